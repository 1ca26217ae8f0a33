"""Polycrystals from grain-label images: the microstructures users already have.

:func:`polycrystal_from_labels` turns a 2D or 3D integer image (one label per voxel, e.g. the
``FeatureIds`` of DREAM.3D, the ``material`` of a DAMASK geometry or an EBSD grain map) and the
orientation of each label into a :class:`LabelPolycrystal`: a :class:`rve.polycrystal.Polycrystal`
whose grains are the connected regions of the image instead of Voronoi cells. It is built by
``lattice.discretize`` in both grain modes (one rotated lattice per grain, and the 3D global
lattice with per-grain direction springs), and ``rve.bounds`` gives it the polycrystal references
(Voigt/Reuss/Hill of its orientation set, the exact K of a cubic aggregate, HS and
self-consistent G).

Conventions
-----------
* The periodic box is the image extent times ``voxel_size``: voxel ``(i, j, k)`` covers
  ``[i h_x, (i + 1) h_x) x ...`` (first index along x, ``indexing="ij"``), as in ``rve.voxels``.
* Orientations are Bunge ZXZ Euler angles ``(phi1, Phi, phi2)`` in **radians**, one row per label
  id (``orientations[label]``), the passive Bunge convention of ``rve.orientations``: the grain's
  crystal -> sample matrix is ``R = Rotation.from_euler("ZXZ", angles).as_matrix()``. They are
  stored wrapped to ``phi1, phi2 in [0, 2 pi)``, ``Phi in [0, pi]`` (the same rotations). A 2D
  image takes one in-plane angle per label, or Bunge angles of rotations about z
  (``Phi = 0``: the angle is ``phi1 + phi2``); other rotations have no 2D counterpart and are
  refused (extrude the map into a 3D columnar image instead).
* Crystals: one crystal, or one per phase (``phases``: the phase of each label id). Several
  different crystals make ``crystal`` None; each grain's ``Phase`` carries its own, and
  ``lattice.discretize`` builds such a scene in both grain modes (each grain's springs are its
  own crystal's; no boundary balance).
* Connectivity: two voxels of one label belong to one grain when a chain of face neighbours
  (4 in 2D, 6 in 3D, across the periodic faces too) of that label joins them.
  ``disconnected='split'`` (default) makes each connected piece its own grain with its label's
  orientation and phase (``label_ids`` keeps the label of every grain); ``'keep'`` keeps the
  pieces of one label as one grain (one crystal lattice through all of them; the build handles
  it); ``'raise'`` refuses such a label.

Examples
--------
>>> import numpy as np
>>> import rve
>>> img = np.zeros((8, 8, 8), dtype=int)
>>> img[:4] = 1                                    # two slabs along x
>>> angles = np.array([[0.0, 0.0, 0.0], [0.3, 0.4, 0.5]])
>>> p = rve.polycrystal_from_labels(img, angles, rve.material("Cu"), voxel_size=1e-6)
>>> p.n_grains, p.box.tolist()
(2, [8e-06, 8e-06, 8e-06])
>>> round(rve.bounds(p)["K_exact_cubic"] / 1e9, 2)
137.07
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from . import tensors
from ._memory import check_image_memory
from ._validation import as_box, readonly_copy
from .errors import InputError
from .materials import Material, MaterialError, as_material
from .orientations import wrap_bunge
from .periodic import min_image
from .polycrystal import MAX_GRAINS, Polycrystal
from .scene import Phase
from .voronoi import Seeds, _as_shape, _grain_centroids, _statistics_from_image

__all__ = ["LabelPolycrystal", "polycrystal_from_labels", "DISCONNECTED"]

#: How a label that is not connected (periodically) is treated (module docstring).
DISCONNECTED = ("split", "keep", "raise")


@dataclass(frozen=True, slots=True, eq=False)
class LabelPolycrystal(Polycrystal):
    """A periodic polycrystal whose grains are the regions of a label image (module docstring).

    Besides the :class:`rve.polycrystal.Polycrystal` attributes (``seeds`` holds one voxel centre
    inside each grain, the one nearest its periodic centroid: the reference point of the grain's
    rotated lattice):

    Attributes
    ----------
    labels : (nx, ny[, nz]) int64 ndarray
        Grain index (0 .. n_grains - 1) of every voxel.
    label_ids : (n_grains,) int64 ndarray
        Label of each grain in the image it was built from.
    grain_phases : (n_grains,) int64 ndarray
        Phase of each grain (``phases[label]``; all 0 for one crystal).
    """

    labels: np.ndarray = field(default_factory=lambda: np.zeros((1, 1), dtype=np.int64))
    label_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    grain_phases: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @property
    def voxel_size(self) -> np.ndarray:
        """(dim,) voxel edges [m]."""
        return self.box / np.asarray(self.labels.shape)

    def phase_at(self, points) -> np.ndarray:
        """Grain index of each point: the voxel it falls in (periodic)."""
        pts = np.asarray(points, dtype=float).reshape(-1, self.dim)
        shape = np.asarray(self.labels.shape)
        idx = np.floor(pts / self.box * shape).astype(np.int64) % shape
        return self.labels[tuple(idx.T)]

    def label_image(self, shape) -> np.ndarray:
        """Grain index at the voxel centres of a ``shape`` image of the box (nearest voxel of ``labels``)."""
        shp = _as_shape(shape, self.dim)
        src = self.labels.shape
        # centre (i + 1/2) / m of the new voxel i falls in old voxel floor((2 i + 1) n / (2 m)), exactly
        idx = [((2 * np.arange(m) + 1) * n) // (2 * m) for m, n in zip(shp, src)]
        return self.labels[np.ix_(*idx)].copy()

    def grain_statistics(self, resolution=None):
        """Per-grain volume, centroid, neighbours measured on ``labels`` (or on a resampled image)."""
        img = self.labels if resolution is None else self.label_image(resolution)
        return _statistics_from_image(img, np.asarray(self.box, float), self.n_grains)

    def extra_bounds(self, fractions=None) -> dict:
        """The polycrystal references (``Polycrystal.extra_bounds``); with several crystals only the grain
        count, since Voigt/Reuss/Hill over the grains' rotated crystals are already the base bounds and the
        exact K and HS/SC of one cubic crystal do not apply."""
        if self.crystal is not None:
            return Polycrystal.extra_bounds(self, fractions)
        return {"n_grains": self.n_grains, "texture_fraction": 0.0}

    def boundary_depth(self, points, grain: int, others) -> np.ndarray:
        """Distance of ``points`` (outside ``grain``) to the voxels of ``grain``, less half a voxel [m].

        The rotated-lattice build fills gaps from sites up to one neighbour distance outside
        their grain; a voxel grain has no bisector plane, so the distance is measured to the
        grain's voxel centres.
        """
        pts = np.asarray(points, dtype=float).reshape(-1, self.dim)
        if pts.shape[0] == 0:
            return np.zeros(0)
        h = self.voxel_size
        vox = np.argwhere(self.labels == grain)
        tree = cKDTree((vox + 0.5) * h, boxsize=np.asarray(self.box, float))
        dist, _ = tree.query(pts % self.box)
        return np.maximum(dist - 0.5 * float(h.min()), 0.0)


def _as_labels(labels, max_memory) -> np.ndarray:
    """``labels`` as a new non-empty 2D or 3D int64 array, refused before any copy if too large."""
    if isinstance(labels, (str, bytes)) or labels is None:
        raise TypeError(f"`labels` must be a 2D or 3D integer array; got {type(labels).__name__}.")
    try:
        lab = np.asarray(labels)
    except ValueError:  # ragged nesting
        raise InputError("`labels` must be a regular 2D or 3D integer array; got ragged nested lists.") from None
    if lab.ndim not in (2, 3):
        raise InputError(f"`labels` must be a 2D or 3D integer image; got {lab.ndim} dimension(s), shape {lab.shape}.")
    if lab.size == 0:
        raise InputError(f"`labels` must contain at least one voxel; got shape {lab.shape}.")
    check_image_memory(lab.shape, "`labels`", max_memory)
    if lab.dtype.kind not in "iu":
        raise TypeError(f"`labels` must be an integer array (grain labels); got dtype {lab.dtype}. "
                        "Round a float image explicitly (np.rint(img).astype(int)) if it holds whole numbers.")
    if lab.dtype.kind == "u" and lab.dtype.itemsize == 8 and int(lab.max()) >= 2**63:
        raise InputError(f"`labels` holds a label {int(lab.max())} beyond the int64 range.")
    lab = lab.astype(np.int64)
    if lab.min() < 0:
        raise InputError(f"`labels` must be >= 0 (every voxel belongs to a grain; voids are not supported in a "
                         f"polycrystal); found {int(lab.min())}.")
    return lab


def _voxel_box(voxel_size, shape) -> tuple[np.ndarray, np.ndarray]:
    """(voxel edges, box) [m], both positive and finite (``InputError`` otherwise)."""
    try:
        vs = as_box(voxel_size, len(shape), "voxel_size")
        box = as_box(vs * np.asarray(shape, float), len(shape), "box (labels.shape * voxel_size)")
    except TypeError:
        raise
    except ValueError as exc:  # as_box raises plain ValueErrors; every refusal here is an InputError
        raise InputError(str(exc)) from None
    return vs, box


def _as_orientations(orientations, dim: int, n_labels: int) -> np.ndarray:
    """(n_labels, 3) Bunge angles (3D) or (n_labels,) in-plane angles (2D), radians, checked."""
    if isinstance(orientations, (str, bytes)) or orientations is None:
        raise TypeError(f"`orientations` must be a real array of angles in radians; got {type(orientations).__name__}.")
    try:
        a = np.asarray(orientations)
    except ValueError:
        raise InputError("`orientations` must be a regular array; got ragged nested lists.") from None
    if a.dtype.kind not in "iuf":
        raise TypeError(f"`orientations` must be a real array of angles in radians; got dtype {a.dtype}.")
    a = a.astype(float)
    want = "(n_labels, 3) Bunge ZXZ angles" if dim == 3 else "(n_labels,) in-plane angles or (n_labels, 3) Bunge angles"
    ok = a.ndim == 2 and a.shape[1] == 3 if dim == 3 else a.ndim == 1 or (a.ndim == 2 and a.shape[1] == 3)
    if not ok:
        raise InputError(f"`orientations` of a {dim}D image must be {want} in radians, one row per label id; "
                         f"got shape {a.shape}.")
    if a.shape[0] < n_labels:
        raise InputError(f"`orientations` has {a.shape[0]} row(s) but the image uses label ids up to {n_labels - 1}; "
                         f"give one row per label id 0..{n_labels - 1} (orientations[label]).")
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.all(np.isfinite(a.reshape(a.shape[0], -1)), axis=1))
        raise InputError(f"`orientations` must be finite; row(s) {bad[:5].tolist()} hold NaN or inf.")
    if dim == 2 and a.ndim == 2:
        a = _in_plane_angles(a)
    return a


def _in_plane_angles(a: np.ndarray) -> np.ndarray:
    """In-plane angles ``phi1 + phi2`` of Bunge rotations about z (``Phi = 0`` mod 2 pi); others refused."""
    P = np.mod(a[:, 1] + math.pi, 2.0 * math.pi) - math.pi
    bad = np.flatnonzero(np.abs(P) > 1e-9)
    if bad.size:
        raise InputError(
            f"`orientations` of a 2D image must be rotations about z (Bunge Phi = 0); row {int(bad[0])} has Phi = "
            f"{a[bad[0], 1]:.6g} rad. A tilted crystal has no 2D counterpart: extrude the map into a 3D image "
            "(np.repeat(img[:, :, None], n, axis=2)) for columnar grains."
        )
    return a[:, 0] + a[:, 2]


def _as_crystals(crystal, phases, dim: int, n_labels: int) -> tuple[Material, np.ndarray]:
    """(the crystal of each phase, phase of every label id)."""
    if isinstance(crystal, (list, tuple)) and crystal and all(isinstance(c, Material) for c in crystal):
        mats = list(crystal)
    else:
        mats = [as_material(crystal, "crystal")]
    if any(m is None for m in mats):
        raise InputError("`crystal` must be a material; got None (a void is not a grain).")
    if phases is None:
        ph = np.zeros(n_labels, dtype=np.int64)
    else:
        p = np.asarray(phases)
        if p.dtype.kind not in "iu" or p.ndim != 1:
            raise TypeError(f"`phases` must be a 1D integer array (the phase of each label id); got dtype {p.dtype}, "
                            f"shape {p.shape}.")
        if p.shape[0] < n_labels or (p.size and (p.min() < 0 or p.max() >= len(mats))):
            raise InputError(f"`phases` must give each label id 0..{n_labels - 1} a phase in 0..{len(mats) - 1} "
                             f"(one per crystal); got shape {p.shape}, values {np.unique(p)[:6].tolist()}.")
        ph = p[:n_labels].astype(np.int64)
    for i, m in enumerate(mats):
        if dim == 3 and m.dim != 3:
            raise MaterialError(f"`crystal` {i} is a 2D (3x3) material; a 3D image needs a 3D crystal.")
    return mats, ph


def _one_crystal(mats, used: np.ndarray, dim: int, plane: str) -> Material | None:
    """The crystal of the used phases, or None when they differ (a polycrystal of several crystals)."""
    first = mats[int(used[0])]
    C0 = first.stiffness_for(dim, plane)
    same = all(np.array_equal(mats[int(u)].stiffness_for(dim, plane), C0) for u in used[1:])
    return first if same else None


def _periodic_components(lab: np.ndarray) -> np.ndarray:
    """Component of every voxel (flat): equal labels joined through periodic face neighbours."""
    n = lab.size
    itype = np.int32 if n < 2**31 else np.int64
    idx = np.arange(n, dtype=itype).reshape(lab.shape)
    rows, cols = [], []
    for a in range(lab.ndim):
        if lab.shape[a] == 1:
            continue
        same = lab == np.roll(lab, -1, axis=a)
        rows.append(idx[same])
        cols.append(np.roll(idx, -1, axis=a)[same])
    r = np.concatenate(rows) if rows else np.zeros(0, itype)
    c = np.concatenate(cols) if cols else np.zeros(0, itype)
    graph = coo_matrix((np.ones(r.size, dtype=np.int8), (r, c)), shape=(n, n)).tocsr()
    return connected_components(graph, directed=False)[1]


def _grains(lab: np.ndarray, disconnected: str) -> tuple[np.ndarray, np.ndarray]:
    """(grain of every voxel (flat), label id of every grain), grains ordered by (label, first voxel)."""
    flat = lab.ravel()
    uniq, inv = np.unique(flat, return_inverse=True)
    if disconnected == "keep":
        return inv.reshape(-1).astype(np.int64), uniq
    comp = _periodic_components(lab)
    cid, first = np.unique(comp, return_index=True)
    if cid.size == uniq.size:
        return inv.reshape(-1).astype(np.int64), uniq
    comp_label = flat[first]
    if disconnected == "raise":
        counts = np.bincount(np.searchsorted(uniq, comp_label), minlength=uniq.size)
        bad = int(np.argmax(counts))
        raise InputError(f"label {int(uniq[bad])} of `labels` is not connected: it has {int(counts[bad])} separate "
                         "pieces (face neighbours, periodic). Pass disconnected='split' (one grain per piece) or "
                         "'keep' (one grain of several pieces).")
    order = np.lexsort((first, comp_label))
    rank = np.empty(cid.size, dtype=np.int64)
    rank[order] = np.arange(cid.size)
    return rank[comp], comp_label[order].astype(np.int64)


def _seed_points(grain: np.ndarray, shape: tuple, box: np.ndarray, n: int) -> np.ndarray:
    """One voxel centre per grain: the grain's voxel nearest its periodic centroid."""
    h = box / np.asarray(shape)
    counts = np.bincount(grain, minlength=n).astype(float)
    cen = _grain_centroids(grain, shape, h, box, n, counts)
    d2 = np.zeros(grain.size)
    sub = np.unravel_index(np.arange(grain.size), shape)
    for a in range(len(shape)):
        d2 += min_image((sub[a] + 0.5) * h[a] - cen[grain, a], box[a]) ** 2
    order = np.lexsort((d2, grain))
    pick = order[np.searchsorted(grain[order], np.arange(n))]
    return np.stack([(s[pick] + 0.5) * h[a] for a, s in enumerate(sub)], axis=1)


