"""Non-spherical inclusions: periodic ellipsoids and capped cylinders (fibres, platelets) in a matrix.

:func:`ellipsoids` packs (:func:`pack_ellipsoids`) ellipsoids or capped cylinders and returns an
:class:`Ellipsoids` scene, which ``lattice.discretize`` turns into a particle model like any scene
(phase by particle position through ``phase_at``). Phase 0 is the matrix, phase 1 the inclusions
(``None``: voids).

Shapes
------
An inclusion has a local frame (rotation ``R``, columns = local x, y, z in the sample frame) whose
local z is its *axis* ``p``:

* ``shape='ellipsoid'``: semi-axes ``(a1, a2, a3)`` along local x, y, z; a spheroid of
  ``aspect_ratio = alpha`` has ``(a, a, alpha a)`` (prolate fibre ``alpha > 1``, oblate platelet
  ``alpha < 1``); ``semi_axes`` gives any three (relative) lengths;
* ``shape='cylinder'``: a capped cylinder (spherocylinder) of radius ``r`` whose core segment of
  half-length ``h`` lies along ``p``; ``aspect_ratio = (h + r) / r`` is its length over its
  diameter (>= 1; 1 is a sphere).

Volumes: ``4 pi a1 a2 a3 / 3`` and ``2 pi r**2 h + 4 pi r**3 / 3``. Sizes are ``scale_i`` times
the unit shape, with ``scale_i`` the relative sizes (``polydispersity``) times one factor chosen so
that the volume fraction is exactly the target.

Orientations
------------
``orientation`` is 'aligned' (every axis along z), a direction (3,) (every axis along it),
'random' or a second-order orientation tensor ``A = <p p^T>`` (3, 3): symmetric, positive
semi-definite, trace 1 (``I / 3`` isotropic, ``diag(1/2, 1/2, 0)`` planar random, ``e e^T``
aligned along ``e``). Axes are drawn from the angular central Gaussian distribution: with
``A = V diag(w) V^T``, ``p = normalize(V diag(sqrt(w)) z)``, ``z`` standard normal. Its
orientation tensor has the eigenvectors of ``A`` but not exactly its eigenvalues, so the sample
is then corrected: ``p <- normalize(A^(1/2) a^(-1/2) p)`` with ``a`` the sample's own tensor,
repeated until ``|a - A| < 1e-12`` (a fixed-point iteration that keeps the eigenvectors and
usually converges in 10-30 steps). The sample's orientation tensor therefore equals the target
to 1e-12, whatever ``n`` (:attr:`EllipsoidPacking.orientation_tensor`); 'random' is the tensor
``I / 3`` (uniform axes, corrected). A triaxial ellipsoid or a platelet is then turned about its
axis by a uniform random angle (for 'aligned' and a direction: 0).

Packing (no overlap, exact)
---------------------------
Random centres, each body at a scale small enough that the bounding spheres are apart (0.49 of
its nearest-centre distance over the largest bounding radius), then cycles of hard-body Monte Carlo
sweeps (:func:`rve._ellipsoid_kernels.mc_sweep`) in which every body that has not reached its final
size tries to grow in place (by a factor ``1 + g_i`` that doubles on success, up to 1.5, and halves
on failure) and then to move (a uniform trial displacement whose width is adapted to an
acceptance of 0.2-0.5). Each body grows as soon as its own neighbours leave room, so no single
close pair holds the others back. Orientations never change, so the orientation tensor is the
sampled one. The packing ends when every body has its final size, followed by ``mc_sweeps``
sweeps at the final sizes; ``info['min_contact']``, the smallest pair growth room recomputed over
all pairs at the end (Perram-Wertheim ``sqrt(F)`` for ellipsoids), is >= 1.

Contact tests are exact (``rve._ellipsoid_kernels``): the Perram-Wertheim contact function for
ellipsoids, the distance of the core segments for capped cylinders. Candidate pairs come from
``scipy.spatial.cKDTree(..., boxsize=box).query_pairs`` within the bounding spheres plus a skin
(half the largest bounding radius), minimum image; a list stays valid while no body moves more than
half the skin from where it was built. This needs every bounding-sphere diameter below half the
smallest box edge (refused otherwise, with the number of inclusions that fits; the skin shrinks so
that the list cutoff stays below half the box edge).

``min_gap`` (a length) keeps surfaces apart: capped cylinders exactly (segment distance
``>= r_i + r_j + min_gap``); ellipsoids by the conservative rule that the ellipsoids scaled about
their centres by ``1 + min_gap / (2 a_min)`` (``a_min`` the smallest semi-axis) do not overlap,
which contains the ``min_gap / 2`` neighbourhood of each body.

A target that the packer cannot reach within ``max_cycles`` (or that stalls: 200 cycles without
growth of the mean scale) raises
:class:`rve.packing.PackingError` with the fraction reached; fractions at or above 0.74 are
refused up front (no ellipsoid packing reaches much beyond this; random ones jam lower, and the
more so the more elongated).
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from . import _ellipsoid_kernels as _k
from ._validation import as_box, as_int, as_real, as_real_array, as_seed
from .errors import InputError
from .estimates import _mori_tanaka as _mt
from .estimates._common import _voigt_moduli
from .materials import as_material
from .packing import PackingError
from .periodic import min_image as _min_image
from .periodic import wrap as _wrap
from .scene import Phase, Scene, _check_material_dim
from .tensors import bulk_shear_from_stiffness

__all__ = [
    "Ellipsoids", "EllipsoidPacking", "EllipsoidError", "ellipsoids", "pack_ellipsoids",
    "check_packing", "PackingPlan", "sample_axes", "orientation_tensor", "MAX_VOLUME_FRACTION", "SHAPES",
]

#: Fractions refused up front (random packings of ellipsoids jam lower, the more elongated the lower).
MAX_VOLUME_FRACTION = 0.74
SHAPES = ("ellipsoid", "cylinder")
_KIND = {"ellipsoid": 0, "cylinder": 1}
_TENSOR_TOL = 1e-12
_MC_TARGET = (0.2, 0.5)
_SKIN = 0.5  # Verlet skin in bounding radii
_STALL_CYCLES = 200  # cycles without growth of the mean scale before the packer gives up


class EllipsoidError(InputError):
    """The arguments of :func:`ellipsoids` or :func:`pack_ellipsoids` do not describe inclusions."""


# ----------------------------------------------------------------------------------------------
# orientations


def orientation_tensor(axes) -> np.ndarray:
    """Second-order orientation tensor ``<p p^T>`` (3, 3) of unit axes ``axes`` (n, 3).

    Examples
    --------
    >>> orientation_tensor([[0, 0, 1], [0, 0, -1]]).tolist()
    [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    """
    p = np.asarray(axes, dtype=float).reshape(-1, 3)
    p = p / np.linalg.norm(p, axis=1)[:, None]
    return p.T @ p / len(p)


def _check_tensor(A) -> np.ndarray:
    a = _as_error(as_real_array, A, "orientation")
    if a.shape != (3, 3) or np.abs(a - a.T).max() > 1e-9 or abs(np.trace(a) - 1.0) > 1e-9 or (
            np.linalg.eigvalsh(0.5 * (a + a.T)).min() < -1e-9):
        raise EllipsoidError(
            f"an `orientation` tensor must be a symmetric positive semi-definite (3, 3) matrix of trace 1 "
            f"(<p p^T>: I/3 random, diag(1/2, 1/2, 0) planar); got {np.round(a, 6).tolist()}. Normalize it "
            "by its trace or give 'random' / 'aligned' / a direction.")
    return 0.5 * (a + a.T)


def _sqrt_psd(a: np.ndarray, inverse: bool = False) -> np.ndarray:
    w, V = np.linalg.eigh(a)
    keep = w > 1e-14
    d = np.zeros(3)
    d[keep] = (1.0 / np.sqrt(w[keep])) if inverse else np.sqrt(w[keep])
    return (V * d) @ V.T


def sample_axes(n: int, target, rng, max_iter: int = 500) -> np.ndarray:
    """``n`` unit axes (n, 3) whose orientation tensor equals ``target`` to 1e-12 (module docstring).

    Examples
    --------
    >>> p = sample_axes(50, np.diag([0.6, 0.3, 0.1]), np.random.default_rng(0))
    >>> bool(np.abs(orientation_tensor(p) - np.diag([0.6, 0.3, 0.1])).max() < 1e-12)
    True
    """
    A = _check_tensor(target)
    A_half = _sqrt_psd(A)
    p = rng.standard_normal((n, 3)) @ A_half
    for _ in range(max_iter):
        p /= np.linalg.norm(p, axis=1)[:, None]
        a = p.T @ p / n
        if np.abs(a - A).max() < _TENSOR_TOL:
            return p
        p = p @ (A_half @ _sqrt_psd(a, inverse=True)).T
    raise EllipsoidError(f"could not match the orientation tensor {np.round(A, 6).tolist()} with {n} axes "
                         f"(reached {np.round(a, 6).tolist()}); use more inclusions (n >= 5).")


def _rotations(n: int, orientation, spin: bool, rng) -> np.ndarray:
    """(n, 3, 3) rotations (local z = axis) for an ``orientation`` argument."""
    if isinstance(orientation, str):
        if orientation == "aligned":
            return np.repeat(np.eye(3)[None], n, axis=0)
        if orientation != "random":
            raise EllipsoidError(f"`orientation` must be 'random', 'aligned', a direction (3,) or an orientation "
                                 f"tensor (3, 3); got {orientation!r}.")
        orientation = np.eye(3) / 3.0
    o = _as_error(as_real_array, orientation, "orientation")
    if o.shape == (3,):
        if not np.linalg.norm(o) > 0:
            raise EllipsoidError("an `orientation` direction must be a nonzero vector (3,); got zeros.")
        return np.repeat(_mt.rotation_to_axis(o), n, axis=0)
    R = _mt.rotation_to_axis(sample_axes(n, o, rng))
    if spin:
        psi = rng.random(n) * 2 * np.pi
        R = R @ Rotation.from_rotvec(psi[:, None] * np.array([0.0, 0.0, 1.0])).as_matrix()
    return R


# ----------------------------------------------------------------------------------------------
# shapes and packing


@dataclass(frozen=True, slots=True, eq=False)
class EllipsoidPacking:
    """Non-overlapping ellipsoids or capped cylinders in a periodic box (from :func:`pack_ellipsoids`).

    Attributes
    ----------
    shape : str
        'ellipsoid' or 'cylinder'.
    centers : (n, 3) float64 ndarray
        Centres in ``[0, box)`` [m].
    rotations : (n, 3, 3) float64 ndarray
        Local frame -> sample (column 2 is the axis ``p``).
    semi_axes : (n, 3) float64 ndarray
        Ellipsoids: semi-axes along local x, y, z [m]. Cylinders: ``(r, r, h + r)`` (radius,
        radius, half the total length).
    box : (3,) float64 ndarray
    volume_fraction : float
        Analytic inclusion fraction.
    min_gap : float
    seed : int or None
    info : dict
        ``cycles``, ``mc_sweeps``, ``mc_acceptance``, ``min_contact`` (the smallest pair growth
        room, >= 1: no overlap), ``wall_time`` [s], ``polydispersity``.
    """

    shape: str
    centers: np.ndarray
    rotations: np.ndarray
    semi_axes: np.ndarray
    box: np.ndarray
    volume_fraction: float
    min_gap: float = 0.0
    seed: int | None = None
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("centers", "rotations", "semi_axes", "box"):
            a = np.array(getattr(self, name), dtype=np.float64)
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def n(self) -> int:
        return int(self.centers.shape[0])

    @property
    def axes(self) -> np.ndarray:
        """Unit axes ``p`` (n, 3) (local z of every inclusion)."""
        return self.rotations[:, :, 2]

    @property
    def orientation_tensor(self) -> np.ndarray:
        """``<p p^T>`` (3, 3) of the inclusions' axes."""
        return orientation_tensor(self.axes)

    @property
    def volumes(self) -> np.ndarray:
        return shape_volumes(self.shape, self.semi_axes)


def shape_volumes(shape: str, semi_axes: np.ndarray) -> np.ndarray:
    """Volumes (n,) of ellipsoids (semi-axes) or capped cylinders (``(r, r, h + r)``)."""
    ax = np.asarray(semi_axes, dtype=float)
    if shape == "ellipsoid":
        return 4.0 * np.pi / 3.0 * np.prod(ax, axis=1)
    r, half = ax[:, 0], ax[:, 2]
    return 2.0 * np.pi * r * r * (half - r) + 4.0 * np.pi / 3.0 * r**3


def _unit_axes(shape: str, aspect_ratio, semi_axes) -> np.ndarray:
    """Relative semi-axes (3,) of one unit inclusion (largest 1)."""
    if semi_axes is not None:
        if shape != "ellipsoid":
            raise EllipsoidError("`semi_axes` applies to shape='ellipsoid'; a capped cylinder takes `aspect_ratio`.")
        if aspect_ratio is not None:
            raise EllipsoidError("give the shape once: `aspect_ratio` (spheroid) or `semi_axes` (any ellipsoid).")
        ax = _as_error(as_real_array, semi_axes, "semi_axes")
        if ax.shape != (3,) or np.any(ax <= 0):
            raise EllipsoidError(f"`semi_axes` must be three positive lengths (a1, a2, a3); got {semi_axes!r}.")
        return ax / ax.max()
    alpha = 1.0 if aspect_ratio is None else as_real(aspect_ratio, "aspect_ratio", EllipsoidError)
    lo = 1.0 if shape == "cylinder" else 0.0
    if not (alpha >= lo and alpha > 0 and alpha <= 1e3 and (shape == "cylinder" or alpha >= 1e-3)):
        raise EllipsoidError(
            f"`aspect_ratio` must be in [1, 1000] for a capped cylinder (length / diameter) and in [0.001, 1000] "
            f"for a spheroid (c / a); got {aspect_ratio!r}. Use shape='ellipsoid' with aspect_ratio < 1 for "
            "platelets.")
    ax = np.array([1.0, 1.0, alpha])
    return ax / ax.max()


def _relative_sizes(polydispersity, n: int, rng) -> tuple[np.ndarray, str]:
    if polydispersity is None or (isinstance(polydispersity, numbers.Real) and polydispersity == 0):
        return np.ones(n), "monodisperse"
    if isinstance(polydispersity, numbers.Real) and not isinstance(polydispersity, bool):
        cv = float(polydispersity)
        if not 0 < cv <= 1:
            raise EllipsoidError(f"`polydispersity` as a relative standard deviation must be in (0, 1]; got {cv}.")
        sig = math.sqrt(math.log1p(cv * cv))
        return rng.lognormal(-0.5 * sig * sig, sig, n), f"lognormal cv={cv:g}"
    rel = _as_error(as_real_array, polydispersity, "polydispersity")
    if rel.shape != (n,) or np.any(rel <= 0):
        raise EllipsoidError(f"`polydispersity` as relative sizes must be {n} positive numbers (one per inclusion); "
                             f"got shape {rel.shape}.")
    return rel / rel.max(), "given"


@dataclass(slots=True)
class _Bodies:
    """Exclusion shapes at unit scale (kernel arguments, ``rve._ellipsoid_kernels``)."""

    kind: int
    E: np.ndarray
    p: np.ndarray
    h: np.ndarray
    rad: np.ndarray
    bound: np.ndarray
    inner: np.ndarray
    box: np.ndarray


def _bodies(shape: str, rotations: np.ndarray, semi_axes: np.ndarray, gap: float, box: np.ndarray) -> _Bodies:
    p = np.ascontiguousarray(rotations[:, :, 2])
    n = len(p)
    if shape == "cylinder":
        rad = semi_axes[:, 0] + 0.5 * gap
        h = semi_axes[:, 2] - semi_axes[:, 0]
        return _Bodies(1, np.zeros((n, 3, 3)), p, h, rad, h + rad, rad.copy(), box)
    ex = semi_axes * (1.0 + 0.5 * gap / semi_axes.min(axis=1))[:, None]
    E = np.einsum("nij,nj,nkj->nik", rotations, ex * ex, rotations)
    srt = np.sort(ex, axis=1)
    longest = np.argmax(ex, axis=1)
    p_long = np.ascontiguousarray(rotations[np.arange(n), :, longest])  # bounding capped cylinder's axis
    return _Bodies(0, np.ascontiguousarray(E), p_long, srt[:, 2].copy(), srt[:, 1].copy(), srt[:, 2].copy(),
                   srt[:, 0].copy(), box)


def _neighbours(x: np.ndarray, b: _Bodies, skin: float) -> tuple:
    """Candidate pairs (m, 2) whose bounding spheres come within ``skin`` (periodic cKDTree within
    ``2 bound_max + skin``, then each pair's own ``bound_i + bound_j + skin``) and their CSR lists."""
    pairs = cKDTree(x, boxsize=b.box).query_pairs(2.0 * float(b.bound.max()) + skin,
                                                   output_type="ndarray").astype(np.int64)
    d = np.linalg.norm(_min_image(x[pairs[:, 1]] - x[pairs[:, 0]], b.box), axis=1)
    pairs = pairs[d < b.bound[pairs[:, 0]] + b.bound[pairs[:, 1]] + skin]
    i = np.concatenate([pairs[:, 0], pairs[:, 1]])
    j = np.concatenate([pairs[:, 1], pairs[:, 0]])
    order = np.argsort(i, kind="stable")
    ptr = np.zeros(len(x) + 1, dtype=np.int64)
    np.cumsum(np.bincount(i, minlength=len(x)), out=ptr[1:])
    return pairs, ptr, np.ascontiguousarray(j[order])


def _skin(b: _Bodies) -> float:
    """Verlet skin: the list cutoff is ``2 bound_max + skin``, below half the smallest box edge."""
    bmax = float(b.bound.max())
    return min(_SKIN * bmax, 0.5 * float(b.box.min()) * (1.0 - 1e-9) - 2.0 * bmax)


def _shake(x, sc, grow, b: _Bodies, sweeps: int, step: float, rng) -> tuple[int, float]:
    """``sweeps`` Monte Carlo sweeps with growth on one neighbour list; returns accepted moves and the step."""
    n = len(x)
    skin = _skin(b)
    nb = _neighbours(x, b, skin)
    x_ref = x.copy()  # the list stays valid while every shape stays within skin / 2 of here
    accepted = 0
    for _ in range(sweeps):
        moves = rng.uniform(-step, step, (n, 3))
        order = rng.permutation(n).astype(np.int64)
        acc = _k.mc_sweep(b.kind, x, b.box, sc, grow, b.E, b.p, b.h, b.rad, b.bound, b.inner, nb[1], nb[2],
                          x_ref, 0.5 * skin, order, moves)
        accepted += acc
        rate = acc / n
        step = step * (1.5 if rate > _MC_TARGET[1] else (0.6 if rate < _MC_TARGET[0] else 1.0))
        step = min(step, 0.5 * skin)
    return accepted, step


def _grow(x: np.ndarray, b: _Bodies, rng, max_cycles: int, sweeps_per_cycle: int) -> tuple[np.ndarray, dict]:
    """Cycles of Monte Carlo with growth until every shape has its final size; returns (scales, info)."""
    d, _ = cKDTree(x, boxsize=b.box).query(x, k=2)
    sc = np.minimum(1.0, 0.49 * d[:, 1] / float(b.bound.max()))  # bounding spheres apart (module docstring)
    grow = np.full(len(x), 0.5)
    step = 0.2 * float(b.inner.min())
    cycles = accepted = sweeps = stalled = 0
    best = sc.mean()
    while sc.min() < 1.0 and cycles < max_cycles and stalled < _STALL_CYCLES:
        cycles += 1
        acc, step = _shake(x, sc, grow, b, sweeps_per_cycle, step, rng)
        accepted += acc
        sweeps += sweeps_per_cycle
        stalled = 0 if sc.mean() > best * (1.0 + 1e-6) else stalled + 1
        best = max(best, sc.mean())
    info = {"cycles": cycles, "mc_sweeps": sweeps, "mc_acceptance": accepted / max(1, sweeps * len(x))}
    return sc, info


def _final_room(x: np.ndarray, b: _Bodies) -> float:
    """Smallest pair growth room at the final sizes over every pair whose bounding spheres meet."""
    pairs = cKDTree(x, boxsize=b.box).query_pairs(2.0 * float(b.bound.max()) * (1 + 1e-9),
                                                   output_type="ndarray").astype(np.int64)
    return float(_k.contact_scale(b.kind, x, b.box, 1.0, b.E, b.p, b.h, b.rad, pairs, np.inf))


def _check_fits(b: _Bodies, n: int) -> None:
    bmax = float(b.bound.max())
    limit = 0.25 * float(b.box.min())
    if bmax >= limit:
        need = int(math.ceil(n * (bmax / limit) ** 3 * 1.05)) + 1
        raise EllipsoidError(
            f"the largest inclusion's bounding sphere (radius {bmax:.4g} m) exceeds a quarter of the smallest box "
            f"edge ({limit:.4g} m), so it could meet two images of a neighbour; use more, smaller inclusions "
            f"(n >= {need}) or a larger box.")


@dataclass(frozen=True, slots=True, eq=False)
class PackingPlan:
    """The checked size arguments of :func:`pack_ellipsoids` (:func:`check_packing`).

    ``axes`` (n, 3) are the physical semi-axes [m]; ``rng`` is the seeded generator after the
    relative sizes were drawn (``pack_ellipsoids`` goes on drawing from it).
    """

    phi: float
    n: int
    box: np.ndarray
    gap: float
    seed: int
    unit: np.ndarray
    axes: np.ndarray
    polydispersity: str
    rng: np.random.Generator


def check_packing(volume_fraction, n, aspect_ratio=None, *, shape="ellipsoid", semi_axes=None, polydispersity=None,
                  box=1.0, min_gap=0.0, seed=0) -> PackingPlan:
    """Check :func:`pack_ellipsoids`' size arguments (all but the orientation and the packing
    budget) and whether the largest inclusion fits the box, in O(n) and before anything is placed.

    ``pack_ellipsoids`` runs it first; study files run it when they are loaded. Raises
    ``EllipsoidError`` (a ValueError) naming the argument, or the ``n`` that fits.

    >>> plan = check_packing(0.3, 200, 5.0, seed=1)
    >>> plan.n, plan.axes.shape
    (200, (200, 3))
    >>> check_packing(0.3, 40, 5.0)
    Traceback (most recent call last):
    ...
    rve.ellipsoids.EllipsoidError: the largest inclusion's bounding sphere ... (n >= 122) or a larger box.
    """
    phi = as_real(volume_fraction, "volume_fraction", EllipsoidError)
    if not 0.0 < phi < MAX_VOLUME_FRACTION:
        raise EllipsoidError(f"`volume_fraction` must be in (0, {MAX_VOLUME_FRACTION}); got {phi}. Ellipsoid and "
                             "cylinder packings do not reach beyond this (random ones jam lower).")
    n = _as_error(as_int, n, "n", minimum=1)
    if not isinstance(shape, str) or shape not in SHAPES:
        raise EllipsoidError(f"`shape` must be one of {SHAPES}; got {shape!r}.")
    b3 = _as_error(as_box, box, 3)
    gap = as_real(min_gap, "min_gap", EllipsoidError)
    if gap < 0:
        raise EllipsoidError(f"`min_gap` must be >= 0 (a length in m); got {gap}.")
    seed = as_seed(seed)
    rng = np.random.default_rng(seed)
    unit = _unit_axes(shape, aspect_ratio, semi_axes)
    rel, kind = _relative_sizes(polydispersity, n, rng)
    axes = _physical_axes(shape, unit, rel, phi * float(np.prod(b3)))
    _check_fits(_bodies(shape, np.repeat(np.eye(3)[None], n, axis=0), axes, gap, b3), n)  # rotation-free bound
    return PackingPlan(phi, n, b3, gap, seed, unit, axes, kind, rng)


def pack_ellipsoids(volume_fraction, n, aspect_ratio=None, *, shape="ellipsoid", semi_axes=None,
                    orientation="random", polydispersity=None, box=1.0, min_gap=0.0, seed=0,
                    mc_sweeps=20, max_cycles=5000, sweeps_per_cycle=2) -> EllipsoidPacking:
    """Random non-overlapping ellipsoids or capped cylinders at an exact volume fraction.

    Parameters
    ----------
    volume_fraction : float
        Target fraction in (0, 0.74) (analytic; reached exactly or a ``PackingError``).
    n : int
        Number of inclusions (>= 1).
    aspect_ratio : float, optional
        Spheroid ``c / a`` (default 1) or capped cylinder length / diameter (>= 1).
    shape : {'ellipsoid', 'cylinder'}
    semi_axes : (3,) array_like, optional
        Relative semi-axes of a triaxial ellipsoid (instead of ``aspect_ratio``).
    orientation : 'random', 'aligned', (3,) direction or (3, 3) orientation tensor
        See the module docstring (the sample's tensor matches the target to 1e-12).
    polydispersity : None, float or (n,) array_like
        None: equal sizes; a float ``cv`` in (0, 1]: lognormal relative sizes (linear scale) of
        relative standard deviation ``cv``; an array: relative sizes.
    box : float or (3,) array_like
        Periodic box edges [m].
    min_gap : float
        Minimum surface gap [m] (module docstring for the ellipsoid rule).
    seed : int
        ``numpy.random.default_rng`` seed.
    mc_sweeps : int
        Monte Carlo sweeps at the final sizes.
    max_cycles, sweeps_per_cycle : int
        Budget of growth cycles and the sweeps in each.

    Returns
    -------
    EllipsoidPacking

    Raises
    ------
    EllipsoidError (ValueError)
        Bad arguments, or shapes too large for the box (with the ``n`` that fits).
    rve.packing.PackingError
        The target was not reached within ``max_cycles`` (``.reached`` holds the fraction reached).

    Examples
    --------
    >>> pk = pack_ellipsoids(0.2, 40, 3.0, seed=1)
    >>> pk.n, round(pk.volume_fraction, 12), pk.info["min_contact"] >= 1.0
    (40, 0.2, True)
    """
    t0 = time.perf_counter()
    plan = check_packing(volume_fraction, n, aspect_ratio, shape=shape, semi_axes=semi_axes,
                         polydispersity=polydispersity, box=box, min_gap=min_gap, seed=seed)
    phi, n, b3, gap, seed, unit, axes, kind, rng = (plan.phi, plan.n, plan.box, plan.gap, plan.seed, plan.unit,
                                                    plan.axes, plan.polydispersity, plan.rng)
    rot = _rotations(n, orientation, spin=shape == "ellipsoid", rng=rng)
    bodies = _bodies(shape, rot, axes, gap, b3)
    x = rng.random((n, 3)) * b3
    sc, info = _grow(x, bodies, rng, _as_error(as_int, max_cycles, "max_cycles", 1),
                     _as_error(as_int, sweeps_per_cycle, "sweeps_per_cycle", 1))
    if sc.min() < 1.0:
        v = shape_volumes(shape, axes)
        reached = phi * float(np.sum(v * sc**3) / v.sum())
        raise PackingError(
            f"packing {n} {shape}s (aspect {unit[2] / unit[0]:.3g}) stalled at volume fraction {reached:.4f} of the "
            f"target {phi:.4f} after {info['cycles']} cycles; lower `volume_fraction`, raise `max_cycles`, or use a "
            "smaller aspect ratio / aligned orientations (which pack denser).", reached=reached)
    _shake(x, sc, np.zeros(n), bodies, _as_error(as_int, mc_sweeps, "mc_sweeps", 0), 0.1 * float(bodies.inner.min()),
           rng)
    info.update(min_contact=_final_room(x, bodies), polydispersity=kind, wall_time=time.perf_counter() - t0)
    if info["min_contact"] < 1.0 - 1e-9:
        raise RuntimeError(f"internal error: overlapping inclusions after packing (room {info['min_contact']})")
    achieved = float(shape_volumes(shape, axes).sum() / np.prod(b3))
    return EllipsoidPacking(shape, _wrap(x, b3), rot, axes, b3, achieved, gap, seed, info)


def _as_error(check, *args, **kw):
    """``check(*args)`` with its plain ValueError re-raised as an EllipsoidError (same message)."""
    try:
        return check(*args, **kw)
    except EllipsoidError:
        raise
    except ValueError as exc:
        if isinstance(exc, InputError):
            raise
        raise EllipsoidError(str(exc)) from None


def _physical_axes(shape: str, unit: np.ndarray, rel: np.ndarray, volume: float) -> np.ndarray:
    """Semi-axes (n, 3) [m] of the inclusions (cylinders: ``(r, r, h + r)``) filling ``volume`` exactly."""
    ax = rel[:, None] * unit[None, :]
    v = shape_volumes(shape, ax).sum()
    return ax * (volume / v) ** (1.0 / 3.0)


# ----------------------------------------------------------------------------------------------
# the scene


def _inside(shape: str, d: np.ndarray, R: np.ndarray, ax: np.ndarray) -> np.ndarray:
    """Closed-body test of offsets ``d`` (m, 3) from one inclusion's centre (rotation R, semi-axes ax)."""
    loc = d @ R
    if shape == "ellipsoid":
        return np.einsum("ij,ij->i", loc / ax, loc / ax) <= 1.0
    r, h = ax[0], ax[2] - ax[0]
    t = np.clip(loc[:, 2], -h, h)
    return loc[:, 0] ** 2 + loc[:, 1] ** 2 + (loc[:, 2] - t) ** 2 <= r * r


@dataclass(frozen=True, slots=True, eq=False)
class Ellipsoids(Scene):
    """Periodic composite of non-overlapping ellipsoids or capped cylinders in a matrix (3D).

    Build it with :func:`ellipsoids`. Phase 0 is the matrix, phase 1 the inclusions (``None``: voids,
    whose points ``phase_at`` labels ``-1``). A point belongs to inclusion ``i`` when it lies in the
    closed body (minimum image); the bodies do not overlap, so at most one contains it.

    Attributes
    ----------
    packing : EllipsoidPacking
        Centres, rotations, semi-axes, the achieved fraction and orientation tensor, packer info.
    """

    packing: EllipsoidPacking | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.packing, EllipsoidPacking):
            raise EllipsoidError(f"`packing` must be an EllipsoidPacking; got {type(self.packing).__name__}.")
        if self.phases[0] is None or len(self.phases) != 2:
            raise EllipsoidError("an Ellipsoids scene has two phases: a matrix material and the inclusion (or None).")

    @property
    def n(self) -> int:
        return self.packing.n

    @property
    def shape(self) -> str:
        return self.packing.shape

    @property
    def volume_fraction(self) -> float:
        """Inclusion fraction (analytic)."""
        return float(self.packing.volumes.sum() / self.volume)

    @property
    def orientation_tensor(self) -> np.ndarray:
        """``<p p^T>`` of the inclusions' axes."""
        return self.packing.orientation_tensor

    @property
    def aspect_ratio(self) -> float:
        """``a3 / a1`` of the unit shape (cylinders: length over diameter)."""
        ax = self.packing.semi_axes[0]
        return float(ax[2] / ax[0])

    def inclusion_at(self, points) -> np.ndarray:
        """Index of the inclusion containing each point (periodic, closed bodies), ``-1`` in the matrix."""
        x = _as_error(as_real_array, points, "points")
        if x.ndim != 2 or x.shape[1] != 3:
            raise EllipsoidError(f"`points` must have shape (N, 3); got {x.shape}.")
        out = -np.ones(len(x), dtype=np.int64)
        if len(x) == 0:
            return out
        b = np.asarray(self.box)
        xw = _wrap(x, b)
        xw[xw >= b] = 0.0  # cKDTree's periodic box is half open
        tree = cKDTree(xw, boxsize=b)
        pk = self.packing
        reach = pk.semi_axes.max(axis=1) * (1.0 + 1e-12)
        for i, idx in enumerate(tree.query_ball_point(pk.centers, reach, workers=1)):
            if not idx:
                continue
            idx = np.asarray(idx, dtype=np.int64)
            d = _min_image(xw[idx] - pk.centers[i], b)
            out[idx[_inside(pk.shape, d, pk.rotations[i], pk.semi_axes[i])]] = i
        return out

    def phase_at(self, points) -> np.ndarray:
        """Phase index at each point: 0 matrix, 1 inclusion, ``-1`` void (exact)."""
        hit = self.inclusion_at(points) >= 0
        return np.where(hit, -1 if self.phases[1] is None else 1, 0).astype(np.int64)

    def phase_fractions(self) -> np.ndarray:
        """Analytic ``[1 - phi, phi]`` (a void phase reports 0)."""
        phi = self.volume_fraction
        return np.array([1.0 - phi, 0.0 if self.phases[1] is None else phi])

    def voxelize(self, shape) -> np.ndarray:
        """Phase label image at the voxel centres ``(i + 1/2) box / shape`` (0, 1, or -1 for voids)."""
        shp = (int(shape),) * 3 if isinstance(shape, numbers.Integral) else tuple(int(s) for s in shape)
        h = np.asarray(self.box) / np.array(shp)
        axes = [(np.arange(s) + 0.5) * ha for s, ha in zip(shp, h)]
        pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        return self.phase_at(pts).reshape(shp)

    # -- estimates ---------------------------------------------------------------------------
    def _stiffnesses(self) -> tuple[np.ndarray, np.ndarray]:
        Cm = self.phases[0].stiffness(3)
        Ci = np.zeros((6, 6)) if self.phases[1] is None else self.phases[1].material.stiffness_for(3, "strain")
        return Cm, Ci

    def _shape_args(self) -> dict:
        ax = self.packing.semi_axes[0]
        if self.shape == "ellipsoid" and not np.isclose(ax[0], ax[1], rtol=1e-12):
            return {"semi_axes": ax}
        return {"aspect_ratio": float(ax[2] / ax[0])}

    def mori_tanaka(self, orientation=None, fraction=None) -> np.ndarray:
        """Mori-Tanaka C (6, 6) [Pa] of the scene (:func:`rve.estimates.mori_tanaka`).

        ``orientation`` None: the inclusions' own rotations (equal weights); otherwise as in
        :func:`rve.estimates.mori_tanaka` (e.g. 'random' for the exact orientation average).
        ``fraction`` replaces the scene's inclusion fraction. Capped cylinders are taken as the
        prolate spheroids of the same aspect ratio (an approximation: no closed form exists).
        """
        Cm, Ci = self._stiffnesses()
        f = self.volume_fraction if fraction is None else fraction
        o = self.packing.rotations if orientation is None else orientation
        return _mt.mori_tanaka(Cm, Ci, f, orientation=o, **self._shape_args())

    def _aligned(self) -> bool:
        """Every inclusion axis along the first one."""
        p = self.packing.axes
        return bool(np.all(np.abs(np.abs(p @ p[0]) - 1.0) < 1e-12))

    def _aligned_spheroids(self) -> bool:
        """Ellipsoids with one common axis, spheroids (a1 = a2) of one aspect ratio (any sizes)."""
        return self._aligned() and self.shape == "ellipsoid" and "aspect_ratio" in self._shape_args()

    def hs_willis_applies(self) -> bool:
        """Whether the Hashin-Shtrikman-Willis tensor bounds of :meth:`hashin_shtrikman` apply.

        They do for aligned spheroids (one axis, one aspect ratio, any sizes) of isotropic,
        well-ordered phases (or voids), under the assumption of HS-Willis: the two-point statistics
        of the inclusions are ellipsoidal with their shape (an affine image of statistically
        isotropic sphere centres). A finite periodic sample meets it approximately (BENCHMARKS.md:
        100 fibres of aspect 5 at phi = 0.2, the sample's own HS lower bound is 0.4-1.1 % below MT
        in C33; 200 and 400 fibres: within 0.3 %).
        """
        if not self._aligned_spheroids():
            return False
        if any(p is not None and p.material.symmetry != "isotropic" for p in self.phases):
            return False
        if self.phases[1] is None:
            return True
        (Km, Gm), (Ki, Gi) = (bulk_shear_from_stiffness(C) for C in self._stiffnesses())
        return (Km - Ki) * (Gm - Gi) >= 0

    def hashin_shtrikman(self, fraction=None) -> dict:
        """``C_hs_lower``, ``C_hs_upper`` (6, 6) [Pa] (:func:`rve.estimates.hashin_shtrikman_spheroids`).

        Aligned inclusions (one common axis): the HS-Willis bounds of spheroidal statistics of their
        aspect ratio along that axis (capped cylinders: the spheroid of the same aspect ratio, an
        approximation; aligned spheroidal voids: zero and the Mori-Tanaka estimate). Otherwise the
        isotropic HS bounds, which hold for statistically isotropic (random) ones only. ``fraction``
        replaces the scene's inclusion fraction. The isotropic ``K_hs_*`` and ``G_hs_*`` of :func:`rve.bounds` are the
        Voigt projections of these tensors for aligned spheroids (:meth:`extra_bounds`).
        """
        Cm, Ci = self._stiffnesses()
        f = self.volume_fraction if fraction is None else fraction
        if self.phases[1] is None and self._aligned_spheroids():
            return {"C_hs_lower": np.zeros((6, 6)), "C_hs_upper": self.mori_tanaka(fraction=f)}
        if self._aligned() and "aspect_ratio" in self._shape_args():
            return _mt.hashin_shtrikman_spheroids(Cm, Ci, f, self.aspect_ratio, orientation=self.packing.axes[0])
        return _mt.hashin_shtrikman_spheroids(Cm, Ci, f, orientation="random")

    def extra_bounds(self, fractions=None) -> dict:
        """``phi``; for isotropic phases ``K_mt``, ``G_mt`` (the Voigt projections of :meth:`mori_tanaka`);
        for aligned spheroids (:meth:`hs_willis_applies`) the HS-Willis tensors ``C_hs_lower``,
        ``C_hs_upper`` and, in place of the isotropic HS moduli, their Voigt projections ``K_hs_*``,
        ``G_hs_*`` (the projections are monotone in the quadratic-form order, so they bound the
        projections of C)."""
        out = {"phi": self.volume_fraction}
        if any(p is not None and p.material.symmetry != "isotropic" for p in self.phases):
            return out
        f = None if fractions is None else float(1.0 - np.asarray(fractions, dtype=float)[0])
        C_mt = self.mori_tanaka(fraction=f)
        K, G = _voigt_moduli(C_mt)
        out.update({"K_mt": float(K), "G_mt": float(G)})
        if self.hs_willis_applies():
            hs = self.hashin_shtrikman(fraction=f)
            (Km, Gm), (Ki, Gi) = (bulk_shear_from_stiffness(C) for C in self._stiffnesses())
            if self.phases[1] is not None and Km + Gm <= Ki + Gi:
                hs["C_hs_lower"] = C_mt  # the same tensor (soft matrix: HS lower = MT), one value for both
            out.update(hs)
            for side in ("lower", "upper"):
                Kb, Gb = _voigt_moduli(hs[f"C_hs_{side}"])
                out.update({f"K_hs_{side}": float(Kb), f"G_hs_{side}": float(Gb)})
        return out


