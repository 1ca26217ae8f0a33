"""Benchmark of ellipsoid and fibre composites through ``rve.ellipsoids``: packing speed and the lattice
against Mori-Tanaka.

Run ``python benchmarks/bench_ellipsoids.py`` (``--quick``: packing only; ``--cells 16 24 32``: the
resolutions of the lattice sections). Reported:

1. packing time of :func:`rve.ellipsoids.pack_ellipsoids` at phi = 0.3, aspect ratio 5 (random,
   aligned, tensor-drawn spheroids, capped cylinders, oblate platelets; 200 and 500 inclusions;
   goal: under a minute), second call timed (the first compiles or loads the numba kernels; wall
   and CPU time of the process: the kernels are serial, so CPU time is the wall time of an idle core), with
   the achieved fraction, the smallest pair contact room (>= 1: no overlap), the largest deviation
   of the sample's orientation tensor from the target;
2. aligned prolate spheroids (aspect ratio 5, ``composite_matrix`` / ``composite_particle``) at
   phi = 0.05 (20 fibres) and 0.2 (100 fibres) on bcc lattices of ``--cells``: the five
   transversely isotropic constants against Mori-Tanaka (the lower Hashin-Shtrikman-Willis bound
   of aligned spheroidal statistics), their relative deviation, and whether each lies between the
   HS-Willis bounds; the distance of C from transverse isotropy;
3. random spheroids (aspect 5, phi = 0.2, 200 fibres): the anisotropy index of the lattice C next
   to that of Mori-Tanaka over the same 200 orientations, K and G against the isotropic HS bounds.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import lattice
import rve
import solvers
from rve.ellipsoids import orientation_tensor, pack_ellipsoids
from rve.estimates import anisotropy_index, hashin_shtrikman_spheroids
from rve.estimates import transversely_isotropic_constants as ti
from rve.tensors import bulk_shear_from_stiffness

MATRIX = rve.material("composite_matrix")
FIBRE = rve.material("composite_particle")
KEYS = ("C11", "C12", "C13", "C33", "C44")
PACKING_CASES = [
    ("random spheroids", 200, dict(aspect_ratio=5.0)),
    ("random spheroids", 500, dict(aspect_ratio=5.0)),
    ("aligned spheroids", 500, dict(aspect_ratio=5.0, orientation="aligned")),
    ("tensor diag(.7,.2,.1)", 200, dict(aspect_ratio=5.0, orientation=np.diag([0.7, 0.2, 0.1]))),
    ("random cylinders", 200, dict(aspect_ratio=5.0, shape="cylinder")),
    ("random platelets 1/5", 200, dict(aspect_ratio=0.2)),
    ("random spheroids cv 0.1", 300, dict(aspect_ratio=5.0, polydispersity=0.1)),
]


def bench_packing(seed: int = 0) -> None:
    print("Packing at phi = 0.3 (second call timed)")
    print(f"{'case':>26} {'n':>5} {'wall [s]':>9} {'CPU [s]':>8} {'cycles':>7} {'achieved phi':>13} {'min room':>9} "
          f"{'|A - A0|':>9}")
    for name, n, kw in PACKING_CASES:
        pack_ellipsoids(0.3, n, seed=seed + 1, **kw)
        t0, c0 = time.perf_counter(), time.process_time()
        pk = pack_ellipsoids(0.3, n, seed=seed, **kw)
        dt, cpu = time.perf_counter() - t0, time.process_time() - c0
        o = kw.get("orientation", "random")
        target = np.eye(3) / 3 if isinstance(o, str) and o == "random" else (
            np.diag([0.0, 0.0, 1.0]) if isinstance(o, str) else o)
        dev = float(np.abs(orientation_tensor(pk.axes) - target).max())
        print(f"{name:>26} {n:>5} {dt:>9.2f} {cpu:>8.2f} {pk.info['cycles']:>7} {pk.volume_fraction:>13.10f} "
              f"{pk.info['min_contact']:>9.4f} {dev:>9.1e}")


def _homogenize(scene, cells: int):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        m = lattice.discretize(scene, "bcc", cells=cells)
        h = solvers.homogenize(m)
    return h.C, m.n_particles, time.perf_counter() - t0


def bench_aligned(phi: float, n: int, cells_list, seed: int = 0) -> None:
    s = rve.ellipsoids(phi, n, 5.0, matrix=MATRIX, inclusion=FIBRE, orientation="aligned", seed=seed)
    mt = ti(s.mori_tanaka())
    hs = hashin_shtrikman_spheroids(MATRIX.stiffness_for(3, "strain"), FIBRE.stiffness_for(3, "strain"), phi, 5.0)
    up = ti(hs["C_hs_upper"])
    print(f"\nAligned spheroids, aspect 5, phi = {phi}, {n} fibres (semi-axes {s.packing.semi_axes[0].round(4)} of a "
          "unit box); GPa")
    print(f"{'':>22}" + "".join(f"{k:>9}" for k in KEYS))
    print(f"{'Mori-Tanaka = HS low':>22}" + "".join(f"{mt[k] / 1e9:>9.3f}" for k in KEYS))
    print(f"{'HS-Willis upper':>22}" + "".join(f"{up[k] / 1e9:>9.3f}" for k in KEYS))
    for cells in cells_list:
        C, npart, dt = _homogenize(s, cells)
        d = ti(C)
        print(f"{f'cells {cells} ({npart})':>22}" + "".join(f"{d[k] / 1e9:>9.3f}" for k in KEYS)
              + f"   {dt:.0f} s, TI residual {d['residual']:.4f}")
        print(f"{'  dev. from MT %':>22}" + "".join(f"{100 * (d[k] / mt[k] - 1):>9.2f}" for k in KEYS)
              + "   inside HS: " + "".join("y" if mt[k] <= d[k] <= up[k] else "n" for k in KEYS))


def bench_random(cells_list, seed: int = 0) -> None:
    s = rve.ellipsoids(0.2, 200, 5.0, matrix=MATRIX, inclusion=FIBRE, orientation="random", seed=seed)
    Cs = s.mori_tanaka()
    b = rve.bounds(s)
    print("\nRandom spheroids, aspect 5, phi = 0.2, 200 fibres")
    print(f"MT over the 200 orientations: anisotropy index {anisotropy_index(Cs):.4f}; exact random average: "
          "K {:.3f}, G {:.3f} GPa".format(*(v / 1e9 for v in bulk_shear_from_stiffness(s.mori_tanaka("random")))))
    print(f"isotropic HS: K [{b['K_hs_lower'] / 1e9:.3f}, {b['K_hs_upper'] / 1e9:.3f}], "
          f"G [{b['G_hs_lower'] / 1e9:.3f}, {b['G_hs_upper'] / 1e9:.3f}] GPa")
    for cells in cells_list:
        C, npart, dt = _homogenize(s, cells)
        K, G = bulk_shear_from_stiffness(C)
        print(f"cells {cells} ({npart}): anisotropy index {anisotropy_index(C):.4f}, K {K / 1e9:.3f}, "
              f"G {G / 1e9:.3f} GPa ({dt:.0f} s)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="packing only")
    ap.add_argument("--cells", type=int, nargs="+", default=[16, 24, 32])
    args = ap.parse_args()
    bench_packing()
    if args.quick:
        return
    bench_aligned(0.05, 20, args.cells)
    bench_aligned(0.2, 100, args.cells)
    bench_random(args.cells[:2])


if __name__ == "__main__":
    main()
