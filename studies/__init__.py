"""Studies: study files run into a resumable store, reports, and the ``vcpm`` command line.

The package level holds what a user calls: load and run a study, load its store, write its
report, and register a computation or a report section. The study families and helpers are
reached by their modules (``studies.polycrystal``, ``studies.strength``, ``studies.composites``,
``studies.sweeps``, ``studies.store.Store``, ...).
"""

# the study families that register computations and report sections when imported
from . import strength  # noqa: F401 ('strength' computation and report section)
from .computations import register_computation
from .report import register_report_section, write_report
from .runners import run_study
from .spec import Study, load_study
from .store import load

__all__ = ["load_study", "Study", "run_study", "load", "write_report", "register_computation",
           "register_report_section"]