def ellipsoids(volume_fraction=None, n=None, aspect_ratio=None, *, matrix, inclusion, shape="ellipsoid",
               semi_axes=None, orientation="random", polydispersity=None, seed=0, box=1.0, min_gap=0.0,
               packing=None, mc_sweeps=20) -> Ellipsoids:
    """Periodic composite of random non-overlapping ellipsoids or capped cylinders in a matrix.

    Packs ``n`` inclusions at ``volume_fraction`` with :func:`pack_ellipsoids` (module docstring),
    or takes a given ``packing``.

    Parameters
    ----------
    volume_fraction : float
        Inclusion fraction in (0, 0.74) (analytic, exact); required unless ``packing`` is given.
    n : int
        Number of inclusions.
    aspect_ratio : float, optional
        Spheroid ``c / a`` (> 1 fibres, < 1 platelets; default 1) or capped-cylinder length over
        diameter (>= 1).
    matrix : Material
        Matrix (phase 0), not None.
    inclusion : Material or None
        Inclusion material (phase 1); None for voids.
    shape : {'ellipsoid', 'cylinder'}
    semi_axes : (3,) array_like, optional
        Relative semi-axes of a triaxial ellipsoid (instead of ``aspect_ratio``).
    orientation : 'random', 'aligned', (3,) direction or (3, 3) orientation tensor
        The axes' distribution; the sample's tensor equals the target (module docstring).
    polydispersity : None, float or (n,) array_like
        Relative size scatter (lognormal ``cv``) or relative sizes.
    seed : int
    box : float or (3,) array_like
        Periodic box edges [m].
    min_gap : float
        Minimum surface gap [m].
    packing : EllipsoidPacking, optional
        A given packing (then the packing arguments must keep their defaults).
    mc_sweeps : int
        Monte Carlo sweeps at the final sizes.

    Returns
    -------
    Ellipsoids

    Raises
    ------
    EllipsoidError (ValueError)
        Bad arguments (what, expected, fix).
    rve.packing.PackingError
        The target fraction was not reached (with the fraction reached).

    Examples
    --------
    >>> from rve import material
    >>> s = ellipsoids(0.2, 40, 3.0, matrix=material("composite_matrix"), inclusion=material("composite_particle"),
    ...                orientation="aligned", seed=1)
    >>> s.n, round(s.volume_fraction, 12), round(float(s.orientation_tensor[2, 2]), 12)
    (40, 0.2, 1.0)
    """
    mat = as_material(matrix, "matrix")
    if mat is None:
        raise EllipsoidError("`matrix` must be a material; a void matrix cannot carry load.")
    inc = as_material(inclusion, "inclusion")
    for name, m in (("matrix", mat), ("inclusion", inc)):
        if m is not None:
            _check_material_dim(m, 3, name)
    if packing is None:
        if volume_fraction is None or n is None:
            raise EllipsoidError("give `volume_fraction` and `n` to pack, or a `packing` "
                                 "(rve.ellipsoids.EllipsoidPacking).")
        packing = pack_ellipsoids(volume_fraction, n, aspect_ratio, shape=shape, semi_axes=semi_axes,
                                  orientation=orientation, polydispersity=polydispersity, box=box, min_gap=min_gap,
                                  seed=seed, mc_sweeps=mc_sweeps)
    elif not isinstance(packing, EllipsoidPacking):
        raise TypeError(f"`packing` must be an rve.ellipsoids.EllipsoidPacking; got {type(packing).__name__}.")
    elif volume_fraction is not None or n is not None:
        raise EllipsoidError("with a given `packing`, `volume_fraction` and `n` must be None (the packing fixes them).")
    phases = (Phase(mat, np.eye(3), name="matrix"), None if inc is None else Phase(inc, np.eye(3), name="inclusion"))
    return Ellipsoids(dim=3, box=packing.box, phases=phases, packing=packing)
