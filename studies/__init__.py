"""Studies: sweeps to pandas tables, bound comparisons, speed-versus-error reports, the CLI."""

from . import polycrystal
from .composites import (
    dilute_study,
    inclusion_property_study,
    interface_study,
    richardson,
    run_composite_case,
    validation_study,
    validation_summary,
)
from . import strength
from .report import register_report_section, write_report
from .store import Store, StoreCorruptError, StoreError, StoreVersionError, load
from .computations import register_computation
from .runners import run_study
from .spec import Study, StudyError, load_study
from .sweeps import grid, sweep

__all__ = [
    "grid", "sweep", "polycrystal", "run_composite_case", "validation_study", "validation_summary",
    "dilute_study", "interface_study", "inclusion_property_study", "richardson", "strength",
    "run_study", "load", "load_study", "Study", "StudyError", "register_computation", "write_report",
    "register_report_section", "Store", "StoreError", "StoreCorruptError", "StoreVersionError",
]
