"""Random packings of non-overlapping spheres (disks in 2D) in a periodic box.

A packing of ``n`` spheres with radii ``R_i`` in a periodic box of edge lengths ``L_a`` has the
inclusion volume fraction

.. math::  \\phi = \\frac{\\sum_i c_d R_i^d}{\\prod_a L_a},
           \\qquad c_3 = \\tfrac{4}{3}\\pi, \\quad c_2 = \\pi,

which :func:`pack_spheres` hits exactly (to rounding) by computing the radii from the target, and
is non-overlapping in the sense ``|x_i - x_j|_{\\min image} >= R_i + R_j + g`` for every pair, with
``g`` the minimum surface gap (``min_gap``, a length).

Algorithm of :func:`pack_spheres`
---------------------------------
Random sequential addition jams near phi = 0.38 (3D), so the generator works in three stages:

1. ``random``: the centres are drawn uniformly in the box (``numpy.random.default_rng(seed)``),
   already at the final radii; dense targets start heavily overlapping.
2. ``fire``: the overlaps are removed by minimising the harmonic overlap energy
   ``U = sum_{d_ij < s_ij} (1 - d_ij / s_ij)**2 / 2`` with FIRE (Bitzek et al. 2006). The soft
   contact distance ``s_ij = (R_i + R_j + g)(1 + delta)`` is inflated by ``delta`` (at most 0.2 %)
   and the stage ends when no pair is closer than ``(R_i + R_j + g)(1 + delta/2)``, so the result
   is strictly overlap free at the true radii. Below random close packing (about 0.64 in 3D for a
   quench from random positions) this succeeds within a few thousand steps; above it the energy
   minimum is a jammed, overlapping state and :class:`PackingError` is raised with the fraction
   actually reached.
3. ``mc``: hard-sphere Metropolis Monte Carlo at the final radii (single-particle moves uniform in
   a cube of half-width ``step``, adapted towards ~35 % acceptance) removes the contact-rich
   signature of the quench, so that moderate densities become an equilibrium-like hard-sphere
   liquid (compare the measured S2 with :func:`rve.correlation.percus_yevick_s2`). Above the
   freezing point (0.494) the MC samples the metastable glassy liquid: particles rattle in their
   cages but the structure is no longer contact dominated.

Minimum-image exactness
-----------------------
All pair checks use the minimum image, which is exact when every contact distance
``R_i + R_j + g`` is at most half the smallest box edge; inputs violating that are refused
("radius too large for the box").

Examples
--------
>>> from rve.packing import pack_spheres, find_overlaps
>>> p = pack_spheres(0.3, n=30, seed=1, mc_sweeps=100)
>>> p.centers.shape, round(p.volume_fraction, 12)
((30, 3), 0.3)
>>> len(find_overlaps(p.centers, p.radii, p.box))
0
"""

from __future__ import annotations

import math
import numbers
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from . import _hardsphere_kernels as _k
from ._validation import as_box, as_dim, as_int, as_real, as_seed
from .errors import GenerationError
from .periodic import min_image, wrap

__all__ = [
    "MAX_VOLUME_FRACTION",
    "MAX_SPHERES",
    "Packing",
    "PackingError",
    "pack_spheres",
    "packing_from_arrays",
    "find_overlaps",
    "voxelize_spheres",
    "sphere_volume",
]

#: Hard limits refused up front: random close packing of spheres (3D) and of disks (2D).
MAX_VOLUME_FRACTION = {3: 0.64, 2: 0.84}

#: Most spheres packed on request: a lattice that resolves each sphere by a few cells would need
#: far more than the memory of a workstation beyond this (and the packer time grows with n).
MAX_SPHERES = 100_000

_LIMIT_NAMES = {3: "random close packing of spheres", 2: "random close packing of disks"}
_MAX_INFLATION = 2e-3  # relative inflation of the soft contact distance in the FIRE stage
_MC_SIGMA_SCALE = 1.0 + 1e-9  # MC contact inflated (kernel `inflate`) so rounding never creates an overlap
_MC_BLOCK = 20  # sweeps per block of pre-drawn random numbers; step size adapted between blocks


