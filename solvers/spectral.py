"""Continuum reference: FFT-Galerkin homogenization of a periodic voxel image (2D and 3D).

Every voxel carries its own (anisotropic) stiffness through a label image and one stiffness per
label, so a polycrystal voxelized on an ``n**3`` grid (each grain its rotated crystal) can be
homogenized in the continuum limit of *the same* grain geometry the lattice model sees. This is a
reference for ``solvers.homogenize`` of a particle model; it does not use the lattice at all.

Formulation (Zeman et al. 2010, de Geus et al. 2017: "FFT-Galerkin + CG")
--------------------------------------------------------------------------
Work in Mandel components (``x_M = (x11, x22, x33, sqrt2 x23, sqrt2 x13, sqrt2 x12)``; 2D:
``(x11, x22, sqrt2 x12)``), in which the Euclidean product is the tensor product ``a : b`` and a
Voigt stiffness becomes ``C_M = W C W`` with ``W = diag(1, 1, 1, sqrt2, sqrt2, sqrt2)``. For a
macroscopic strain ``E`` the strain is ``eps = E + e`` with ``e`` a compatible, zero-mean
fluctuation. Let ``G`` be the orthogonal projection (in the voxel-sum product) onto compatible
zero-mean fields. Minimizing the energy ``sum_v eps_v : C_v : eps_v`` over ``e = G e`` gives the
Galerkin equations

    G C G e = -G C E,

a symmetric positive (semi)definite system on the range of ``G``, solved by
``scipy.sparse.linalg.cg`` on a ``LinearOperator`` (no reference medium; the iteration count grows
like the square root of the phase contrast, modest for polycrystals). The effective stiffness
column ``b`` is the voxel mean of ``sigma = C (e_b + e)`` for the unit (engineering) strain
``e_b``; the result is symmetrized (the asymmetry, of the order of the CG tolerance, is reported).

The projection
--------------
``G`` is diagonal in Fourier space. Write a discrete gradient as ``(D u)^(xi) = i k(xi) u^(xi)``
with a real "modified wave vector" ``k`` (up to a unit complex factor common to all components,
which cancels below). Compatible strains are ``sym(k (x) u)`` for ``u in C^d``; the map
``L u = sym(k (x) u)`` has the adjoint ``L* tau = tau k`` (in ``a : b``) and
``L* L u = (|k|^2 u + k (k . u)) / 2``, whose inverse is ``(2 / |k|^2) (I - n (x) n / 2)`` with
``n = k / |k|``. Hence ``G = L (L* L)^-1 L*``, i.e. for every frequency

    (G tau)_ij = n_i (tau n)_j + n_j (tau n)_i - (n . tau n) n_i n_j,

the continuum compatibility projection with ``n`` the unit modified wave vector, and ``G = 0``
where ``k = 0`` (the mean, and the modes a discrete gradient cannot see). ``G`` is real and
symmetric (an orthogonal projection), so ``G C G`` is symmetric for symmetric ``C_v``.

Discretizations (``discretization=``)
-------------------------------------
``"rotated"`` (default; Willot 2015, the "rotated" finite-difference scheme): displacements live
at voxel corners and the strain of a voxel is the centred difference of its ``2**d`` corners
(the derivative along ``x_j`` averaged over the ``2**(d-1)`` edges along ``x_j``), i.e. the
trilinear (bilinear) element with one-point integration. In Fourier, with ``t_j = xi_j h_j``,

    k_j = (2 / h_j) sin(t_j / 2) prod_{l != j} cos(t_l / 2).

It converges to the continuum of the voxel image without the Gibbs oscillations of the
trigonometric scheme and stays well posed for voids. Where ``t_l = pi`` for two or more axes,
``k = 0``: those checkerboard modes carry no strain (they are the hourglass modes of one-point
integration, invisible in this strain-based form).

``"fourier"`` (Moulinec-Suquet / Zeman trigonometric collocation): ``k_j = xi_j`` with the
integer wave numbers in ``[-n/2, n/2)``; on even grids the Nyquist component ``k_j`` is set to 0
(otherwise ``G`` would not map real fields to real fields). Its local fields ring (Gibbs) at
sharp interfaces and its effective stiffness converges more slowly with the voxel size; it is
kept for comparison (``benchmarks/bench_polycrystal_accuracy.py`` measures both).

Measured convergence with the voxel resolution (``benchmarks/bench_polycrystal_accuracy.py
--convergence``; Cu, 40 grains, seed 0, ``hard_core=0.3``, rtol 1e-8; G = isotropic part of C
in GPa; K is exact at every resolution, see below)::

    voxels      16^3     24^3     32^3     48^3     64^3     96^3
    rotated   48.4227  48.4111  48.4177  48.4069  48.4045  48.4036
    fourier   48.3990  48.3982  48.4090  48.4009  48.4003  48.4008

The staircase of the grain boundaries makes the convergence irregular at coarse grids; at
96^3 the two schemes differ by 0.006 % and the rotated one moves by 0.002 % from 64^3. The G of
the single (-1, 1, 1) loading (eq. 4.5.4), which depends more on the local boundary geometry,
moves by 0.024 % from 64^3 to 96^3 (both schemes within 0.015 % of each other at 96^3).

Both discretizations are exact for a laminate whose layers are aligned with a grid axis (odd
grids for ``"fourier"``): the exact laminate strain depends on one coordinate only, and at
``xi = xi_j e_j`` both give ``n = e_j``, the continuum compatibility. Both lie between the
Voigt and Reuss bounds of the image exactly: the uniform strain is admissible (upper bound) and
the discrete compatible fields are a subset of all fields of mean ``E`` (lower bound).

Voids
-----
A label whose stiffness is exactly zero (or label ``-1``) is a void: it stores no energy and
its strain is left undetermined by the semidefinite system; CG started from zero stays in the
range of the operator, where the system is consistent, so it converges to the energy minimizer
of the solid. Stiffness matrices that are merely singular (neither zero nor positive definite)
are refused. The effective stiffness then tends to the limit of a vanishing compliant phase
(``tests/solvers/test_spectral.py`` compares with a phase of relative stiffness 1e-7).

Units: the stiffness is returned in the units it was given (Pa); the result does not depend on
the overall voxel size, only on the voxel aspect ratio (``voxel_size`` per axis).

Examples
--------
>>> import numpy as np
>>> from rve import estimates, tensors
>>> C1, C2 = tensors.isotropic_stiffness(70e9, 0.3), tensors.isotropic_stiffness(450e9, 0.17)
>>> labels = np.zeros((4, 4, 8), dtype=int)
>>> labels[:, :, 4:] = 1                      # a two-ply laminate normal to z
>>> r = spectral_homogenize((labels, np.array([C1, C2])))
>>> exact = estimates.laminate_exact([C1, C2], [0.5, 0.5], normal=2)
>>> bool(np.abs(r.C - exact).max() < 1e-10 * np.abs(exact).max()), r.n_iter  # gamma12: uniform strain
(True, (1, 1, 1, 1, 1, 0))
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.fft
from scipy.sparse.linalg import LinearOperator, cg

from rve.errors import ConvergenceError
from rve.tensors import bulk_shear_from_stiffness

from .errors import SolverInputError

__all__ = [
    "SPECTRAL_DISCRETIZATIONS",
    "SpectralHomogenization",
    "spectral_homogenize",
    "spectral_homogenize_scene",
    "voxelize_scene",
    "compatibility_projection",
]

#: Accepted values of ``discretization`` (first = default).
SPECTRAL_DISCRETIZATIONS = ("rotated", "fourier")

#: CG iterations per load case unless ``maxiter`` is given.
DEFAULT_MAXITER = 2000

#: Largest image accepted (voxels): 256**3 voxels need about 6 GB of CG vectors in 3D.
MAX_VOXELS = 256**3

_SQ2 = np.sqrt(2.0)

#: Largest per-voxel stiffness field expanded in memory (bytes); larger images use label blocks.
_DENSE_LAW_BYTES = 1.5e9


def _mandel_weights(nv: int) -> np.ndarray:
    return np.array([1.0, 1.0, 1.0, _SQ2, _SQ2, _SQ2]) if nv == 6 else np.array([1.0, 1.0, _SQ2])


# Tensor index pair of each Mandel component (same order as rve.tensors' Voigt order).
_PAIRS = {6: ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1)), 3: ((0, 0), (1, 1), (0, 1))}


@dataclass(frozen=True)
class SpectralHomogenization:
    """Effective stiffness of a voxel image (``spectral_homogenize``).

    Attributes
    ----------
    C : (6, 6) or (3, 3) float64 ndarray
        Effective Voigt stiffness (engineering shear), symmetrized, in the input units (Pa).
    K, G : float
        Voigt isotropic projection of ``C`` (``rve.tensors.bulk_shear_from_stiffness``; 2D: area
        bulk and in-plane shear moduli).
    n_iter : tuple of int
        CG iterations of each of the ``nv`` unit-strain load cases.
    residual : float
        Largest final relative residual ``|G sigma| / |G C E|`` over the load cases, recomputed
        from the solution (0 for a load case whose right-hand side vanishes: a uniform strain
        already in equilibrium, e.g. a homogeneous medium).
    asymmetry : float
        ``max |C - C^T| / max |C|`` before symmetrization.
    shape : tuple of int
        Voxels per axis.
    discretization : str
        One of ``SPECTRAL_DISCRETIZATIONS``.
    wall_time : float
        Seconds spent in the solves.
    info : dict
        ``rtol``, ``maxiter``, ``n_labels`` (labels used), ``void_fraction``.
    """

    C: np.ndarray
    K: float
    G: float
    n_iter: tuple
    residual: float
    asymmetry: float
    shape: tuple
    discretization: str
    wall_time: float
    info: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------------------------
# validation
# ----------------------------------------------------------------------------------------------


def _check_stiffnesses(C, nv: int, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Validate (L, nv, nv) stiffnesses; return them and a mask of the void (all-zero) ones."""
    if C.ndim != 3 or C.shape[1:] != (nv, nv):
        raise SolverInputError(
            f"`{name}` must have shape (n_labels, {nv}, {nv}) for a {2 if nv == 3 else 3}D image "
            f"(Voigt stiffness per label); got {C.shape}."
        )
    if not np.all(np.isfinite(C)):
        raise SolverInputError(f"`{name}` must be finite; found {int((~np.isfinite(C)).sum())} non-finite entries.")
    scale = np.abs(C).max(axis=(1, 2))
    void = scale == 0.0
    asym = np.abs(C - np.swapaxes(C, 1, 2)).max(axis=(1, 2))
    bad = np.flatnonzero(asym > 1e-10 * np.where(void, 1.0, scale))
    if bad.size:
        i = int(bad[0])
        raise SolverInputError(
            f"`{name}[{i}]` is not symmetric (max |C - C^T| = {asym[i]:.3g}, max |C| = {scale[i]:.3g}); "
            "a stiffness must be symmetric: pass (C + C.T) / 2 if the asymmetry is round-off."
        )
    if np.all(void):
        raise SolverInputError(f"every stiffness in `{name}` is zero: the image is all void, nothing to homogenize.")
    for i in np.flatnonzero(~void):
        w = np.linalg.eigvalsh(C[i])
        if w[0] <= 1e-12 * w[-1]:
            raise SolverInputError(
                f"`{name}[{i}]` is not positive definite (eigenvalues {w[0]:.3g} .. {w[-1]:.3g}); give a positive "
                "definite stiffness, or exactly zero for a void."
            )
    return C, void


