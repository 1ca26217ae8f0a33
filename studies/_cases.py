"""Typed study cases: frozen dataclasses built from dicts that refuse unknown or missing keys.

Every study's ``run_case(params)`` takes one of these (or the dict it is built from), so a typo in a
sweep axis is an error naming the valid keys instead of a silently used default.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping
from dataclasses import MISSING, fields

__all__ = ["case_from_mapping", "check_positive_int", "check_choice"]


def case_from_mapping(cls, params, error: type[Exception], what: str):
    """``cls(**params)`` after refusing unknown and missing keys (``error`` names them and the valid ones).

    ``params`` may already be a ``cls`` (returned as is); ``what`` names the case in messages
    (``"composite case"``).
    """
    if isinstance(params, cls):
        return params
    if not isinstance(params, Mapping):
        raise TypeError(f"`params` must be a {cls.__name__} or a dict; got {type(params).__name__}.")
    valid = [f.name for f in fields(cls)]
    unknown = sorted(set(params) - set(valid))
    if unknown:
        raise error(f"{what} has unknown keys {unknown}; valid keys are {valid}.")
    missing = [f.name for f in fields(cls)
               if f.default is MISSING and f.default_factory is MISSING and f.name not in params]
    if missing:
        raise error(f"{what} needs {', '.join(f'`{m}`' for m in missing)}; valid keys are {valid}.")
    return cls(**params)


def check_positive_int(case, names, error: type[Exception]) -> None:
    """Refuse fields of ``case`` that are not positive integers (bools refused)."""
    for name in names:
        v = getattr(case, name)
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < 1:
            raise error(f"`{name}` must be a positive integer; got {v!r}.")


def check_choice(value, name: str, options, error: type[Exception]) -> None:
    """Refuse ``value`` unless it is one of ``options``."""
    if value not in options:
        raise error(f"`{name}` must be one of {', '.join(map(repr, options))}; got {value!r}.")
