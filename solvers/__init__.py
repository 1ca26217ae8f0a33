"""Solvers: static solves, homogenization, extrapolation, fracture and the continuum reference.

The package level holds what a user calls: ``homogenize`` and its options, ``solve``, the
two-resolution extrapolation and the Richardson limit, the ``fracture`` package with the load
path constructors, and the spectral continuum reference. Everything else is reached by its
module (``solvers.homogenize.Homogenization``, ``solvers.options.METHODS``,
``solvers.constraints.BOUNDARY_CONDITIONS``, ``solvers.preconditioners``, ``solvers.operators``,
``solvers.explicit``, ``solvers.loading.LoadPath``, ...); errors come from ``rve.errors``.
"""

from . import fracture
from .convergence import observed_order, richardson
from .extrapolate import homogenize_extrapolated
from .homogenize import homogenize
from .implicit import solve
from .loading import shear, strain_path, stress_path, uniaxial_strain, uniaxial_stress
from .options import HomogenizeOptions, SolveOptions
from .spectral import spectral_homogenize, spectral_homogenize_scene

__all__ = [
    "homogenize", "HomogenizeOptions", "solve", "SolveOptions",
    "homogenize_extrapolated", "richardson", "observed_order",
    "fracture", "uniaxial_stress", "uniaxial_strain", "shear", "strain_path", "stress_path",
    "spectral_homogenize", "spectral_homogenize_scene",
]
