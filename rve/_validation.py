"""Small shared validators: ``as_*`` coerce and return (the PyVista check/validate split).

Each takes the argument's ``name`` so that messages read "`n` must be an integer; got 'a'.".
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from .errors import InputError

__all__ = ["readonly_copy", "as_int", "as_real", "as_real_array", "as_dim", "as_box", "as_seed"]


def readonly_copy(a, dtype=None) -> np.ndarray:
    """A read-only copy of ``a`` (for the arrays of frozen dataclasses)."""
    out = np.array(a, dtype=dtype, copy=True)
    out.setflags(write=False)
    return out


def as_int(value, name: str, minimum: int | None = None) -> int:
    """An integer (not a bool), optionally ``>= minimum``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"`{name}` must be an integer; got {type(value).__name__} {value!r}.")
    v = int(value)
    if minimum is not None and v < minimum:
        raise ValueError(f"`{name}` must be >= {minimum}; got {v}.")
    return v


def as_real(value, name: str, error: type[ValueError] = ValueError, largest: float | None = None) -> float:
    """A finite real number (not a bool); with ``largest``, at most that in magnitude.

    Out-of-range values raise ``error`` (a ``ValueError`` subclass such as ``MaterialError``).
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"`{name}` must be a real number; got {type(value).__name__} {value!r}.")
    try:
        v = float(value)
    except OverflowError:  # a Python int beyond the float range
        if largest is not None:
            raise error(f"`{name}` must be at most {largest:.0e} in magnitude; got {value}.") from None
        raise error(f"`{name}` must be finite; got an integer of {len(str(abs(value)))} digits.") from None
    if not math.isfinite(v):
        raise error(f"`{name}` must be finite; got {v}.")
    return v


def as_dim(dim) -> int:
    """2 or 3."""
    if isinstance(dim, bool) or not isinstance(dim, numbers.Integral) or int(dim) not in (2, 3):
        raise ValueError(f"`dim` must be 2 or 3; got {dim!r}.")
    return int(dim)


def _holds_bool(seq) -> bool:
    """True if a (nested) list holds a bool, which numpy would silently turn into 0.0 / 1.0."""
    return any(isinstance(v, (bool, np.bool_)) or (isinstance(v, (list, tuple)) and _holds_bool(v)) for v in seq)


def as_real_array(value, name: str, *, finite: bool = True) -> np.ndarray:
    """A float64 array from real numbers only: no strings, bools, objects or ragged nesting.

    ``np.asarray(value, dtype=float)`` alone would accept ``"2"`` and ``True`` and raise numpy's
    own messages for ragged lists; this names the argument instead.
    """
    if isinstance(value, (list, tuple)) and _holds_bool(value):
        raise TypeError(f"`{name}` must hold real numbers; got a bool in {value!r}.")
    try:
        a = np.asarray(value)
    except (TypeError, ValueError):  # ragged nesting
        raise TypeError(f"`{name}` must be a number or a regular array of numbers; got {value!r}.") from None
    if a.dtype.kind not in "iuf":
        raise TypeError(
            f"`{name}` must be a real number or an array of real numbers; got {type(value).__name__} {value!r}."
        )
    a = a.astype(np.float64)
    if finite and not np.all(np.isfinite(a)):
        raise ValueError(f"`{name}` must be finite; got {a.tolist()}.")
    return a


def as_box(value, dim: int, name: str = "box") -> np.ndarray:
    """Positive finite edge lengths, a scalar broadcast to ``dim`` axes; read-only array.

    The volume (area) must be a finite positive float too: ``1e300`` edges would overflow it.
    """
    b = as_real_array(value, name, finite=False)
    if b.ndim == 0:
        b = np.full(dim, float(b))
    if b.shape != (dim,):
        raise ValueError(f"`{name}` must be a scalar or have shape ({dim},); got shape {b.shape}.")
    if not np.all(np.isfinite(b)) or np.any(b <= 0):
        raise ValueError(f"`{name}` edges must be finite and > 0; got {b.tolist()}.")
    vol = math.prod(b.tolist())
    if not (math.isfinite(vol) and vol > 0):
        raise ValueError(
            f"`{name}` edges {b.tolist()} give a volume of {vol} that is not a finite positive float; "
            "give the edges in metres at a representable scale."
        )
    b = b.copy()
    b.setflags(write=False)
    return b


def as_seed(seed) -> int:
    """A non-negative integer seed: the one check of every generator (a non-integer is a
    ``TypeError``, a negative integer an ``InputError``, a ``ValueError``)."""
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"`seed` must be a non-negative integer (explicit seeds only); got {type(seed).__name__} "
                        f"{seed!r}.")
    if seed < 0:
        raise InputError(f"`seed` must be a non-negative integer; got {seed!r}. Use 0, 1, 2, ... (numpy.random."
                         "default_rng seeds).")
    return int(seed)
