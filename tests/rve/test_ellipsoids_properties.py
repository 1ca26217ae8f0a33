"""Property-based tests of ``rve.ellipsoids`` (hypothesis, derandomized).

Valid draws (fraction, count, aspect ratio, shape, orientation, polydispersity, box) must give a
scene at exactly the requested fraction, with the requested orientation tensor, no overlaps
(the kernels' contact room >= 1) and inclusion centres in phase 1; invalid draws of one argument
must raise a ValueError or TypeError naming that argument, and nothing else.
"""

from __future__ import annotations

import math

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

import rve
from rve.ellipsoids import EllipsoidError

from .. import corruptions as bad

MATRIX = rve.Isotropic(E=70e9, nu=0.3)
FIBRE = rve.Isotropic(E=450e9, nu=0.17)
SETTINGS = settings(max_examples=40, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow])
VALID = settings(SETTINGS, max_examples=8)  # each example packs 40-80 inclusions

ORIENTATIONS = st.one_of(
    st.sampled_from(["random", "aligned"]),
    st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: np.linalg.norm(v) > 0.1),
    st.lists(st.floats(0.05, 1.0), min_size=3, max_size=3).map(lambda w: np.diag(np.array(w) / np.sum(w))),
)


@st.composite
def valid_args(draw):
    shape = draw(st.sampled_from(["ellipsoid", "cylinder"]))
    lo = 1.0 if shape == "cylinder" else 0.3
    return dict(volume_fraction=draw(st.floats(0.02, 0.2)), n=draw(st.integers(40, 80)),
                aspect_ratio=draw(st.floats(lo, 3.0)), shape=shape, orientation=draw(ORIENTATIONS),
                polydispersity=draw(st.sampled_from([None, 0.1])), seed=draw(st.integers(0, 5)),
                box=draw(st.sampled_from([1.0, [1.0, 1.1, 1.2]])))


@VALID
@given(valid_args())
def test_valid_arguments_give_the_requested_scene(kw):
    s = rve.ellipsoids(matrix=MATRIX, inclusion=FIBRE, **kw)
    assert s.volume_fraction == pytest.approx(kw["volume_fraction"], rel=1e-12)
    assert s.packing.info["min_contact"] >= 1.0
    o = kw["orientation"]
    if isinstance(o, str):
        target = np.eye(3) / 3 if o == "random" else np.diag([0.0, 0.0, 1.0])
    elif np.shape(o) == (3,):
        d = np.asarray(o) / np.linalg.norm(o)
        target = np.outer(d, d)
    else:
        target = o
    assert np.abs(s.orientation_tensor - target).max() < 1e-10
    assert np.all(s.phase_at(s.packing.centers) == 1)
    assert s.aspect_ratio == pytest.approx(kw["aspect_ratio"], rel=1e-9)


BAD = {
    "volume_fraction": st.one_of(bad.real(lo=0.0, hi=0.74, lo_open=True, hi_open=True), st.just(0.0)),
    "n": st.one_of(st.integers(max_value=0), st.floats(1.5, 3.5), bad.TEXT, st.none()),
    "aspect_ratio": st.one_of(st.floats(-5, 0), bad.NONFINITE, st.floats(1e4, 1e6), bad.TEXT),
    "shape": st.one_of(bad.TEXT.filter(lambda t: t not in ("ellipsoid", "cylinder")), st.integers()),
    "orientation": st.one_of(bad.TEXT.filter(lambda t: t not in ("random", "aligned")), st.just(np.zeros(3)),
                             st.just(np.eye(3)), st.just([[1.0, 2.0], [3.0]]), st.just(np.full((3, 3), math.nan))),
    "polydispersity": st.one_of(st.floats(1.01, 10), st.floats(-1, -0.01), st.just([1.0, 2.0])),
    "min_gap": st.one_of(st.floats(-1, -1e-6), bad.NONFINITE, bad.TEXT),
    "seed": st.one_of(st.integers(max_value=-1), st.floats(0.5, 2.5), bad.TEXT),
    "box": st.one_of(st.floats(-1, 0), st.just([1.0, 1.0]), bad.NONFINITE),
}


@SETTINGS
@given(st.sampled_from(sorted(BAD)).flatmap(lambda k: st.tuples(st.just(k), BAD[k])))
def test_one_invalid_argument_raises_a_clear_error(case):
    key, value = case
    kw = dict(volume_fraction=0.1, n=40, aspect_ratio=2.0) | {key: value}
    with pytest.raises((ValueError, TypeError)) as info:
        rve.ellipsoids(matrix=MATRIX, inclusion=FIBRE, **kw)
    msg = str(info.value)
    assert key in msg or (key == "volume_fraction" and "fraction" in msg), msg
    assert "\n" not in msg
    if isinstance(info.value, ValueError):  # every value error is one of rve.errors
        assert isinstance(info.value, (EllipsoidError, rve.errors.InputError)), type(info.value)