def _as_labels(labels) -> np.ndarray:
    lab = np.asarray(labels)
    if lab.dtype.kind not in "iu":
        raise SolverInputError(f"`labels` must be an integer image; got dtype {lab.dtype}.")
    if lab.ndim not in (2, 3):
        raise SolverInputError(f"`labels` must be a 2D or 3D image; got {lab.ndim} dimensions (shape {lab.shape}).")
    if lab.size > MAX_VOXELS:
        raise SolverInputError(f"the image has {lab.size} voxels; at most {MAX_VOXELS} (256**3) are accepted.")
    return lab.astype(np.int64)


def _parse_image(image):
    """(labels, C_per_label) from a per-voxel stiffness array or a (labels, C_per_label) pair."""
    if isinstance(image, tuple):
        if len(image) != 2:
            raise SolverInputError(f"`image` as a tuple must be (labels, C_per_label); got a tuple of {len(image)}.")
        lab = _as_labels(image[0])
        nv = 6 if lab.ndim == 3 else 3
        Cl = np.asarray(image[1])
        if Cl.dtype.kind not in "iuf":
            raise SolverInputError(f"`C_per_label` must be a real array; got dtype {Cl.dtype}.")
        Cl = Cl.astype(float)
        if Cl.ndim == 2:
            Cl = Cl[None]
        Cl, void = _check_stiffnesses(Cl, nv, "C_per_label")
        if lab.min() < -1 or lab.max() >= Cl.shape[0]:
            raise SolverInputError(
                f"`labels` must lie in -1..{Cl.shape[0] - 1} (-1 = void, else an index into `C_per_label` of "
                f"{Cl.shape[0]} stiffnesses); found {lab.min()}..{lab.max()}."
            )
        return lab, Cl, void
    a = np.asarray(image)
    if a.dtype.kind not in "iuf":
        raise SolverInputError(
            "`image` must be a per-voxel stiffness array (nx, ny[, nz], nv, nv) or a tuple (labels, C_per_label); "
            f"got {type(image).__name__} of dtype {a.dtype}."
        )
    if a.ndim not in (4, 5) or a.shape[-1] != a.shape[-2] or a.shape[-1] != (6 if a.ndim == 5 else 3):
        raise SolverInputError(
            "`image` as a per-voxel stiffness must have shape (nx, ny, 3, 3) (2D) or (nx, ny, nz, 6, 6) (3D); "
            f"got {a.shape}."
        )
    shape, nv = a.shape[:-2], a.shape[-1]
    if int(np.prod(shape)) > MAX_VOXELS:
        raise SolverInputError(f"the image has {int(np.prod(shape))} voxels; at most {MAX_VOXELS} are accepted.")
    flat = a.reshape(-1, nv * nv).astype(float)
    uniq, inv = np.unique(flat, axis=0, return_inverse=True)
    Cl, void = _check_stiffnesses(uniq.reshape(-1, nv, nv), nv, "image stiffness")
    return inv.reshape(shape).astype(np.int64), Cl, void