class PackingError(GenerationError):
    """A feasible volume fraction was not reached within the algorithm's budget.

    Attributes
    ----------
    reached : float
        The largest volume fraction at which the final configuration is overlap free (the target
        scaled by the worst pair's ``(d_ij - g) / (R_i + R_j)`` to the power ``dim``).
    """

    def __init__(self, message: str, reached: float = float("nan")) -> None:
        super().__init__(message)
        self.reached = reached


def sphere_volume(radii, dim: int = 3) -> np.ndarray:
    """Volume ``4/3 pi R**3`` (dim 3) or area ``pi R**2`` (dim 2) of each sphere."""
    r = np.asarray(radii, dtype=np.float64)
    if dim == 3:
        return (4.0 / 3.0) * np.pi * r**3
    if dim == 2:
        return np.pi * r**2
    raise ValueError(f"`dim` must be 2 or 3; got {dim!r}.")


# ----------------------------------------------------------------------------------------------
# small validators (check_* raise, as_* coerce and return)










def _as_points(centers, name: str = "centers") -> np.ndarray:
    c = np.asarray(centers)
    if not np.issubdtype(c.dtype, np.number) or np.issubdtype(c.dtype, np.complexfloating):
        raise TypeError(f"`{name}` must be a real array; got dtype {c.dtype}.")
    c = c.astype(np.float64)
    if c.ndim != 2 or c.shape[1] not in (2, 3):
        raise ValueError(f"`{name}` must have shape (n, 2) or (n, 3); got {c.shape}.")
    if not np.all(np.isfinite(c)):
        raise ValueError(f"`{name}` must be finite.")
    return c


def _as_radii(radii, n: int) -> np.ndarray:
    r = np.asarray(radii)
    if not np.issubdtype(r.dtype, np.number) or np.issubdtype(r.dtype, np.complexfloating):
        raise TypeError(f"`radii` must be a real array; got dtype {r.dtype}.")
    r = r.astype(np.float64)
    if r.ndim == 0:
        r = np.full(n, float(r))
    if r.shape != (n,):
        raise ValueError(f"`radii` must have shape ({n},) to match `centers`; got {r.shape}.")
    if not np.all(np.isfinite(r)) or np.any(r <= 0):
        raise ValueError("`radii` must be finite and > 0.")
    return r


def _check_min_gap(min_gap) -> float:
    g = as_real(min_gap, "min_gap")
    if g < 0:
        raise ValueError(f"`min_gap` must be >= 0; got {g}.")
    return g


def _check_fits(radii: np.ndarray, box: np.ndarray, min_gap: float) -> None:
    """Every contact distance must be <= half the smallest edge (minimum image is then exact)."""
    contact = 2.0 * float(radii.max()) + min_gap
    half = 0.5 * float(box.min())
    if contact > half:
        raise ValueError(
            f"radius too large for the box: 2 * max radius + `min_gap` must be <= half the smallest "
            f"`box` edge ({half:.6g}); got {contact:.6g} (max radius {radii.max():.6g}). Use more, "
            "smaller spheres (a larger `n`, a smaller `radius` or `volume_fraction`) or a larger `box`."
        )


# ----------------------------------------------------------------------------------------------
# data object


