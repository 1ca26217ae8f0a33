"""Property tests of the strength solver's inputs: random valid settings and load paths construct (and a few
run); random corruption of one field gives one ValueError / TypeError that names the field."""

import functools
import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import lattice
import rve
from lattice.failure import CriticalStretch, FailureCriteria
from solvers import fracture, loading

# every test runs fracture solves on random inputs (2-4 s each in the full run on 2 shared cores)
pytestmark = pytest.mark.slow

PROPERTY = settings(derandomize=True, max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
RUNS = settings(derandomize=True, max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
STRETCH = FailureCriteria(CriticalStretch(1e-3))


@functools.cache
def _models():
    """A tiny homogeneous model per dimension, built on first use (not while collecting)."""
    out = {}
    for structure, dim, cells in (("bcc", 3, 2), ("hex", 2, 4)):
        scene = rve.homogeneous(rve.Isotropic(70e9, 0.3), dim=dim, box=1e-3)
        out[dim] = lattice.discretize(scene, structure, cells=cells)
    return out


@functools.cache
def _first_break(dim: int) -> float:
    """First-break path stress of the ``dim`` model with the default settings."""
    run = fracture.run(_models()[dim], STRETCH, loading.uniaxial_stress(np.eye(dim)[0], dim),
                       settings=fracture.FractureSettings(max_events=1))
    return run.curve.stress.iloc[1]


# -- FractureSettings --------------------------------------------------------------------------------------------------

@st.composite
def valid_settings(draw, rtol_max=1e-3):
    method = draw(st.sampled_from(["auto", "cg", "direct"]))
    kw = {
        "method": method,
        "rtol": draw(st.floats(1e-12, rtol_max)),
        "tie_tol": draw(st.floats(1e-9, 0.49)),
        "stop_ratio": draw(st.floats(1e-6, 0.99)),
        "max_events": draw(st.none() | st.integers(1, 10**12)),
        "max_load": draw(st.none() | st.floats(1e-12, 1e12)),
        "rebuild_factor": draw(st.floats(1.0, 100.0)),
        "threads": draw(st.sampled_from([None, "auto", 1, 2])),
        "rhs": draw(st.sampled_from(["auto", "unit"] if method == "direct" else ["auto", "unit", "path"])),
    }
    if method != "direct":
        kw["preconditioner"] = draw(st.sampled_from(["auto", "fft", "grain-amg", "amg", "jacobi", "none"]))
        kw["maxiter"] = draw(st.none() | st.integers(1, 10**6))
    return kw


NAN, INF = float("nan"), float("inf")
BAD_SETTING_VALUES = {
    "method": ["lu", "", "CG", None, 1, True],
    "preconditioner": ["grain_amg", "ilu", "AMG", None, 3, True],
    "rtol": [0, 0.0, -1e-8, 0.5, 1e300, NAN, INF, True, "1e-8", None, [1e-8]],
    "tie_tol": [0, 0.5, 1.0, -1e-6, NAN, INF, True, "1e-6", None],
    "stop_ratio": [0, 1, 2.0, -0.01, NAN, -INF, False, "0.01", None],
    "max_events": [0, -1, 1.5, True, "10", NAN, INF, [3]],
    "max_load": [0, -1.0, NAN, INF, True, "1.0", 10**400, [1.0]],
    "rebuild_factor": [0.5, 0, -1.0, NAN, INF, True, "3", None],
    "maxiter": [0, -5, 2.5, True, "100", NAN],
    "threads": [0, -1, 1.5, True, "all", "", NAN],
    "rhs": ["one", "", None, 1, True],
}


@PROPERTY
@given(valid_settings())
def test_random_valid_settings_construct(kw):
    s = fracture.FractureSettings(**kw)
    for k, v in kw.items():
        assert getattr(s, k) == v


@PROPERTY
@given(valid_settings(), st.sampled_from(sorted(BAD_SETTING_VALUES)), st.data())
def test_one_corrupted_setting_gives_one_error_naming_it(kw, name, data):
    bad = data.draw(st.sampled_from(BAD_SETTING_VALUES[name]), label="bad value")
    with pytest.raises((ValueError, TypeError)) as exc:
        fracture.FractureSettings(**{**kw, name: bad})
    assert f"`{name}`" in str(exc.value)


@RUNS
@given(valid_settings(rtol_max=1e-7), st.sampled_from([3, 2]))
def test_random_valid_settings_run_and_break_at_the_same_load(kw, dim):
    m = _models()[dim]
    kw = {**kw, "max_events": 2, "max_load": None}
    if "maxiter" in kw:
        kw["maxiter"] = None  # a valid but tiny maxiter makes CG raise ConvergenceError, as it must
    if dim == 2 and kw["method"] == "auto":  # a small 2D model: 'auto' is the direct solver
        kw.update(rhs="unit" if kw["rhs"] == "path" else kw["rhs"], preconditioner="auto")
    path = loading.uniaxial_stress(np.eye(dim)[0], dim)
    r = fracture.run(m, STRETCH, path, settings=fracture.FractureSettings(**kw))
    assert r.status in fracture.STATUSES and r.info["events"] >= 1
    assert r.curve.stress.iloc[1] == pytest.approx(_first_break(dim), rel=1e-6)
    if kw["method"] != "direct" and r.info["method"] == "cg":
        want = kw.get("preconditioner", "auto")
        assert r.info["preconditioner"] == ("grain-amg" if want == "auto" else want)


# -- load paths --------------------------------------------------------------------------------------------------------

def _vector(n):
    return st.lists(st.floats(-10, 10), min_size=n, max_size=n).filter(lambda v: float(np.linalg.norm(v)) > 1e-3)


@st.composite
def valid_paths(draw):
    """``(constructor name, positional args, keyword args)`` of a valid load path."""
    dim = draw(st.sampled_from([2, 3]))
    nv = 6 if dim == 3 else 3
    kind = draw(st.sampled_from(["uniaxial_stress", "uniaxial_strain", "shear", "strain_path", "stress_path",
                                 "mixed", "load_path"]))
    if kind in ("uniaxial_stress", "uniaxial_strain"):
        return kind, (draw(_vector(dim)), dim), {"compression": draw(st.booleans())}
    if kind == "shear":
        i, j = draw(st.permutations(range(dim)))[:2]
        return kind, (i, j, dim), {}
    if kind in ("strain_path", "stress_path"):
        return kind, (draw(_vector(nv)),), {"dim": draw(st.sampled_from([None, dim]))}
    if kind == "mixed":
        idx = draw(st.permutations(range(nv)))
        k = draw(st.integers(0, nv))
        values = draw(st.lists(st.floats(-5, 5), min_size=nv, max_size=nv).filter(lambda v: any(v)))
        return kind, ({i: values[i] for i in idx[:k]}, {i: values[i] for i in idx[k:]}, dim), {}
    name = draw(st.sampled_from(loading.LOADS))
    kw = {"compression": draw(st.booleans()) if name != "shear" else False}
    if name.startswith("uniaxial"):
        kw["direction"] = draw(st.none() | _vector(dim))
    return kind, (name, dim), kw


def _build(kind, args, kw):
    return getattr(loading, kind)(*args, **kw)


@PROPERTY
@given(valid_paths())
def test_random_valid_load_paths_construct_and_meet_their_constraints(spec):
    p = _build(*spec)
    assert isinstance(p, loading.LoadPath) and p.G.shape[0] + p.Q.shape[0] == p.nv
    rng = np.random.default_rng(0)
    X = rng.standard_normal((p.nv, p.nv))
    C = X @ X.T + p.nv * np.eye(p.nv)
    e = p.direction(C)
    assert np.allclose(p.G @ e, p.g, atol=1e-12 * np.abs(p.g).max(initial=1.0))
    assert np.allclose(p.Q @ C @ e, p.q, atol=1e-10 * max(1.0, np.abs(C @ e).max()))


@RUNS
@given(valid_paths())
def test_random_valid_load_paths_run(spec):
    p = _build(*spec)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        r = fracture.run(_models()[p.dim], STRETCH, p, settings=fracture.FractureSettings(max_events=2))
    assert r.status in fracture.STATUSES
    assert math.isfinite(r.strength) and r.initial_stiffness > 0


BAD_VECTORS = [[NAN, 1.0, 0.0], [INF, 0.0, 0.0], [True, False, False], ["1", "0", "0"], "100", None, [[1.0, 0.0]],
               [1.0], [0.0, 0.0, 0.0]]
BAD_DIMS = [1, 4, 2.5, True, "3", None]
BAD_FLAGS = ["yes", 1, None, 0.0]
BAD_AXES = [-1, 3, 1.5, True, "0", None]
BAD_VALUES = [NAN, INF, -INF, True, "1", None, [1.0]]
BAD_KEYS = [True, 1.5, -1, 6, "0", None]


@st.composite
def corrupted_paths(draw):
    """``(callable, name that the error must contain)`` for one corrupted argument of a valid path."""
    kind, args, kw = draw(valid_paths())
    args = list(args)
    if kind in ("uniaxial_stress", "uniaxial_strain"):
        field = draw(st.sampled_from(["direction", "dim", "compression"]))
        if field == "direction":
            args[0] = draw(st.sampled_from(BAD_VECTORS))
        elif field == "dim":
            args[1] = draw(st.sampled_from(BAD_DIMS))
        else:
            kw["compression"] = draw(st.sampled_from(BAD_FLAGS))
        return (lambda: _build(kind, args, kw)), f"`{field}`"
    if kind == "shear":
        k = draw(st.integers(0, 2))
        args[k] = draw(st.sampled_from(BAD_DIMS if k == 2 else BAD_AXES))
        return (lambda: _build(kind, args, kw)), f"`{'ijd'[k] if k < 2 else 'dim'}`"
    if kind in ("strain_path", "stress_path"):
        field = "E" if kind == "strain_path" else "S"
        if draw(st.booleans()):
            args[0] = draw(st.sampled_from(BAD_VECTORS + [list(args[0]) + [1.0]]))
            return (lambda: _build(kind, args, kw)), f"`{field}`"
        kw["dim"] = draw(st.sampled_from([d for d in BAD_DIMS if d is not None]))
        return (lambda: _build(kind, args, kw)), "`dim`"
    if kind == "mixed":
        strain, stress, dim = args
        target = draw(st.sampled_from(["strain", "stress", "dim"]))
        if target == "dim":
            args[2] = draw(st.sampled_from(BAD_DIMS))
            return (lambda: _build(kind, args, kw)), "`dim`"
        d = dict(strain if target == "strain" else stress)
        if d and draw(st.booleans()):
            key = sorted(d)[0]
            d[key] = draw(st.sampled_from(BAD_VALUES))
            name = f"`{target}[{key}]`"
        else:
            key = draw(st.sampled_from(BAD_KEYS))
            d.pop(key, None)  # True == 1 would only overwrite the entry of index 1
            d[key] = 1.0
            name = f"`{target}` keys"
        args[0 if target == "strain" else 1] = d
        return (lambda: _build(kind, args, kw)), name
    field = draw(st.sampled_from(["load", "dim", "compression"] + (["direction"] if "direction" in kw else [])))
    if field == "load":
        args[0] = draw(st.sampled_from(["torsion", "uniaxial_stress", "", None, 3]))
    elif field == "dim":
        args[1] = draw(st.sampled_from(BAD_DIMS))
    elif field == "compression":
        kw["compression"] = draw(st.sampled_from(BAD_FLAGS))
    else:
        kw["direction"] = draw(st.sampled_from([v for v in BAD_VECTORS if v is not None]))
    return (lambda: _build(kind, args, kw)), f"`{field}`"


@PROPERTY
@given(corrupted_paths())
def test_one_corrupted_load_path_argument_gives_one_error_naming_it(case):
    make, name = case
    with pytest.raises((ValueError, TypeError)) as exc:
        make()
    assert name in str(exc.value)
