"""Benchmark: the overlap threshold of the grain boundaries (``gb_threshold``, radii R).

Run ``python benchmarks/bench_gb_threshold.py`` (W, 8 grains, seed 1, hard core 0.3, bcc, 16
cells, default compensation, full C). W's grains are nearly isotropic, so the K and G errors
against its isotropic moduli are the boundary model's. Prints particles, boundary fraction,
one-sided particles of the balance and the errors [%] for each threshold.
"""

from __future__ import annotations

import argparse
import warnings

import lattice
import rve
import solvers
import solvers.grain_preconditioner
from rve import material

W = material("W")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--thresholds", type=float, nargs="+", default=[0.8, 1.0, 1.2, 1.4, 1.6])
    ap.add_argument("--cells", type=int, default=16)
    args = ap.parse_args(argv)
    p = rve.polycrystal(8, W, seed=1, hard_core=0.3)
    b = rve.bounds(p)
    print(f"{'thr R':>6} {'particles':>9} {'GB frac':>7} {'one-sided':>9} {'K err %':>8} {'G err %':>8}")
    for thr in args.thresholds:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            m = lattice.discretize(p, "bcc", args.cells, boundaries={"threshold": thr})
        pc = solvers.grain_preconditioner.GrainAMGPreconditioner(m)
        h = solvers.homogenize(m, method="cg", preconditioner=pc, rtol=1e-8)
        print(f"{thr:6.2f} {m.n_particles:9d} {m.info['gb_fraction']:7.3f} "
              f"{m.info['gb_balance']['one_sided_particles']:9d} {100 * (h.K / b['K_exact_cubic'] - 1):8.3f} "
              f"{100 * (h.G / b['G_hill'] - 1):8.3f}", flush=True)


if __name__ == "__main__":
    main()
