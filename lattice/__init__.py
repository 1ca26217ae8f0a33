"""Lattice engine: structures, calibration of bond parameters, and discretization of scenes."""

from rve.errors import ConvergenceError, InputError, VcpmError
from rve.materials import Anisotropic, Cubic, Isotropic, Material, MaterialError, Orthotropic

from .build import INTERFACE_RULES, ModelTooLargeError, discretize, estimate_memory
from .calibration import BondParameters, CalibrationError, bloch_eigenvalues, calibrate, stiffness_from_bonds
from .gb_balance import BalanceError, affine_balance, hydrostatic_balance
from .grains import AFFINE_GAP, AFFINE_MAX_POISSON, DEFAULT_GB_THRESHOLD, GB_COMPENSATIONS, GB_RULES, bond_cutoffs, discretize_grains, estimate_grain_memory
from .energy import Evaluator, affine_matrix
from .failure import (CriticalForce, CriticalStretch, FailureCriteria, TensileStrength, Weibull, bond_thresholds,
                      calibrate_threshold)
from .model import ParticleModel
from .state import BondState, Connectivity, MechanicalState, connectivity, effective_parameters
from .structures import STRUCTURES, Structure, get_structure

__all__ = [
    "VcpmError", "InputError", "ConvergenceError",
    "Isotropic", "Cubic", "Orthotropic", "Anisotropic", "Material", "MaterialError",
    "discretize", "estimate_memory", "ModelTooLargeError", "INTERFACE_RULES",
    "calibrate", "stiffness_from_bonds", "bloch_eigenvalues", "BondParameters", "CalibrationError",
    "discretize_grains", "estimate_grain_memory", "bond_cutoffs", "GB_RULES", "GB_COMPENSATIONS", "DEFAULT_GB_THRESHOLD",
    "AFFINE_GAP", "AFFINE_MAX_POISSON", "BalanceError", "affine_balance", "hydrostatic_balance", "Evaluator", "affine_matrix", "ParticleModel", "BondState", "MechanicalState", "Connectivity", "connectivity", "effective_parameters", "STRUCTURES", "Structure", "get_structure",
    "CriticalStretch", "CriticalForce", "TensileStrength", "Weibull", "FailureCriteria", "bond_thresholds", "calibrate_threshold",
]
