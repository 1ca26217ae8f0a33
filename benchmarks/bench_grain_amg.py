"""Benchmark: the pieces of the auxiliary-matrix AMG on the 100-grain Cu polycrystal.

Run ``python benchmarks/bench_grain_amg.py --cells 48`` (``--cells 16`` for a quick look). It
builds the scene of ``bench_polycrystal.py`` once and prints

* the assembly of the auxiliary matrix: the numba block assembly (``auxiliary_matrix``) against
  the sparse triple product ``B^T diag(h) B`` it replaced, and their largest difference;
* one block V-cycle on 6 random residuals for each Gauss-Seidel smoother;
* for each smoother (``--smoothers``): the preconditioner setup, the full-C homogenization
  (setup included), the CG iterations, K and G.

The numba kernels are warmed up on a tiny model first. Single runs: other processes sharing the
CPU inflate the times (the load average is printed).
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np
import scipy.sparse as sp

import lattice
import solvers
from lattice.energy import elongation_matrix
from rve import material
from rve.polycrystal import polycrystal
from solvers.grain_preconditioner import SMOOTHERS, GrainAMGPreconditioner, auxiliary_matrix, lumped_bond_diagonal

CU = material("Cu")


def _model(cells: int, grains: int, seed: int):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return lattice.discretize(polycrystal(grains, CU, seed=seed, hard_core=0.3), "bcc", cells,
                                  boundaries={"lattice": "rotated"})  # grain-AMG on the rotated lattices


def measure(cells: int, grains: int, seed: int = 0, smoothers=SMOOTHERS) -> dict:
    """Build the RVE, compare the two assemblies of the auxiliary matrix and homogenize with each
    smoother. Returns the figures the table prints (times in s, moduli in Pa)."""
    warm = _model(8, 4, 0)
    GrainAMGPreconditioner(warm)(np.zeros((6, warm.n_particles, 3)))
    auxiliary_matrix(warm)
    m = _model(cells, grains, seed)
    t0 = time.perf_counter()
    A = auxiliary_matrix(m)
    t1 = time.perf_counter()
    B = elongation_matrix(m)
    A_ref = B.T @ (sp.diags_array(lumped_bond_diagonal(m)) @ B)
    A_ref = sp.csr_array(0.5 * (A_ref + A_ref.T))
    t2 = time.perf_counter()
    out = {"particles": m.n_particles, "assembly_s": t1 - t0, "triple_product_s": t2 - t1,
           "assembly_difference": float(abs(A - A_ref).max() / abs(A_ref).max()), "rows": []}
    R = np.random.default_rng(0).standard_normal((6, m.n_particles, 3))
    for name in smoothers:
        t0 = time.perf_counter()
        M = GrainAMGPreconditioner(m, smoother=name)
        t1 = time.perf_counter()
        M(R)
        t2 = time.perf_counter()
        h = solvers.homogenize(m, method="cg", preconditioner=M, rtol=1e-6)
        t3 = time.perf_counter()
        out["rows"].append({"smoother": name, "setup_s": t1 - t0, "vcycle_s": t2 - t1,
                            "homogenize_s": t3 - t2 + t1 - t0,
                            "iterations": h.solve_info.n_iter, "K": h.K, "G": h.G})
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=48)
    ap.add_argument("--grains", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--smoothers", nargs="+", default=list(SMOOTHERS), choices=list(SMOOTHERS))
    args = ap.parse_args(argv)
    r = measure(args.cells, args.grains, args.seed, args.smoothers)
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; {args.grains} grains, Cu, bcc, "
          f"{args.cells} cells, {r['particles']} particles")
    print(f"auxiliary matrix: numba blocks {r['assembly_s']:.2f} s, "
          f"sparse triple product {r['triple_product_s']:.2f} s, "
          f"max difference {r['assembly_difference']:.1e}")
    print(f"{'smoother':>16} {'setup s':>8} {'V-cycle s':>10} {'homog s':>8} {'iters':>6} {'K GPa':>8} {'G GPa':>8}")
    for row in r["rows"]:
        print(f"{row['smoother']:>16} {row['setup_s']:8.2f} {row['vcycle_s']:10.2f} {row['homogenize_s']:8.2f} "
              f"{row['iterations']:6d} {row['K'] / 1e9:8.3f} {row['G'] / 1e9:8.3f}", flush=True)


if __name__ == "__main__":
    main()
