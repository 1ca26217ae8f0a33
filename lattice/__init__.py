"""Lattice engine: structures, calibration of bond parameters, and discretization of scenes.

``discretize(scene, structure, cells)`` -> ``ParticleModel`` (immutable topology and parameters,
with a typed ``report`` of the build and, on one global lattice, its ``embedding``); the state
drivers change lives beside it (``BondState``, ``MechanicalState``; ``lattice.state``).

The package level holds what a user calls: ``discretize`` and its grain-boundary options, the
calibration, the memory estimate, the evaluator, the failure criteria and the warnings a build
or a solve may give. Everything else is reached by its module (``lattice.model.ParticleModel``,
``lattice.build.lattice_plan``, ``lattice.options.INTERFACE_RULES``, ``lattice.report``,
``lattice.state``, ...); materials come from ``rve`` and errors from ``rve.errors``.
"""

from .build import discretize
from .calibration import calibrate, calibrate_directions
from .energy import Evaluator
from .failure import CriticalForce, CriticalStretch, FailureCriteria, TensileStrength, Weibull
from .gb_balance import BoundaryBalanceWarning
from .memory import estimate_memory
from .one_lattice import BoxStretchWarning
from .options import GrainBoundaries
from .references import BoundsWarning

__all__ = [
    "discretize", "GrainBoundaries", "calibrate", "calibrate_directions", "estimate_memory", "Evaluator",
    "CriticalStretch", "CriticalForce", "TensileStrength", "Weibull", "FailureCriteria",
    "BoundsWarning", "BoxStretchWarning", "BoundaryBalanceWarning",
]
