"""Benchmark: wall time per explicit step on one and on two numba threads against model size.

Run ``python benchmarks/bench_explicit_threads.py`` (homogeneous aluminium-like isotropic block,
bcc in 3D and hex in 2D, undamped velocity Verlet at 0.5 x ``stable_time_step``). Each row times
``--steps`` steps after a warm-up (the first calls compile), best and mean of ``--repeat``; ``threads=None``
with ``numba.set_num_threads`` so that the driver's own 'auto' guard is out of the way. Prints DOF,
microseconds per step (best, mean) for 1 and 2 threads and the ratio of the means;
``solvers.explicit.SERIAL_MAX_DOF`` is set from it (the DOF count above which two threads start to
pay). The load of the machine matters: with busy cores two threads lose far more (BENCHMARKS.md gives
the measured ratios).
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

import lattice
import rve
from solvers.explicit import particle_masses, stable_time_step, verlet

MAT = rve.Isotropic(E=70e9, nu=0.3)


def time_per_step(model, threads: int, steps: int, repeat: int) -> tuple[float, float]:
    """Best and mean wall time [s] of one Verlet step on ``threads`` numba threads."""
    mass = particle_masses(model, 2700.0)
    init, step = verlet(model, mass, 0.5 * stable_time_step(model, mass), threads=None)
    e = np.full(model.dim * (model.dim + 1) // 2, 1e-4)
    old = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        s = step(init(e))  # warm-up (compilation, buffers)
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            for _ in range(steps):
                s = step(s)
            times.append((time.perf_counter() - t0) / steps)
    finally:
        numba.set_num_threads(old)
    return min(times), float(np.mean(times))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells3d", type=int, nargs="+", default=[2, 4, 6, 8, 12, 16])
    ap.add_argument("--cells2d", type=int, nargs="+", default=[4, 8, 16, 32, 64])
    ap.add_argument("--steps", type=int, default=50)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    if numba.config.NUMBA_NUM_THREADS < 2:
        raise SystemExit("numba has one thread only (NUMBA_NUM_THREADS); nothing to compare.")
    print(f"{'lattice':>7} {'cells':>5} {'DOF':>7} {'1 thr best':>10} {'mean':>9} {'2 thr best':>10} {'mean':>9} "
          f"{'2/1':>6}   [us per step]")
    cases = [("bcc", c, rve.homogeneous(MAT)) for c in args.cells3d]
    cases += [("hex", c, rve.homogeneous(MAT, dim=2)) for c in args.cells2d]
    for structure, cells, scene in cases:
        m = lattice.discretize(scene, structure, cells=cells)
        (b1, t1), (b2, t2) = (time_per_step(m, nt, args.steps, args.repeat) for nt in (1, 2))
        print(f"{structure:>7} {cells:5d} {m.n_dof:7d} {1e6 * b1:10.1f} {1e6 * t1:9.1f} {1e6 * b2:10.1f} "
              f"{1e6 * t2:9.1f} {t2 / t1:6.2f}", flush=True)


if __name__ == "__main__":
    main()
