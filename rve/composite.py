"""Sphere-inclusion composites: periodic random spheres (disks in 2D) in a matrix.

:func:`spheres` packs (:func:`rve.packing.pack_spheres`) or takes a given set of non-overlapping
spheres (:func:`rve.packing.packing_from_arrays`) and returns a :class:`Spheres` scene, which
``lattice.discretize`` turns into a particle model. Phase ``0`` is the matrix, phases ``1..m`` are
the inclusion phases (a phase ``None`` is a void).

Phase map
---------
A point ``x`` belongs to sphere ``i`` when its minimum-image distance satisfies
``|x - c_i|_min <= R_i`` (closed ball, as in :func:`rve.packing.voxelize_spheres`). The spheres do
not overlap, so at most one sphere contains a point, but with polydisperse radii the nearest
*centre* need not be that sphere. The sphere to test is the one of smallest *power distance*
``p_i(x) = |x - c_i|**2 - R_i**2`` (the only one with ``p_i <= 0`` when ``x`` is inside). Lifting
each centre to ``(c_i, sqrt(R_max**2 - R_i**2))`` and each query point to ``(x, 0)`` turns the power
distance into a Euclidean one, ``|x' - c_i'|**2 = p_i(x) + R_max**2``, so one periodic
``scipy.spatial.cKDTree`` nearest-neighbour query bounded by ``R_max`` finds the candidate, which
is then confirmed with the exact test above.

Volume fractions
----------------
Analytic: ``phi_p = sum_{i in p} c_d R_i**d / V`` (``c_3 = 4 pi / 3``, ``c_2 = pi``) and
``phi_0 = 1 - sum_i c_d R_i**d / V``. A discretized model's particle fractions differ from these
by the discretization error (``model.info['phase_fractions_discrete']``).

Minimum gap in lattice spacings
-------------------------------
``min_gap_spacings = s`` with ``cells`` and ``structure`` sets the surface gap to
``g = s * d_nn`` with ``a = box[0] / cells`` the conventional cell edge (as in
``lattice.discretize``, which counts cells along x) and ``d_nn`` the first-neighbour distance of
the structure: ``sc`` and ``square``: ``a``; ``bcc``: ``a sqrt(3) / 2``; ``fcc``: ``a / sqrt(2)``;
``hex``: ``a``. No bond of length ``l`` joins two spheres when ``g > l``; with the default
neighbour shells the longest bond is ``a sqrt(2)`` (sc, square), ``a`` (bcc, fcc, hex), i.e.
``s > 1.414, 1.155, 1.414, 1.0`` for sc, bcc, fcc, hex (and ``1.414`` for square).

Estimates (``extra_bounds``)
----------------------------
For isotropic phases, with Hill's constraint moduli of the matrix ``K* = 4 G_m / 3`` and
``zeta = G_m (9 K_m + 8 G_m) / (6 (K_m + 2 G_m))`` (2D: ``K* = G_m``,
``zeta = K_m G_m / (K_m + 2 G_m)``), see :mod:`rve.estimates`:

* dilute Eshelby (each phase on its own, first order in its fraction):
  ``K = K_m + sum_p phi_p (K_p - K_m) (K_m + K*) / (K_p + K*)``, and the same for ``G`` with
  ``zeta``;
* Mori-Tanaka (Benveniste): ``K = sum_r f_r K_r a_r / sum_r f_r a_r``,
  ``a_r = (K_m + K*) / (K_r + K*)`` over matrix and inclusions (likewise ``G``);
* self-consistent: ``sum_r f_r (K_r - K) / (K_r + K*(G)) = 0`` and
  ``sum_r f_r (G_r - G) / (G_r + zeta(K, G)) = 0``.

Hashin-Shtrikman bounds (multiphase, Walpole's form), Voigt and Reuss come from
:func:`rve.bounds` itself.

References
----------
Chen, H. (2015). Lattice particle method (dissertation), section 4.5.
Torquato, S. (2002). Random Heterogeneous Materials, Springer (ch. 2, 3, 12).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from . import correlation as _corr
from . import estimates
from .errors import InputError
from .estimates._common import _voigt_moduli
from .materials import Material, as_material
from .packing import Packing, pack_spheres, packing_from_arrays, sphere_volume, voxelize_spheres
from .periodic import min_image as _min_image
from .periodic import wrap as _wrap
from .scene import Phase, Scene, _as_box, _check_dim, _check_material_dim, _check_plane

__all__ = ["Spheres", "spheres", "two_point_correlation", "nearest_neighbour_distance", "CompositeError"]

#: First-neighbour distance of each lattice structure in units of its conventional cell edge ``a``
#: (the same table as ``lattice.structures``; ``rve`` must not import ``lattice``).
NEAREST_NEIGHBOUR = {"sc": 1.0, "bcc": math.sqrt(3.0) / 2.0, "fcc": 1.0 / math.sqrt(2.0), "hex": 1.0, "square": 1.0}
_STRUCTURE_DIM = {"sc": 3, "bcc": 3, "fcc": 3, "hex": 2, "square": 2}
_DEFAULT_GRID = 64


class CompositeError(InputError):
    """The arguments of :func:`spheres` do not describe a composite."""


def nearest_neighbour_distance(structure: str, cells: int, box) -> float:
    """First-neighbour distance [m] of ``structure`` with ``cells`` conventional cells along x.

    Parameters
    ----------
    structure : {'sc', 'bcc', 'fcc', 'hex', 'square'}
    cells : int
        Conventional cells along the first box edge (``lattice.discretize(..., cells=cells)``).
    box : float or array_like
        Box edge lengths [m]; ``box[0]`` is used.

    Returns
    -------
    float
        ``d_nn = f_s * box[0] / cells`` with ``f_s`` = 1 (sc, hex, square), ``sqrt(3)/2`` (bcc),
        ``1/sqrt(2)`` (fcc).

    Examples
    --------
    >>> round(nearest_neighbour_distance("bcc", 10, 1.0), 6)
    0.086603
    """
    if not isinstance(structure, str) or structure not in NEAREST_NEIGHBOUR:
        raise CompositeError(
            f"`structure` must be one of {', '.join(map(repr, NEAREST_NEIGHBOUR))}; got {structure!r}."
        )
    if isinstance(cells, bool) or not isinstance(cells, numbers.Integral):
        raise TypeError(f"`cells` must be a positive integer; got {type(cells).__name__} {cells!r}.")
    if cells < 1:
        raise CompositeError(f"`cells` must be >= 1; got {cells}.")
    b0 = float(np.atleast_1d(np.asarray(box, dtype=float))[0])
    return NEAREST_NEIGHBOUR[structure] * b0 / int(cells)


@dataclass(frozen=True, slots=True, eq=False)
class Spheres(Scene):
    """Periodic composite of non-overlapping spheres (disks in 2D) in a matrix.

    Build it with :func:`spheres`. Phase 0 is the matrix, phase ``p >= 1`` an inclusion phase
    (``None`` for voids, whose points ``phase_at`` labels ``-1``).

    Attributes
    ----------
    dim : int
        2 or 3.
    box : (dim,) float64 ndarray
        Periodic box edge lengths [m].
    phases : tuple
        ``(matrix, inclusion_1, ..., inclusion_m)``; entries are :class:`rve.scene.Phase` or None.
    plane : str
        'strain' or 'stress' (2D only).
    centers : (n, dim) float64 ndarray
        Sphere centres in ``[0, box)`` [m].
    radii : (n,) float64 ndarray
        Sphere radii [m].
    sphere_phase : (n,) int64 ndarray
        Phase index (``1..m``) of every sphere.
    packing : rve.packing.Packing
        The packing (seed, minimum gap, generator diagnostics in ``packing.info``).
    """

    centers: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    radii: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sphere_phase: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    packing: Packing | None = None
    _tree: object = field(default=None, init=False, repr=False, compare=False)
    _lift_box: float = field(default=0.0, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        c = np.array(self.centers, dtype=np.float64)
        r = np.array(self.radii, dtype=np.float64)
        lab = np.array(self.sphere_phase, dtype=np.int64)
        if c.ndim != 2 or c.shape[1] != self.dim or c.shape[0] < 1:
            raise CompositeError(f"`centers` must have shape (n, {self.dim}) with n >= 1; got {c.shape}.")
        n = c.shape[0]
        if r.shape != (n,) or np.any(~np.isfinite(r)) or np.any(r <= 0):
            raise CompositeError(f"`radii` must be {n} finite positive radii; got shape {r.shape}.")
        if lab.shape != (n,) or lab.min() < 1 or lab.max() >= len(self.phases):
            raise CompositeError(
                f"`sphere_phase` must hold {n} phase indices in 1..{len(self.phases) - 1}; got "
                f"shape {lab.shape}, range [{lab.min()}, {lab.max()}]."
            )
        if self.phases[0] is None:
            raise CompositeError("the matrix (phase 0) must be a material, not None (a void).")
        c = _wrap(c, np.asarray(self.box))
        for name, arr in (("centers", c), ("radii", r), ("sphere_phase", lab)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        rmax = float(r.max())
        # lifted coordinates: Euclidean distance in dim + 1 = power distance + R_max**2 (module doc)
        lift = np.sqrt(np.maximum(rmax * rmax - r * r, 0.0))
        lift_box = 3.0 * rmax  # > 2 R_max: the extra axis never wraps for queries at height 0
        data = np.concatenate([c, lift[:, None]], axis=1)
        tree = cKDTree(data, boxsize=np.concatenate([np.asarray(self.box), [lift_box]]))
        object.__setattr__(self, "_tree", tree)
        object.__setattr__(self, "_lift_box", lift_box)

    # -- geometry --------------------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of spheres."""
        return int(self.radii.shape[0])

    @property
    def volume_fraction(self) -> float:
        """Total sphere fraction (solid inclusions and voids), analytic."""
        return float(np.sum(sphere_volume(self.radii, self.dim)) / self.volume)

    @property
    def min_gap(self) -> float:
        """Minimum surface gap honoured by the spheres [m]."""
        return float(self.packing.min_gap) if self.packing is not None else 0.0

    def sphere_at(self, points) -> np.ndarray:
        """Index of the sphere containing each point (periodic, closed balls), ``-1`` in the matrix.

        Parameters
        ----------
        points : (N, dim) array_like
            Points [m], anywhere (wrapped periodically).

        Returns
        -------
        (N,) int64 ndarray
        """
        x = np.asarray(points, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != self.dim:
            raise ValueError(f"`points` must have shape (N, {self.dim}); got {x.shape}.")
        out = -np.ones(len(x), dtype=np.int64)
        if len(x) == 0:
            return out
        b = np.asarray(self.box)
        xw = _wrap(x, b)
        q = np.concatenate([xw, np.zeros((len(x), 1))], axis=1)
        rmax = float(self.radii.max())
        # one worker: cKDTree's worker threads keep reading the query arrays when a Ctrl-C unwinds
        # the main thread, which crashed the interpreter at exit; threads gained only ~10 % here
        _, idx = self._tree.query(q, k=1, distance_upper_bound=rmax * (1.0 + 1e-9), workers=1)
        cand = np.flatnonzero(idx < self.n)
        j = idx[cand]
        d = _min_image(xw[cand] - self.centers[j], b)
        inside = np.einsum("ij,ij->i", d, d) <= self.radii[j] ** 2
        out[cand[inside]] = j[inside]
        return out

    def phase_at(self, points) -> np.ndarray:
        """Phase index at each point: 0 matrix, ``p >= 1`` inclusion phase, ``-1`` void (exact)."""
        s = self.sphere_at(points)
        labels = self._labels_with_voids()
        out = np.zeros(len(s), dtype=np.int64)
        hit = s >= 0
        out[hit] = labels[s[hit]]
        return out

    def _labels_with_voids(self) -> np.ndarray:
        void = np.array([p is None for p in self.phases])
        return np.where(void[self.sphere_phase], -1, self.sphere_phase)

    def phase_fractions(self) -> np.ndarray:
        """Analytic volume fraction of every phase (void phases report 0: voids are excluded).

        Returns
        -------
        (m + 1,) float64 ndarray
            ``[1 - sum_i v_i / V, phi_1, ..., phi_m]`` with ``v_i`` the sphere volumes.
        """
        v = sphere_volume(self.radii, self.dim) / self.volume
        f = np.bincount(self.sphere_phase, weights=v, minlength=len(self.phases)).astype(float)
        f[0] = 1.0 - float(v.sum())
        for p, ph in enumerate(self.phases):
            if ph is None:
                f[p] = 0.0
        return f

    def inclusion_fractions(self) -> np.ndarray:
        """Analytic fraction of every phase including voids: ``[phi_matrix, phi_1, ..., phi_m]``."""
        v = sphere_volume(self.radii, self.dim) / self.volume
        f = np.bincount(self.sphere_phase, weights=v, minlength=len(self.phases)).astype(float)
        f[0] = 1.0 - float(v.sum())
        return f

    def voxelize(self, shape) -> np.ndarray:
        """Phase label image: the phase at every voxel centre ``(i + 1/2) box / shape``.

        Parameters
        ----------
        shape : int or tuple of ``dim`` ints
            Voxels per axis.

        Returns
        -------
        int64 ndarray of shape ``shape``
            0 matrix, ``p`` inclusion phase, ``-1`` void; identical to ``phase_at`` at the voxel
            centres (usable as ``rve.voxels(img, materials)`` input after mapping -1).
        """
        img = voxelize_spheres(self.centers, self.radii, self.box, shape, labels=self.sphere_phase)
        img = img.astype(np.int64)
        void = [p for p, ph in enumerate(self.phases) if ph is None]
        if void:
            img[np.isin(img, void)] = -1
        return img

    # -- references ------------------------------------------------------------------------------
    def _isotropic_moduli(self):
        """(K, G) of every phase (zeros for voids), or None if a solid phase is not isotropic."""
        KG = []
        for ph in self.phases:
            if ph is None:
                KG.append((0.0, 0.0))
                continue
            if ph.material.symmetry != "isotropic":
                return None
            KG.append(_voigt_moduli(ph.stiffness(self.dim, self.plane)))
        return np.array(KG)

    def extra_bounds(self, fractions=None) -> dict:
        """Inclusion estimates merged into :func:`rve.bounds` (isotropic phases only).

        ``fractions`` (one per phase) replaces the scene's phase fractions (matrix first).

        Returns
        -------
        dict
            ``K_dilute``, ``G_dilute`` (Eshelby, first order), ``K_mt``, ``G_mt`` (Mori-Tanaka
            with the matrix as reference), ``K_sc``, ``G_sc`` (self-consistent), in Pa (2D: area
            bulk modulus ``K2`` and in-plane shear modulus), plus ``phi`` (total sphere
            fraction). Empty (except ``phi``) when a solid phase is not isotropic. See the module
            docstring for the formulas.
        """
        out = {"phi": self.volume_fraction}
        KG = self._isotropic_moduli()
        if KG is None:
            return out
        if fractions is None:
            f = self.inclusion_fractions()
        else:
            f = np.asarray(fractions, dtype=float).copy()
            voids = [p for p, ph in enumerate(self.phases) if ph is None]
            if voids:  # a discretized model has no void particles: the rest of the box is void
                f[voids[0]] += max(0.0, 1.0 - float(f.sum()))
        Km, Gm = KG[0]
        Kd, Gd = Km, Gm
        inc = []
        for p in range(1, len(self.phases)):
            if f[p] <= 0:
                continue
            dl = estimates.dilute_spheres(Km, Gm, KG[p, 0], KG[p, 1], f[p], dim=self.dim)
            Kd += dl["K"] - Km
            Gd += dl["G"] - Gm
            inc.append((KG[p, 0], KG[p, 1], f[p]))
        mt = estimates.mori_tanaka_spheres(Km, Gm, inc, dim=self.dim) if inc else {"K": Km, "G": Gm}
        keep = f > 0
        sc = estimates.self_consistent_spheres(KG[keep, 0], KG[keep, 1], f[keep], dim=self.dim)
        out.update({
            "K_dilute": float(Kd), "G_dilute": float(Gd),
            "K_mt": float(mt["K"]), "G_mt": float(mt["G"]),
            "K_sc": float(sc["K"]), "G_sc": float(sc["G"]),
        })
        return out


# ----------------------------------------------------------------------------------------------
# constructor


def _inclusion_list(inclusion) -> list:
    if isinstance(inclusion, (list, tuple)) and len(inclusion) > 0 and all(
        m is None or isinstance(m, Material) for m in inclusion
    ):
        return [as_material(m, f"inclusion[{i}]") for i, m in enumerate(inclusion)]
    return [as_material(inclusion, "inclusion")]


def _sphere_phases(inclusion_phase, n: int, m: int) -> np.ndarray:
    if inclusion_phase is None:
        return np.arange(n, dtype=np.int64) % m + 1
    lab = np.asarray(inclusion_phase)
    if lab.ndim == 0:
        lab = np.full(n, lab)
    if not np.issubdtype(lab.dtype, np.integer):
        raise TypeError(f"`inclusion_phase` must be integer indices into `inclusion`; got dtype {lab.dtype}.")
    if lab.shape != (n,):
        raise CompositeError(f"`inclusion_phase` must have shape ({n},) (one entry per sphere); got {lab.shape}.")
    if lab.min() < 0 or lab.max() >= m:
        raise CompositeError(
            f"`inclusion_phase` entries must index `inclusion` (0..{m - 1}); got range [{lab.min()}, {lab.max()}]."
        )
    return lab.astype(np.int64) + 1


def spheres(
    volume_fraction=None,
    n=None,
    radius=None,
    *,
    matrix,
    inclusion,
    seed=0,
    centers=None,
    radii=None,
    box=1.0,
    dim=3,
    polydispersity=None,
    min_gap=0.0,
    min_gap_spacings=None,
    cells=None,
    structure="bcc",
    inclusion_phase=None,
    mc_sweeps=1000,
    plane="strain",
) -> Spheres:
    """Periodic composite of random non-overlapping spheres (disks if ``dim == 2``) in a matrix.

    Either packs spheres at ``volume_fraction`` (give ``n`` or ``radius``) with
    :func:`rve.packing.pack_spheres`, or takes ``centers`` and ``radii`` from the user (e.g. a
    packing from another tool) through :func:`rve.packing.packing_from_arrays`.

    Parameters
    ----------
    volume_fraction : float, optional
        Total sphere fraction, ``0 < phi < 0.64`` (3D) / ``0.84`` (2D); reached exactly
        (analytic). Required unless ``centers`` is given.
    n : int, optional
        Number of spheres (exactly one of ``n`` and ``radius`` when packing).
    radius : float, optional
        Requested (mean) radius [m]; ``n = round(phi V / v(radius))``.
    matrix : Material
        Matrix material (phase 0); not None.
    inclusion : Material, None, or list of (Material or None)
        Inclusion material(s); ``None`` is a void. A list gives several inclusion phases
        ``1..m`` (``inclusion[p - 1]`` is phase ``p``).
    seed : int, optional
        Packing seed (``numpy.random.default_rng``); ignored with ``centers``.
    centers : (n, dim) array_like, optional
        Given sphere centres [m] (then ``radii`` is required and ``volume_fraction``, ``n``,
        ``radius``, ``polydispersity`` must be None).
    radii : (n,) array_like or float, optional
        Given radii [m].
    box : float or (dim,) array_like, optional
        Periodic box edge lengths [m]; default 1.
    dim : {3, 2}, optional
    polydispersity : None, float or (n,) array_like, optional
        See :func:`rve.packing.pack_spheres` (lognormal relative std, or relative radii).
    min_gap : float, optional
        Minimum surface gap between spheres [m].
    min_gap_spacings : float, optional
        Minimum gap in first-neighbour distances of the lattice ``structure`` with ``cells``
        cells along x: ``min_gap = min_gap_spacings * nearest_neighbour_distance(structure,
        cells, box)`` (module docstring). Exclusive with a nonzero ``min_gap``.
    cells : int, optional
        Lattice cells along x used to convert ``min_gap_spacings`` (required with it).
    structure : str, optional
        Lattice structure used to convert ``min_gap_spacings`` (default 'bcc').
    inclusion_phase : int or (n,) int array_like, optional
        Index into ``inclusion`` for every sphere. Default: sphere ``i`` gets ``i % m`` (the
        packing order is random, so this is a random, balanced assignment).
    mc_sweeps : int, optional
        Hard-sphere Monte Carlo sweeps of the packer (default 1000).
    plane : {'strain', 'stress'}, optional
        2D assumption.

    Returns
    -------
    Spheres

    Raises
    ------
    CompositeError (ValueError)
        Inconsistent arguments (both or neither of a fraction and given centres, a gap given
        twice, a phase assignment out of range, ...).
    ValueError, rve.packing.PackingError
        From the packer: a fraction at or above random close packing, spheres too large for the
        box, a jammed target (with the fraction reached), overlapping given spheres.
    TypeError
        Wrong argument types (materials, seeds, indices).

    Examples
    --------
    >>> from rve import material
    >>> s = spheres(0.3, n=30, matrix=material("composite_matrix"), inclusion=material("composite_particle"),
    ...             seed=1, mc_sweeps=100)
    >>> s.n, round(float(s.phase_fractions()[1]), 12)
    (30, 0.3)
    >>> int(s.phase_at(s.centers[:2]).sum())
    2
    """
    d = _check_dim(dim)
    plane = _check_plane(plane)
    mat = as_material(matrix, "matrix")
    if mat is None:
        raise CompositeError("`matrix` must be a material; a void matrix cannot carry load.")
    _check_material_dim(mat, d, "matrix")
    incs = _inclusion_list(inclusion)
    for i, m in enumerate(incs):
        if m is not None:
            _check_material_dim(m, d, f"inclusion[{i}]")
    if min_gap_spacings is not None:
        min_gap = _gap_from_spacings(min_gap_spacings, min_gap, cells, structure, box, d)
    # -- spheres --------------------------------------------------------------------------------
    if centers is not None:
        given = {k: v for k, v in (("volume_fraction", volume_fraction), ("n", n), ("radius", radius),
                                   ("polydispersity", polydispersity)) if v is not None}
        pk = _given_packing(centers, radii, box, d, min_gap, given)
    else:
        if radii is not None:
            raise CompositeError("`radii` must come with `centers`; to pack, give `volume_fraction` and `n` or "
                                 "`radius`.")
        if volume_fraction is None:
            raise CompositeError("give `volume_fraction` (with `n` or `radius`) to pack, or `centers` and `radii`.")
        pk = pack_spheres(volume_fraction, n, radius, box=box, dim=d, polydispersity=polydispersity,
                          min_gap=min_gap, seed=seed, mc_sweeps=mc_sweeps)
    lab = _sphere_phases(inclusion_phase, pk.n, len(incs))
    phases = [Phase(mat, np.eye(d), name="matrix")]
    for i, m in enumerate(incs):
        phases.append(None if m is None else Phase(m, np.eye(d), name=f"inclusion{i}"))
    return Spheres(dim=d, box=_as_box(pk.box, d), phases=tuple(phases), plane=plane, centers=pk.centers,
                   radii=pk.radii, sphere_phase=lab, packing=pk)


def _gap_from_spacings(min_gap_spacings, min_gap, cells, structure, box, dim: int) -> float:
    """``min_gap_spacings`` first-neighbour distances of the lattice, as a length [m] (see :func:`spheres`)."""
    if isinstance(min_gap_spacings, bool) or not isinstance(min_gap_spacings, numbers.Real):
        raise TypeError(f"`min_gap_spacings` must be a real number; got {type(min_gap_spacings).__name__}.")
    if not (math.isfinite(min_gap_spacings) and min_gap_spacings >= 0):
        raise CompositeError(f"`min_gap_spacings` must be finite and >= 0; got {min_gap_spacings}.")
    if min_gap not in (0, 0.0):
        raise CompositeError(
            f"give the gap once: `min_gap` ({min_gap}) as a length or `min_gap_spacings` "
            f"({min_gap_spacings}) in lattice spacings, not both."
        )
    if cells is None:
        raise CompositeError("`min_gap_spacings` needs `cells` (lattice cells along x) to convert to a length.")
    if _STRUCTURE_DIM.get(structure, dim) != dim:
        raise CompositeError(f"`structure` {structure!r} is a {_STRUCTURE_DIM[structure]}D lattice; the scene is "
                             f"{dim}D.")
    return float(min_gap_spacings) * nearest_neighbour_distance(structure, cells, _as_box(box, dim))


def _given_packing(centers, radii, box, dim: int, min_gap: float, given: dict) -> Packing:
    """Packing of user-given ``centers`` and ``radii``; ``given`` (packing arguments not None) must be empty."""
    if given:
        raise CompositeError(
            f"with given `centers`, {', '.join(f'`{k}`' for k in given)} must be None (the centres and "
            "radii fix the spheres and their fraction)."
        )
    if radii is None:
        raise CompositeError("`radii` must be given with `centers`.")
    c = np.asarray(centers)
    if c.ndim != 2 or c.shape[1] != dim:
        raise CompositeError(f"`centers` must have shape (n, {dim}) for a {dim}D scene; got {c.shape}.")
    return packing_from_arrays(c, radii, box, min_gap=min_gap)


# ----------------------------------------------------------------------------------------------
# S2 of a scene


def _grid_shape(grid, dim: int) -> tuple:
    if grid is None:
        return (_DEFAULT_GRID,) * dim
    if isinstance(grid, numbers.Integral) and not isinstance(grid, bool):
        shp = (int(grid),) * dim
    elif isinstance(grid, (tuple, list, np.ndarray)) and all(
        isinstance(g, numbers.Integral) and not isinstance(g, bool) for g in grid
    ):
        shp = tuple(int(g) for g in grid)
    else:
        raise TypeError(f"`grid` must be an int or a tuple of {dim} ints; got {grid!r}.")
    if len(shp) != dim or min(shp) < 2:
        raise ValueError(f"`grid` must give {dim} voxel counts >= 2; got {shp}.")
    return shp


def _scene_image(scene: Scene, shape: tuple) -> np.ndarray:
    if isinstance(scene, Spheres):
        return scene.voxelize(shape)
    h = np.asarray(scene.box) / np.array(shape)
    axes = [(np.arange(s) + 0.5) * ha for s, ha in zip(shape, h)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, scene.dim)
    out = np.empty(len(pts), dtype=np.int64)
    step = 1 << 20
    for s in range(0, len(pts), step):
        out[s : s + step] = scene.phase_at(pts[s : s + step])
    return out.reshape(shape)


def two_point_correlation(scene_or_image, grid=None, phase=1, bins=None, r_max=None, *, voxel_size=1.0):
    """Radially averaged two-point correlation ``S2(r)`` of a phase of a scene or a voxel image.

    Parameters
    ----------
    scene_or_image : rve.scene.Scene or ndarray
        A scene (voxelized with ``phase_at`` at the voxel centres of ``grid``; spheres use their
        exact ``voxelize``) or a periodic label / boolean image (passed through).
    grid : None, int or tuple of ints, optional
        Voxels per axis for a scene (default 64 per axis). Must be None for an image.
    phase : int or sequence of int, optional
        Phase label (default 1, the first inclusion phase of :func:`spheres`); a sequence selects
        the union of several labels (e.g. ``(1, 2)`` for all inclusions of two phases, ``-1``
        for voids). For a boolean image True/False as in
        :func:`rve.correlation.two_point_correlation`.
    bins : None, int or array_like, optional
        Radial bin edges, see :func:`rve.correlation.two_point_correlation`.
    r_max : float, optional
        Largest distance, at most half the smallest box edge [m].
    voxel_size : float or (ndim,) array_like, optional
        Voxel edge(s) [m] of an image (a scene's voxel size is ``box / grid``).

    Returns
    -------
    rve.correlation.TwoPointCorrelation
        ``r``, ``S2``, ``bin_edges``, ``counts``, ``phi`` (= ``S2(0)`` of the image), ``box``;
        ``.plot()`` draws S2 against r and ``.to_frame()`` gives a DataFrame.

    Notes
    -----
    ``S2(r) = < I(x) I(x + r) >`` is computed exactly for the periodic voxel image by FFT
    (``S2[m] = IFFT(|FFT(I)|**2)[m] / N``) and averaged over displacements of minimum-image length
    in each bin; ``S2(0) = phi`` and ``S2 -> phi**2`` for large r. The voxel fraction of a sphere
    scene differs from the analytic fraction by the voxelization error (about ``s h / 2`` relative,
    ``s`` the specific surface, ``h`` the voxel edge, but of random sign).

    Examples
    --------
    >>> from rve import material
    >>> s = spheres(0.3, n=30, matrix=material("composite_matrix"), inclusion=material("composite_particle"),
    ...             seed=1, mc_sweeps=100)
    >>> c = two_point_correlation(s, grid=48)
    >>> bool(abs(c.S2[0] - 0.3) < 0.01)
    True
    """
    if isinstance(scene_or_image, Scene):
        scene = scene_or_image
        shape = _grid_shape(grid, scene.dim)
        img = _scene_image(scene, shape)
        h = np.asarray(scene.box) / np.array(shape)
    else:
        if grid is not None:
            raise ValueError("`grid` applies to scenes only; an image is used as it is (give `voxel_size`).")
        img = np.asarray(scene_or_image)
        h = voxel_size
    if isinstance(phase, (list, tuple, np.ndarray)):
        labels = np.asarray(phase)
        if labels.ndim != 1 or labels.size == 0 or not np.issubdtype(labels.dtype, np.integer):
            raise TypeError(f"`phase` must be an int label or a non-empty sequence of int labels; got {phase!r}.")
        if not np.issubdtype(img.dtype, np.integer):
            raise TypeError(f"a sequence of `phase` labels needs an integer label image; got dtype {img.dtype}.")
        ind = np.isin(img, labels)
        if not ind.any():
            raise ValueError(f"`phase` labels {labels.tolist()} do not occur in the image.")
        return _corr.two_point_correlation(ind, True, voxel_size=h, bins=bins, r_max=r_max)
    return _corr.two_point_correlation(img, phase, voxel_size=h, bins=bins, r_max=r_max)
