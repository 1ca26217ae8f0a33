"""Study files (the names of ``studies.spec``, ``studies.computations`` and ``studies.runners``).

A study is a scene template, axes and computations, run case by case into a store; the format
is described in :mod:`studies.spec`. This module keeps ``from studies.study import X`` working:

- :mod:`studies.spec`: the study file, its options and cases, case keys;
- :mod:`studies.migrations`: the versioned case-key migrations;
- :mod:`studies.computations`: the computation registry and the built-in computations;
- :mod:`studies.runners`: one case, the serial and Dask drivers;
- :mod:`studies.provenance`: the vcpm version and the facts of the process.
"""

from __future__ import annotations

from .computations import (
    RESULT_NAMES,
    CaseContext,
    Computation,
    computations,
    register_computation,
)
from .runners import SchedulerError, execute_case, run_study
from .spec import Axis, Case, LatticeOptions, SolverOptions, Study, StudyError, load_study

__all__ = [
    "Study",
    "Axis",
    "Case",
    "CaseContext",
    "Computation",
    "LatticeOptions",
    "SolverOptions",
    "StudyError",
    "SchedulerError",
    "load_study",
    "register_computation",
    "computations",
    "run_study",
    "execute_case",
    "RESULT_NAMES",
]
