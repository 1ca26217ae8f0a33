"""Periodic Voronoi and Laguerre (power) polycrystals grown from hard-core seeds.

A polycrystal is described by ``n`` seeds ``s_i`` in a periodic box ``[0, L_1) x ... x [0, L_d)``
(d = 2 or 3) and optional weights ``w_i``. A point ``x`` belongs to grain

    Voronoi:   argmin_i  |x - s_i|_per                     (nearest seed)
    Laguerre:  argmin_i  |x - s_i|_per**2 - w_i            (power distance, radical tessellation)

where ``|.|_per`` is the minimum-image distance of the periodic box. Both tessellations have convex
(in the periodic sense) polyhedral cells; for equal weights the Laguerre diagram is the Voronoi
diagram.

Seeds come from hard-particle Monte Carlo (Chen 2015, Sec. 3.3.3): every seed carries a hard core
of diameter ``d_i`` and no two cores overlap, ``|s_i - s_j|_per >= (d_i + d_j) / 2``. The
hard-core packing fraction

    hard_core = sum_i v(d_i) / prod(L),   v(d) = pi d**3 / 6 (3D),  pi d**2 / 4 (2D)

controls the regularity of the grains: 0 gives Poisson seeds (Poisson-Voronoi cells, cell-volume
coefficient of variation about 0.42 in 3D and 0.53 in 2D); larger fractions give more uniform
grains. Monodisperse cores give equiaxed grains of nearly equal size; polydisperse cores
(``diameters``) combined with the Laguerre weights ``w_i = (d_i / 2)**2`` give grains whose sizes
follow the core sizes. For non-overlapping cores every core lies inside its own power cell (for a
point inside core i the power distance to i is negative, to any other j it is positive), so no
Laguerre cell is empty.

The generator reaches dense packings by staged compression: random sequential addition (RSA)
places the cores at a low fraction; then, stage by stage, all diameters grow by a small step,
the overlaps this creates are removed by collective rearrangement (the force-biased /
Jodrey-Tory idea), and a few single-particle Monte Carlo sweeps shake the packing; finally the
configuration is equilibrated at the target with further hard-particle Monte Carlo sweeps.
Disordered compression jams near random close packing, so in practice about 0.6 (3D) and 0.8
(2D) are the reachable limits; the densest packings are pi / (3 sqrt 2) = 0.7405 (3D) and
pi / (2 sqrt 3) = 0.9069 (2D).

Labels come from ``scipy.spatial.cKDTree`` with ``boxsize`` (periodic minimum image); Laguerre
labels use an exact lifting to dim + 1 dimensions (see :func:`grain_labels`). Grain statistics
are measured on voxel images (:func:`grain_statistics`).

All lengths are in metres (any consistent unit works); seeds are reproducible from ``seed``.

Examples
--------
>>> from rve.voronoi import hard_core_seeds, label_image, grain_statistics
>>> s = hard_core_seeds(50, 1e-3, dim=2, hard_core=0.4, seed=1)
>>> s.points.shape, round(s.hard_core_achieved, 6)
((50, 2), 0.4)
>>> label_image(s, (64, 64)).shape
(64, 64)
>>> bool(abs(grain_statistics(s, resolution=128).volumes.sum() - 1e-6) < 1e-18)
True
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from scipy.spatial import cKDTree

from . import _hardsphere_kernels as _kern
from ._validation import as_box, as_dim, as_int, as_real, as_seed, readonly_copy
from .errors import GenerationError
from .periodic import min_image, wrap

__all__ = [
    "Seeds",
    "GrainStatistics",
    "DENSEST_PACKING",
    "hard_core_seeds",
    "grain_labels",
    "label_image",
    "grain_statistics",
]

#: Densest packing fraction of equal discs (2) and spheres (3); no hard-core target may reach it.
DENSEST_PACKING = MappingProxyType({2: math.pi / (2.0 * math.sqrt(3.0)), 3: math.pi / (3.0 * math.sqrt(2.0))})

# Practical limits of disordered compression, quoted in error messages.
_PRACTICAL_LIMIT = {2: 0.8, 3: 0.6}
# Default RSA start fractions (RSA saturates at 0.38 in 3D and 0.547 in 2D).
_RSA_FRACTION = {2: 0.3, 3: 0.2}
# Relative safety margin on the hard-core distance used inside the Monte Carlo (see the kernels).
_TOL = 1e-9
# Compression stages: packing-fraction increment per stage (halved on failure down to
# _MIN_STAGE), relaxation iterations allowed per stage, Monte Carlo sweeps after each stage, and
# the relative inflation of the diameters while overlaps are removed.
_STAGE = 0.02
_MIN_STAGE = 1e-3
_RELAX_ITER = 1000
_STAGE_SWEEPS = 2
_RELAX_MARGIN = 1e-6
_OVERSHOOT = 1e-3
# Query points handled per cKDTree call (bounds the temporary memory of labelling).
_CHUNK = 1 << 17




# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------










def _as_points(name: str, pts, dim: int | None = None) -> np.ndarray:
    p = np.asarray(pts)
    if p.dtype.kind not in "iuf":
        raise TypeError(f"`{name}` must be a real array; got dtype {p.dtype}.")
    p = p.astype(float)
    if p.ndim != 2 or p.shape[1] not in (2, 3) or (dim is not None and p.shape[1] != dim):
        want = f"(n, {dim})" if dim is not None else "(n, 2) or (n, 3)"
        raise ValueError(f"`{name}` must have shape {want}; got {p.shape}.")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"`{name}` must be finite; got {int((~np.isfinite(p)).sum())} non-finite entries.")
    return p


def _ball_volume(d: np.ndarray, dim: int) -> np.ndarray:
    d = np.asarray(d, dtype=float)
    return math.pi * d**3 / 6.0 if dim == 3 else math.pi * d**2 / 4.0


def _coinciding_pair(points: np.ndarray, box: np.ndarray) -> tuple[int, int] | None:
    """A pair of seeds closer than 1e-12 * min(box) under periodicity, or None."""
    if points.shape[0] < 2:
        return None
    tree = cKDTree(points, boxsize=box)
    pairs = tree.query_pairs(r=1e-12 * float(box.min()), output_type="ndarray")
    if pairs.shape[0] == 0:
        return None
    i, j = sorted(int(v) for v in pairs[0])
    return i, j


# --------------------------------------------------------------------------------------------
# data objects
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True, eq=False)
class Seeds:
    """Grain seeds of a periodic polycrystal.

    Attributes
    ----------
    points : (n, dim) float64 ndarray
        Seed positions in [0, box), metres.
    box : (dim,) float64 ndarray
        Edges of the periodic box, metres.
    hard_core_achieved : float
        Hard-core packing fraction ``sum_i v(d_i) / prod(box)`` of ``diameters`` (0 for Poisson
        seeds).
    diameters : (n,) float64 ndarray
        Absolute hard-core diameters in metres; no two cores overlap under periodicity. Zeros
        for Poisson seeds.
    weights : (n,) float64 ndarray or None
        Laguerre (power) weights in m**2, ``w_i = (d_i / 2)**2`` from :func:`hard_core_seeds`;
        None for a plain Voronoi tessellation.
    seed : int or None
        Seed of the generator (None for user-supplied points).
    info : Mapping
        Read-only generation diagnostics (sweep counts, acceptance, RSA start fraction, ...).

    Notes
    -----
    Seeds must be pairwise distinct under periodicity (closer than ``1e-12 * min(box)`` counts
    as coinciding), otherwise a grain would be empty. Build user-supplied seeds with
    :meth:`Seeds.from_points`; change fields with ``dataclasses.replace``, e.g.
    ``replace(seeds, weights=None)`` to tessellate Laguerre seeds as a Voronoi diagram.
    """

    points: np.ndarray
    box: np.ndarray
    hard_core_achieved: float = 0.0
    diameters: np.ndarray | None = None
    weights: np.ndarray | None = None
    seed: int | None = None
    info: Mapping = field(default_factory=lambda: MappingProxyType({}))

    def __post_init__(self) -> None:
        pts = _as_points("points", self.points)
        n, dim = pts.shape
        if n < 1:
            raise ValueError("`points` must hold at least one seed; got 0.")
        box = as_box(self.box, dim)
        if np.any(pts < 0.0) or np.any(pts >= box):
            raise ValueError(
                "`points` must lie in [0, box); got coordinates outside. "
                "Use `Seeds.from_points()`, which wraps them into the box."
            )
        pair = _coinciding_pair(pts, box)
        if pair is not None:
            raise ValueError(
                f"`points` must be distinct under periodicity; seeds {pair[0]} and {pair[1]} coincide."
            )
        if self.diameters is None:
            d = np.zeros(n)
        else:
            d = np.asarray(self.diameters, dtype=float)
            if d.shape != (n,) or not np.all(np.isfinite(d)) or np.any(d < 0.0):
                raise ValueError(f"`diameters` must be finite, >= 0 and have shape ({n},); got shape {d.shape}.")
        w = None
        if self.weights is not None:
            w = np.asarray(self.weights, dtype=float)
            if w.shape != (n,) or not np.all(np.isfinite(w)):
                raise ValueError(f"`weights` must be finite with shape ({n},); got shape {w.shape}.")
        hc = as_real(self.hard_core_achieved, "hard_core_achieved")
        object.__setattr__(self, "points", readonly_copy(pts))
        object.__setattr__(self, "box", readonly_copy(box))
        object.__setattr__(self, "diameters", readonly_copy(d))
        object.__setattr__(self, "weights", None if w is None else readonly_copy(w))
        object.__setattr__(self, "hard_core_achieved", hc)
        object.__setattr__(self, "info", MappingProxyType(dict(self.info)))

    @classmethod
    def from_points(cls, points, box, weights=None) -> Seeds:
        """Seeds from user coordinates (wrapped into the box) and optional Laguerre weights.

        Parameters
        ----------
        points : (n, dim) array_like
            Seed coordinates, metres; any real values (they are wrapped periodically).
        box : float or (dim,) array_like
            Box edges, metres.
        weights : (n,) array_like, optional
            Laguerre weights, m**2.
        """
        pts = _as_points("points", points)
        b = as_box(box, pts.shape[1])
        return cls(points=wrap(pts, b), box=b, weights=weights)

    @property
    def n(self) -> int:
        """Number of seeds (grains)."""
        return int(self.points.shape[0])

    @property
    def dim(self) -> int:
        """Spatial dimension, 2 or 3."""
        return int(self.points.shape[1])

    @property
    def volume(self) -> float:
        """Box volume (area in 2D)."""
        return float(np.prod(self.box))


@dataclass(frozen=True, slots=True, eq=False)
class GrainStatistics:
    """Per-grain geometry of a tessellation measured on a voxel image.

    Attributes
    ----------
    volumes : (n,) float64 ndarray
        Voxel-count estimate of each grain's volume (area in 2D), ``count * voxel_volume``; they
        sum to the box volume. The error of one grain is of the order of (its surface voxels) x
        voxel_volume / 2 with random sign, so it falls as ``h / D`` (voxel size over grain
        size); the relative error of ``volume_cv`` is much smaller because the errors are
        uncorrelated.
    centroids : (n, dim) float64 ndarray
        Periodic centroid of each grain in [0, box): the circular mean of its voxel centres
        along each axis, refined by the arithmetic mean of the minimum-image offsets about it
        (exact for grains narrower than half the box). NaN for a grain with no voxel.
    neighbour_indptr, neighbour_indices : int64 ndarrays
        Face neighbours in CSR form: the neighbours of grain ``i`` are
        ``neighbour_indices[neighbour_indptr[i]:neighbour_indptr[i+1]]`` (sorted). Two grains are
        neighbours when some pair of face-adjacent voxels (6-connectivity in 3D, 4 in 2D, with
        periodic wrap) carries their labels; a grain is never its own neighbour.
    contact_areas : (nnz,) float64 ndarray
        Staircase area (length in 2D) of voxel faces between each neighbour pair, aligned with
        ``neighbour_indices``. It overestimates the true face area by about 3/2 (3D) or 4/pi
        (2D) for randomly oriented faces.
    volume_cv : float
        Coefficient of variation of the cell volumes, ``std(volumes) / mean(volumes)``
        (population std, ddof = 0): the achieved cell-volume spread.
    resolution : tuple of int
        Voxels along each axis of the image used.
    voxel_volume : float
        Volume of one voxel, ``prod(box / resolution)``.
    box : (dim,) float64 ndarray
        Box edges.
    """

    volumes: np.ndarray
    centroids: np.ndarray
    neighbour_indptr: np.ndarray
    neighbour_indices: np.ndarray
    contact_areas: np.ndarray
    volume_cv: float
    resolution: tuple
    voxel_volume: float
    box: np.ndarray

    def __post_init__(self) -> None:
        n = np.asarray(self.volumes).shape[0]
        ptr = np.asarray(self.neighbour_indptr, dtype=np.int64)
        idx = np.asarray(self.neighbour_indices, dtype=np.int64)
        if ptr.shape != (n + 1,) or ptr[-1] != idx.shape[0]:
            raise ValueError(f"`neighbour_indptr` must have shape ({n + 1},) and end at len(neighbour_indices).")
        object.__setattr__(self, "volumes", readonly_copy(np.asarray(self.volumes, dtype=float)))
        object.__setattr__(self, "centroids", readonly_copy(np.asarray(self.centroids, dtype=float)))
        object.__setattr__(self, "neighbour_indptr", readonly_copy(ptr))
        object.__setattr__(self, "neighbour_indices", readonly_copy(idx))
        object.__setattr__(self, "contact_areas", readonly_copy(np.asarray(self.contact_areas, dtype=float)))
        object.__setattr__(self, "box", readonly_copy(np.asarray(self.box, dtype=float)))
        object.__setattr__(self, "resolution", tuple(int(r) for r in self.resolution))

    @property
    def n(self) -> int:
        """Number of grains."""
        return int(self.volumes.shape[0])

    @property
    def n_neighbours(self) -> np.ndarray:
        """(n,) int64 number of face neighbours of each grain."""
        return np.diff(self.neighbour_indptr)

    @property
    def neighbour_pairs(self) -> np.ndarray:
        """(m, 2) int64 unique neighbour pairs ``(i, j)`` with ``i < j``, sorted."""
        rows = np.repeat(np.arange(self.n, dtype=np.int64), self.n_neighbours)
        keep = rows < self.neighbour_indices
        return np.column_stack([rows[keep], self.neighbour_indices[keep]])

    @property
    def equivalent_diameters(self) -> np.ndarray:
        """(n,) diameter of the sphere (disc in 2D) with each grain's volume, metres."""
        if self.box.shape[0] == 3:
            return np.cbrt(6.0 * self.volumes / math.pi)
        return np.sqrt(4.0 * self.volumes / math.pi)

    def neighbours(self, i: int) -> np.ndarray:
        """Sorted face neighbours of grain ``i``."""
        i = as_int(i, "i", 0)
        if i >= self.n:
            raise ValueError(f"`i` must be < {self.n}; got {i}.")
        return self.neighbour_indices[self.neighbour_indptr[i] : self.neighbour_indptr[i + 1]]

    def to_dataframe(self):
        """One row per grain: ``volume``, ``equivalent_diameter``, ``centroid_x``.., ``n_neighbours``."""
        import pandas as pd

        cols = {"volume": self.volumes, "equivalent_diameter": self.equivalent_diameters}
        for a, name in enumerate("xyz"[: self.box.shape[0]]):
            cols[f"centroid_{name}"] = self.centroids[:, a]
        cols["n_neighbours"] = self.n_neighbours
        return pd.DataFrame(cols).rename_axis("grain")


