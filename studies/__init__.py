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
from .sweeps import grid, sweep

__all__ = [
    "grid", "sweep", "polycrystal", "run_composite_case", "validation_study", "validation_summary",
    "dilute_study", "interface_study", "inclusion_property_study", "richardson", "strength",
]
