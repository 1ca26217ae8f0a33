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
   to that of Mori-Tanaka over the same 200 orientations, K and G against the isotropic HS bounds;
4. ``--convergence`` (instead of 2 and 3): the aligned composites for ``--seeds`` at every
   ``--cells``: the deviation of the five constants from MT at the model's particle fraction, the
   quadratic-form excess of C below the lower HS-Willis bound (``lattice.references``), the
   first-order Richardson limit of the two finest resolutions (``solvers.convergence.richardson``)
   and, per seed, the sample's own Hashin-Shtrikman bounds (:func:`sample_hs_bounds`: rigorous for
   that periodic sample, without the assumption of ellipsoidal statistics);
5. ``--own-hs 100 200 400``: only those own bounds at phi = 0.2 for more fibres in the same box
   (the cross part to ``N = 16 (n / 100)^(1/3)``);
6. ``--voxel-check 96 128 160``: only the check of the own bound (seed 2) against the same sum from
   FFTs of the voxelized sample, with the first-order limit of the two finest.

The sample's own bounds: with a homogeneous reference ``C0`` below (above) both phases and a
polarisation constant in each phase, the HS variational principle bounds the effective stiffness
of one periodic microstructure by ``C0 + phi [(C_i - C0)^-1 + (1 - phi) P_s]^-1`` (two phases; the
upper bound likewise with the stiff phase as reference), where ``phi (1 - phi) P_s = sum_{k != 0}
Gamma0(k / |k|) |chi(k)|^2`` over the box's wave vectors, ``chi(k)`` the Fourier coefficient of
the inclusion indicator. For identical aligned spheroids ``chi(k) = (v / V) F(|A k|) sum_i
exp(-i k x_i)`` with ``F(q) = 3 (sin q - q cos q) / q^3`` and ``A`` the semi-axes. Ellipsoidal
statistics give ``P_s = P`` of the spheroid (the HS-Willis bounds, the lower one MT); a finite sample
does not. The sum splits into the self part (``n F^2``, summed to ``|k_i| <= 2 pi 80 / L``; its
rest by Parseval, ``sum_k |chi_1(k)|^2 = v / V``, spread over directions by the asymptotic weight)
and the cross part (to ``|k_i| <= 2 pi N / L``; N = 16 and 24 agree to 0.02 %, the self part to
80 and 160 to 1e-5). Checked against the
same sum from the FFT of the voxelized sample (96, 128, 160 voxels: first order in the voxel size,
its Richardson limit within 0.15 % of the analytic value in C33).
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import lattice
import rve
import solvers
from lattice.options import INTERFACE_RULES
from lattice.references import quadratic_form_excess
from rve.ellipsoids import orientation_tensor, pack_ellipsoids
from rve.estimates import _mori_tanaka as _mt
from rve.estimates import anisotropy_index, hashin_shtrikman_spheroids, mori_tanaka
from rve.estimates import transversely_isotropic_constants as ti
from rve.tensors import bulk_shear_from_stiffness
from solvers.convergence import richardson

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


def _gamma_sum(C0, n, w) -> np.ndarray:
    """``sum_m w_m Gamma0(n_m)`` (3, 3, 3, 3) over unit vectors ``n`` (m, 3), isotropic ``C0`` (Voigt),
    from the second and fourth moments of the directions."""
    K0, G0 = bulk_shear_from_stiffness(C0)
    lam, mu = K0 - 2 * G0 / 3, G0
    M2 = (n * w[:, None]).T @ n
    A = np.stack([n[:, i] * n[:, j] for i in range(3) for j in range(3)], 1)
    M4 = ((A * w[:, None]).T @ A).reshape(3, 3, 3, 3)
    d = np.eye(3)
    sym = sum(np.einsum(f"{a},{b}->ijkl", d, M2) for a, b in (("ik", "jl"), ("il", "jk"), ("jk", "il"), ("jl", "ik")))
    return sym / (4 * mu) - (lam + mu) / (mu * (lam + 2 * mu)) * M4


def _form(q: np.ndarray) -> np.ndarray:
    q = np.maximum(q, 1e-12)
    return np.where(q < 1e-3, 1 - q * q / 10, 3 * (np.sin(q) - q * np.cos(q)) / q**3)


