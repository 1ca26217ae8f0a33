"""Interface rules against the bounds when the matrix's Poisson ratio falls below zero.

8 spheres of E = 450 GPa, nu = 0.17 at phi = 0.3 (seed 0) in a matrix of E = 70 GPa and the given
nu, bcc, K and G from the two loadings of eq. 4.5.4. Prints K and G of the 'series' and 'particle'
interface rules at each resolution beside the Voigt and Hashin-Shtrikman bounds of the scene, and
what the bound check of ``solvers.homogenize`` reports.

Usage: ``python benchmarks/bench_interface_poisson.py [--nu 0.3 -0.5 -0.8 -0.95] [--cells 8 12 16 24]``
"""

import argparse
import time
import warnings

import lattice
import rve
import solvers


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--nu", type=float, nargs="+", default=[0.3, -0.5, -0.8, -0.95])
    ap.add_argument("--cells", type=int, nargs="+", default=[8, 12, 16, 24])
    ap.add_argument("--rules", nargs="+", default=["series", "particle"])
    args = ap.parse_args()
    for nu in args.nu:
        scene = rve.spheres(0.3, n=8, matrix=rve.Isotropic(70e9, nu), inclusion=rve.Isotropic(450e9, 0.17), seed=0)
        b = rve.bounds(scene)
        print(f"\nmatrix nu = {nu}: K Voigt {b['K_voigt'] / 1e9:.2f}, HS [{b['K_hs_lower'] / 1e9:.2f}, "
              f"{b['K_hs_upper'] / 1e9:.2f}]; G Voigt {b['G_voigt'] / 1e9:.2f}, HS [{b['G_hs_lower'] / 1e9:.2f}, "
              f"{b['G_hs_upper'] / 1e9:.2f}] GPa")
        print(f"{'rule':9} {'cells':>5} {'K GPa':>8} {'G GPa':>8} {'wall s':>7}  check")
        for rule in args.rules:
            for cells in args.cells:
                t = time.perf_counter()
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    try:
                        h = solvers.homogenize(lattice.discretize(scene, "bcc", cells, interface=rule), only="KG")
                    except (ValueError, RuntimeError) as exc:
                        print(f"{rule:9} {cells:5d}  {type(exc).__name__}: {str(exc)[:90]}")
                        continue
                v = h.info["bounds_violation"] or "inside"
                print(f"{rule:9} {cells:5d} {h.K / 1e9:8.2f} {h.G / 1e9:8.2f} {time.perf_counter() - t:7.1f}  {v}",
                      flush=True)


if __name__ == "__main__":
    main()
