"""Benchmark: boundary compensation against the grains' Poisson's ratio (isotropic grains).

Run ``python benchmarks/bench_grain_poisson.py --cells 8 12``. A polycrystal of an isotropic
crystal is exactly the crystal, so every error is the boundary model's. For each Poisson's ratio
and resolution it prints the K and G errors [%] (two loadings of eq. 4.5.4) with
``gb_compensation`` 'none', 'balance' and 'affine' (4 grains, seed 0, hard core 0.3, bcc,
E = 100 GPa), or the error class when the build refuses.
"""

from __future__ import annotations

import argparse
import warnings

import lattice
import lattice.gb_balance
import rve
import solvers
import solvers.grain_preconditioner


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[8, 12])
    ap.add_argument("--nu", type=float, nargs="+", default=[-0.5, 0.1, 0.3, 0.45, 0.49])
    ap.add_argument("--grains", type=int, default=4)
    args = ap.parse_args(argv)
    rules = ("none", "balance", "affine")
    print(f"{'nu':>5} {'cells':>5} " + " ".join(f"{c + ' K %':>12} {c + ' G %':>12}" for c in rules))
    for nu in args.nu:
        p = rve.polycrystal(args.grains, rve.Isotropic(E=100e9, nu=nu), seed=0, hard_core=0.3)
        b = rve.bounds(p)
        for cells in args.cells:
            cols = []
            for comp in ("none", "balance", "affine"):
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore", UserWarning)
                        m = lattice.discretize(p, "bcc", cells, boundaries={"compensation": comp})
                    h = solvers.homogenize(m, only="KG", method="cg",
                                           preconditioner=solvers.grain_preconditioner.GrainAMGPreconditioner(m),
                                           rtol=1e-8)
                    cols += [f"{100 * (h.K / b['K_voigt'] - 1):12.2f}", f"{100 * (h.G / b['G_voigt'] - 1):12.2f}"]
                except lattice.gb_balance.BalanceError:
                    cols += [f"{'BalanceError':>12}", f"{'':>12}"]
            print(f"{nu:5.2f} {cells:5d} " + " ".join(cols), flush=True)


if __name__ == "__main__":
    main()