def _waves(r: np.ndarray, r3, L: float) -> np.ndarray:
    I = np.stack(np.meshgrid(r, r, r3, indexing="ij"), -1).reshape(-1, 3)
    return 2 * np.pi * I[np.any(I != 0, axis=1)] / L


def sample_polarization(pk, C0, n_cross: int = 16, n_self: int = 80) -> np.ndarray:
    """``P_s`` (3, 3, 3, 3) of a packing of identical aligned spheroids in a cubic box (module docstring)."""
    L, ax, R = float(np.asarray(pk.box).ravel()[0]), pk.semi_axes[0], pk.rotations[0]
    v, n = 4 * np.pi * ax.prod() / 3 / L**3, pk.n
    phi = n * v
    k = _waves(np.arange(-n_cross, n_cross + 1), np.arange(-n_cross, n_cross + 1), L)
    S = np.concatenate([np.abs(np.exp(-1j * (kc @ pk.centers.T)).sum(1)) ** 2 - n for kc in np.array_split(k, 40)])
    w = v**2 * _form(np.linalg.norm((k @ R) * ax, axis=1)) ** 2 * S
    P = _gamma_sum(C0, k / np.linalg.norm(k, axis=1)[:, None], w)
    r, mass = np.arange(-n_self, n_self + 1), 0.0
    for i3 in r:
        k = _waves(r, [i3], L)
        w = n * v**2 * _form(np.linalg.norm((k @ R) * ax, axis=1)) ** 2
        mass += w.sum()
        P += _gamma_sum(C0, k / np.linalg.norm(k, axis=1)[:, None], w)
    eta, wq = _mt._sphere_quadrature(96)  # the rest (Parseval), weighted as F^2 ~ |A k|^-4 outside a cube
    dw = wq * np.linalg.norm((eta @ R) * ax, axis=1) ** -4 * np.abs(eta).max(1)
    P += (n * (v - v * v) - mass) * _gamma_sum(C0, eta, dw / dw.sum())
    return P / (phi * (1 - phi))


def voxel_polarization(scene, C0, voxels: int):
    """``P_s`` from the FFT of the voxelized inclusion indicator (the check of :func:`sample_polarization`),
    and the voxel image's inclusion fraction."""
    chi = (scene.voxelize(voxels) == 1).astype(float)
    phi = float(chi.mean())
    w = (np.abs(np.fft.fftn(chi) / chi.size) ** 2).ravel()
    f = np.fft.fftfreq(voxels, 1.0 / voxels)
    k = np.stack(np.meshgrid(f, f, f, indexing="ij"), -1).reshape(-1, 3)
    keep = np.any(k != 0, axis=1)
    k, w = k[keep], w[keep]
    return _gamma_sum(C0, k / np.linalg.norm(k, axis=1)[:, None], w) / (phi * (1 - phi)), phi


def _hs_from_polarization(P, C0, phi: float) -> np.ndarray:
    """Two-phase HS with the reference ``C0`` and the polarisation tensor ``P`` (Voigt (6, 6))."""
    Cm, Ci = MATRIX.stiffness_for(3, "strain"), FIBRE.stiffness_for(3, "strain")
    S0 = _mt._mandel_from_tensor(P) @ _mt._mandel_from_voigt(C0)
    M = _mt._reference_estimate(_mt._mandel_from_voigt(C0), _mt._mandel_from_voigt(Cm), _mt._mandel_from_voigt(Ci),
                                phi, S0, np.eye(3)[None])
    return _mt._voigt_from_mandel(M)