@dataclass(frozen=True, slots=True)
class Packing:
    """Non-overlapping spheres (disks for ``dim == 2``) in a periodic box.

    Build it with :func:`pack_spheres` or :func:`packing_from_arrays`; the constructor takes the
    canonical arrays and checks shapes only.

    Attributes
    ----------
    centers : (n, dim) float64 ndarray
        Sphere centres, wrapped into ``[0, box)`` [m].
    radii : (n,) float64 ndarray
        Sphere radii [m].
    box : (dim,) float64 ndarray
        Periodic box edge lengths [m].
    volume_fraction : float
        Achieved inclusion volume fraction, analytic ``sum(c_d R_i**d) / prod(box)``.
    seed : int or None
        Seed the packing was generated from (None for user-given arrays).
    min_gap : float
        Minimum surface-to-surface gap honoured by the packing [m].
    info : dict
        Diagnostics: ``stages``, ``relax_steps``, ``mc_sweeps``, ``mc_acceptance``, ``mc_step``,
        ``wall_time`` [s], ``stage_times`` [s], ... (see :func:`pack_spheres`).
    """

    centers: np.ndarray
    radii: np.ndarray
    box: np.ndarray
    volume_fraction: float
    seed: int | None = None
    min_gap: float = 0.0
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        c = np.ascontiguousarray(self.centers, dtype=np.float64)
        if c.ndim != 2 or c.shape[1] not in (2, 3):
            raise ValueError(f"`centers` must have shape (n, 2) or (n, 3); got {c.shape}.")
        n, dim = c.shape
        r = np.ascontiguousarray(self.radii, dtype=np.float64)
        if r.shape != (n,):
            raise ValueError(f"`radii` must have shape ({n},); got {r.shape}.")
        b = np.ascontiguousarray(self.box, dtype=np.float64)
        if b.shape != (dim,):
            raise ValueError(f"`box` must have shape ({dim},); got {b.shape}.")
        phi = float(np.sum(sphere_volume(r, dim)) / np.prod(b))
        if not math.isclose(phi, float(self.volume_fraction), rel_tol=1e-9):
            raise ValueError(
                f"`volume_fraction` must equal sum of sphere volumes / box volume ({phi:.12g}); "
                f"got {self.volume_fraction}."
            )
        for name, arr in (("centers", c), ("radii", r), ("box", b)):
            if arr is getattr(self, name):
                arr = arr.copy()
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "volume_fraction", float(self.volume_fraction))

    @property
    def n(self) -> int:
        """Number of spheres."""
        return self.centers.shape[0]

    @property
    def dim(self) -> int:
        """Spatial dimension (2 or 3)."""
        return self.centers.shape[1]

    @property
    def number_density(self) -> float:
        """Spheres per unit volume (area in 2D) [1/m**dim]."""
        return self.n / float(np.prod(self.box))

    def overlaps(self, min_gap: float | None = None) -> np.ndarray:
        """Pairs closer than ``R_i + R_j + min_gap`` (default: the packing's own gap)."""
        return find_overlaps(self.centers, self.radii, self.box, self.min_gap if min_gap is None else min_gap)

    def voxelize(self, shape, labels=None) -> np.ndarray:
        """Label image of the packing, see :func:`voxelize_spheres`."""
        return voxelize_spheres(self.centers, self.radii, self.box, shape, labels=labels)


# ----------------------------------------------------------------------------------------------
# geometry helpers


def find_overlaps(centers, radii, box, min_gap: float = 0.0) -> np.ndarray:
    """Pairs of spheres closer than ``R_i + R_j + min_gap`` (periodic, minimum image, exact).

    Parameters
    ----------
    centers : (n, dim) array_like
        Sphere centres [m], dim 2 or 3; wrapped into the box before the search.
    radii : (n,) array_like or float
        Sphere radii [m], > 0.
    box : float or (dim,) array_like
        Periodic box edge lengths [m].
    min_gap : float, optional
        Required surface-to-surface gap [m]; pairs with a smaller gap are reported.

    Returns
    -------
    pairs : (m, 2) int64 ndarray
        Index pairs ``i < j``, sorted lexicographically; empty (0, 2) if none.

    Raises
    ------
    ValueError
        Bad shapes or values, or a contact distance above half the smallest box edge (the
        minimum image would no longer be the only image that can touch).

    Notes
    -----
    Candidates come from ``scipy.spatial.cKDTree(..., boxsize=box).query_pairs(2 R_max + g)``;
    each is then tested exactly with ``|d_ij| < R_i + R_j + g``. Touching spheres
    (``|d_ij| == R_i + R_j + g``) do not count as overlapping.

    Examples
    --------
    >>> find_overlaps([[0.05, 0.5], [0.95, 0.5]], 0.06, 1.0)  # overlap across the boundary
    array([[0, 1]])
    """
    c = _as_points(centers)
    n, dim = c.shape
    b = as_box(box, dim)
    r = _as_radii(radii, n)
    g = _check_min_gap(min_gap)
    if n < 2:
        return np.zeros((0, 2), dtype=np.int64)
    _check_fits(r, b, g)
    w = wrap(c, b)
    tree = cKDTree(w, boxsize=b)
    cand = tree.query_pairs(2.0 * float(r.max()) + g, output_type="ndarray").astype(np.int64)
    if cand.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    d = min_image(w[cand[:, 1]] - w[cand[:, 0]], b)
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    pairs = cand[dist < r[cand[:, 0]] + r[cand[:, 1]] + g]
    pairs = np.sort(pairs, axis=1)
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return np.ascontiguousarray(pairs[order])