def _check_options(discretization, rtol, maxiter):
    if not isinstance(discretization, str) or discretization not in SPECTRAL_DISCRETIZATIONS:
        raise SolverInputError(f"`discretization` must be one of {SPECTRAL_DISCRETIZATIONS}; got {discretization!r}.")
    if isinstance(rtol, bool) or not isinstance(rtol, (int, float, np.floating)) or not 0.0 < float(rtol) < 1.0:
        raise SolverInputError(f"`rtol` must be a number in (0, 1); got {rtol!r}.")
    if maxiter is not None and (isinstance(maxiter, bool) or not isinstance(maxiter, (int, np.integer)) or maxiter < 1):
        raise SolverInputError(f"`maxiter` must be a positive integer or None; got {maxiter!r}.")


def _voxel_size(voxel_size, dim: int) -> np.ndarray:
    try:
        h = np.array(np.broadcast_to(np.asarray(voxel_size, dtype=float), (dim,)))
    except (TypeError, ValueError):
        h = None
    if h is None or not np.all(np.isfinite(h)) or not np.all(h > 0):
        raise SolverInputError(f"`voxel_size` must be a positive number or {dim} positive numbers; got {voxel_size!r}.")
    return h


# ----------------------------------------------------------------------------------------------
# the projection and the material law
# ----------------------------------------------------------------------------------------------


