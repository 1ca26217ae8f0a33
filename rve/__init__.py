"""Scene generators: homogeneous blocks, laminates, voxel images, polycrystals, sphere and ellipsoid composites.

Scenes describe geometry, phases and orientations only; ``lattice.discretize`` turns them into
particle models. Every function here is pure and deterministic for a given seed.

The package level holds what a user calls: the materials, the scene constructors, the bounds
and the two-point correlation, and four namespaces: ``rve.errors`` (the one error hierarchy of
every layer), ``rve.tensors`` (Voigt conventions, rotations, moduli conversions),
``rve.estimates`` (closed-form bounds and estimates) and ``rve.orientations``. Everything else
is reached by its module (``rve.packing.pack_spheres``, ``rve.voronoi.grain_statistics``,
``rve.correlation.percus_yevick_s2``, ``rve.scene.Scene``, ...).
"""

from . import errors, estimates, orientations, tensors
from .bounds import bounds
from .composite import spheres, two_point_correlation
from .correlation import rve_size_criterion
from .ellipsoids import ellipsoids
from .io import read_microstructure, write_damask, write_dream3d
from .labels import polycrystal_from_labels
from .library import material
from .materials import Anisotropic, Cubic, Isotropic, Material, Orthotropic
from .polycrystal import polycrystal
from .scene import homogeneous, laminate, voxels

__all__ = [
    "errors", "tensors", "estimates", "orientations",
    "Material", "Isotropic", "Cubic", "Orthotropic", "Anisotropic", "material",
    "homogeneous", "laminate", "voxels", "spheres", "ellipsoids", "polycrystal", "polycrystal_from_labels",
    "bounds", "two_point_correlation", "rve_size_criterion",
    "read_microstructure", "write_damask", "write_dream3d",
]
