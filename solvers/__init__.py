"""Solvers: stiffness operators, preconditioners, static solves and homogenization."""

from rve.errors import InputError, VcpmError

from .errors import ConvergenceError, SolverInputError
from .explicit import (ExplicitState, RelaxInfo, adaptive_relaxation, kinetic_damping, particle_masses, relax,
                       stable_time_step, verlet)
from .homogenize import BOUNDARY_CONDITIONS, Homogenization, homogenize, isotropic_part, young_poisson
from .convergence import observed_order, richardson
from .extrapolate import Extrapolation, homogenize_extrapolated, lattice_moduli
from .grain_preconditioner import GrainAMGPreconditioner, auxiliary_matrix
from . import fracture, loading
from .fracture import FractureResult, FractureSettings, FractureState
from .loading import LoadPath, shear, strain_path, stress_path, uniaxial_strain, uniaxial_stress
from .implicit import METHODS, PRECONDITIONERS, SolveInfo, solve
from .options import HomogenizeOptions, SolveOptions
from .operators import StiffnessOperator, assemble_stiffness
from .preconditioners import AMGPreconditioner, FFTPreconditioner, JacobiPreconditioner
from .spectral import (SPECTRAL_DISCRETIZATIONS, SpectralHomogenization, spectral_homogenize,
                       spectral_homogenize_scene, voxelize_scene)

__all__ = [
    "VcpmError", "InputError",
    "verlet", "kinetic_damping", "adaptive_relaxation", "relax", "particle_masses", "stable_time_step",
    "ExplicitState", "RelaxInfo",
    "ConvergenceError", "SolverInputError", "homogenize", "Homogenization", "BOUNDARY_CONDITIONS",
    "isotropic_part", "young_poisson", "solve", "SolveInfo", "SolveOptions", "HomogenizeOptions", "METHODS", "PRECONDITIONERS",
    "GrainAMGPreconditioner", "auxiliary_matrix", "StiffnessOperator", "assemble_stiffness", "FFTPreconditioner", "AMGPreconditioner", "JacobiPreconditioner",
    "fracture", "loading", "FractureResult", "FractureSettings", "FractureState", "LoadPath", "uniaxial_stress",
    "uniaxial_strain", "shear", "strain_path", "stress_path",
    "spectral_homogenize", "spectral_homogenize_scene", "voxelize_scene", "SpectralHomogenization",
    "SPECTRAL_DISCRETIZATIONS", "Extrapolation", "homogenize_extrapolated", "lattice_moduli", "richardson", "observed_order",
]