def _unit_wave_vectors(shape: tuple, h: np.ndarray, discretization: str) -> np.ndarray:
    """(d, *rfft_shape) unit modified wave vectors ``n = k / |k|`` (0 where ``k = 0``)."""
    d = len(shape)
    t = []  # t_j = xi_j h_j on the rfft grid (last axis halved)
    for j, m in enumerate(shape):
        f = np.fft.rfftfreq(m) if j == d - 1 else np.fft.fftfreq(m)
        t.append(2.0 * np.pi * f)
    grids = np.meshgrid(*t, indexing="ij")
    if discretization == "rotated":
        s = [np.sin(g / 2.0) for g in grids]
        c = [np.cos(g / 2.0) for g in grids]
        k = []
        for j in range(d):
            kj = 2.0 / h[j] * s[j]
            for l in range(d):
                if l != j:
                    kj = kj * c[l]
            k.append(kj)
    else:
        k = []
        for j, (g, m) in enumerate(zip(grids, shape)):
            kj = g / h[j]
            if m % 2 == 0:
                kj = np.where(np.isclose(np.abs(g), np.pi), 0.0, kj)  # Nyquist: no real derivative
            k.append(kj)
    k = np.array(k)
    norm = np.sqrt((k**2).sum(axis=0))
    scale = norm.max()
    zero = norm <= 1e-12 * scale
    return np.where(zero, 0.0, k / np.where(zero, 1.0, norm))