def voxelize_spheres(centers, radii, box, shape, labels=None) -> np.ndarray:
    """Label image of spheres in a periodic box.

    Parameters
    ----------
    centers : (n, dim) array_like
        Sphere centres [m] (dim 2 or 3); any position, the image is periodic.
    radii : (n,) array_like or float
        Sphere radii [m], > 0.
    box : float or (dim,) array_like
        Box edge lengths [m]; voxel size ``h = box / shape`` per axis.
    shape : int or tuple of int
        Number of voxels per axis (an int means the same along every axis).
    labels : (n,) array_like of int, optional
        Label of each sphere, >= 1 (0 is the matrix). Default ``k + 1`` for sphere ``k``.

    Returns
    -------
    image : int32 ndarray of shape ``shape``
        0 in the matrix, the sphere's label where the voxel centre ``(i + 0.5) h`` lies in the
        closed ball (periodically). Where spheres overlap (penetrable spheres) the later one wins.

    Examples
    --------
    >>> img = voxelize_spheres([[0.5, 0.5]], 0.25, 1.0, 8)
    >>> int(img.sum())  # the 12 of 64 voxel centres within 0.25 of the centre
    12
    """
    c = _as_points(centers)
    n, dim = c.shape
    b = as_box(box, dim)
    r = _as_radii(radii, n)
    if isinstance(shape, numbers.Integral) and not isinstance(shape, bool):
        shape = (int(shape),) * dim
    try:
        shp = tuple(as_int(s, "shape") for s in shape)
    except TypeError as exc:
        raise TypeError(f"`shape` must be an int or a tuple of {dim} ints; got {shape!r}.") from exc
    if len(shp) != dim or min(shp) < 1:
        raise ValueError(f"`shape` must be {dim} positive ints; got {shp}.")
    if labels is None:
        lab = np.arange(1, n + 1, dtype=np.int64)
    else:
        lab = np.asarray(labels)
        if not np.issubdtype(lab.dtype, np.integer):
            raise TypeError(f"`labels` must be an integer array; got dtype {lab.dtype}.")
        if lab.shape != (n,):
            raise ValueError(f"`labels` must have shape ({n},); got {lab.shape}.")
        if n and lab.min() < 1:
            raise ValueError(f"`labels` must be >= 1 (0 is the matrix); got min {lab.min()}.")
    dtype = np.int32 if (n == 0 or lab.max() < 2**31) else np.int64
    c3 = np.zeros((n, 3))
    c3[:, :dim] = wrap(c, b)
    b3 = np.ones(3)
    b3[:dim] = b
    s3 = np.ones(3, dtype=np.int64)
    s3[:dim] = shp
    out = np.zeros(tuple(s3), dtype=dtype)
    if n:
        _k.voxelize(c3, r, lab.astype(dtype), b3, s3, dim, out)
    return out.reshape(shp)


