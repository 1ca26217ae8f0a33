"""Benchmark: 100-grain Cu polycrystal RVE (bcc, 2 shells) at cells 24, 32, 48, 64.

Run ``python benchmarks/bench_polycrystal.py`` (``--quick``: cells 12 and 16 with 20 grains, for
CI; ``--cells 24 32`` to choose). For each resolution it reports the build time
(``lattice.discretize``), the homogenization time of the full C (6 load cases, CG with the
``solvers.grain_preconditioner.GrainAMGPreconditioner``, setup included), the CG iterations, the peak resident memory
of the process so far (``resource.getrusage(RUSAGE_SELF).ru_maxrss``, a high-water mark, so it is
monotone over the rows), particles, grain-boundary fraction, K and G, and their change against
the finest run. The first call of the numba kernels is warmed up on a tiny model and not timed.
Other processes sharing the CPU inflate the times; the load average is printed.
"""

from __future__ import annotations

import argparse
import os
import resource
import time
import warnings

import lattice
import rve
import solvers
from rve import material
from rve.polycrystal import polycrystal
from solvers.convergence import richardson
from solvers.grain_preconditioner import SMOOTHERS, GrainAMGPreconditioner

CU = material("Cu")


def run(cells: int, grains: int, seed: int, rtol: float, smoother: str = SMOOTHERS[0]) -> dict:
    scene = polycrystal(grains, CU, seed=seed, hard_core=0.3)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model = lattice.discretize(scene, "bcc", cells, boundaries={"lattice": "rotated"})  # the rotated lattices
    t1 = time.perf_counter()
    M = GrainAMGPreconditioner(model, smoother=smoother)
    h = solvers.homogenize(model, method="cg", preconditioner=M, rtol=rtol)
    t2 = time.perf_counter()
    b = rve.bounds(scene)
    return {
        "cells": cells, "particles": model.n_particles, "gb_fraction": model.info["gb_fraction"],
        "build_s": t1 - t0, "amg_setup_s": M.setup_time, "homogenize_s": t2 - t1, "iterations": h.solve_info.n_iter,
        "peak_rss_GiB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20,
        "K_GPa": h.K / 1e9, "G_GPa": h.G / 1e9, "K_exact": b["K_exact_cubic"] / 1e9,
        "G_hs": (b["G_hs_lower"] / 1e9, b["G_hs_upper"] / 1e9),
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[24, 32, 48, 64])
    ap.add_argument("--grains", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rtol", type=float, default=1e-6)
    ap.add_argument("--smoother", default=SMOOTHERS[0], choices=list(SMOOTHERS))
    ap.add_argument("--quick", action="store_true", help="cells 12 16 with 20 grains (smoke test)")
    args = ap.parse_args(argv)
    cells, grains = ([12, 16], 20) if args.quick else (args.cells, args.grains)
    run(8, 4, 0, args.rtol)  # numba JIT / cache load, not reported
    rows = [run(c, grains, args.seed, args.rtol, args.smoother) for c in cells]
    ref = rows[-1]
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; {grains} grains, Cu, bcc")
    hdr = (f"{'cells':>5} {'particles':>9} {'GB frac':>7} {'build s':>7} {'AMG s':>6} {'homog s':>7} {'iters':>5} "
           f"{'peak GiB':>8} {'K GPa':>8} {'dK %':>6} {'G GPa':>7} {'dG %':>6}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{r['cells']:>5} {r['particles']:>9} {r['gb_fraction']:>7.3f} {r['build_s']:>7.1f} "
              f"{r['amg_setup_s']:>6.1f} "
              f"{r['homogenize_s']:>7.1f} {r['iterations']:>5} {r['peak_rss_GiB']:>8.2f} {r['K_GPa']:>8.2f} "
              f"{100 * (r['K_GPa'] / ref['K_GPa'] - 1):>6.2f} {r['G_GPa']:>7.2f} "
              f"{100 * (r['G_GPa'] / ref['G_GPa'] - 1):>6.2f}")
    print(f"K exact {ref['K_exact']:.2f} GPa; G HS bounds [{ref['G_hs'][0]:.2f}, {ref['G_hs'][1]:.2f}] GPa")
    if len(rows) >= 2:
        a, b = rows[-2], rows[-1]
        K_lim, K_err = richardson(a["K_GPa"], b["K_GPa"], a["cells"], b["cells"])
        G_lim, G_err = richardson(a["G_GPa"], b["G_GPa"], a["cells"], b["cells"])
        print(f"first-order Richardson limit from cells {a['cells']} and {b['cells']}: K {K_lim:.2f} GPa, "
              f"G {G_lim:.2f} GPa (error estimate of the finest run: {K_err:.2f}, {G_err:.2f} GPa)")


if __name__ == "__main__":
    main()