def polycrystal_from_labels(labels, orientations, crystal, *, voxel_size=1.0, phases=None,
                            disconnected: str = "split", plane: str = "strain",
                            max_memory=None) -> LabelPolycrystal:
    """A periodic polycrystal whose grains are the connected labels of a 2D or 3D image.

    Parameters
    ----------
    labels : (nx, ny) or (nx, ny, nz) integer array_like
        Label id (>= 0) of every voxel; first index along x. Ids need not be contiguous.
    orientations : (n_labels, 3) float array_like (2D: (n_labels,) or (n_labels, 3))
        Bunge ZXZ angles ``(phi1, Phi, phi2)`` in radians of each label id (row ``label``; rows
        of unused ids are ignored but must be finite); 2D: the in-plane angle, or Bunge angles
        of a rotation about z. Crystal -> sample: ``R = Rotation.from_euler("ZXZ", angles)``.
    crystal : Material, Voigt array, or list of Materials
        The crystal [Pa] in its own frame, or one per phase (indexed by ``phases``).
    voxel_size : float or (dim,) array_like
        Voxel edges [m]; the box is ``labels.shape * voxel_size``.
    phases : (n_labels,) int array_like, optional
        Phase of each label id (index into ``crystal``); default all 0. When the labels used map
        to different crystals, ``crystal`` of the scene is None and each grain's phase carries its
        own: such a polycrystal is built on rotated lattices (2D and 3D; each grain calibrated to
        its own crystal, a boundary bond the ``rule`` of its two ends' springs) or on the 3D global
        lattice (the default for cubic or isotropic crystals on bcc with 4 shells or fcc with 3),
        without the hydrostatic boundary balance, and its bounds are Voigt/Reuss/Hill over the
        grains.
    disconnected : {'split', 'keep', 'raise'}
        Treatment of a label whose voxels form several periodic face-connected pieces (module
        docstring); 'split' makes one grain per piece.
    plane : {'strain', 'stress'}
        2D reduction of a 3D crystal.
    max_memory : float, optional
        Refuse images needing more than this many bytes (default: the available memory;
        ``rve._memory.BYTES_PER_VOXEL`` per voxel), checked before any copy.

    Returns
    -------
    LabelPolycrystal
        Grains ordered by (label id, first voxel in C order): an image whose labels 0..n-1 are
        each connected keeps them as grain indices.

    Raises
    ------
    TypeError
        A non-integer image, non-real orientations, a non-material crystal.
    InputError (ValueError)
        Wrong shapes, negative labels, label ids without orientation rows, non-finite angles,
        bad voxel sizes, a disconnected label with ``disconnected='raise'``;
        ``rve._memory.ImageTooLargeError`` for an image beyond ``max_memory``.
    """
    lab = _as_labels(labels, max_memory)
    dim = lab.ndim
    if not isinstance(plane, str) or plane not in ("strain", "stress"):
        raise InputError(f"`plane` must be 'strain' or 'stress'; got {plane!r}.")
    if not isinstance(disconnected, str) or disconnected not in DISCONNECTED:
        raise InputError(f"`disconnected` must be one of {DISCONNECTED}; got {disconnected!r}.")
    vs, box = _voxel_box(voxel_size, lab.shape)
    n_labels = int(lab.max()) + 1
    ang = _as_orientations(orientations, dim, n_labels)
    mats, label_phase = _as_crystals(crystal, phases, dim, n_labels)
    grain, ids = _grains(lab, disconnected)
    n = int(ids.size)
    if n > MAX_GRAINS:
        raise InputError(f"`labels` has {n} grains, more than {MAX_GRAINS} (rve.polycrystal.MAX_GRAINS).")
    mat = _one_crystal(mats, np.unique(label_phase[ids]), dim, plane)
    grain_mats = [mat if mat is not None else mats[int(label_phase[i])] for i in ids]
    points = _seed_points(grain, lab.shape, np.asarray(box, float), n)
    angles = wrap_bunge(ang[ids]) if dim == 3 else np.mod(ang[ids], 2.0 * math.pi)
    Rs = tensors.rotation_matrix(angles).reshape(n, 3, 3) if dim == 3 else \
        np.array([tensors.rotation_matrix_2d(t) for t in angles])
    counts = np.bincount(grain, minlength=n)
    return LabelPolycrystal(
        dim=dim, box=box, phases=tuple(Phase(m, R, name=f"grain{g}") for g, (m, R) in enumerate(zip(grain_mats, Rs))),
        plane=plane,
        crystal=mat, seeds=Seeds(points=points, box=box), angles=readonly_copy(angles, float),
        volumes=readonly_copy(counts * float(np.prod(vs)), float), textured=readonly_copy(np.zeros(n, bool)),
        resolution=tuple(lab.shape), labels=readonly_copy(grain.reshape(lab.shape), np.int64),
        label_ids=readonly_copy(ids, np.int64), grain_phases=readonly_copy(label_phase[ids], np.int64),
    )
