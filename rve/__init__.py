"""Scene generators: homogeneous blocks, laminates, voxel images, polycrystals, sphere composites.

Scenes describe geometry, phases and orientations only; ``lattice.discretize`` turns them into
particle models. Every function here is pure and deterministic for a given seed.
"""

from . import estimates, library, orientations, periodic, tensors
from .errors import ConvergenceError, GenerationError, InputError, VcpmError
from .bounds import bounds, phase_stiffnesses
from .composite import CompositeError, Spheres, nearest_neighbour_distance, spheres, two_point_correlation
from .correlation import (
    RVESizeCheck, TwoPointCorrelation, penetrable_spheres_s2, percus_yevick_s2,
    percus_yevick_structure_factor, rve_size_criterion, two_point_correlation_bf,
)
from .correlation import two_point_correlation as two_point_correlation_image
from .orientations import (
    CUBIC_SYMMETRY, misorientation_angles, misorientation_statistics, random_angles_2d,
    random_orientations, textured_angles_2d, textured_orientations,
)
from .packing import Packing, PackingError, find_overlaps, pack_spheres, packing_from_arrays, voxelize_spheres
from .polycrystal import TEXTURE_KEYS, Polycrystal, polycrystal
from .voronoi import GrainStatistics, Seeds, grain_labels, grain_statistics, hard_core_seeds, label_image
from .materials import Anisotropic, Cubic, Isotropic, Material, MaterialError, Orthotropic
from .library import material
from .scene import Homogeneous, Laminate, Phase, Scene, Voxels, homogeneous, laminate, voxels

__all__ = [
    "VcpmError", "InputError", "ConvergenceError", "tensors", "estimates", "periodic", "Material",
    "MaterialError", "Isotropic", "Cubic", "Orthotropic", "Anisotropic", "library", "material", "Phase",
    "Scene", "Homogeneous", "Laminate", "Voxels", "homogeneous", "laminate", "voxels", "bounds",
    "phase_stiffnesses", "orientations", "TwoPointCorrelation", "RVESizeCheck",
    "two_point_correlation_image", "two_point_correlation_bf", "percus_yevick_s2",
    "percus_yevick_structure_factor", "penetrable_spheres_s2", "rve_size_criterion", "CUBIC_SYMMETRY",
    "random_orientations", "textured_orientations", "random_angles_2d", "textured_angles_2d",
    "misorientation_angles", "misorientation_statistics", "Packing", "PackingError", "pack_spheres",
    "packing_from_arrays", "find_overlaps", "voxelize_spheres", "Spheres", "spheres",
    "two_point_correlation", "nearest_neighbour_distance", "CompositeError", "Polycrystal",
    "polycrystal", "TEXTURE_KEYS", "GenerationError", "Seeds", "GrainStatistics", "hard_core_seeds",
    "grain_labels", "label_image", "grain_statistics"
]
