"""Benchmark of sphere composites through ``rve.spheres``: packing and build + homogenize times.

Run ``python benchmarks/bench_composites.py`` (``--quick``: only the 30-sphere packing and the
cells-16 composite). Reported:

1. packing time of ``rve.composite.spheres`` for phi = 0.55 with 30 spheres and phi = 0.60 with
   500 spheres (target: each below 10 s on a 2-core machine), second call timed (the
   first compiles / loads the numba kernels);
2. the dissertation RVE (30 spheres, phi = 0.3, Table 4.5.1 phases) on bcc lattices of
   ``--cells`` (default 16 and 32): build time, homogenization time (full C, six load cases),
   CG iterations, peak RSS growth, K and G and their change against the finest run.
"""

from __future__ import annotations

import argparse
import resource
import time
import warnings

import lattice
import rve
import solvers
from rve.composite import spheres

MATRIX = rve.material("composite_matrix")  # Table 4.5.1
SPHERE = rve.material("composite_particle")
PACKING_CASES = [(0.55, 30), (0.60, 500)]


def _rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def bench_packing(cases, seed: int = 0) -> list[dict]:
    rows = []
    for phi, n in cases:
        kw = dict(n=n, matrix=MATRIX, inclusion=SPHERE, seed=seed)
        spheres(phi, **kw)  # JIT / cache load, not timed
        t0 = time.perf_counter()
        s = spheres(phi, **kw)
        dt = time.perf_counter() - t0
        rows.append(dict(phi=phi, n=n, time_s=dt, achieved=s.volume_fraction,
                         overlaps=len(s.packing.overlaps()), mc_acceptance=s.packing.info["mc_acceptance"]))
    return rows


def bench_composite(cells_list, seed: int = 0, structure: str = "bcc") -> list[dict]:
    s = spheres(0.3, n=30, matrix=MATRIX, inclusion=SPHERE, seed=seed)
    b = rve.bounds(s)
    lattice.discretize(s, structure, cells=8)  # warm-up (JIT), not timed
    rows = []
    for cells in cells_list:
        rss0 = _rss_mib()
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            m = lattice.discretize(s, structure, cells=cells)
        t1 = time.perf_counter()
        h = solvers.homogenize(m)
        t2 = time.perf_counter()
        rows.append(dict(cells=cells, particles=m.n_particles, build_s=t1 - t0, solve_s=t2 - t1,
                         n_iter=h.solve_info.n_iter, rss_growth_MiB=_rss_mib() - rss0, K=h.K / 1e9, G=h.G / 1e9))
    finest = rows[-1]
    for r in rows:
        r["dK_%"] = 100 * (r["K"] - finest["K"]) / finest["K"]
        r["dG_%"] = 100 * (r["G"] - finest["G"]) / finest["G"]
    print(f"HS bounds: K [{b['K_hs_lower'] / 1e9:.2f}, {b['K_hs_upper'] / 1e9:.2f}], "
          f"G [{b['G_hs_lower'] / 1e9:.2f}, {b['G_hs_upper'] / 1e9:.2f}] GPa; MT K {b['K_mt'] / 1e9:.2f}, "
          f"SC K {b['K_sc'] / 1e9:.2f}, G {b['G_sc'] / 1e9:.2f} GPa")
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="30-sphere packing and cells 16 only")
    parser.add_argument("--cells", type=int, nargs="+", default=[16, 32], help="bcc cells per edge (default 16 32)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    cases = PACKING_CASES[:1] if args.quick else PACKING_CASES
    cells = [16] if args.quick else sorted(args.cells)

    print("Packing through rve.spheres (second call timed)")
    print(f"{'phi':>6} {'n':>5} {'time [s]':>9} {'achieved phi':>14} {'overlaps':>8} {'MC acc.':>7}")
    for r in bench_packing(cases, args.seed):
        print(f"{r['phi']:>6.2f} {r['n']:>5d} {r['time_s']:>9.3f} {r['achieved']:>14.12f} {r['overlaps']:>8d} "
              f"{r['mc_acceptance']:>7.3f}")
    print()
    print("30 spheres, phi = 0.3, bcc, series interface: build + homogenize (full C)")
    rows = bench_composite(cells, args.seed)
    print(f"{'cells':>5} {'particles':>9} {'build [s]':>9} {'solve [s]':>9} {'CG it.':>12} {'RSS+ [MiB]':>10} "
          f"{'K [GPa]':>8} {'G [GPa]':>8} {'dK %':>6} {'dG %':>6}")
    for r in rows:
        print(f"{r['cells']:>5d} {r['particles']:>9d} {r['build_s']:>9.2f} {r['solve_s']:>9.2f} {str(r['n_iter']):>12} "
              f"{r['rss_growth_MiB']:>10.0f} {r['K']:>8.2f} {r['G']:>8.2f} {r['dK_%']:>6.2f} {r['dG_%']:>6.2f}")


if __name__ == "__main__":
    main()
