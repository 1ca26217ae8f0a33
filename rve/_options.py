"""One way to build an option object from what a user or a file gives: None, the object itself, or
a mapping of its fields (unknown keys refused with the closest valid one, never ignored).

Every layer owns its frozen option dataclasses (``lattice.GrainBoundaries``,
``solvers.HomogenizeOptions``, ``solvers.fracture.FractureSettings``); scene files, study files and
the command line build them through :func:`from_mapping`, so the defaults live in one place: the
dataclass.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from difflib import get_close_matches

from .errors import InputError

__all__ = ["from_mapping", "to_mapping"]


def from_mapping(cls, value, *, name: str | None = None, error=InputError):
    """``cls`` from None (its defaults), an instance of ``cls``, or a mapping of its fields.

    Raises ``error`` (an ``InputError`` by default) naming unknown keys with the closest valid one,
    and ``TypeError`` for anything else; the dataclass checks the values.
    """
    label = name or cls.__name__
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, Mapping):
        valid = [f.name for f in dataclasses.fields(cls) if f.init]
        unknown = [k for k in value if k not in valid]
        if unknown:
            hints = [f" (did you mean {m[0]!r}?)" if (m := get_close_matches(str(k), valid, 1)) else ""
                     for k in unknown]
            raise error(f"unknown {label} option(s) " + ", ".join(f"{k!r}{h}" for k, h in zip(unknown, hints))
                        + f"; valid: {', '.join(valid)}.")
        return cls(**value)
    raise TypeError(f"`{label}` must be a {cls.__name__}, a mapping of its fields or None; got {type(value).__name__}.")


def to_mapping(obj) -> dict:
    """The fields of the option object ``obj`` as a plain dict (what :func:`from_mapping` reads back)."""
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if f.init}