def packing_from_arrays(centers, radii, box, *, min_gap: float = 0.0) -> Packing:
    """Validate a user-given sphere set (e.g. from another tool) and wrap it as a :class:`Packing`.

    Parameters
    ----------
    centers : (n, dim) array_like
        Sphere centres [m]; wrapped into ``[0, box)``.
    radii : (n,) array_like or float
        Radii [m], > 0.
    box : float or (dim,) array_like
        Periodic box edge lengths [m].
    min_gap : float, optional
        Surface gap that every pair must keep [m].

    Returns
    -------
    Packing
        With ``seed=None`` and ``info={'stages': ('arrays',)}``.

    Raises
    ------
    ValueError
        Bad shapes or values, spheres too large for the box, or overlapping pairs (the first few
        are named).
    """
    c = _as_points(centers)
    n, dim = c.shape
    if n < 1:
        raise ValueError("`centers` must hold at least one sphere; got 0.")
    b = as_box(box, dim)
    r = _as_radii(radii, n)
    g = _check_min_gap(min_gap)
    _check_fits(r, b, g)
    pairs = find_overlaps(c, r, b, g)
    if len(pairs):
        shown = ", ".join(f"({i}, {j})" for i, j in pairs[:5])
        raise ValueError(
            f"`centers` and `radii` must describe non-overlapping spheres (gap >= {g:g}); got "
            f"{len(pairs)} overlapping pairs, e.g. {shown}."
        )
    phi = float(np.sum(sphere_volume(r, dim)) / np.prod(b))
    return Packing(wrap(c, b), r, b, phi, seed=None, min_gap=g, info={"stages": ("arrays",)})


# ----------------------------------------------------------------------------------------------
# generator


def _relative_radii(polydispersity, n, radius, phi, volume, dim, rng):
    """Relative radii ``a`` (mean about 1) and the count ``n``."""
    c_d = float(sphere_volume(1.0, dim))
    cv = 0.0
    if polydispersity is not None and np.ndim(polydispersity) == 0:
        cv = as_real(polydispersity, "polydispersity")
        if not 0.0 <= cv <= 1.0:
            raise ValueError(f"`polydispersity` (relative std of the radii) must be in [0, 1]; got {cv}.")
    if polydispersity is None or (np.ndim(polydispersity) == 0 and cv == 0.0):
        kind = "mono"
        moment = 1.0
    elif np.ndim(polydispersity) == 0:
        kind = "lognormal"
        moment = (1.0 + cv * cv) ** (dim * (dim - 1) / 2.0)  # E[a**dim] of the mean-1 lognormal
    else:
        a = np.asarray(polydispersity)
        if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
            raise TypeError(
                f"`polydispersity` must be a float or an array of relative radii; got dtype {a.dtype}."
            )
        a = a.astype(np.float64)
        if a.ndim != 1 or a.size < 1:
            raise ValueError(f"`polydispersity` relative radii must have shape (n,); got {a.shape}.")
        if not np.all(np.isfinite(a)) or np.any(a <= 0):
            raise ValueError("`polydispersity` relative radii must be finite and > 0.")
        if radius is not None:
            raise ValueError("`radius` must be None when `polydispersity` gives explicit relative radii "
                             "(the count and the fraction already fix the radii).")
        if n is not None and n != a.size:
            raise ValueError(f"`n` must equal len(`polydispersity`) = {a.size}; got {n}.")
        return a / a.mean(), a.size, "explicit"
    if (n is None) == (radius is None):
        raise ValueError("exactly one of `n` and `radius` must be given; got "
                         + ("both." if n is not None else "neither."))
    if n is None:
        n_float = phi * volume / (c_d * radius**dim * moment)
        if n_float < 0.5:
            raise ValueError(f"`radius` {radius:g} is too large: fewer than one sphere fits at "
                             f"volume fraction {phi:g} in box volume {volume:g}.")
        if not n_float <= MAX_SPHERES:
            raise ValueError(f"`radius` {radius:g} is too small: it gives {n_float:.3g} spheres at volume "
                             f"fraction {phi:g} in box volume {volume:g}, more than {MAX_SPHERES}.")
        n = max(1, int(round(n_float)))
    if kind == "mono":
        return np.ones(n), n, kind
    s2 = math.log1p(cv * cv)
    a = rng.lognormal(mean=-0.5 * s2, sigma=math.sqrt(s2), size=n)
    return a, n, kind


