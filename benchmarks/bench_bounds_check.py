"""The bound self-check on the validation sets of BENCHMARKS.md .

Runs the composite validation set (the Table 4.5.1 composite: 30 and 50 spheres, phi 0.1 / 0.3 /
0.5, three seeds, 12 and 24 bcc cells, series rule, K and G from eq. 4.5.4) and the polycrystal set
(40 random grains of Cu, Fe, W, Al, three seeds, the default lattice, which is the global one, at
16 / 24 cells, full C), and prints for every run the moduli, the Hashin-Shtrikman bounds of the
scene and what the check of ``solvers.homogenize`` reports (``info['bounds_violation']``).

Usage: ``python benchmarks/bench_bounds_check.py [--sets composite polycrystal] [--composite-cells 12 24]
[--polycrystal-cells 16 24] [--seeds 0 1 2]``
"""

import argparse
import time
import warnings

import lattice
import rve
import solvers


def _run(scene, structure, cells, only):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t = time.perf_counter()
        m = lattice.discretize(scene, structure, cells)
        h = solvers.homogenize(m, only=only)
    return m, h, time.perf_counter() - t


def _row(label, m, h, wall):
    b = m.bounds
    hs = (f"[{b.K_hs_lower / 1e9:8.3f}, {b.K_hs_upper / 1e9:8.3f}] "
          f"[{b.G_hs_lower / 1e9:8.3f}, {b.G_hs_upper / 1e9:8.3f}]")
    v = h.info["bounds_violation"] or "inside"
    print(f"{label:34} {h.K / 1e9:9.3f} {h.G / 1e9:9.3f}  {hs}  {wall:6.1f}  {v}", flush=True)
    return bool(h.info["bounds_violation"])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--sets", nargs="+", default=["composite", "polycrystal"])
    ap.add_argument("--composite-cells", type=int, nargs="+", default=[12, 24])
    ap.add_argument("--polycrystal-cells", type=int, nargs="+", default=[16, 24])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = ap.parse_args()
    head = f"{'case':34} {'K GPa':>9} {'G GPa':>9}  {'HS K [lo, up]':>20} {'HS G [lo, up]':>20}  {'wall s':>6}  check"
    flagged = total = 0
    if "composite" in args.sets:
        print("Composite validation set (bcc, series, only='KG'; HS of the scene)")
        print(head)
        matrix, sphere = rve.material("composite_matrix"), rve.material("composite_particle")
        for phi in (0.1, 0.3, 0.5):
            for n in (30, 50):
                for seed in args.seeds:
                    scene = rve.spheres(phi, n=n, matrix=matrix, inclusion=sphere, seed=seed)
                    for cells in args.composite_cells:
                        m, h, wall = _run(scene, "bcc", cells, "KG")
                        flagged += _row(f"phi {phi} n {n} seed {seed} cells {cells}", m, h, wall)
                        total += 1
    if "polycrystal" in args.sets:
        print("\nPolycrystal set (40 grains, hard core 0.3, default lattice, full C)")
        print(head)
        for name in ("Cu", "Fe", "W", "Al"):
            for seed in args.seeds:
                scene = rve.polycrystal(40, rve.material(name), seed=seed, hard_core=0.3)
                for cells in args.polycrystal_cells:
                    m, h, wall = _run(scene, "bcc", cells, None)
                    flagged += _row(f"{name} seed {seed} cells {cells} ({m.info['gb_method']})", m, h, wall)
                    total += 1
    print(f"\n{flagged} of {total} runs outside a bound")


if __name__ == "__main__":
    main()
