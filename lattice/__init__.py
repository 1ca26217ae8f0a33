"""Lattice engine: structures, calibration of bond parameters, and discretization of scenes.

``discretize(scene, structure, cells)`` -> ``ParticleModel`` (immutable topology and parameters,
with a typed ``report`` of the build and, on one global lattice, its ``embedding``); the state
drivers change lives beside it (``BondState``, ``MechanicalState``; ``lattice.state``).
"""

from rve.errors import ConvergenceError, InputError, VcpmError
from rve.materials import Anisotropic, Cubic, Isotropic, Material, MaterialError, Orthotropic

from .build import (BoxStretchWarning, discretize, discretize_global_grains, discretize_grains, lattice_plan,
                    perfect_lattice)
from .calibration import (BondParameters, CalibrationError, bloch_eigenvalues, calibrate, calibrate_directions,
                          stiffness_from_bonds)
from .energy import Evaluator, affine_matrix, boundary_line_form
from .gb_balance import BalanceError, BoundaryBalanceWarning, affine_balance, hydrostatic_balance
from .grains import AFFINE_GAP, AFFINE_MAX_POISSON, bond_cutoffs
from .failure import (CriticalForce, CriticalStretch, FailureCriteria, TensileStrength, Weibull, bond_thresholds,
                      calibrate_threshold)
from .memory import ModelTooLargeError, estimate_grain_memory, estimate_memory
from .model import (BOND_BULK, BOND_GRAIN_BOUNDARY, BOND_INTERFACE, BOND_KINDS, BoundaryLines, LatticeEmbedding,
                    ParticleModel)
from .options import DEFAULT_GB_THRESHOLD, GB_COMPENSATIONS, GB_RULES, GRAIN_LATTICES, INTERFACE_RULES, GrainBoundaries
from .references import BoundsCheck, BoundsWarning, ModelBounds
from .report import BuildReport, GlobalGrainsReport, InterfaceReport, LatticeReport, RotatedGrainsReport
from .state import BondState, Connectivity, MechanicalState, connectivity, effective_parameters
from .structures import STRUCTURES, Structure, get_structure

__all__ = [
    "VcpmError", "InputError", "ConvergenceError",
    "Isotropic", "Cubic", "Orthotropic", "Anisotropic", "Material", "MaterialError",
    "discretize", "discretize_grains", "discretize_global_grains", "GRAIN_LATTICES", "lattice_plan", "perfect_lattice", "GrainBoundaries", "INTERFACE_RULES",
    "GB_RULES", "GB_COMPENSATIONS", "DEFAULT_GB_THRESHOLD", "AFFINE_GAP", "AFFINE_MAX_POISSON", "bond_cutoffs",
    "estimate_memory", "estimate_grain_memory", "ModelTooLargeError",
    "calibrate", "calibrate_directions", "stiffness_from_bonds", "bloch_eigenvalues", "BondParameters", "CalibrationError",
    "BalanceError", "BoundaryBalanceWarning", "affine_balance", "hydrostatic_balance",
    "Evaluator", "affine_matrix",
    "ParticleModel", "LatticeEmbedding", "BoundaryLines", "boundary_line_form", "BOND_KINDS", "BOND_BULK", "BOND_INTERFACE", "BOND_GRAIN_BOUNDARY",
    "BuildReport", "LatticeReport", "InterfaceReport", "RotatedGrainsReport", "GlobalGrainsReport", "ModelBounds", "BoundsCheck", "BoundsWarning",
    "BoxStretchWarning",
    "BondState", "MechanicalState", "Connectivity", "connectivity", "effective_parameters",
    "STRUCTURES", "Structure", "get_structure",
    "CriticalStretch", "CriticalForce", "TensileStrength", "Weibull", "FailureCriteria", "bond_thresholds", "calibrate_threshold",
]