def compatibility_projection(field: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Apply ``G`` (module docstring) to a real Mandel field ``(nv, *shape)``; returns a new field.

    ``n`` is the ``(d, *rfft_shape)`` array of unit modified wave vectors (``_unit_wave_vectors``).
    """
    nv, shape = field.shape[0], field.shape[1:]
    d = len(shape)
    axes = tuple(range(1, d + 1))
    F = scipy.fft.rfftn(field, axes=axes)
    pairs = _PAIRS[nv]
    # tensor components t_ij of the Mandel field (off-diagonal = Mandel / sqrt2)
    t = [[None] * d for _ in range(d)]
    for a, (i, j) in enumerate(pairs):
        c = F[a] if i == j else F[a] / _SQ2
        t[i][j] = t[j][i] = c
    v = [sum(t[i][j] * n[j] for j in range(d)) for i in range(d)]  # tau n
    s = sum(n[i] * v[i] for i in range(d))  # n . tau n
    out = np.empty_like(F)
    for a, (i, j) in enumerate(pairs):
        p = n[i] * v[j] + n[j] * v[i] - s * n[i] * n[j]
        out[a] = p if i == j else _SQ2 * p
    return scipy.fft.irfftn(out, s=shape, axes=axes)


class _Law:
    """``sigma_M = C_M(label) eps_M`` voxel by voxel, on (nv, N) arrays.

    Below ``_DENSE_LAW_BYTES`` the stiffness is expanded to a per-voxel (nv, nv, N) field (one
    ``einsum`` per call, several times faster); above it, voxels are sorted by label once and each
    label's block is multiplied by its matrix.
    """

    def __init__(self, labels: np.ndarray, CM: np.ndarray, void: np.ndarray):
        lab = labels.ravel()
        nv = CM.shape[1]
        CMz = np.concatenate([np.where(void[:, None, None], 0.0, CM), np.zeros((1, nv, nv))])  # label -1 -> zeros
        self.dense = None
        if lab.size * nv * nv * 8 <= _DENSE_LAW_BYTES:
            self.dense = np.ascontiguousarray(np.moveaxis(CMz[lab], 0, -1))
            return
        self.order = np.argsort(lab, kind="stable")
        sorted_lab = lab[self.order]
        self.blocks = []
        for l in np.unique(sorted_lab):
            if l < 0 or void[l]:
                continue
            a, b = np.searchsorted(sorted_lab, [l, l + 1])
            self.blocks.append((int(a), int(b), CM[l]))

    def __call__(self, eps: np.ndarray) -> np.ndarray:
        if self.dense is not None:
            return np.einsum("abn,bn->an", self.dense, eps)
        ep = eps[:, self.order]
        sp = np.zeros_like(ep)
        for a, b, C in self.blocks:
            sp[:, a:b] = C @ ep[:, a:b]
        out = np.empty_like(eps)
        out[:, self.order] = sp
        return out


class _GalerkinOperator(LinearOperator):
    """``x -> G C x`` on flattened Mandel fluctuation fields.

    On the range of ``G`` this equals ``G C G`` (symmetric); CG started from zero with a
    right-hand side ``-G C E`` never leaves that range (every residual and search direction is an
    image of ``G``), so the first projection of ``G C G`` is skipped (de Geus et al. 2017).
    """

    def __init__(self, law: _Law, n: np.ndarray, shape: tuple, nv: int):
        N = int(np.prod(shape))
        super().__init__(dtype=np.float64, shape=(nv * N, nv * N))
        self._law, self._n, self._shape, self._nv, self._N = law, n, tuple(shape), nv, N

    def project(self, f2: np.ndarray) -> np.ndarray:
        """G on a (nv, N) field, returned as (nv, N)."""
        g = compatibility_projection(f2.reshape((self._nv,) + self._shape), self._n)
        return g.reshape(self._nv, self._N)

    def _matvec(self, x):
        e = np.asarray(x, dtype=float).reshape(self._nv, self._N)
        return self.project(self._law(e)).ravel()

    def _adjoint(self):
        return self


# ----------------------------------------------------------------------------------------------
# public API
# ----------------------------------------------------------------------------------------------


def spectral_homogenize(image, *, voxel_size=1.0, discretization: str = "rotated", rtol: float = 1e-8,
                        maxiter: int | None = None) -> SpectralHomogenization:
    """Effective stiffness of a periodic voxel image by FFT-Galerkin + CG (module docstring).

    Parameters
    ----------
    image : ndarray or tuple
        Either a per-voxel Voigt stiffness ``(nx, ny, nz, 6, 6)`` (2D: ``(nx, ny, 3, 3)``, e.g.
        a plane-strain reduced stiffness), or a pair ``(labels, C_per_label)`` with an integer
        image ``labels`` (2D or 3D; ``-1`` = void) and ``C_per_label`` of shape
        ``(n_labels, nv, nv)``. Stiffnesses in Pa, engineering shear, symmetric and positive
        definite, or exactly zero (void).
    voxel_size : float or (d,) floats
        Voxel edges (only their ratios matter).
    discretization : {'rotated', 'fourier'}
        Discrete gradient (module docstring); 'rotated' (Willot 2015) by default.
    rtol : float
        Relative CG tolerance ``|G sigma| <= rtol |G C E|`` of every load case.
    maxiter : int, optional
        CG iterations per load case (default 2000; polycrystals of cubic metals need 15-25, a
        two-phase image of contrast 1e3 about 250 at ``rtol=1e-7``).

    Returns
    -------
    SpectralHomogenization

    Raises
    ------
    SolverInputError (InputError)
        Bad shapes, dtypes, labels, a non-symmetric or non-positive-definite stiffness, an
        all-void image, bad options; checked before any solve.
    ConvergenceError
        CG did not reach ``rtol`` within ``maxiter`` iterations for some load case.
    """
    _check_options(discretization, rtol, maxiter)
    labels, Cl, void = _parse_image(image)
    shape = labels.shape
    d = len(shape)
    nv = 6 if d == 3 else 3
    h = _voxel_size(voxel_size, d)
    used = np.unique(labels)
    solid = np.isin(labels, np.flatnonzero(~void))
    if not solid.any():
        raise SolverInputError("`labels` selects only void voxels (label -1 or zero stiffness); nothing to homogenize.")
    maxiter = int(maxiter) if maxiter is not None else DEFAULT_MAXITER
    w = _mandel_weights(nv)
    CM = Cl * w[None, :, None] * w[None, None, :]
    law = _Law(labels, CM, void)
    n = _unit_wave_vectors(shape, h, discretization)
    A = _GalerkinOperator(law, n, shape, nv)
    N = labels.size
    t0 = time.perf_counter()
    S = np.zeros((nv, nv))
    iters, resid = [], []
    for b in range(nv):
        EM = np.zeros(nv)
        EM[b] = 1.0 / w[b]  # unit engineering strain in Mandel components
        eps, count, rel = _solve_load_case(A, law, EM, N, rtol, maxiter, b)
        S[:, b] = law(eps).mean(axis=1) / w  # Mandel stress -> Voigt stress
        iters.append(count)
        resid.append(rel)
    wall = time.perf_counter() - t0
    asym = float(np.abs(S - S.T).max() / np.abs(S).max())
    C = 0.5 * (S + S.T)
    C.setflags(write=False)
    K, G = bulk_shear_from_stiffness(C)
    info = {"rtol": float(rtol), "maxiter": maxiter, "n_labels": int(np.sum(used >= 0)),
            "void_fraction": float(1.0 - solid.mean())}
    return SpectralHomogenization(C=C, K=K, G=G, n_iter=tuple(iters), residual=float(max(resid)), asymmetry=asym,
                                  shape=tuple(shape), discretization=discretization, wall_time=wall, info=info)


def _solve_load_case(A, law, EM: np.ndarray, N: int, rtol: float, maxiter: int, b: int):
    """(strain field, iterations, relative residual) of the macroscopic Mandel strain ``EM``."""
    nv = len(EM)
    sig0 = law(np.repeat(EM[:, None], N, axis=1))
    rhs = -A.project(sig0).ravel()
    bnorm = np.linalg.norm(rhs)
    count = [0]

    def _cb(_xk):
        count[0] += 1

    if bnorm <= 1e-14 * np.linalg.norm(sig0):
        return np.repeat(EM[:, None], N, axis=1), 0, 0.0  # the uniform strain is in equilibrium
    x, status = cg(A, rhs, rtol=rtol, atol=0.0, maxiter=maxiter, callback=_cb)
    rel = float(np.linalg.norm(A @ x - rhs) / bnorm)
    if status != 0 or rel > 10.0 * rtol:
        raise ConvergenceError(
            f"spectral CG did not converge for load case {b} of {nv}: relative residual {rel:.3g} after "
            f"{count[0]} iterations (rtol {rtol:g}, maxiter {maxiter}); raise `maxiter`, loosen `rtol`, or "
            "reduce the phase contrast (the iteration count grows like its square root)."
        )
    return EM[:, None] + x.reshape(nv, N), count[0], rel


def voxelize_scene(scene, resolution=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Label image, per-label sample-frame stiffness and voxel size of an ``rve`` scene.

    Parameters
    ----------
    scene : rve scene
        A polycrystal (grain of each voxel centre: nearest seed under the periodic minimum image,
        or least power distance for Laguerre seeds, ``rve.voronoi.label_image``), a ``Voxels``
        image (its own labels; ``resolution`` must be None or its shape), or any other scene
        with ``phase_at`` (sampled at the voxel centres).
    resolution : int or tuple of d ints
        Voxels per axis; an int applies to every axis. Required except for ``Voxels``.

    Returns
    -------
    labels : int64 ndarray (``-1`` = void), C_per_label : (n_phases, nv, nv) Pa (zero for a void
    phase; phase ``g`` of a polycrystal is ``rotate_stiffness(C_crystal, R_g)``), voxel_size : (d,).
    """
    from rve.scene import Scene, Voxels  # rve is below solvers: allowed

    if not isinstance(scene, Scene):
        raise TypeError(f"`scene` must be an rve scene; got {type(scene).__name__}.")
    d = scene.dim
    nv = 6 if d == 3 else 3
    Cl = np.array([np.zeros((nv, nv)) if p is None else p.stiffness(d, scene.plane) for p in scene.phases])
    if isinstance(scene, Voxels):
        if resolution is not None and tuple(np.broadcast_to(resolution, (d,))) != scene.labels.shape:
            raise SolverInputError(
                f"`resolution` {resolution!r} differs from the voxel image {scene.labels.shape}; pass None to use the "
                "image as it is (resampling a segmented image is not done here)."
            )
        labels = np.array(scene.labels, dtype=np.int64)
        return labels, Cl, np.asarray(scene.box, dtype=float) / np.array(labels.shape)
    if resolution is None:
        raise SolverInputError(f"`resolution` (voxels per axis) is required for a {type(scene).__name__} scene.")
    res = np.broadcast_to(np.asarray(resolution), (d,))
    if res.dtype.kind not in "iu" or np.any(res < 1):
        raise SolverInputError(f"`resolution` must be a positive integer or {d} positive integers; got {resolution!r}.")
    shape = tuple(int(r) for r in res)
    if int(np.prod(shape)) > MAX_VOXELS:
        raise SolverInputError(f"`resolution` {shape} has more than {MAX_VOXELS} voxels.")
    box = np.asarray(scene.box, dtype=float)
    hv = box / np.array(shape)
    label_image = getattr(scene, "label_image", None)
    if callable(label_image):
        labels = np.asarray(label_image(shape), dtype=np.int64)
    else:
        axes = [(np.arange(m) + 0.5) * hv[a] for a, m in enumerate(shape)]
        pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, d)
        labels = np.asarray(scene.phase_at(pts), dtype=np.int64).reshape(shape)
    return labels, Cl, hv


def spectral_homogenize_scene(scene, resolution=None, **kwargs) -> SpectralHomogenization:
    """``spectral_homogenize`` of ``voxelize_scene(scene, resolution)`` (keywords passed on)."""
    if "voxel_size" in kwargs:
        raise SolverInputError("`voxel_size` comes from the scene's box and `resolution`; do not pass it.")
    labels, Cl, hv = voxelize_scene(scene, resolution)
    return spectral_homogenize((labels, Cl), voxel_size=hv, **kwargs)
