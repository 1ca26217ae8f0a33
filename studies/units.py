"""Units of study columns: SI in every record and store (the unit in the key name, ``_Pa``,
``_J``, ``_J_m3``, ``_s``), GPa and MPa only at the presentation edge (reports, figures, printed
tables).

:func:`display_name` and :func:`display_frame` give the presentation form of SI columns: a stress
of a strength run (``strength_Pa``, ``first_break_Pa``, ``curve_stress_Pa``) in MPa, every other
``_Pa`` column (moduli, stiffness entries and arrays, bounds, limits) in GPa. :func:`si_name`
reads a name given in a presentation unit (the GPa names of study files before SI columns,
``K_GPa``) as its SI column and the factor to it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["GPA", "MPA", "STRESS_PREFIXES", "display_name", "display_unit", "display_frame", "to_display",
           "si_name"]

GPA, MPA = 1e9, 1e6
#: SI columns shown in MPa: the stresses of strength runs (all other ``_Pa`` columns in GPa).
STRESS_PREFIXES = ("strength", "first_break", "curve_stress")


def display_unit(column: str) -> tuple[str, float] | None:
    """(unit, factor) a ``_Pa`` column is shown in (``('GPa', 1e9)``); None for any other column."""
    if not column.endswith("_Pa"):
        return None
    return ("MPa", MPA) if column.startswith(STRESS_PREFIXES) else ("GPa", GPA)


def display_name(column: str) -> str:
    """``K_Pa`` -> ``K_GPa``, ``strength_Pa`` -> ``strength_MPa``; other names unchanged."""
    unit = display_unit(column)
    return column if unit is None else f"{column[:-3]}_{unit[0]}"


def to_display(column: str, value):
    """``value`` of SI column ``column`` in its presentation unit (scalars and arrays)."""
    unit = display_unit(column)
    if unit is None or value is None:
        return value
    if isinstance(value, np.ndarray):
        return value / unit[1]
    if isinstance(value, list):  # nested lists of numbers (the C of ``polycrystal.resolution``)
        return (np.asarray(value, float) / unit[1]).tolist()
    if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
        return float(value) / unit[1]
    return value


def display_frame(df):
    """A copy of ``df`` with every ``_Pa`` column in its presentation unit and name (a column
    whose presentation name is taken already, e.g. by an old GPa column, is left as it is)."""
    out = df.copy()
    renames = {}
    for c in df.columns:
        name = display_name(c) if isinstance(c, str) else c
        if name == c or name in df.columns:
            continue
        out[c] = [to_display(c, v) for v in df[c]] if df[c].dtype == object else df[c] / display_unit(c)[1]
        renames[c] = name
    return out.rename(columns=renames)


def si_name(name: str) -> tuple[str, float]:
    """The SI column of a name in a presentation unit and the factor to it: ``K_GPa`` ->
    ``('K_Pa', 1e9)``, ``strength_MPa`` -> ``('strength_Pa', 1e6)``; any other name ``(name, 1.0)``."""
    for suffix, factor in (("_GPa", GPA), ("_MPa", MPA)):
        if name.endswith(suffix):
            return name[: -len(suffix)] + "_Pa", factor
    return name, 1.0