def bench_voxel_check(voxels, seed: int = 2) -> None:
    """C33 of the own HS lower bound (phi 0.2, 100 fibres) from the analytic sum and from voxel FFTs."""
    Cm = MATRIX.stiffness_for(3, "strain")
    s = rve.ellipsoids(0.2, 100, 5.0, matrix=MATRIX, inclusion=FIBRE, orientation="aligned", seed=seed)
    exact = ti(sample_hs_bounds(s)["C_hs_lower"])["C33"]
    print(f"\nOwn HS lower bound, phi 0.2, 100 fibres, seed {seed}: C33 analytic {exact / 1e9:.3f} GPa")
    rows = []
    for n in voxels:
        P, phi = voxel_polarization(s, Cm, n)
        d = ti(_hs_from_polarization(P, Cm, phi))["C33"] / ti(mori_tanaka(Cm, FIBRE.stiffness_for(3, "strain"),
                                                                          phi, 5.0))["C33"]
        rows.append((n, d))
        print(f"  {n:>4} voxels: phi {phi:.4f}, C33 / MT(phi) - 1 = {100 * (d - 1):.2f} %")
    (n1, d1), (n2, d2) = rows[-2], rows[-1]
    print(f"  first-order limit {100 * (richardson(d1, d2, n1, n2)[0] - 1):.2f} %; analytic "
          f"{100 * (exact / ti(mori_tanaka(Cm, FIBRE.stiffness_for(3, 'strain'), 0.2, 5.0))['C33'] - 1):.2f} %")


def sample_hs_bounds(scene, n_cross: int = 16) -> dict:
    """The Hashin-Shtrikman bounds of one aligned-spheroid sample (module docstring), Voigt (6, 6) [Pa]."""
    Cm, Ci = MATRIX.stiffness_for(3, "strain"), FIBRE.stiffness_for(3, "strain")
    phi = scene.volume_fraction
    return {key: _hs_from_polarization(sample_polarization(scene.packing, C0, n_cross), C0, phi)
            for key, C0 in (("C_hs_lower", Cm), ("C_hs_upper", Ci))}


def _convergence_rows(s, cells_list):
    """Per resolution: C, the inclusion particle fraction, wall time."""
    rows = []
    for cells in cells_list:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t0 = time.perf_counter()
            m = lattice.discretize(s, "bcc", cells=cells)
            C = solvers.homogenize(m).C
        rows.append((cells, C, float(m.bounds.model_fractions[1]), time.perf_counter() - t0))
    return rows


def bench_convergence(phi: float, n: int, cells_list, seeds) -> None:
    Cm, Ci = MATRIX.stiffness_for(3, "strain"), FIBRE.stiffness_for(3, "strain")
    mt = mori_tanaka(Cm, Ci, phi, 5.0)
    print(f"\nAligned spheroids, aspect 5, phi = {phi}, {n} fibres: % from MT (at the model's particle fraction f, "
          "limit: at phi); qf: quadratic-form excess below MT = HS-Willis lower, % of |MT|")
    print(f"{'seed':>4} {'cells':>5} {'f':>7}" + "".join(f"{k:>8}" for k in KEYS) + f"{'qf %':>8}{'wall s':>8}")
    for seed in seeds:
        s = rve.ellipsoids(phi, n, 5.0, matrix=MATRIX, inclusion=FIBRE, orientation="aligned", seed=seed)
        rows = _convergence_rows(s, cells_list)
        for cells, C, f, dt in rows:
            d, r = ti(C), ti(mori_tanaka(Cm, Ci, f, 5.0))
            print(f"{seed:>4} {cells:>5} {f:>7.4f}" + "".join(f"{100 * (d[k] / r[k] - 1):>8.2f}" for k in KEYS)
                  + f"{100 * max(quadratic_form_excess(C, mt), 0):>8.2f}{dt:>8.0f}")
        (c1, C1, _, _), (c2, C2, _, _) = rows[-2], rows[-1]
        lim, _ = richardson(C1, C2, c1, c2)
        d, r = ti(lim), ti(mt)
        print(f"{seed:>4} {f'{c1}>{c2}':>5} {'limit':>7}" + "".join(f"{100 * (d[k] / r[k] - 1):>8.2f}" for k in KEYS)
              + f"{100 * max(quadratic_form_excess(lim, mt), 0):>8.2f}")
        low = ti(sample_hs_bounds(s)["C_hs_lower"])
        print(f"{seed:>4} {'':>5} {'own HS':>7}" + "".join(f"{100 * (low[k] / r[k] - 1):>8.2f}" for k in KEYS)
              + "   the sample's own HS lower bound")


