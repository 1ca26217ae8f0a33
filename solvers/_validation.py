"""Small validators of the solver options and load paths: ``as_*`` coerce and return.

Each takes the argument's ``name`` and raises ``TypeError`` for a wrong type (bools and strings
are never numbers) or ``InputError`` (a ``ValueError``) for a wrong value, with the message
"`name` must ...; got ...".
"""

from __future__ import annotations

import math
import numbers
from difflib import get_close_matches

import numpy as np

from rve._validation import as_real_array
from rve.errors import InputError

__all__ = ["as_choice", "as_finite", "as_real_in", "as_count", "as_flag", "as_vector"]


def as_choice(value, name: str, options) -> str:
    """One of the strings ``options``; a near miss gets a "did you mean"."""
    options = tuple(options)
    if isinstance(value, str) and value in options:
        return value
    hint = ""
    if isinstance(value, str) and (close := get_close_matches(value, options, 1, 0.6)):
        hint = f" Did you mean {close[0]!r}?"
    raise InputError(f"`{name}` must be one of {', '.join(map(repr, options))}; got {value!r}.{hint}")


def _real(value, name: str) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"`{name}` must be a real number; got {type(value).__name__} {value!r}.")
    try:
        return float(value)
    except OverflowError:  # a Python int beyond the float range
        raise InputError(f"`{name}` must be finite; got an integer of {len(str(abs(value)))} digits.") from None


def as_finite(value, name: str) -> float:
    """A finite real number (not a bool, a string or a sequence)."""
    v = _real(value, name)
    if not math.isfinite(v):
        raise InputError(f"`{name}` must be a finite number; got {v!r}.")
    return v


def as_real_in(value, name: str, lo: float, hi: float = math.inf, *, lo_closed: bool = False) -> float:
    """A finite real number in ``(lo, hi)`` (``[lo, hi)`` with ``lo_closed``)."""
    v = _real(value, name)
    above = v >= lo if lo_closed else v > lo
    if not (math.isfinite(v) and above and v < hi):
        left = "[" if lo_closed else "("
        interval = f"> {lo:g}" if hi == math.inf and not lo_closed else (
            f">= {lo:g}" if hi == math.inf else f"in {left}{lo:g}, {hi:g})")
        raise InputError(f"`{name}` must be a finite number {interval}; got {v!r}.")
    return v


def as_count(value, name: str, minimum: int = 1) -> int:
    """An integer (not a bool) ``>= minimum``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise TypeError(f"`{name}` must be an integer >= {minimum}; got {type(value).__name__} {value!r}.")
    if value < minimum:
        raise InputError(f"`{name}` must be an integer >= {minimum}; got {int(value)}.")
    return int(value)


def as_flag(value, name: str) -> bool:
    """``True`` or ``False`` (numpy bools too); ``1``, ``'yes'`` and ``None`` are refused."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"`{name}` must be True or False; got {type(value).__name__} {value!r}.")
    return bool(value)


def as_vector(value, name: str, size: int | None = None) -> np.ndarray:
    """A 1-D float64 array of finite real numbers (``size`` entries if given)."""
    a = as_real_array(value, name, finite=False)
    if a.ndim != 1 or (size is not None and a.size != size):
        want = "be a 1-D sequence of numbers" if size is None else f"have {size} components (a 1-D sequence)"
        raise InputError(f"`{name}` must {want}; got shape {a.shape}.")
    if not np.all(np.isfinite(a)):
        raise InputError(f"`{name}` must be finite; got {a.tolist()}.")
    return a