def pack_spheres(
    volume_fraction,
    n=None,
    radius=None,
    *,
    box=1.0,
    dim=3,
    polydispersity=None,
    min_gap=0.0,
    seed=0,
    mc_sweeps=1000,
    max_relax_steps=50_000,
) -> Packing:
    """Random non-overlapping spheres (disks if ``dim == 2``) at an exact volume fraction.

    Parameters
    ----------
    volume_fraction : float
        Target inclusion fraction, in (0, 0.64) for dim 3 and (0, 0.84) for dim 2
        (:data:`MAX_VOLUME_FRACTION`). Achieved exactly (analytic, to rounding).
    n : int, optional
        Number of spheres. Exactly one of ``n`` and ``radius`` (unless ``polydispersity`` is an
        array of relative radii, which fixes ``n``).
    radius : float, optional
        Requested (mean) radius [m]; ``n = round(phi V / v(radius))`` and the radii are then
        rescaled by ``info['radius_scale']`` (close to 1) so that the fraction is exact.
    box : float or (dim,) array_like, optional
        Periodic box edge lengths [m]. Default 1.
    dim : {3, 2}, optional
        Spheres in 3D or disks in 2D.
    polydispersity : None, float or (n,) array_like, optional
        None or 0: identical spheres. A float ``cv`` in (0, 1]: radii drawn from a mean-1
        lognormal with relative standard deviation ``cv`` (seeded), then scaled to the fraction.
        An array: relative radii (scaled to the fraction; ``n = len``).
    min_gap : float, optional
        Minimum surface-to-surface distance between spheres [m]. Default 0.
    seed : int, optional
        Seed of ``numpy.random.default_rng``; the result is a deterministic function of all
        arguments.
    mc_sweeps : int, optional
        Hard-sphere Monte Carlo sweeps (``n`` attempted moves each) at the final radii.
    max_relax_steps : int, optional
        Budget of FIRE steps for the overlap-removal stage.

    Returns
    -------
    Packing
        ``info`` holds ``stages``, ``relax_steps``, ``relax_status``, ``inflation``,
        ``mc_sweeps``, ``mc_acceptance``, ``mc_step`` (final half-width of the trial move, in
        mean diameters), ``stage_times`` and ``wall_time`` [s], ``radius_scale`` and
        ``polydispersity``.

    Raises
    ------
    ValueError
        Invalid input, a target at or above the hard limit (also counting the gap), or spheres
        too large for the box; all before any heavy work.
    PackingError
        The overlap-removal stage jammed or ran out of steps (the message and ``.reached`` give
        the fraction reached).

    Notes
    -----
    Radii: ``R_i = s a_i`` with ``s**dim = phi V / (c_d sum a_i**dim)``. See the module docstring
    for the three stages (random placement, FIRE overlap removal, hard-sphere MC).

    Examples
    --------
    >>> p = pack_spheres(0.5, n=40, seed=3, mc_sweeps=200)
    >>> p.n, round(p.volume_fraction, 12), p.info["stages"]
    (40, 0.5, ('random', 'fire', 'mc'))
    """
    t_start = time.perf_counter()
    d = as_dim(dim)
    b = as_box(box, d)
    phi = _check_fraction(volume_fraction, d)
    n, radius = _check_count(n, radius)
    g = _check_min_gap(min_gap)
    seed = as_seed(seed)
    mc_sweeps = as_int(mc_sweeps, "mc_sweeps", minimum=0)
    max_relax_steps = as_int(max_relax_steps, "max_relax_steps", minimum=1)

    rng = np.random.default_rng(seed)
    volume = float(np.prod(b))
    radii, kind = _target_radii(polydispersity, n, radius, phi, b, d, g, rng)
    n = radii.shape[0]
    unit, box3, core_u, delta = _mean_diameter_units(radii, b, g, d)
    info: dict = {"stages": ("random", "fire", "mc"), "polydispersity": kind, "inflation": delta}
    if radius is not None:
        info["radius_scale"] = float(radii.mean() / radius)

    t0 = time.perf_counter()
    x = np.zeros((n, 3))
    x[:, :d] = rng.random((n, d)) * box3[:d]
    _k.wrap_positions(x, box3)
    stage_times = {"random": time.perf_counter() - t0}

    t0 = time.perf_counter()
    steps, status = _fire_stage(x, box3, core_u, delta, d, max_relax_steps)
    stage_times["fire"] = time.perf_counter() - t0
    info["relax_steps"] = steps
    if status != _k.RELAX_CONVERGED:
        _raise_not_relaxed(wrap(x[:, :d] * unit, b), radii, b, g, phi, d, status, steps, max_relax_steps)

    t0 = time.perf_counter()
    accepted, step = _mc_stage(x, box3, core_u, d, mc_sweeps, rng)
    stage_times["mc"] = time.perf_counter() - t0
    info["mc_sweeps"] = mc_sweeps
    info["mc_acceptance"] = accepted / (mc_sweeps * n) if mc_sweeps else float("nan")
    info["mc_step"] = step

    centers = _checked_centers(wrap(x[:, :d] * unit, b), radii, b, g, phi, d)
    info["stage_times"] = stage_times
    info["wall_time"] = time.perf_counter() - t_start
    achieved = float(np.sum(sphere_volume(radii, d)) / volume)
    return Packing(centers, radii, b, achieved, seed=seed, min_gap=g, info=info)


