"""Scenes: what the microstructure is, independent of how it is discretized.

A scene has a dimension, a periodic box (edge lengths in m), a tuple of *phases* and a phase map
``phase_at(points)``. A phase is a material plus the rotation from its crystal/material frame to the
sample frame (identity unless oriented). Label ``-1`` (or a phase ``None``) is a void.

Constructors: ``homogeneous``, ``laminate``, ``voxels`` (and, in other modules, polycrystals and
sphere composites). All of them validate their input before returning.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import tensors
from ._validation import as_box, as_dim, as_real, as_real_array
from .materials import Material, MaterialError, as_material

# names kept for modules that import them from here
_as_box = as_box
_check_dim = as_dim

__all__ = ["Phase", "Scene", "Homogeneous", "Laminate", "Voxels", "homogeneous", "laminate", "voxels"]


@dataclass(frozen=True, slots=True, eq=False)
class Phase:
    """A material in a given orientation. ``rotation`` maps material frame -> sample frame."""

    material: Material
    rotation: np.ndarray
    name: str = ""

    def __post_init__(self) -> None:
        R = np.array(self.rotation, dtype=float)
        d = R.shape[0]
        if R.shape not in ((3, 3), (2, 2)) or not np.allclose(R @ R.T, np.eye(d), atol=1e-10) or np.linalg.det(R) < 0:
            raise ValueError(f"`rotation` must be a proper rotation matrix (2x2 or 3x3); got {R!r}.")
        R.setflags(write=False)
        object.__setattr__(self, "rotation", R)

    def stiffness(self, dim: int, plane: str = "strain") -> np.ndarray:
        """Stiffness in the sample frame (Voigt, Pa)."""
        C = self.material.stiffness_for(dim, plane)
        R = self.rotation if self.rotation.shape[0] == dim else self.rotation[:2, :2]
        return tensors.rotate_stiffness(C, R)


@dataclass(frozen=True, slots=True, eq=False)
class Scene:
    """Base class. Subclasses implement ``phase_at``."""

    dim: int
    box: np.ndarray
    phases: tuple
    plane: str = "strain"

    @property
    def kind(self) -> str:
        return type(self).__name__.lower()

    @property
    def volume(self) -> float:
        return float(np.prod(self.box))

    def phase_at(self, points: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def phase_fractions(self) -> np.ndarray:
        """Exact (or image-exact) volume fraction of every phase, void excluded."""
        raise NotImplementedError  # pragma: no cover


def _check_plane(plane: str) -> str:
    if not isinstance(plane, str) or plane not in ("strain", "stress"):
        raise ValueError(f"`plane` must be 'strain' or 'stress'; got {plane!r}.")
    return plane






def _rotation_from(orientation, dim: int, name: str = "orientation") -> np.ndarray:
    if orientation is None:
        return np.eye(dim)
    o = as_real_array(orientation, name)
    if dim == 2:
        if o.ndim == 0:
            return tensors.rotation_matrix_2d(float(o))
        raise ValueError(f"`{name}` of a 2D phase must be one in-plane angle in radians; got {orientation!r}.")
    if o.shape == (3,):
        return tensors.rotation_matrix(o)
    if o.shape == (3, 3):
        if not np.allclose(o @ o.T, np.eye(3), atol=1e-10) or np.linalg.det(o) < 0:
            raise ValueError(f"`{name}` as a 3x3 matrix must be a proper rotation (R R^T = I, det R = 1); got "
                             f"{o.tolist()}.")
        return o
    raise ValueError(
        f"`{name}` must be Bunge ZXZ angles (phi1, Phi, phi2) in radians or a 3x3 rotation; got {orientation!r}."
    )


def _check_material_dim(material: Material, dim: int, name: str) -> None:
    if dim == 3 and material.dim != 3:
        raise MaterialError(f"`{name}` is a 2D (3x3) material; a 3D scene needs a 3D material.")


@dataclass(frozen=True, slots=True, eq=False)
class Homogeneous(Scene):
    def phase_at(self, points):
        return np.zeros(len(points), dtype=np.int64)

    def phase_fractions(self):
        return np.array([1.0])


def homogeneous(material, *, dim: int = 3, orientation=None, plane: str = "strain", box=1.0) -> Homogeneous:
    """A homogeneous block of ``material``, optionally rotated (Bunge angles in rad; 2D: one angle).

    Its smallest periodic cell is one lattice cell, which is what ``lattice.discretize`` builds by
    default.
    """
    dim = as_dim(dim)
    mat = as_material(material)
    if mat is None:
        raise ValueError("`material` of a homogeneous scene must not be None (a void).")
    _check_material_dim(mat, dim, "material")
    phase = Phase(mat, _rotation_from(orientation, dim))
    return Homogeneous(dim=dim, box=as_box(box, dim), phases=(phase,), plane=_check_plane(plane))


@dataclass(frozen=True, slots=True, eq=False)
class Laminate(Scene):
    normal: int = 2
    edges: np.ndarray = field(default_factory=lambda: np.zeros(0))  # ply boundaries (fractions), len n+1
    angles: np.ndarray = field(default_factory=lambda: np.zeros(0))  # ply angles [rad]
    fractions: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def phase_at(self, points):
        s = (np.asarray(points)[:, self.normal] / self.box[self.normal]) % 1.0
        return np.clip(np.searchsorted(self.edges, s, side="right") - 1, 0, len(self.phases) - 1)

    def phase_fractions(self):
        return self.fractions.copy()


_AXES = {"x": 0, "y": 1, "z": 2, 0: 0, 1: 1, 2: 2}


def laminate(plies, normal="z", *, box=1.0) -> Laminate:
    """A periodic laminate of plies ``(material, thickness_fraction, angle_deg)`` stacked along ``normal``.

    Each ply is rotated by ``angle_deg`` about the stacking normal (right-handed). Thickness
    fractions must be positive and sum to 1. The scene is 3D; ``C_exact`` in ``rve.bounds`` is the
    exact effective stiffness.
    """
    if isinstance(normal, bool) or not isinstance(normal, (str, int, np.integer)) or normal not in _AXES:
        raise ValueError(f"`normal` must be one of 'x', 'y', 'z'; got {normal!r}.")
    ax = _AXES[normal]
    if not isinstance(plies, (list, tuple)) or len(plies) == 0:
        raise ValueError("`plies` must be a non-empty list of (material, thickness_fraction, angle_deg).")
    phases, fr, ang = [], [], []
    for i, ply in enumerate(plies):
        if not isinstance(ply, (list, tuple)) or len(ply) not in (2, 3):
            raise ValueError(f"`plies[{i}]` must be (material, thickness_fraction[, angle_deg]); got {ply!r}.")
        mat = as_material(ply[0], f"plies[{i}] material")
        if mat is None:
            raise ValueError(f"`plies[{i}]`: a void ply would disconnect the laminate; give a material.")
        _check_material_dim(mat, 3, f"plies[{i}] material")
        t = as_real(ply[1], f"plies[{i}] thickness fraction")
        if not t > 0:
            raise ValueError(f"`plies[{i}]` thickness fraction must be > 0; got {t}.")
        a = np.deg2rad(as_real(ply[2], f"plies[{i}] angle_deg")) if len(ply) == 3 else 0.0
        axis = np.zeros(3)
        axis[ax] = 1.0
        from scipy.spatial.transform import Rotation

        R = Rotation.from_rotvec(a * axis).as_matrix()
        phases.append(Phase(mat, R, name=f"ply{i}"))
        fr.append(t)
        ang.append(a)
    fr = np.array(fr)
    if abs(fr.sum() - 1.0) > 1e-9:
        raise ValueError(f"`plies` thickness fractions must sum to 1; got {fr.sum():.12g}.")
    edges = np.concatenate([[0.0], np.cumsum(fr)])
    edges[-1] = 1.0
    for a in (edges, fr, np.array(ang)):
        a.setflags(write=False)
    return Laminate(dim=3, box=as_box(box, 3), phases=tuple(phases), normal=ax, edges=edges,
                    angles=np.array(ang), fractions=fr)


@dataclass(frozen=True, slots=True, eq=False)
class Voxels(Scene):
    labels: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def phase_at(self, points):
        shape = np.array(self.labels.shape)
        idx = np.floor(np.asarray(points) / self.box * shape).astype(np.int64) % shape
        return self.labels[tuple(idx.T)]

    def phase_fractions(self):
        counts = np.bincount(self.labels[self.labels >= 0].ravel(), minlength=len(self.phases))
        return counts / self.labels.size


def _label_image(labels) -> np.ndarray:
    """``labels`` as a new non-empty 2D or 3D int64 array (integral floats accepted)."""
    try:
        lab = np.asarray(labels)
    except ValueError:  # ragged nesting
        raise ValueError("`labels` must be a regular 2D or 3D integer array; got ragged nested lists.") from None
    if lab.ndim not in (2, 3):
        raise ValueError(f"`labels` must be a 2D or 3D integer image; got {lab.ndim} dimensions.")
    if not np.issubdtype(lab.dtype, np.integer):
        if np.issubdtype(lab.dtype, np.floating) and np.all(lab == np.round(lab)) and np.all(np.abs(lab) < 2**53):
            lab = lab.astype(np.int64)
        else:
            raise TypeError(f"`labels` must be an integer array; got dtype {lab.dtype}.")
    if lab.size == 0:
        raise ValueError(f"`labels` must contain at least one voxel; got shape {lab.shape}.")
    return lab.astype(np.int64)


def _material_list(materials) -> list:
    """``materials`` (one material, or a non-empty list or tuple indexed by label) as a list."""
    if isinstance(materials, Material):
        mats = [materials]
    elif isinstance(materials, (list, tuple)):
        mats = list(materials)
    else:
        raise TypeError(
            f"`materials` must be a list of materials (or None for a void) indexed by label; got "
            f"{type(materials).__name__} {materials!r}."
        )
    if not mats:
        raise ValueError("`materials` must hold at least one material (one per label).")
    return mats


def voxels(labels, materials, *, voxel_size=1.0, plane: str = "strain", orientations=None) -> Voxels:
    """A segmented 2D/3D label image; label ``i`` uses ``materials[i]``; ``-1`` or ``None`` is void.

    Parameters
    ----------
    labels : (nx, ny[, nz]) integer array.
    materials : sequence of materials (or ``None`` for voids), indexed by label.
    voxel_size : edge of one voxel [m] (scalar or per axis).
    plane : 'strain' or 'stress' for 2D images.
    orientations : optional per-label orientation (Bunge angles / 2D angle).
    """
    lab = _label_image(labels)
    dim = lab.ndim
    mats = _material_list(materials)
    if lab.min() < -1:
        raise ValueError(f"`labels` must be >= -1 (-1 = void); found {lab.min()}.")
    used = np.unique(lab[lab >= 0])
    if used.size and used.max() >= len(mats):
        missing = [int(u) for u in used if u >= len(mats)]
        raise ValueError(
            f"`labels` uses label(s) {missing} but `materials` has only {len(mats)} entries "
            f"(labels 0..{len(mats) - 1}); add a material (or None for a void) for each label."
        )
    orients = orientations if orientations is not None else [None] * len(mats)
    if not isinstance(orients, (list, tuple, np.ndarray)):
        raise TypeError(f"`orientations` must be a list with one entry per material; got {type(orients).__name__}.")
    if len(orients) != len(mats):
        raise ValueError(f"`orientations` must have one entry per material ({len(mats)}); got {len(orients)}.")
    phases = []
    for i, (m, o) in enumerate(zip(mats, orients)):
        m = as_material(m, f"materials[{i}]")
        if m is None:
            phases.append(None)
            continue
        _check_material_dim(m, dim, f"materials[{i}]")
        phases.append(Phase(m, _rotation_from(o, dim, f"orientations[{i}]"), name=f"label{i}"))
    void_labels = [i for i, p in enumerate(phases) if p is None]
    if void_labels:
        lab = np.where(np.isin(lab, void_labels), -1, lab)
    if not np.any(lab >= 0):
        raise ValueError("`labels` contains no solid voxel (every label used is -1 or a void in `materials`); "
                         "nothing to homogenize.")
    vs = as_box(voxel_size, dim, "voxel_size")
    box = vs * np.array(lab.shape)
    box.setflags(write=False)
    lab.setflags(write=False)
    return Voxels(dim=dim, box=box, phases=tuple(phases), plane=_check_plane(plane), labels=lab)
