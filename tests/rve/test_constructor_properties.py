"""Property-based tests of the public constructors (hypothesis, derandomized).

``rve.homogeneous``, ``rve.laminate``, ``rve.voxels``, ``rve.spheres``, ``rve.polycrystal`` and the
materials get one corrupted argument at a time (wrong types, None, NaN, infinities, negative and
huge numbers, empty or ragged lists, wrong shapes, unknown choices). Each call must raise a
ValueError or TypeError that names the argument, and nothing else (no KeyError, IndexError,
AttributeError, numpy or overflow errors). Only scenes are built (no discretization), small.
"""

from __future__ import annotations

import math

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

import rve
from rve.packing import MAX_SPHERES
from rve.polycrystal import MAX_GRAINS

from .. import corruptions as bad

SETTINGS = settings(max_examples=500, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow])

ISO = rve.Isotropic(E=70e9, nu=0.3)
STIFF = rve.Isotropic(E=450e9, nu=0.17)
W = rve.Cubic(C11=522.4e9, C12=204.4e9, C44=160.6e9)
PLY = dict(E1=140e9, E2=10e9, E3=10e9, nu12=0.3, nu13=0.3, nu23=0.45, G12=5e9, G13=5e9, G23=3.4e9)
C_ISO = rve.tensors.isotropic_stiffness(70e9, 0.3)
LABELS = np.array([[0, 1], [1, 0]])

#: Python-only invalid values for arguments that do not accept None.
PY_ONLY = st.one_of(st.none(), st.just(object()), st.complex_numbers(max_magnitude=10, allow_nan=False),
                    st.just(np.array(["a", "b"])))
NOT_A_MATERIAL = st.one_of(st.none(), st.just(object()), bad.TEXT, st.integers(), st.booleans(), bad.NONFINITE,
                           st.just({"E": 1.0}), st.just([[1.0, 2.0], [3.0]]), st.just([[1.0, 0.0], [0.0, -1.0]]))
MATRIX = st.one_of(
    bad.TEXT, st.just([[1.0, 2.0], [3.0]]), st.just(np.zeros((4, 4))), st.just(np.full((6, 6), np.nan)),
    st.just(np.triu(C_ISO)), st.just(-C_ISO), st.just(C_ISO * 1e30), st.just(C_ISO.astype(str)),
    st.just([[True] * 6] * 6), st.just(np.eye(6) * 1e-320),
)


def _ply_kwargs(name, value):
    return {**PLY, name: value}