# --------------------------------------------------------------------------------------------
# seed generation
# --------------------------------------------------------------------------------------------


def _poisson_points(n: int, box: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    pts = wrap(rng.random((n, box.shape[0])) * box, box)
    # Coinciding seeds would give an empty grain; redraw the second of any such pair (this has
    # probability ~0 but keeps the contract unconditional).
    for _ in range(100):
        if n < 2:
            break
        tree = cKDTree(pts, boxsize=box)
        pairs = tree.query_pairs(r=1e-12 * float(box.min()), output_type="ndarray")
        if pairs.shape[0] == 0:
            break
        redo = np.unique(pairs.max(axis=1))
        pts[redo] = wrap(rng.random((redo.size, box.shape[0])) * box, box)
    return pts


def _grid(box3: np.ndarray, width: float, dim: int, n: int) -> np.ndarray:
    """Cells per axis, each at least ``width`` wide, with at most about max(64, 4n) cells."""
    if width <= 0.0:
        nc = np.ones(3, dtype=np.int64)
    else:
        nc = np.maximum(1, np.floor(box3 / width)).astype(np.int64)
    if dim == 2:
        nc[2] = 1
    cap = max(64, 4 * n)
    while int(np.prod(nc)) > cap:
        a = int(np.argmax(nc))
        nc[a] = max(1, nc[a] // 2)
    return nc


class _CellGrids:
    """Cell grids of one generation run with their neighbour tables, built once per grid."""

    def __init__(self, box3: np.ndarray, dim: int, n: int) -> None:
        self.box3, self.dim, self.n = box3, dim, n
        self._tables: dict = {}

    def __call__(self, width: float) -> tuple[np.ndarray, np.ndarray]:
        """Grid ``nc`` with cells at least ``width`` wide and its table ``nbr``."""
        nc = _grid(self.box3, width, self.dim, self.n)
        key = tuple(nc.tolist())
        if key not in self._tables:
            self._tables[key] = _kern.neighbour_cells(nc)
        return nc, self._tables[key]

    def lists(self, nc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Empty linked-cell arrays ``head`` (-1), ``nxt``, ``cell`` for grid ``nc``."""
        return (np.full(int(np.prod(nc)), -1, dtype=np.int64), np.full(self.n, -1, dtype=np.int64),
                np.full(self.n, -1, dtype=np.int64))


def _verify_hard_core(points: np.ndarray, box: np.ndarray, diameters: np.ndarray) -> float:
    """Smallest ratio of pair distance to hard-core distance (inf when no pair is in range)."""
    n = points.shape[0]
    if n < 2 or diameters.max() <= 0.0:
        return math.inf
    tree = cKDTree(points, boxsize=box)
    pairs = tree.query_pairs(r=1.5 * float(diameters.max()), output_type="ndarray")
    if pairs.shape[0] == 0:
        return math.inf
    d = min_image(points[pairs[:, 0]] - points[pairs[:, 1]], box)
    r = np.sqrt(np.einsum("ij,ij->i", d, d))
    return float(np.min(r / (0.5 * (diameters[pairs[:, 0]] + diameters[pairs[:, 1]]))))


def _hard_core_fraction(phi: float, dim: int) -> None:
    """Check the target hard-core fraction ``phi``: >= 0 and below the densest packing."""
    if phi < 0.0:
        raise ValueError(f"`hard_core` must be >= 0; got {phi}.")
    dense = DENSEST_PACKING[dim]
    if phi >= dense:
        raise GenerationError(
            f"`hard_core` must be < {dense:.4f} (the densest packing in {dim}D); got {phi}. "
            f"Disordered compression jams below about {_PRACTICAL_LIMIT[dim]}; "
            f"use hard_core <= {_PRACTICAL_LIMIT[dim] - 0.05:.2f}."
        )


def _rsa_fraction(rsa_fraction, dim: int) -> float:
    """Packing fraction of the random sequential addition: the default of ``dim`` or checked."""
    if rsa_fraction is None:
        return _RSA_FRACTION[dim]
    phi_rsa = as_real(rsa_fraction, "rsa_fraction")
    if not 0.0 < phi_rsa < 0.5:
        raise ValueError(f"`rsa_fraction` must be in (0, 0.5); got {phi_rsa}.")
    return phi_rsa


def _relative_diameters(diameters, n: int, phi: float) -> np.ndarray:
    """Relative core diameters ``(n,)`` float: ones by default, else the checked ``diameters``."""
    if diameters is None:
        return np.ones(n)
    rel = np.asarray(diameters)
    if rel.dtype.kind not in "iuf":
        raise TypeError(f"`diameters` must be a real array; got dtype {rel.dtype}.")
    rel = rel.astype(float)
    if rel.shape != (n,):
        raise ValueError(f"`diameters` must have shape ({n},); got {rel.shape}.")
    if not np.all(np.isfinite(rel)) or np.any(rel <= 0.0):
        raise ValueError("`diameters` must be finite and > 0 (relative core diameters).")
    if phi == 0.0:
        raise ValueError(
            "`diameters` needs `hard_core` > 0 (the cores are scaled to that packing "
            "fraction); got hard_core=0."
        )
    return rel


def _core_fraction(scale: float, rel: np.ndarray, dim: int, volume: float) -> float:
    """Packing fraction of cores of diameters ``scale * rel`` in a box of ``volume``."""
    return float(_ball_volume(scale * rel, dim).sum() / volume)


def _target_scale(phi: float, rel: np.ndarray, box: np.ndarray, dim: int) -> float:
    """Size factor ``s`` of the diameters ``s * rel`` at fraction ``phi``; the largest core must fit."""
    volume = float(np.prod(box))
    n = rel.shape[0]
    scale_target = (phi * volume / float(_ball_volume(rel, dim).sum())) ** (1.0 / dim)
    rmax = float(rel.max())
    # A core must not overlap its own periodic image: d_i (1 + tol) <= min(box).
    scale_cap = float(box.min()) / (rmax * (1.0 + _TOL))
    if scale_target > scale_cap:
        raise GenerationError(
            f"`hard_core` {phi} cannot be reached with {n} seed(s) in this box: the largest core "
            f"must fit in the box (diameter <= min(box)), which caps the fraction at "
            f"{_core_fraction(scale_cap, rel, dim, volume):.4f} (the most that can be reached); lower "
            "`hard_core` or use more seeds."
        )
    return scale_target


class _HardCoreMC:
    """State of one :func:`hard_core_seeds` run: cores of relative diameters ``rel`` embedded in 3D
    (z = 0 in 2D) at positions ``x3``, the cell grids, the random generator and the adaptive trial
    step of the Monte Carlo sweeps.

    Contact rule of the kernels: ``r_ij < (s / 2) (rel_i + rel_j) (1 + margin)`` for size factor
    ``s``.
    """

    def __init__(self, rel: np.ndarray, box: np.ndarray, dim: int, scale_target: float,
                 rng: np.random.Generator) -> None:
        self.rel, self.dim, self.n, self.rng = rel, dim, rel.shape[0], rng
        self.rmax = float(rel.max())
        self.box3 = np.ones(3)
        self.box3[:dim] = box
        self.x3 = np.zeros((self.n, 3))
        self.grids = _CellGrids(self.box3, dim, self.n)
        # moves longer than a core diameter are almost always rejected in dense packings
        self.step_max = min(0.25 * float(box.min()), scale_target * self.rmax)
        self.mean_d = math.nan
        self.step = math.nan
        self.last_rate = math.nan

    def rsa(self, scale: float, phi: float, phi0: float) -> int:
        """Random sequential addition at size factor ``scale``, largest cores first; candidates used."""
        n, dim, box3 = self.n, self.dim, self.box3
        order = np.argsort(-self.rel, kind="stable").astype(np.int64)
        nc, nbr = self.grids(scale * self.rmax * (1.0 + _TOL))
        head, nxt, cell = self.grids.lists(nc)
        placed, used_total = 0, 0
        budget = 2000 * n + 10000
        while placed < n:
            m = max(64, 2 * (n - placed))
            cand = self.rng.random((m, 3)) * box3
            cand = np.where(cand >= box3, 0.0, cand)
            if dim == 2:
                cand[:, 2] = 0.0
            placed, used = _kern.rsa_place(self.x3, placed, order, self.rel, 0.5 * scale, 1.0 + _TOL, box3, nc, nbr,
                                           head, nxt, cell, cand)
            used_total += used
            if placed < n and used_total >= budget:
                raise GenerationError(
                    f"`hard_core` {phi} not reached: random sequential addition placed only {placed} of "
                    f"{n} cores at fraction {phi0:.3f} after {used_total} attempts (reached 0); lower "
                    "`rsa_fraction` or make `diameters` less disperse."
                )
        return used_total

    def start_sweeps(self, scale: float) -> None:
        """Initial trial step, a quarter of the mean core diameter at size factor ``scale``."""
        self.mean_d = float(self.rel.mean())
        self.step = 0.25 * scale * self.mean_d

    def sweep(self, scale: float) -> None:
        """One Monte Carlo sweep at size factor ``scale``, then adapt the step to 30-50 % acceptance."""
        n = self.n
        nc_, nbr_ = self.grids(scale * self.rmax * (1.0 + _TOL))
        perm = self.rng.permutation(n).astype(np.int64)
        disp = self.rng.uniform(-1.0, 1.0, size=(n, 3))
        if self.dim == 2:
            disp[:, 2] = 0.0
        acc = int(_kern.hard_sphere_mc(self.x3, self.box3, self.rel, 0.5 * scale, 1.0 + _TOL, nc_, nbr_, perm, disp,
                                       self.step))
        self.last_rate = acc / n
        step = self.step
        if self.last_rate < 0.3:
            step *= 0.8
        elif self.last_rate > 0.5:
            step *= 1.25
        self.step = min(max(step, 1e-12 * scale * self.mean_d), self.step_max)

    def relax(self, scale: float, budget: int) -> int:
        """Remove the overlaps at size factor ``scale`` (< 0 when ``budget`` iterations do not suffice)."""
        nc, nbr = self.grids(scale * self.rmax * (1.0 + _RELAX_MARGIN))
        head, nxt, cell = self.grids.lists(nc)
        return int(_kern.relax_overlaps(self.x3, self.rel, 0.5 * scale, 1.0 + _RELAX_MARGIN, _OVERSHOOT, self.box3,
                                        nc, nbr, head, nxt, cell, budget))

    def compress(self, scale: float, scale_target: float, phi: float, sweeps: int,
                 fraction) -> tuple[float, int, int]:
        """Compression in stages from ``scale`` to ``scale_target``; (scale, budget used, stages).

        A stage grows the cores, removes the overlaps this creates by collective rearrangement,
        then shakes the packing with a few Monte Carlo sweeps at the new size. A stage that cannot
        be relaxed is undone and retried with half the growth.
        """
        dim = self.dim
        used = 0  # compression budget spent: relaxation iterations + Monte Carlo sweeps
        n_stages = 0
        dphi = _STAGE
        phi_good = fraction(scale)
        x_good = self.x3.copy()
        while scale < scale_target:
            phi_next = min(phi, phi_good + dphi)
            s_next = scale_target if phi_next >= phi else scale_target * (phi_next / phi) ** (1.0 / dim)
            left = sweeps - used
            if left <= 0:
                raise GenerationError(
                    f"`hard_core` {phi} not reached within `sweeps`={sweeps} (reached {phi_good:.4f}); "
                    "raise `sweeps` or lower `hard_core`."
                )
            budget = min(_RELAX_ITER, left)
            it = self.relax(s_next, budget)
            used += budget if it < 0 else it
            if it < 0:
                self.x3[:] = x_good
                dphi *= 0.5
                if dphi < _MIN_STAGE or used >= sweeps:
                    why = "stalled (the packing jams)" if used < sweeps else f"ran out of `sweeps`={sweeps}"
                    raise GenerationError(
                        f"`hard_core` {phi} not reached: compression {why} after {used} sweeps "
                        f"(reached {phi_good:.4f}). Lower `hard_core` (disordered packings jam near "
                        f"{_PRACTICAL_LIMIT[dim]} in {dim}D) or raise `sweeps`."
                    )
                continue
            scale = s_next
            phi_good = fraction(scale)
            n_stages += 1
            for _ in range(_STAGE_SWEEPS):
                self.sweep(scale)
            used += _STAGE_SWEEPS
            x_good[:] = self.x3
            dphi = min(2.0 * dphi, _STAGE)
        return scale, used, n_stages


def _poisson_seeds(n: int, box: np.ndarray, laguerre: bool, seed: int, rng: np.random.Generator) -> Seeds:
    """Poisson seeds: no hard core (``hard_core = 0``)."""
    return Seeds(
        points=_poisson_points(n, box, rng),
        box=box,
        hard_core_achieved=0.0,
        diameters=np.zeros(n),
        weights=np.zeros(n) if laguerre else None,
        seed=seed,
        info={"method": "poisson"},
    )


def _hard_core_result(mc: _HardCoreMC, box: np.ndarray, scale: float, laguerre: bool, seed: int,
                      hard_core_achieved: float, info: dict) -> Seeds:
    """Seeds from the final packing, checked for overlaps independently of the kernels."""
    pts = np.ascontiguousarray(mc.x3[:, :mc.dim])
    pts = wrap(pts, box)
    d_abs = scale * mc.rel
    ratio = _verify_hard_core(pts, box, d_abs)
    if ratio < 1.0:  # pragma: no cover - guards the kernels, cannot be triggered by input
        raise RuntimeError(f"internal error: hard cores overlap after generation (min ratio {ratio}).")
    info = {**info, "acceptance": float(mc.last_rate), "step": float(mc.step), "min_distance_ratio": float(ratio)}
    return Seeds(
        points=pts,
        box=box,
        hard_core_achieved=hard_core_achieved,
        diameters=d_abs,
        weights=(0.5 * d_abs) ** 2 if laguerre else None,
        seed=seed,
        info=info,
    )


def hard_core_seeds(
    n: int,
    box=1.0,
    *,
    dim: int = 3,
    hard_core: float = 0.0,
    diameters=None,
    laguerre: bool = False,
    seed: int = 0,
    sweeps: int = 5000,
    equilibration_sweeps: int = 100,
    rsa_fraction: float | None = None,
) -> Seeds:
    """Grain seeds with non-overlapping hard cores in a periodic box (hard-particle Monte Carlo).

    Parameters
    ----------
    n : int
        Number of seeds (grains), >= 1. ``n = 1`` is a valid single-grain scene.
    box : float or (dim,) array_like, optional
        Edge(s) of the periodic box, metres. Default 1.
    dim : {2, 3}, optional
        Spatial dimension. Default 3.
    hard_core : float, optional
        Target hard-core packing fraction ``sum_i v(d_i) / prod(box)`` with ``v`` the volume
        (area) of a sphere (disc) of diameter ``d_i``. 0 (default) gives Poisson seeds. It must
        be below the densest packing (0.7405 in 3D, 0.9069 in 2D); disordered compression
        reaches about 0.6 (3D) and 0.8 (2D).
    diameters : (n,) array_like, optional
        Relative hard-core diameters (positive; only ratios matter) for a target grain-size
        distribution. They are scaled by one common factor to reach ``hard_core``, which must
        then be > 0. Default: equal diameters.
    laguerre : bool, optional
        Also return Laguerre weights ``w_i = (d_i / 2)**2`` (radical tessellation), so that the
        grain sizes follow the core sizes. Default False (Voronoi).
    seed : int, optional
        Seed of ``np.random.default_rng``; equal arguments give identical seeds. Default 0.
    sweeps : int, optional
        Budget of the compression: relaxation iterations plus Monte Carlo sweeps (each visits
        every seed once). Default 5000.
    equilibration_sweeps : int, optional
        Sweeps at the target fraction after compression (and after RSA when no compression is
        needed). Default 100.
    rsa_fraction : float, optional
        Packing fraction at which random sequential addition places the cores before
        compression starts; default 0.2 (3D) or 0.3 (2D), below the RSA saturation limits
        0.38 and 0.547. Targets at or below it are placed by RSA directly.

    Returns
    -------
    Seeds
        Points in [0, box), absolute core ``diameters``, ``hard_core_achieved`` (equal to the
        target up to rounding), ``weights`` (or None) and diagnostics in ``info``.

    Raises
    ------
    GenerationError
        When the target cannot be reached: at or above the densest packing, when a single core
        would not fit in the box, when RSA cannot place the cores, or when compression stalls
        or exhausts ``sweeps``. The message names the largest fraction reached and a remedy.
    ValueError, TypeError
        For invalid arguments.

    Notes
    -----
    Algorithm (all random numbers drawn from ``np.random.default_rng(seed)`` in Python; the
    numba kernels are deterministic):

    1. RSA at ``phi_0 = min(hard_core, rsa_fraction)``, largest cores first.
    2. Compression in stages of at most 0.02 in packing fraction. A stage scales all diameters
       to the next fraction and removes the overlaps by collective rearrangement: every
       overlapping pair is pushed apart along its axis by half its overlap (Jacobi steps of
       steepest descent on the harmonic overlap energy) until no pair overlaps, at most 1000
       iterations. Two Monte Carlo sweeps follow (each seed once, random order, displacement
       uniform in a cube of half-edge ``step``, rejected on overlap; ``step`` adapts to an
       acceptance rate of 0.3-0.5). A stage that does not relax is undone and retried with
       half the increment; below an increment of 0.001 the packing counts as jammed.
    3. Equilibration: ``equilibration_sweeps`` Monte Carlo sweeps at the target.

    The hard-core distance is enforced with a relative margin of 1e-9 (1e-6 while relaxing),
    so the returned seeds satisfy ``|s_i - s_j|_per >= (d_i + d_j) / 2`` strictly in floating
    point; the result is checked independently with ``cKDTree`` before it is returned.
    Typical cost (3D, 1000 seeds): about 0.1 s at ``hard_core = 0.4`` and 1 s at 0.6, after
    the one-off numba compilation (cached on disk).

    Examples
    --------
    >>> s = hard_core_seeds(100, 2e-4, hard_core=0.4, seed=3)
    >>> bool(s.diameters.min() > 0), s.weights is None
    (True, True)
    """
    n = as_int(n, "n", 1)
    dim = as_dim(dim)
    b = as_box(box, dim)
    phi = as_real(hard_core, "hard_core")
    seed_ = as_seed(seed)
    sweeps = as_int(sweeps, "sweeps", 0)
    equilibration_sweeps = as_int(equilibration_sweeps, "equilibration_sweeps", 0)
    _hard_core_fraction(phi, dim)
    phi_rsa = _rsa_fraction(rsa_fraction, dim)
    rel = _relative_diameters(diameters, n, phi)
    if not isinstance(laguerre, (bool, np.bool_)):
        raise TypeError(f"`laguerre` must be a bool; got {type(laguerre).__name__}.")

    rng = np.random.default_rng(seed_)
    if phi == 0.0:
        return _poisson_seeds(n, b, laguerre, seed_, rng)
    volume = float(np.prod(b))

    def fraction(scale: float) -> float:
        return _core_fraction(scale, rel, dim, volume)

    scale_target = _target_scale(phi, rel, b, dim)
    mc = _HardCoreMC(rel, b, dim, scale_target, rng)
    # 1. Random sequential addition at a low fraction, largest cores first.
    phi0 = min(phi, phi_rsa)
    scale = scale_target * (phi0 / phi) ** (1.0 / dim)
    used_total = mc.rsa(scale, phi, phi0)
    # 2. Compression in stages.
    mc.start_sweeps(scale)
    scale, used, n_stages = mc.compress(scale, scale_target, phi, sweeps, fraction)
    # 3. Equilibration at the target.
    for _ in range(equilibration_sweeps):
        mc.sweep(scale)
    info = {
        "method": "hard_core_mc",
        "rsa_fraction": phi0,
        "rsa_candidates": int(used_total),
        "compression_sweeps": int(used),
        "compression_stages": int(n_stages),
        "equilibration_sweeps": int(equilibration_sweeps),
    }
    return _hard_core_result(mc, b, scale, laguerre, seed_, fraction(scale), info)


# --------------------------------------------------------------------------------------------
# tessellation
# --------------------------------------------------------------------------------------------


class _Tessellation:
    """Nearest-seed (Voronoi) or least-power (Laguerre) lookup on a periodic cKDTree.

    Laguerre cells are found by lifting: with ``W = max(w)`` each seed gets the extra coordinate
    ``z_i = sqrt(W - w_i)`` and each query point ``z = 0``, so that the squared lifted distance is
    ``|x - s_i|_per**2 + W - w_i``, the power distance plus a constant. The extra axis is given
    a period ``B > 2 max(z)``, for which its minimum-image distance is ``|z_i|`` itself, so one
    nearest-neighbour query in dim + 1 dimensions returns the exact least-power seed.
    """

    def __init__(self, seeds: np.ndarray, box: np.ndarray, weights: np.ndarray | None):
        self.n = seeds.shape[0]
        self.box = box
        if weights is None:
            self.tree = cKDTree(seeds, boxsize=box)
            self.lifted = False
        else:
            z = np.sqrt(np.maximum(float(weights.max()) - weights, 0.0))
            period = 2.5 * float(z.max()) if z.max() > 0.0 else 1.0
            self.tree = cKDTree(np.column_stack([seeds, z]), boxsize=np.append(box, period))
            self.lifted = True

    def __call__(self, pts: np.ndarray) -> np.ndarray:
        out = np.empty(pts.shape[0], dtype=np.int64)
        if self.n == 1:
            out[:] = 0
            return out
        for start in range(0, pts.shape[0], _CHUNK):
            q = wrap(pts[start : start + _CHUNK], self.box)
            if self.lifted:
                q = np.column_stack([q, np.zeros(q.shape[0])])
            _, idx = self.tree.query(q, k=1)
            out[start : start + q.shape[0]] = idx
        return out


def _tessellation_args(seeds, box, weights):
    if isinstance(seeds, Seeds):
        s, b = seeds.points, seeds.box
        if box is not None and not np.allclose(as_box(box, seeds.dim), b, rtol=1e-12, atol=0.0):
            raise ValueError(f"`box` must match `seeds.box` {b.tolist()} when `seeds` is a Seeds; got {box!r}.")
        w = seeds.weights if weights is None else weights
    else:
        s = _as_points("seeds", seeds)
        if box is None:
            raise ValueError("`box` is required when `seeds` is an array; got None.")
        b = as_box(box, s.shape[1])
        s = wrap(s, b)
        w = weights
        pair = _coinciding_pair(s, b)
        if pair is not None:
            raise ValueError(f"`seeds` must be distinct under periodicity; seeds {pair[0]} and {pair[1]} coincide.")
    if w is not None:
        w = np.asarray(w, dtype=float)
        if w.shape != (s.shape[0],) or not np.all(np.isfinite(w)):
            raise ValueError(f"`weights` must be finite with shape ({s.shape[0]},); got shape {w.shape}.")
    return s, b, w


def grain_labels(points, seeds, box=None, weights=None) -> np.ndarray:
    """Grain id of each query point: nearest seed (Voronoi) or least power distance (Laguerre).

    Parameters
    ----------
    points : (m, dim) array_like
        Query points, metres; wrapped periodically into the box.
    seeds : (n, dim) array_like or Seeds
        Seed positions (pairwise distinct under periodicity). With a :class:`Seeds`, ``box``
        and ``weights`` default to its own.
    box : float or (dim,) array_like
        Periodic box edges, metres (required for array seeds).
    weights : (n,) array_like, optional
        Laguerre weights ``w_i`` (m**2); the label minimises ``|x - s_i|_per**2 - w_i``.

    Returns
    -------
    (m,) int64 ndarray
        Index of the owning seed.

    Notes
    -----
    The periodic metric comes from ``scipy.spatial.cKDTree(seeds, boxsize=box)``. The Laguerre
    minimum is exact, found with one nearest-neighbour query after lifting the seeds into
    dim + 1 dimensions: seed i gets the extra coordinate ``z_i = sqrt(max(w) - w_i)`` and the
    query point ``z = 0``, so the squared lifted distance is ``|x - s_i|_per**2 - w_i + max(w)``,
    the power distance plus a constant (the extra axis has a period larger than ``2 max z_i``,
    which makes its minimum-image distance ``z_i`` itself). Unlike a k-nearest-neighbour search
    with a certificate based on ``max(w) - min(w)``, this needs no fallback however disperse
    the weights are (cells may then be empty). Points exactly on a cell boundary (to rounding)
    go to one of the tied seeds.
    """
    s, b, w = _tessellation_args(seeds, box, weights)
    pts = _as_points("points", points, s.shape[1])
    return _Tessellation(s, b, w)(pts)


#: Largest voxel image for grain statistics (2**27 voxels, 1 GiB of int64 labels, about two
#: minutes at one second per million voxels).
MAX_IMAGE_VOXELS = 2**27


def _as_shape(shape, dim: int, name: str = "shape") -> tuple[int, ...]:
    if isinstance(shape, (int, np.integer)) and not isinstance(shape, bool):
        shape = (int(shape),) * dim
    try:
        shp = tuple(shape)
    except TypeError:
        raise TypeError(f"`{name}` must be an int or a tuple of {dim} ints; got {shape!r}.") from None
    if len(shp) != dim or not all(
        isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 1 for v in shp
    ):
        raise ValueError(f"`{name}` must be an int or a tuple of {dim} ints >= 1; got {shape!r}.")
    if math.prod(int(v) for v in shp) > MAX_IMAGE_VOXELS:
        raise ValueError(
            f"`{name}` {tuple(int(v) for v in shp)} asks for more than {MAX_IMAGE_VOXELS} voxels "
            "(rve.voronoi.MAX_IMAGE_VOXELS); use fewer voxels per axis."
        )
    return tuple(int(v) for v in shp)


def label_image(seeds: Seeds, shape, weights=None) -> np.ndarray:
    """Voxel (pixel) image of the tessellation of ``seeds``.

    Parameters
    ----------
    seeds : Seeds
        Seeds and box.
    shape : int or tuple of dim ints
        Voxels along each axis (an int applies to every axis).
    weights : (n,) array_like, optional
        Laguerre weights; default ``seeds.weights`` (None: Voronoi). Use
        ``dataclasses.replace(seeds, weights=None)`` to force a Voronoi image.

    Returns
    -------
    shape int64 ndarray
        ``img[i, j, (k)]`` is the grain of the voxel centred at ``((i + 0.5) h_x, (j + 0.5) h_y,
        ...)`` with ``h = box / shape`` (first index along x, ``indexing="ij"``).
    """
    if not isinstance(seeds, Seeds):
        raise TypeError(
            f"`seeds` must be a Seeds; got {type(seeds).__name__}. "
            "Use `Seeds.from_points(points, box)` for raw coordinates."
        )
    s, b, w = _tessellation_args(seeds, None, weights)
    shp = _as_shape(shape, seeds.dim)
    h = b / np.asarray(shp)
    axes = [(np.arange(m) + 0.5) * h[a] for a, m in enumerate(shp)]
    tess = _Tessellation(s, b, w)
    img = np.empty(shp, dtype=np.int64)
    plane = int(np.prod(shp[1:]))
    rest = np.stack(np.meshgrid(*axes[1:], indexing="ij"), axis=-1).reshape(plane, -1)
    step = max(1, _CHUNK // plane)
    for i0 in range(0, shp[0], step):
        xs = axes[0][i0 : i0 + step]
        pts = np.empty((xs.size * plane, seeds.dim))
        pts[:, 0] = np.repeat(xs, plane)
        pts[:, 1:] = np.tile(rest, (xs.size, 1))
        img[i0 : i0 + xs.size] = tess(pts).reshape((xs.size,) + shp[1:])
    return img


def _default_resolution(seeds: Seeds) -> tuple[int, ...]:
    edge = (seeds.volume / seeds.n) ** (1.0 / seeds.dim)
    h = edge / 12.0
    return tuple(max(16, int(math.ceil(L / h))) for L in seeds.box)


def grain_statistics(seeds: Seeds, resolution=None) -> GrainStatistics:
    """Per-grain volume, centroid and face neighbours, measured on a voxel image.

    Parameters
    ----------
    seeds : Seeds
        Seeds, box and (optional) Laguerre weights.
    resolution : int or tuple of dim ints, optional
        Voxels along each axis of the image. Default: 12 voxels per mean grain edge
        ``(prod(box) / n)**(1/dim)`` along every axis, at least 16 (about 1700 voxels per grain
        in 3D; the cost grows with the voxel count, about 1 s per million voxels).

    Returns
    -------
    GrainStatistics
        See its attributes for the estimators and their accuracy.

    Warns
    -----
    RuntimeWarning
        When a grain has no voxel at this resolution (its volume is 0 and centroid NaN).
    """
    if not isinstance(seeds, Seeds):
        raise TypeError(f"`seeds` must be a Seeds; got {type(seeds).__name__}.")
    shp = _default_resolution(seeds) if resolution is None else _as_shape(resolution, seeds.dim, "resolution")
    img = label_image(seeds, shp)
    return _statistics_from_image(img, seeds.box, seeds.n)


def _statistics_from_image(img: np.ndarray, box: np.ndarray, n: int) -> GrainStatistics:
    shp = img.shape
    h = box / np.asarray(shp)
    vvox = float(np.prod(h))
    flat = img.ravel()
    counts = np.bincount(flat, minlength=n).astype(float)
    volumes = counts * vvox
    empty = counts == 0
    if np.any(empty):
        warnings.warn(
            f"{int(empty.sum())} grain(s) have no voxel at resolution {shp} (e.g. grain "
            f"{int(np.flatnonzero(empty)[0])}); their volume is 0 and centroid NaN. Raise `resolution`.",
            RuntimeWarning,
            stacklevel=3,
        )
    centroids = _grain_centroids(flat, shp, h, box, n, counts)
    indptr, cols, ar = _grain_contacts(img, h, vvox, n)
    mean = volumes.mean()
    cv = float(volumes.std() / mean) if n > 1 else 0.0
    return GrainStatistics(
        volumes=volumes,
        centroids=centroids,
        neighbour_indptr=indptr,
        neighbour_indices=cols.astype(np.int64),
        contact_areas=ar,
        volume_cv=cv,
        resolution=shp,
        voxel_volume=vvox,
        box=box,
    )


def _grain_centroids(flat: np.ndarray, shp: tuple, h: np.ndarray, box: np.ndarray, n: int,
                     counts: np.ndarray) -> np.ndarray:
    """Periodic centroids ``(n, dim)`` of the grains of the flattened image ``flat`` (NaN if empty).

    Per axis: the circular mean of the voxel centres gives a reference inside the grain, and the
    mean minimum-image offset from it the centroid.
    """
    dim = len(shp)
    empty = counts == 0
    safe = np.where(empty, 1.0, counts)
    centroids = np.full((n, dim), np.nan)
    for a in range(dim):
        coord = (np.arange(shp[a]) + 0.5) * h[a]
        view = [1] * dim
        view[a] = shp[a]
        x = np.broadcast_to(coord.reshape(view), shp).ravel()
        theta = 2.0 * math.pi * x / box[a]
        cs = np.bincount(flat, weights=np.cos(theta), minlength=n)
        sn = np.bincount(flat, weights=np.sin(theta), minlength=n)
        c0 = np.mod(np.arctan2(sn, cs), 2.0 * math.pi) * box[a] / (2.0 * math.pi)
        dx = min_image(x - c0[flat], box[a])
        c = c0 + np.bincount(flat, weights=dx, minlength=n) / safe
        c = wrap(c, box[a])
        centroids[:, a] = np.where(empty, np.nan, c)
    return centroids


def _grain_contacts(img: np.ndarray, h: np.ndarray, vvox: float, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Face neighbours of the grains of the periodic label image ``img`` in CSR form.

    (indptr, neighbour indices, contact areas): the area of a pair sums the voxel faces between
    its two grains.
    """
    flat = img.ravel()
    keys, areas = [], []
    for a in range(img.ndim):
        nb = np.roll(img, -1, axis=a).ravel()
        m = flat != nb
        lo = np.minimum(flat[m], nb[m])
        hi = np.maximum(flat[m], nb[m])
        keys.append(lo * n + hi)
        areas.append(np.full(lo.size, vvox / h[a]))
    key = np.concatenate(keys) if keys else np.zeros(0, np.int64)
    area = np.concatenate(areas) if areas else np.zeros(0)
    ukey, inv = np.unique(key, return_inverse=True)
    uarea = np.bincount(inv.ravel(), weights=area, minlength=ukey.size)
    i, j = ukey // n, ukey % n
    rows = np.concatenate([i, j])
    cols = np.concatenate([j, i])
    ar = np.concatenate([uarea, uarea])
    order = np.lexsort((cols, rows))
    rows, cols, ar = rows[order], cols[order], ar[order]
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    return indptr, cols, ar