def _check_fraction(volume_fraction, dim: int) -> float:
    """The target fraction of :func:`pack_spheres`, in (0, MAX_VOLUME_FRACTION[dim])."""
    phi = as_real(volume_fraction, "volume_fraction")
    limit = MAX_VOLUME_FRACTION[dim]
    if not phi > 0:
        raise ValueError(f"`volume_fraction` must be > 0; got {phi}.")
    if not phi < limit:
        raise ValueError(f"`volume_fraction` must be < {limit} ({_LIMIT_NAMES[dim]}, dim={dim}); got {phi}.")
    return phi


def _check_count(n, radius) -> tuple:
    """``n`` (int, at most MAX_SPHERES) and ``radius`` (float > 0) of :func:`pack_spheres`, or None."""
    if n is not None:
        n = as_int(n, "n", minimum=1)
        if n > MAX_SPHERES:
            raise ValueError(f"`n` must be <= {MAX_SPHERES} (rve.packing.MAX_SPHERES); got {n}.")
    if radius is not None:
        radius = as_real(radius, "radius")
        if radius <= 0:
            raise ValueError(f"`radius` must be > 0; got {radius}.")
    return n, radius


def _target_radii(polydispersity, n, radius, phi, box, dim, gap, rng) -> tuple[np.ndarray, str]:
    """Radii at exactly fraction ``phi`` and the polydispersity kind, checked against the box and gap."""
    volume = float(np.prod(box))
    limit = MAX_VOLUME_FRACTION[dim]
    a, n, kind = _relative_radii(polydispersity, n, radius, phi, volume, dim, rng)
    c_d = float(sphere_volume(1.0, dim))
    scale = (phi * volume / (c_d * np.sum(a**dim))) ** (1.0 / dim)
    radii = scale * a
    _check_fits(radii, box, gap)
    phi_gap = float(np.sum(sphere_volume(radii + 0.5 * gap, dim)) / volume)
    if gap > 0 and not phi_gap < limit:
        raise ValueError(
            f"`min_gap` {gap:g} too large: the spheres grown by half the gap would fill {phi_gap:.4g} "
            f"of the box; that must be < {limit} ({_LIMIT_NAMES[dim]}). Lower `min_gap` or the fraction."
        )
    return radii, kind


def _mean_diameter_units(radii, box, gap, dim) -> tuple[float, np.ndarray, np.ndarray, float]:
    """Units of the mean hard-core diameter, embedded in 3D (z = 0 for disks).

    (unit [m], box3 and hard-core radii ``core_u`` in that unit, relative inflation ``delta`` of
    the soft contact in the FIRE stage).
    """
    core = radii + 0.5 * gap  # hard-core radius: contact at R_i + R_j + g
    unit = 2.0 * float(core.mean())
    box3 = np.ones(3)
    box3[:dim] = box / unit
    core_u = core / unit
    margin = 0.5 * float(box.min()) / (2.0 * float(core.max()))  # >= 1 by _check_fits
    delta = min(_MAX_INFLATION, 0.5 * (margin - 1.0))
    return unit, box3, core_u, delta


