"""Speed, memory and convergence of the full-C homogenization of a 30-sphere voxel composite.

Scene: 30 non-overlapping spheres at volume fraction 0.3 (``rve.packing.pack_spheres(0.3, n=30, seed=0)``),
voxelized at one voxel per lattice cell; matrix E = 70 GPa, nu = 0.3; spheres E = 450 GPa,
nu = 0.17; bcc lattice, periodic boundary conditions, six load cases, default solver
(FFT-preconditioned CG). Each size runs in a fresh subprocess so that the peak resident memory
(``ru_maxrss``) belongs to that size alone; inside it a small warm-up run compiles the kernels
first, so the times exclude JIT compilation.

Usage::

    python benchmarks/bench_homogenize.py                 # cells 16 32 48 64
    python benchmarks/bench_homogenize.py --cells 16 32   # a subset
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time


def run_one(cells: int) -> dict:
    import numpy as np

    import lattice
    import rve
    import rve.packing
    import solvers

    matrix = rve.material("composite_matrix")  # Table 4.5.1
    sphere = rve.material("composite_particle")
    pk = rve.packing.pack_spheres(0.3, n=30, seed=0)

    def scene(n):
        lab = (rve.packing.voxelize_spheres(pk.centers, pk.radii, pk.box, (n,) * 3) > 0).astype(np.int64)
        return rve.voxels(lab, [matrix, sphere], voxel_size=1.0 / n)

    solvers.homogenize(lattice.discretize(scene(6), "bcc", cells=6), method="cg")  # JIT warm-up
    sc = scene(cells)
    t0 = time.perf_counter()
    model = lattice.discretize(sc, "bcc", cells=cells)
    t1 = time.perf_counter()
    h = solvers.homogenize(model)
    t2 = time.perf_counter()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    return {
        "cells": cells, "particles": model.n_particles, "dof": model.n_dof,
        "iterations": h.solve_info.n_iter, "build_s": t1 - t0, "homogenize_s": t2 - t1,
        "total_s": t2 - t0, "peak_GiB": peak / 2**30, "K_GPa": h.K / 1e9, "G_GPa": h.G / 1e9,
        "precond": h.solve_info.preconditioner, "estimate_GiB": model.info["memory_estimate_bytes"] / 2**30,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[16, 32, 48, 64])
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one is not None:
        print(json.dumps(run_one(args.one)))
        return
    rows = []
    for c in args.cells:
        out = subprocess.run([sys.executable, __file__, "--one", str(c)], capture_output=True, text=True, check=True)
        rows.append(json.loads(out.stdout.strip().splitlines()[-1]))
    ref = rows[-1]
    print(f"{'cells':>5} {'particles':>10} {'DOF':>10} {'iter':>5} {'build s':>8} {'homog s':>8} {'total s':>8} "
          f"{'peak GiB':>9} {'est GiB':>8} {'K GPa':>9} {'G GPa':>9} {'dK %':>7} {'dG %':>7}")
    for r in rows:
        dK = 100 * (r["K_GPa"] - ref["K_GPa"]) / ref["K_GPa"]
        dG = 100 * (r["G_GPa"] - ref["G_GPa"]) / ref["G_GPa"]
        print(f"{r['cells']:5d} {r['particles']:10,d} {r['dof']:10,d} {r['iterations']:5d} {r['build_s']:8.2f} "
              f"{r['homogenize_s']:8.2f} {r['total_s']:8.2f} {r['peak_GiB']:9.2f} {r['estimate_GiB']:8.2f} "
              f"{r['K_GPa']:9.3f} {r['G_GPa']:9.3f} {dK:7.2f} {dG:7.2f}")


if __name__ == "__main__":
    main()
