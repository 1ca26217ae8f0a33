"""Periodic polycrystal scenes: Voronoi/Laguerre grains of one crystal in many orientations.

A :class:`Polycrystal` is a :class:`rve.scene.Scene` with one :class:`rve.scene.Phase` per grain:
the same crystal stiffness ``C`` (crystal frame) and the grain's rotation ``R_g`` (crystal ->
sample, ``R_g = rotation_matrix(angles[g])`` for Bunge ZXZ angles in radians, see
``rve.orientations``; 2D: ``R_g = rotation_matrix_2d(theta_g)``). Grain membership is the
nearest seed under the periodic metric (``rve.voronoi.grain_labels``), or the least power distance
for Laguerre seeds. The sample-frame stiffness of grain ``g`` is

    C_g = R_g * C      (C'_ijkl = R_ip R_jq R_kr R_ls C_pqrs)

References (``extra_bounds``; all moduli in Pa, 2D: area bulk modulus K2 and in-plane G2):

* Voigt / Reuss / Hill of the actual orientation set weighted by the grain volumes
  (``rve.estimates.polycrystal_voigt_reuss_hill``). ``C_voigt`` and ``C_reuss`` carry the
  texture; the isotropic projections are rotation invariants.
* Cubic crystals (and square-symmetric 2D crystals, ``C11 = C22``, ``C16 = C26 = 0``): the
  bulk modulus of *any* aggregate with perfect boundaries is exactly

      K_exact_cubic = (C11 + 2 C12) / 3      (2D: (C11 + C12) / 2),

  because the hydrostatic strain is an eigenvector of every rotated cubic ``C_g`` with the same
  eigenvalue 3K: the uniform strain field is then in equilibrium. ``K_hs_lower = K_hs_upper``
  equal it; ``G_hs_lower``, ``G_hs_upper`` are the Hashin-Shtrikman bounds of a statistically
  isotropic (random, untextured) aggregate and ``G_sc`` the Hershey-Kroner self-consistent
  estimate (``rve.estimates``). HS and SC assume random orientations; for a textured set they
  are reported but only the Voigt/Reuss values bound the result.

Examples
--------
>>> from rve import material
>>> from rve.polycrystal import polycrystal
>>> p = polycrystal(8, material("Cu"), seed=1)
>>> len(p.phases), p.angles.shape
(8, (8, 3))
>>> round(p.extra_bounds()["K_exact_cubic"] / 1e9, 2)
137.07
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from . import estimates, tensors
from ._validation import as_real, as_real_array, as_seed, readonly_copy
from .materials import Material, MaterialError, as_material
from .orientations import (
    misorientation_statistics,
    random_angles_2d,
    random_orientations,
    textured_angles_2d,
    textured_orientations,
)
from .periodic import min_image
from .scene import Phase, Scene, _as_box, _check_dim, _check_plane
from .voronoi import Seeds, grain_labels, grain_statistics, hard_core_seeds, label_image

__all__ = ["Polycrystal", "polycrystal", "TEXTURE_KEYS", "MAX_GRAINS"]

#: Most grains: a lattice resolving each grain by a few cells would not fit in memory beyond this,
#: and the default grain-volume image (12 voxels per grain edge) stays below
#: ``rve.voronoi.MAX_IMAGE_VOXELS``.
MAX_GRAINS = 50_000

#: Keys of a texture specification (``orientations=`` as a mapping).
def _readonly_float(a) -> np.ndarray:
    return readonly_copy(a, float)


TEXTURE_KEYS = ("fraction", "orientation", "spread_deg", "scatter")


@dataclass(frozen=True, slots=True, eq=False)
class Polycrystal(Scene):
    """A periodic polycrystal of one crystal (see the module docstring).

    Attributes
    ----------
    crystal : Material
        Crystal stiffness in its own frame.
    seeds : rve.voronoi.Seeds
        Grain seeds (and Laguerre weights, if any).
    angles : (n, 3) float64 ndarray (2D: (n,))
        Bunge ZXZ angles (radians) of each grain; 2D: in-plane angle.
    volumes : (n,) float64 ndarray
        Grain volumes (areas) from a voxel image of ``resolution`` voxels (``grain_statistics``).
    textured : (n,) bool ndarray
        Grains placed at the texture orientation (all False for random orientations).
    resolution : tuple of int
        Voxel image used for ``volumes``.
    """

    crystal: Material | None = None
    seeds: Seeds | None = None
    angles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    volumes: np.ndarray = field(default_factory=lambda: np.zeros(0))
    textured: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    resolution: tuple = ()

    @property
    def n_grains(self) -> int:
        return int(self.seeds.n)

    @property
    def rotations(self) -> np.ndarray:
        """(n, d, d) crystal -> sample matrices of the grains."""
        return np.array([p.rotation for p in self.phases])

    def phase_at(self, points) -> np.ndarray:
        """Grain index of each point (nearest seed under periodicity; power distance if Laguerre)."""
        return grain_labels(points, self.seeds)

    def phase_fractions(self) -> np.ndarray:
        """Grain volume fractions (voxel estimate, see ``volumes``); they sum to 1."""
        return self.volumes / self.volumes.sum()

    def grain_statistics(self, resolution=None):
        """Per-grain volume, centroid, neighbours (``rve.voronoi.grain_statistics``)."""
        return grain_statistics(self.seeds, resolution)

    def label_image(self, shape) -> np.ndarray:
        """Voxel image of grain indices (``rve.voronoi.label_image``)."""
        return label_image(self.seeds, shape)

    def boundary_depth(self, points, grain: int, others) -> np.ndarray:
        """Distance [m] of ``points`` (lying in the grains ``others``) beyond the boundary of ``grain``.

        The rotated-lattice build (``lattice.grains``) keeps the sites of a grain's lattice up to
        one neighbour distance outside it as candidates to fill gaps. Voronoi (Laguerre) cells:
        the distance past the bisector (power) plane of the two seeds,
        ``(|x - s_g|^2 - w_g - |x - s_h|^2 + w_h) / (2 |s_h - s_g|)`` (minimum images).
        """
        s, box = self.seeds.points, self.box
        w = np.zeros(self.n_grains) if self.seeds.weights is None else np.asarray(self.seeds.weights, float)
        sep = min_image(s[others] - s[grain], box)
        pg = np.sum(min_image(points - s[grain], box) ** 2, axis=1) - w[grain]
        ph = np.sum(min_image(points - s[others], box) ** 2, axis=1) - w[others]
        return (pg - ph) / (2.0 * np.linalg.norm(sep, axis=1))

    def misorientation_statistics(self, *, neighbours: bool = True, resolution=None, bins=None):
        """Cubic disorientation statistics of neighbouring grains (or of all pairs).

        3D only (2D misorientations are plain angle differences modulo the crystal symmetry).
        ``neighbours=True`` uses the face-neighbour pairs of a voxel image; the random cubic mean
        is about 40.7 degrees (Mackenzie, ``rve.orientations.MACKENZIE_CUBIC_MEAN``).
        """
        if self.dim != 3:
            raise ValueError("`misorientation_statistics` needs a 3D polycrystal; got a 2D scene.")
        pairs = self.grain_statistics(resolution).neighbour_pairs if neighbours else None
        if pairs is not None and pairs.shape[0] == 0:
            pairs = None
        return misorientation_statistics(self.angles, pairs=pairs, bins=bins)

    def extra_bounds(self, fractions=None) -> dict:
        """Polycrystal references: Voigt/Reuss/Hill of the orientation set, HS, SC, exact K.

        ``fractions`` (grain volume fractions, default the tessellation's) weights the grains.
        """
        C = self.crystal.stiffness_for(self.dim, self.plane)
        w = self.phase_fractions() if fractions is None else np.asarray(fractions, float)
        out = dict(estimates.polycrystal_voigt_reuss_hill(C, self.rotations, weights=w))
        cub = _cubic_constants(C, self.dim)
        if cub is not None:
            c11, c12, c44 = cub
            hs = estimates.hashin_shtrikman_cubic_polycrystal(c11, c12, c44, dim=self.dim)
            out.update({
                "K_exact_cubic": hs["K"],
                "K_hs_lower": hs["K"],
                "K_hs_upper": hs["K"],
                "G_hs_lower": hs["G_hs_lower"],
                "G_hs_upper": hs["G_hs_upper"],
                "G_sc": estimates.self_consistent_cubic_polycrystal(c11, c12, c44, dim=self.dim),
            })
        out["n_grains"] = self.n_grains
        out["texture_fraction"] = float(self.textured.mean()) if self.textured.size else 0.0
        return out


def _cubic_constants(C: np.ndarray, dim: int):
    """(C11, C12, C44) if ``C`` has cubic (3D) / square (2D) symmetry in its frame, else None."""
    tol = 1e-9 * np.abs(C).max()
    if dim == 3:
        c11, c12, c44 = C[0, 0], C[0, 1], C[3, 3]
        ref = np.zeros((6, 6))
        ref[:3, :3] = c12
        ref[[0, 1, 2], [0, 1, 2]] = c11
        ref[[3, 4, 5], [3, 4, 5]] = c44
    else:
        c11, c12, c44 = C[0, 0], C[0, 1], C[2, 2]
        ref = np.array([[c11, c12, 0.0], [c12, c11, 0.0], [0.0, 0.0, c44]])
    if np.abs(C - ref).max() > tol:
        return None
    return float(c11), float(c12), float(c44)


def _child_seeds(seed: int) -> tuple[int, int]:
    """Two independent integer seeds (positions, orientations) from one user seed.

    Using ``seed`` itself for both streams would correlate seed positions with orientations
    (both would start from the same bit stream).
    """
    kids = np.random.SeedSequence(seed).spawn(2)
    return tuple(int(k.generate_state(1, dtype=np.uint32)[0]) for k in kids)


def _orientations(spec, n: int, dim: int, seed: int):
    """Angles and textured mask from 'random', a texture mapping, or explicit angles."""
    if isinstance(spec, str):
        if spec != "random":
            raise ValueError(f"`orientations` must be 'random', a texture mapping or an array; got {spec!r}.")
        ang = random_orientations(n, seed=seed) if dim == 3 else random_angles_2d(n, seed=seed)
        return ang, np.zeros(n, dtype=bool)
    if isinstance(spec, Mapping):
        unknown = sorted(set(spec) - set(TEXTURE_KEYS))
        if unknown or "fraction" not in spec:
            raise ValueError(
                f"`orientations` as a texture specification must have the key 'fraction' and only keys "
                f"{TEXTURE_KEYS}; got {sorted(spec)}."
            )
        kw = {"spread_deg": spec.get("spread_deg", 0.0), "scatter": spec.get("scatter", "uniform")}
        try:
            if dim == 3:
                o = spec.get("orientation", (0.0, 0.0, 0.0))
                return textured_orientations(n, spec["fraction"], o, seed=seed, return_mask=True, **kw)
            o = as_real(spec.get("orientation", 0.0), "orientation")
            return textured_angles_2d(n, spec["fraction"], o, seed=seed, return_mask=True, **kw)
        except (TypeError, ValueError) as exc:  # name the argument the texture came in
            raise type(exc)(f"`orientations` texture: {exc}") from None
    a = np.asarray(spec)
    if a.dtype.kind not in "iuf":
        raise TypeError("`orientations` must be 'random', a texture mapping or a real array; got "
                        f"{type(spec).__name__}.")
    want = (n, 3) if dim == 3 else (n,)
    if a.shape != want:
        raise ValueError(f"`orientations` array must have shape {want} (radians); got {a.shape}.")
    if not np.all(np.isfinite(a)):
        raise ValueError("`orientations` must be finite.")
    return a.astype(float), np.zeros(n, dtype=bool)


def polycrystal(n_grains: int, crystal, *, dim: int = 3, seed: int = 0, hard_core: float = 0.0,
                orientations="random", box=1.0, plane: str = "strain", diameters=None,
                laguerre: bool = False, points=None, resolution=None) -> Polycrystal:
    """A periodic Voronoi (or Laguerre) polycrystal of ``crystal`` with ``n_grains`` grains.

    Parameters
    ----------
    n_grains : int
        Number of grains, >= 1 (one grain is the rotated single crystal).
    crystal : Material or Voigt array
        Crystal stiffness [Pa] in its own frame (any material of ``rve.materials``; a (3, 3)
        array is a 2D crystal).
    dim : {3, 2}
        Dimension of the scene.
    seed : int
        Seed of the whole scene; positions and orientations use two independent child seeds
        (``numpy.random.SeedSequence(seed).spawn(2)``).
    hard_core : float
        Hard-core packing fraction of the seeds (0: Poisson seeds), see ``rve.voronoi``.
    orientations : 'random', mapping or array
        'random' (uniform on SO(3); 2D: uniform angle), a texture specification
        ``{"fraction": f, "orientation": (phi1, Phi, phi2) (2D: angle), "spread_deg": s,
        "scatter": "uniform" | "normal"}`` (Chen 2015, Fig. 3.3.7; ``rve.orientations``), or
        explicit angles (n, 3) (2D: (n,)) in radians.
    box : float or (dim,) array_like
        Periodic box edges [m].
    plane : {'strain', 'stress'}
        2D reduction of a 3D crystal.
    diameters, laguerre
        Polydisperse hard cores and Laguerre weights (``rve.voronoi.hard_core_seeds``).
    points : (n_grains, dim) array_like, optional
        Explicit seed coordinates instead of hard-core seeds (wrapped into the box).
    resolution : int or tuple, optional
        Voxel image for the grain volumes (default of ``grain_statistics``: 12 voxels per mean
        grain edge).

    Raises
    ------
    ValueError
        Bad arguments, or two seeds that coincide under periodicity (the message names them:
        drop one of them, which merges the two grains).
    rve.voronoi.GenerationError
        Unreachable ``hard_core``.
    """
    dim = _check_dim(dim)
    plane = _check_plane(plane)
    if isinstance(n_grains, bool) or not isinstance(n_grains, (int, np.integer)):
        raise TypeError(f"`n_grains` must be a positive integer; got {type(n_grains).__name__} {n_grains!r}.")
    if not 1 <= n_grains <= MAX_GRAINS:
        raise ValueError(f"`n_grains` must be in 1..{MAX_GRAINS} (rve.polycrystal.MAX_GRAINS); got {n_grains!r}.")
    seed = as_seed(seed)
    n = int(n_grains)
    mat = as_material(crystal, "crystal")
    if mat is None:
        raise ValueError("`crystal` must be a material; got None.")
    if dim == 3 and mat.dim != 3:
        raise MaterialError("`crystal` is a 2D (3x3) material; a 3D polycrystal needs a 3D crystal.")
    if not isinstance(laguerre, (bool, np.bool_)):
        raise TypeError(f"`laguerre` must be True or False; got {type(laguerre).__name__} {laguerre!r}.")
    b = _as_box(box, dim)
    s_pos, s_ori = _child_seeds(int(seed))
    if points is not None:
        pts = as_real_array(points, "points")
        if pts.shape != (n, dim):
            raise ValueError(f"`points` must have shape ({n}, {dim}); got {pts.shape}.")
        try:
            seeds = Seeds.from_points(pts, b)
        except ValueError as exc:
            if "coincide" in str(exc):
                raise ValueError(
                    f"{exc} Two grains would share one seed and one of them would be empty; drop one of the "
                    "two points (merging the grains) or move it."
                ) from None
            raise
    else:
        seeds = hard_core_seeds(n, b, dim=dim, hard_core=hard_core, diameters=diameters, laguerre=laguerre,
                                seed=s_pos)
    angles, mask = _orientations(orientations, n, dim, s_ori)
    if dim == 3:
        Rs = tensors.rotation_matrix(np.atleast_2d(angles)).reshape(n, 3, 3)
    else:
        Rs = np.array([tensors.rotation_matrix_2d(t) for t in angles])
    phases = tuple(Phase(mat, R, name=f"grain{g}") for g, R in enumerate(Rs))
    stats = grain_statistics(seeds, resolution)
    vol = stats.volumes
    if np.any(vol <= 0):
        # a grain below the voxel resolution: give it a tiny positive share so fractions stay defined
        vol = np.where(vol > 0, vol, 1e-12 * vol.sum())
    return Polycrystal(dim=dim, box=_readonly_float(b), phases=phases, plane=plane, crystal=mat, seeds=seeds,
                       angles=_readonly_float(angles), volumes=_readonly_float(vol),
                       textured=np.array(mask, dtype=bool), resolution=tuple(stats.resolution))