def _checked_centers(centers, radii, box, gap, phi, dim) -> np.ndarray:
    """``centers``, after an independent check that no pair of spheres overlaps."""
    bad = find_overlaps(centers, radii, box, gap)
    if len(bad):  # cannot happen unless a kernel is wrong; never return an overlapping packing
        raise PackingError(f"internal error: {len(bad)} overlapping pairs after packing; please report.",
                           reached=_reached_fraction(centers, radii, box, gap, phi, dim))
    return centers


def _fire_stage(x, box3, core_u, delta, dim, max_relax_steps) -> tuple[int, int]:
    """Overlap removal (FIRE) of the cores ``core_u`` inflated by ``1 + delta``; (steps, status)."""
    soft = core_u * (1.0 + delta)
    nc = _cells(box3, 2.0 * float(soft.max()), dim)
    stats = np.zeros(4)
    check_scale = (1.0 + 0.5 * delta) / (1.0 + delta)
    status = _k.fire_relax(x, box3, soft, nc, _k.neighbour_cells(nc), check_scale, max_relax_steps, 0.1, 1.0, 1e-9,
                           stats)
    return int(stats[0]), status


def _raise_not_relaxed(centers, radii, box, gap, phi, dim, status, steps, max_relax_steps):
    """Raise the PackingError of an overlap removal that did not converge."""
    limit = MAX_VOLUME_FRACTION[dim]
    reached = _reached_fraction(centers, radii, box, gap, phi, dim)
    why = "jammed (forces balanced with overlaps left)" if status == _k.RELAX_JAMMED else (
        f"ran out of `max_relax_steps` = {max_relax_steps}")
    raise PackingError(
        f"`volume_fraction` {phi:g} not reached: overlap removal {why} after {steps} "
        f"steps (reached {reached:.4f} without overlaps). Lower the fraction (random close "
        f"packing is about {limit} in {dim}D), use more spheres, try another `seed` or raise "
        "`max_relax_steps`.",
        reached=reached,
    )


def _mc_stage(x, box3, core_u, dim, mc_sweeps, rng) -> tuple[int, float]:
    """Hard-sphere Monte Carlo at the final radii, in blocks of sweeps; (accepted moves, final step)."""
    n = x.shape[0]
    nc = _cells(box3, 2.0 * float(core_u.max()) * _MC_SIGMA_SCALE * (1.0 + 1e-9), dim)
    nbr = _k.neighbour_cells(nc)
    step = min(0.05, 0.25 * float(box3[:dim].min()))
    step_max = 0.25 * float(box3[:dim].min())
    accepted = 0
    done = 0
    while done < mc_sweeps:
        sweeps = min(_MC_BLOCK, mc_sweeps - done)
        m = sweeps * n
        idx = rng.integers(0, n, size=m, dtype=np.int64)
        disp = np.zeros((m, 3))
        disp[:, :dim] = rng.uniform(-1.0, 1.0, size=(m, dim))
        acc = _k.hard_sphere_mc(x, box3, core_u, 1.0, _MC_SIGMA_SCALE, nc, nbr, idx, disp, step)
        accepted += acc
        done += sweeps
        rate = acc / m
        step = min(step_max, step * float(np.clip(rate / 0.35, 0.5, 2.0)) if rate > 0 else step * 0.5)
    return accepted, step


def _cells(box3: np.ndarray, cutoff: float, dim: int) -> np.ndarray:
    nc = np.maximum(1, np.floor(box3 / cutoff)).astype(np.int64)
    if dim == 2:
        nc[2] = 1
    return nc


def _reached_fraction(centers, radii, box, gap, phi, dim) -> float:
    """Fraction at which the configuration would be overlap free (radii scaled down)."""
    w = wrap(centers, box)
    tree = cKDTree(w, boxsize=box)
    cand = tree.query_pairs(2.0 * float(radii.max()) + gap, output_type="ndarray")
    if len(cand) == 0:
        return phi
    dv = min_image(w[cand[:, 1]] - w[cand[:, 0]], box)
    dist = np.sqrt(np.einsum("ij,ij->i", dv, dv))
    ratio = np.min((dist - gap) / (radii[cand[:, 0]] + radii[cand[:, 1]]))
    return phi * float(np.clip(ratio, 0.0, 1.0)) ** dim
