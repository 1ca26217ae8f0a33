"""Benchmark: a laminate of two crystals (one per phase) on rotated lattices against its exact C.

Run ``python benchmarks/bench_several_crystals.py``. Two layers normal to z, one voxel each, of a
label image (``rve.polycrystal_from_labels``), bcc with 2 shells on rotated lattices; the box is
``n x n x 2k`` lattice cells (``k`` cells per layer). For each case it prints the largest error of
C relative to the largest entry of the exact laminate C (``rve.estimates.laminate_exact``) and the
wall time. Cases: Cu | Al unrotated (the two lattices share their sites); Cu | Al rotated by
(0.3, 0.5, 0.2) and (1.1, 0.4, 2.0) rad (several crystals: no boundary compensation); and one Cu
crystal with the same rotations, uncompensated and with the hydrostatic balance, for comparison.
The numbers are quoted in docs/microstructures.md.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import lattice
import rve
import solvers

CU, AL = rve.material("Cu"), rve.material("Al")
TURNED = np.array([[0.3, 0.5, 0.2], [1.1, 0.4, 2.0]])


def _error(mats, angles, n: int, k: int, compensation: str) -> tuple[float, float]:
    p = rve.polycrystal_from_labels(np.array([0, 1]).reshape(1, 1, 2), angles, list(mats), phases=[0, 1],
                                    voxel_size=[float(n), float(n), float(k)])
    Cs = [rve.tensors.rotate_stiffness(m.stiffness_for(3, "strain"), rve.tensors.rotation_matrix(a).reshape(3, 3))
          for m, a in zip(mats, angles)]
    C_ex = rve.estimates.laminate_exact(Cs, [0.5, 0.5], normal=2)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the bounds warning of the soft rotated boundaries
        m = lattice.discretize(p, "bcc", n, boundaries={"lattice": "rotated", "compensation": compensation})
        C = solvers.homogenize(m).C
    return float(np.abs(C - C_ex).max() / np.abs(C_ex).max()), time.perf_counter() - t0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[5, 10], help="in-plane cells n (k = 8 n / 5)")
    args = ap.parse_args(argv)
    cases = [("Cu | Al, unrotated", (CU, AL), np.zeros((2, 3)), "auto"),
             ("Cu | Al, rotated", (CU, AL), TURNED, "auto"),
             ("Cu | Cu, rotated, none", (CU, CU), TURNED, "none"),
             ("Cu | Cu, rotated, balance", (CU, CU), TURNED, "balance")]
    print(f"{'case':<28} {'n':>3} {'k':>3} {'C error %':>10} {'wall s':>7}")
    for name, mats, angles, comp in cases:
        for n in args.sizes:
            k = 8 * n // 5
            err, wall = _error(mats, angles, n, k, comp)
            print(f"{name:<28} {n:>3} {k:>3} {100 * err:>10.2f} {wall:>7.1f}")


if __name__ == "__main__":
    main()