TARGETS = [
    # materials
    (rve.Isotropic, {"E": 70e9, "nu": 0.3}, "E", bad.real(lo=0.0, lo_open=True)),
    (rve.Isotropic, {"E": 70e9, "nu": 0.3}, "nu", bad.real(lo=-1.0, lo_open=True, hi=0.5, hi_open=True)),
    (rve.Cubic, {"C11": 522.4e9, "C12": 204.4e9, "C44": 160.6e9}, "C11", bad.real(lo=204.4e9, lo_open=True)),
    (rve.Cubic, {"C11": 522.4e9, "C12": 204.4e9, "C44": 160.6e9}, "C12",
     bad.real(lo=-261.2e9, lo_open=True, hi=522.4e9, hi_open=True)),
    (rve.Cubic, {"C11": 522.4e9, "C12": 204.4e9, "C44": 160.6e9}, "C44", bad.real(lo=0.0, lo_open=True)),
    *[(rve.Orthotropic, PLY, k, bad.real(lo=0.0, lo_open=True)) for k in ("E1", "E2", "E3", "G12", "G13", "G23")],
    *[(rve.Orthotropic, PLY, k, bad.real()) for k in ("nu12", "nu13", "nu23")],
    (rve.Anisotropic, {"C": C_ISO}, "C", MATRIX),
    # homogeneous
    (rve.homogeneous, {"material": ISO}, "material", NOT_A_MATERIAL),
    (rve.homogeneous, {"material": ISO}, "dim", st.one_of(bad.choice({2, 3}, ints_ok=True), PY_ONLY)),
    (rve.homogeneous, {"material": W}, "orientation", st.one_of(bad.angles(3), st.just(np.eye(3) * 2),
                                                               st.just(object()), st.just(np.array(["a"] * 3)))),
    (rve.homogeneous, {"material": ISO, "dim": 2}, "orientation", st.one_of(bad.angles(1), bad.NONFINITE)),
    (rve.homogeneous, {"material": ISO}, "plane", st.one_of(bad.choice({"strain", "stress"}), PY_ONLY)),
    (rve.homogeneous, {"material": ISO}, "box", st.one_of(bad.box(3), PY_ONLY)),
    # laminate
    (rve.laminate, {"plies": [(ISO, 0.5, 0.0), (STIFF, 0.5, 45.0)]}, "plies", st.one_of(bad.plies(ISO), PY_ONLY)),
    (rve.laminate, {"plies": [(ISO, 1.0, 0.0)]}, "normal",
     st.one_of(bad.choice({"x", "y", "z", 0, 1, 2}, ints_ok=True), PY_ONLY)),
    (rve.laminate, {"plies": [(ISO, 1.0, 0.0)]}, "box", st.one_of(bad.box(3), PY_ONLY)),
    # voxels
    (rve.voxels, {"labels": LABELS, "materials": [ISO, STIFF]}, "labels", st.one_of(
        bad.TEXT, st.integers(), st.just(np.zeros((0, 3), dtype=int)), st.just(np.zeros(4, dtype=int)),
        st.just(np.zeros((2, 2, 2, 2), dtype=int)), st.just(LABELS + 0.5), st.just(LABELS * np.nan),
        st.just(LABELS.astype(bool)), st.just(LABELS - 2), st.just(LABELS + 2), st.just([[0, 1], [1]]),
        st.just(np.full((2, 2), 1e300)), st.just(-np.ones((2, 2), dtype=int)), PY_ONLY)),
    (rve.voxels, {"labels": LABELS, "materials": [ISO, STIFF]}, "materials", st.one_of(
        st.integers(), bad.TEXT, st.just([]), st.just([ISO]), st.just([ISO, 5]), st.just([ISO, "steel"]),
        st.just({0: ISO}), st.just(object()), st.just([None, None]))),
    (rve.voxels, {"labels": LABELS, "materials": [ISO, STIFF]}, "voxel_size", st.one_of(bad.box(2), PY_ONLY)),
    (rve.voxels, {"labels": LABELS, "materials": [ISO, STIFF]}, "plane", st.one_of(bad.choice({"strain", "stress"}), PY_ONLY)),
    (rve.voxels, {"labels": LABELS, "materials": [ISO, W]}, "orientations", st.one_of(
        st.integers(), bad.TEXT, st.just([None]), st.just([None, None, None]), st.just([None, [0.0, 0.0, 0.0]]),
        st.just([None, math.nan]), st.just([None, "a"]))),
    # spheres
    *[(rve.spheres, {"volume_fraction": 0.2, "n": 4, "matrix": ISO, "inclusion": STIFF, "mc_sweeps": 5}, name, s)
      for name, s in [
          ("volume_fraction", st.one_of(bad.real(lo=0.0, lo_open=True, hi=0.64, hi_open=True), PY_ONLY)),
          ("n", st.one_of(bad.integer(lo=1, hi=MAX_SPHERES), st.just(object()))),
          ("matrix", NOT_A_MATERIAL),
          ("inclusion", st.one_of(bad.TEXT, st.integers(), st.just([]), st.just([STIFF, "x"]), st.just(object()))),
          ("seed", st.one_of(bad.integer(lo=0), PY_ONLY)),
          ("mc_sweeps", st.one_of(bad.integer(lo=0), PY_ONLY)),
          ("min_gap", st.one_of(bad.real(lo=0.0), PY_ONLY)),
          ("box", st.one_of(bad.box(3), PY_ONLY)),
          ("dim", st.one_of(bad.choice({2, 3}, ints_ok=True), PY_ONLY)),
          ("plane", st.one_of(bad.choice({"strain", "stress"}), PY_ONLY)),
          ("polydispersity", st.one_of(bad.real(lo=0.0, hi=1.0, lists_ok=True), st.just(object()),
                                       st.just([0.5, -1.0, 1.0, 1.0]), st.just([1.0, math.nan, 1.0, 1.0]),
                                       st.just(["a"] * 4), st.just([[1.0] * 4]))),
          ("inclusion_phase", st.one_of(st.integers(1, 5), st.integers(-5, -1), bad.TEXT, st.floats(0.1, 0.9),
                                        st.lists(st.integers(0, 0), min_size=1, max_size=3), st.just(object()))),
          ("radius", st.floats(0.01, 0.2)),  # given with `n`: exactly one of them
      ]],
    # polycrystal
    *[(rve.polycrystal, {"n_grains": 3, "crystal": W, "seed": 1}, name, s) for name, s in [
        ("n_grains", st.one_of(bad.integer(lo=1, hi=MAX_GRAINS), PY_ONLY)),
        ("crystal", NOT_A_MATERIAL),
        ("dim", st.one_of(bad.choice({2, 3}, ints_ok=True), PY_ONLY)),
        ("seed", st.one_of(bad.integer(lo=0), PY_ONLY)),
        ("hard_core", st.one_of(bad.real(lo=0.0, hi=0.7405), PY_ONLY)),
        ("orientations", st.one_of(bad.choice({"random"}), st.just({}), st.just({"bogus": 1}),
                                   bad.real(lo=0.0, hi=1.0).map(lambda f: {"fraction": f}),
                                   st.just({"fraction": 0.5, "spread_deg": math.nan}),
                                   st.just({"fraction": 0.5, "scatter": "gauss"}),
                                   st.just({"fraction": 0.5, "orientation": [0.0, "a", 0.0]}),
                                   st.just(np.zeros((2, 3))), st.just(np.full((3, 3), np.nan)), st.just(object()))),
        ("box", st.one_of(bad.box(3), PY_ONLY)),
        ("plane", st.one_of(bad.choice({"strain", "stress"}), PY_ONLY)),
        ("diameters", st.one_of(bad.TEXT, st.just([1.0, -1.0, 1.0]), st.just([1.0, 1.0]), st.just([1.0, math.nan, 1.0]),
                                st.just(object()))),
        ("laguerre", st.one_of(st.integers(), bad.TEXT, st.floats(-1, 1), PY_ONLY)),
        ("points", st.one_of(bad.TEXT, st.just(np.zeros((2, 3))), st.just(np.full((3, 3), np.nan)),
                             st.just([[0.0, 0.0, 0.0]] * 3), st.just(object()), st.just([[0.1, 0.2, True]] * 3))),
        ("resolution", st.one_of(bad.integer(lo=1), st.integers(600, 10**9), st.just((4, 4)), st.just(object()))),
    ]],
]
IDS = [f"{getattr(f, '__name__', f)}-{name}" for f, _, name, _ in TARGETS]


def _expect_refusal(func, kwargs, name):
    bad.expect_refusal(lambda: func(**kwargs), name, func.__name__, kwargs[name])


@pytest.mark.slow
@SETTINGS
@given(data=st.data())
def test_corrupted_arguments_are_refused_naming_them(data):
    func, base, name, strategy = data.draw(st.sampled_from(TARGETS))
    _expect_refusal(func, {**base, name: data.draw(strategy)}, name)


@pytest.mark.parametrize("target", TARGETS, ids=IDS)
def test_every_base_call_is_valid(target):
    """The uncorrupted calls succeed, so a refusal above is caused by the corrupted argument."""
    func, base, name, _ = target
    func(**base)


@pytest.mark.slow
@settings(SETTINGS, max_examples=200)
@given(E=st.floats(1e-3, 1e30), nu=st.floats(-0.999, 0.499), c=st.floats(1e-3, 1e29))
def test_valid_materials_have_finite_stiffness(E, nu, c):
    for m in (rve.Isotropic(E=E, nu=nu), rve.Cubic(C11=3 * c, C12=c, C44=c)):
        assert np.all(np.isfinite(m.stiffness)) and np.all(np.isfinite(m.compliance))