def bench_own_hs(ns, seeds, phi: float = 0.2) -> None:
    """The samples' own HS lower bound against MT for more fibres in the same box (no lattice)."""
    mt = ti(mori_tanaka(MATRIX.stiffness_for(3, "strain"), FIBRE.stiffness_for(3, "strain"), phi, 5.0))
    print(f"\nThe samples' own HS lower bound, aligned spheroids of aspect 5 at phi = {phi}: % from MT")
    print(f"{'n':>5} {'seed':>4}" + "".join(f"{k:>8}" for k in KEYS))
    for n in ns:
        for seed in seeds:
            s = rve.ellipsoids(phi, n, 5.0, matrix=MATRIX, inclusion=FIBRE, orientation="aligned", seed=seed)
            d = ti(sample_hs_bounds(s, n_cross=int(round(16 * (n / 100) ** (1 / 3))))["C_hs_lower"])
            print(f"{n:>5} {seed:>4}" + "".join(f"{100 * (d[k] / mt[k] - 1):>8.2f}" for k in KEYS))


def bench_rules(phi: float, n: int, cells_list, seed: int = 0) -> None:
    """The five TI constants of aligned spheroids under each interface rule, against MT (= HS-Willis
    lower) and the HS-Willis upper bound as quadratic forms."""
    Cm, Ci = MATRIX.stiffness_for(3, "strain"), FIBRE.stiffness_for(3, "strain")
    s = rve.ellipsoids(phi, n, 5.0, matrix=MATRIX, inclusion=FIBRE, orientation="aligned", seed=seed)
    hs = hashin_shtrikman_spheroids(Cm, Ci, phi, 5.0)
    lo, up = hs["C_hs_lower"], hs["C_hs_upper"]
    print(f"\nAligned spheroids, aspect 5, phi = {phi}, {n} fibres, seed {seed}: % from MT at phi; qf_lo / qf_up: "
          "quadratic-form excess below MT / above the HS-Willis upper bound, % of the bound")
    print(f"{'rule':>10} {'cells':>5}" + "".join(f"{k:>8}" for k in KEYS) + f"{'qf_lo':>8}{'qf_up':>8}{'wall s':>8}")
    for rule in INTERFACE_RULES:
        for cells in cells_list:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                t0 = time.perf_counter()
                C = solvers.homogenize(lattice.discretize(s, "bcc", cells=cells, interface=rule)).C
            d, r = ti(C), ti(lo)
            print(f"{rule:>10} {cells:>5}" + "".join(f"{100 * (d[k] / r[k] - 1):>8.2f}" for k in KEYS)
                  + "".join(f"{100 * max(quadratic_form_excess(a, b), 0):>8.3f}" for a, b in ((C, lo), (up, C)))
                  + f"{time.perf_counter() - t0:>8.0f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="packing only")
    ap.add_argument("--cells", type=int, nargs="+", default=[16, 24, 32])
    ap.add_argument("--convergence", action="store_true", help="aligned fibres: seeds, limits, the samples' own HS")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--own-hs", type=int, nargs="+", metavar="N",
                    help="only the samples' own HS bounds for these numbers of fibres (phi = 0.2)")
    ap.add_argument("--voxel-check", type=int, nargs="+", metavar="VOXELS",
                    help="only the check of the own HS bound against voxel FFTs (e.g. 96 128 160)")
    ap.add_argument("--rules", action="store_true",
                    help="aligned fibres under each interface rule (seed: the first of --seeds)")
    args = ap.parse_args()
    if args.rules:
        bench_rules(0.05, 20, args.cells, args.seeds[0])
        bench_rules(0.2, 100, args.cells, args.seeds[0])
        return
    if args.voxel_check:
        bench_voxel_check(args.voxel_check)
        return
    if args.own_hs:
        bench_own_hs(args.own_hs, args.seeds)
        return
    if args.convergence:
        bench_convergence(0.05, 20, args.cells, args.seeds)
        bench_convergence(0.2, 100, args.cells, args.seeds)
        return
    bench_packing()
    if args.quick:
        return
    bench_aligned(0.05, 20, args.cells)
    bench_aligned(0.2, 100, args.cells)
    bench_random(args.cells[:2])


if __name__ == "__main__":
    main()
