"""Hypothesis strategies of *invalid* values, by the kind of argument they corrupt.

Every strategy here yields only values that the argument must refuse (wrong types, NaN and
infinities, negative or huge numbers, empty lists, unknown names), so a property can demand an
error for each draw. ``file_safe=True`` restricts them to what TOML and JSON can hold.
"""

from __future__ import annotations

import math
import re

import hypothesis.strategies as st

NONFINITE = st.sampled_from([math.nan, math.inf, -math.inf])
TEXT = st.text(alphabet="abcxyz019 ._-", max_size=6)
_DICT = st.dictionaries(st.sampled_from(["a", "x", "type"]), st.integers(-3, 3), max_size=2)
_WRONG_CONTAINERS = st.one_of(_DICT, st.lists(TEXT, max_size=2))


def _not_number(extra=()):
    """Values that are not a real number: text, bools, tables and lists of text."""
    return st.one_of(TEXT, st.booleans(), _WRONG_CONTAINERS, *extra)


def real(*, lo=None, hi=None, lo_open=False, hi_open=False, huge_ok=False, lists_ok=False):
    """Invalid values for a real scalar in ``[lo, hi]`` (None: unbounded; ``*_open``: bound excluded).

    ``huge_ok``: values above 1e31 are valid (else they are drawn as invalid moduli);
    ``lists_ok``: lists of numbers are valid (box edges per axis).
    """
    out = [_not_number(), NONFINITE]
    if not lists_ok:
        out.append(st.lists(st.floats(0.1, 1.0), min_size=1, max_size=3))
    if lo is not None:
        below = st.floats(max_value=lo, exclude_max=not lo_open, allow_nan=False, allow_infinity=False)
        out.append(below.filter(lambda v: v < lo or (lo_open and v == lo)))
    if hi is not None:
        above = st.floats(min_value=hi, exclude_min=not hi_open, allow_nan=False, allow_infinity=False)
        out.append(above.filter(lambda v: v > hi or (hi_open and v == hi)))
    elif not huge_ok:
        out.append(st.floats(min_value=1e31, max_value=1e308))
    return st.one_of(*out)


def box(dim: int):
    """Invalid box edges: non-positive, non-finite, wrong counts, text, a volume that overflows."""
    return st.one_of(
        real(lo=0.0, lo_open=True, huge_ok=True, lists_ok=True),
        st.integers(0, 5).filter(lambda k: k not in (1, dim)).flatmap(lambda k: st.lists(st.floats(0.5, 2), min_size=k, max_size=k)),
        st.lists(st.floats(max_value=0.0), min_size=dim, max_size=dim),
        st.just([1e200] * dim), st.just(1e300),
    )


def integer(*, lo=None, hi=None):
    """Invalid values for an integer in ``[lo, hi]``: non-integers (floats too), bools, out of range."""
    out = [_not_number(), NONFINITE, st.floats(-1e6, 1e6).filter(lambda v: v != int(v)), st.just(3.0),
           st.lists(st.integers(1, 3), min_size=1, max_size=2)]
    if lo is not None:
        out.append(st.integers(max_value=lo - 1, min_value=lo - 10**6))
    if hi is not None:
        out.append(st.integers(min_value=hi + 1, max_value=hi + 10**12))
    return st.one_of(*out)


def choice(valid, *, ints_ok=False):
    """Invalid values for an argument that takes one of ``valid`` (strings, or ints with ``ints_ok``)."""
    valid = set(valid)
    bad_text = TEXT.filter(lambda s: s not in valid)
    out = [bad_text, st.booleans(), _WRONG_CONTAINERS, st.floats(-10, 10).filter(lambda v: v not in valid)]
    out.append(st.integers(-10, 10).filter(lambda v: v not in valid) if ints_ok else st.integers(-10, 10))
    return st.one_of(*out)


def name(valid):
    """Invalid material references: unknown names, numbers, bools, tables, lists of numbers."""
    valid = set(valid) | {"void"}
    return st.one_of(TEXT.filter(lambda s: s not in valid), st.integers(-5, 5), st.booleans(), _DICT,
                     st.lists(st.integers(0, 3), min_size=1, max_size=2))


def angles(n=3):
    """Invalid Bunge angles: wrong lengths, text, NaN and infinities inside."""
    ok = st.floats(-3.0, 3.0)
    bad_entry = st.one_of(NONFINITE, TEXT, st.booleans())
    wrong_len = st.integers(0, 5).filter(lambda k: k != n).flatmap(lambda k: st.lists(ok, min_size=k, max_size=k))
    with_bad = st.tuples(st.lists(ok, min_size=n - 1, max_size=n - 1), bad_entry).map(lambda t: [*t[0], t[1]])
    return st.one_of(wrong_len, with_bad, TEXT, st.booleans(), _DICT, NONFINITE)


def plies(material):
    """Invalid laminate ``plies`` lists whose valid material is ``material`` (a name in files, a
    Material object in Python)."""
    good = st.just([material, 0.5, 0.0])
    bad_fraction = real(lo=0.0, lo_open=True, hi=1.0)
    bad_angle = st.one_of(NONFINITE, TEXT, st.booleans(), _DICT)
    bad_ply = st.one_of(
        st.just([]), st.just([material]), st.tuples(name([material])).map(lambda t: [t[0], 0.5]),
        st.just([material, 0.5, 0.0, 1.0]), bad_fraction.map(lambda f: [material, f]),
        bad_angle.map(lambda a: [material, 0.5, a]), TEXT, st.integers(),
    )
    return st.one_of(
        st.just([]), TEXT, st.integers(), _DICT,
        st.tuples(good, bad_ply).map(list), st.tuples(bad_ply, good).map(list),
        st.floats(0.01, 0.49).map(lambda f: [[material, f], [material, f]]),  # fractions not summing to 1
    )


def names_key(message: str, key: str) -> bool:
    """Does ``message`` name ``key`` (as a word: `n` must not match inside other words)?"""
    return re.search(rf"(?<![A-Za-z0-9_]){re.escape(key)}(?![A-Za-z0-9_])", message) is not None


def expect_refusal(call, name: str, what: str, value) -> None:
    """``call()`` must raise one ``ValueError`` / ``TypeError`` whose message names ``name``; any other
    exception, or none, fails the test (``what`` names the function in the message, ``value`` the
    corrupted value)."""
    import pytest

    try:
        call()
    except (ValueError, TypeError) as exc:
        assert names_key(str(exc), name), f"{what}: message does not name `{name}`: {exc}"
        return
    except Exception as exc:  # noqa: BLE001 - the property is that nothing else escapes
        pytest.fail(f"{what}: {type(exc).__name__} (not a ValueError/TypeError) for `{name}` = {value!r}: {exc}")
    pytest.fail(f"{what} accepted a corrupted `{name}`: {value!r}")
