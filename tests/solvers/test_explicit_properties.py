"""Property-based tests of the explicit drivers (hypothesis, derandomized).

Random valid input (small 2D hex and 3D sc models of 2-4 cells, random small strains, per-particle
masses, time steps below the stable one, damping, starting fields, thread settings) runs and stays
finite; a random corruption of one argument (NaN, infinity, bool, string, negative, zero, wrong
shape, a time step above the stable one, an unknown method) raises one ValueError or TypeError
that names the argument, and nothing else.
"""

from __future__ import annotations

import functools
import math

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

import lattice
import rve
import rve.errors
from lattice.energy import voigt_size
from solvers import explicit as ex

from .. import corruptions as bad

SETTINGS = settings(deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow])
MATS = [rve.Isotropic(E=70e9, nu=0.3), rve.Isotropic(E=450e9, nu=0.17)]
#: (structure, cells, two phases): composites need 3 cells per heterogeneous edge for 'sc' (2 shells).
MODELS = [("hex", 2, False), ("hex", 3, True), ("hex", 4, True), ("sc", 2, False), ("sc", 3, True), ("sc", 4, True)]


@functools.cache
def _model(structure: str, cells: int, composite: bool):
    dim = 2 if structure == "hex" else 3
    if not composite:
        return lattice.discretize(rve.homogeneous(MATS[0], dim=dim), structure, cells=cells)
    labels = np.random.default_rng(cells).integers(0, 2, (cells,) * dim)
    labels.flat[:2] = (0, 1)
    return lattice.discretize(rve.voxels(labels, MATS), structure, cells=cells)


def _base(m):
    """Valid arguments of every driver for model ``m``."""
    w = ex.particle_masses(m, 2700.0)
    return {"model": m, "masses": w, "dt": 0.5 * ex.stable_time_step(m, w), "strain": np.full(voigt_size(m.dim), 1e-4)}


# -- random valid input ---------------------------------------------------------------------------------

def _finite_state(s, m):
    mech = s.mechanical
    for a in (mech.u, mech.v, s.force, s.accel):
        assert a.shape == (m.n_particles, m.dim) and np.all(np.isfinite(a))
    assert math.isfinite(s.kinetic) and s.kinetic >= 0 and math.isfinite(s.damping)


@pytest.mark.slow
@settings(SETTINGS, max_examples=25)
@given(data=st.data())
def test_valid_input_runs_and_stays_finite(data):
    m = _model(*data.draw(st.sampled_from(MODELS), label="model"))
    n, d, nv = m.n_particles, m.dim, voigt_size(m.dim)
    small = st.floats(-2e-3, 2e-3, allow_subnormal=False)
    e = np.array(data.draw(st.lists(small, min_size=nv, max_size=nv), label="strain"))
    rho = data.draw(st.floats(500.0, 20_000.0), label="density")
    factors = np.array(data.draw(st.lists(st.floats(0.5, 2.0), min_size=n, max_size=n), label="mass factors"))
    w = ex.particle_masses(m, rho) * factors
    u0 = None
    if data.draw(st.booleans(), label="u0 given"):
        u0 = np.random.default_rng(data.draw(st.integers(0, 2**16), label="u0 seed")).standard_normal((n, d))
        u0 *= 1e-3 * m.spacing
    threads = data.draw(st.sampled_from(["auto", 1, None]), label="threads")
    driver = data.draw(st.sampled_from(["verlet", "kinetic", "adaptive", "relax-kinetic", "relax-adaptive"]),
                       label="driver")
    if driver.startswith("relax"):
        method = driver.split("-")[1]
        kw = {"masses": w} if method == "kinetic" else {}
        state, info = ex.relax(m, e, method=method, u0=u0, rtol=1e-6, threads=threads, **kw)
        assert info.converged and info.residual_norm <= info.tolerance
        assert np.all(np.isfinite(state.u)) and np.all(state.v == 0)
        return
    c0 = 2.0 / ex.stable_time_step(m, w)  # damping in units of the inverse stable step
    damping = data.draw(st.sampled_from([0.0, 0.1, 1.0]), label="damping / c0") * c0 if driver == "verlet" else 0.0
    dt0 = ex.stable_time_step(m, w)
    dt = data.draw(st.floats(0.05, 0.9), label="dt / stable") * ex.stable_time_step(m, w, damping=damping)
    if driver == "adaptive":
        init, step = ex.adaptive_relaxation(m, threads=threads)
    elif driver == "kinetic":
        init, step = ex.kinetic_damping(m, w, dt, threads=threads)
    else:
        init, step = ex.verlet(m, w, dt, damping=damping, threads=threads)
    v0 = None if driver == "adaptive" else np.zeros((n, d)) + data.draw(st.floats(-1e-3, 1e-3), label="v0")
    s = init(e, u=u0, v=v0)
    _finite_state(s, m)
    e_total0 = step.forces.energy(s.mechanical.u, e) + s.kinetic
    k = data.draw(st.integers(1, 40), label="steps")
    for _ in range(k):
        s = step(s)
        _finite_state(s, m)
    assert s.mechanical.step == k
    if driver != "adaptive":
        assert s.mechanical.time == pytest.approx(k * dt)
        # Verlet conserves the modified energy 1/2 v.M v + 1/2 u.K u - dt^2/8 a.M a of each mode, so the
        # energy stays below e_total0 / (1 - (omega dt / 2)^2), omega dt / 2 <= dt / dt0; damping and resets
        # only remove energy
        e_total = step.forces.energy(s.mechanical.u, e) + s.kinetic
        assert e_total <= e_total0 / (1.0 - (dt / dt0) ** 2) * (1 + 1e-9) + 1e-300


# -- random corruption of one argument -------------------------------------------------------------------

NOT_NUMBER = st.one_of(bad.TEXT, st.booleans(), st.just([1.0, "a"]), st.just(object()), st.just({"a": 1}))


def _scalar(*, positive=False, nonneg=False, below=None, none_ok=True, lists=True):
    """Invalid values of a real scalar argument (``positive``: > 0, ``nonneg``: >= 0, ``below``: at most
    that; ``lists``: lists of numbers are invalid too)."""
    out = [NOT_NUMBER, bad.NONFINITE]
    if lists:
        out.append(st.lists(st.floats(0.1, 1.0), min_size=1, max_size=3))
    if positive:
        out.append(st.floats(max_value=0.0, allow_nan=False, allow_infinity=False))
    if nonneg:
        out.append(st.floats(max_value=-1e-300, allow_nan=False, allow_infinity=False))
    if below is not None:
        out.append(st.floats(min_value=below, allow_nan=False, allow_infinity=False, exclude_min=True))
    if not none_ok:
        out.append(st.none())
    return st.one_of(*out)


def _array(shape, *, positive=False, none_ok=True):
    """Invalid values of a float array of ``shape``: non-finite entries, bools, strings, wrong shapes
    (and with ``positive`` an entry <= 0)."""

    def with_entry(value_and_index):
        value, index = value_and_index
        a = np.full(shape, 1e-4)
        a.flat[index % a.size] = value
        return a

    entries = [bad.NONFINITE] + ([st.floats(max_value=0.0, allow_nan=False, allow_infinity=False)] if positive else [])
    wrong = [s for s in (shape[:-1], shape[:-1] + (shape[-1] + 1,), shape + (1,), (shape[0] - 1,) + shape[1:]) if s]
    out = [st.tuples(st.one_of(*entries), st.integers(0, 10**6)).map(with_entry),
           st.sampled_from(wrong).map(lambda s: np.full(s, 1e-4)), st.just(np.zeros(shape, dtype=bool)),
           st.just(np.full(shape, "1.0")), bad.TEXT, st.booleans(), st.just(object()),
           st.just(np.full(shape, 1e-4).tolist()[:-1])]
    if not none_ok:
        out.append(st.none())
    return st.one_of(*out)


def _corruptions(m, base):
    """``(call, argument, strategy)``: the driver stage that must refuse the argument."""
    n, d, nv = m.n_particles, m.dim, voigt_size(m.dim)
    threads = st.one_of(st.integers(-5, 0), st.booleans(), st.floats(0.5, 4.5), bad.TEXT, st.just([1]))
    fixed = st.one_of(st.just(np.zeros(n)), st.just(np.zeros(n, dtype=int)), st.just(np.zeros(n + 1, dtype=bool)),
                      st.just(np.zeros((n, 1), dtype=bool)), bad.TEXT, st.just(True), st.just(np.zeros(n).tolist()))
    return [
        ("verlet", "masses", _array((n,), positive=True, none_ok=False)),
        ("verlet", "dt", _scalar(positive=True, below=base["dt"] * 2.0000001, none_ok=False)),
        ("kinetic", "dt", _scalar(positive=True, below=base["dt"] * 2.0000001, none_ok=False)),
        ("verlet", "damping", _scalar(nonneg=True, none_ok=False)),
        ("verlet", "dt_limit", _scalar(positive=True)),
        ("verlet", "fixed", fixed),
        ("adaptive", "fixed", fixed),
        ("verlet", "threads", threads),
        ("adaptive", "threads", threads),
        ("verlet", "bonds", st.one_of(st.just(np.ones(m.n_bonds, bool)), bad.TEXT, st.integers())),
        ("verlet", "model", st.one_of(st.none(), bad.TEXT, st.just(object()), st.just(MATS[0]))),
        ("init", "strain", _array((nv,))),
        ("init", "u", _array((n, d))),
        ("init", "v", _array((n, d))),
        ("step", "strain", _array((nv,))),
        ("step", "state", st.one_of(st.none(), bad.TEXT, st.integers(), st.just(np.zeros((n, d))))),
        ("relax", "strain", _array((nv,))),
        ("relax", "u0", _array((n, d))),
        ("relax", "method", st.one_of(bad.choice(set(ex.RELAX_METHODS)), st.none())),
        ("relax", "rtol", _scalar(positive=True, below=1.0 - 1e-16, none_ok=False)),
        ("relax", "f_scale", _scalar(nonneg=True)),
        ("relax", "max_steps", st.one_of(bad.integer(lo=1), st.none())),
        ("relax", "progress", st.one_of(bad.TEXT, st.integers(), st.none(), st.just([True]))),
        ("relax", "threads", threads),
        ("relax-kinetic", "dt", _scalar(positive=True, below=base["dt"] * 2.0000001)),
        ("relax-kinetic", "masses", _array((n,), positive=True, none_ok=False)),
        ("masses", "density", st.one_of(_scalar(positive=True, none_ok=False, lists=False), st.just([2700.0] * 3),
                                     st.just([2700.0, -1.0]), st.just([[2700.0]]))),
        ("stable", "masses", _array((n,), positive=True, none_ok=False)),
        ("stable", "damping", _scalar(nonneg=True, none_ok=False)),
    ]


def _call(stage, name, value, base):
    m = base["model"]
    if stage == "masses":
        return ex.particle_masses(m, value)
    if stage == "stable":
        kw = {"masses": base["masses"], "damping": 0.0, name: value}
        return ex.stable_time_step(m, kw.pop("masses"), **kw)
    if stage.startswith("relax"):
        kw = {"method": "kinetic", "masses": base["masses"]} if stage == "relax-kinetic" else {}
        kw = {"strain": base["strain"], "max_steps": 1, **kw, name: value}
        return ex.relax(m, kw.pop("strain"), **kw)
    if stage == "adaptive":
        return ex.adaptive_relaxation(m, **{name: value})
    kw = {"model": m, "masses": base["masses"], "dt": base["dt"]}
    if stage in ("verlet", "kinetic"):
        kw[name] = value
    make = ex.kinetic_damping if stage == "kinetic" else ex.verlet
    init, step = make(kw.pop("model"), kw.pop("masses"), kw.pop("dt"), **kw)
    if stage == "init":
        return init(**{"strain": base["strain"], name: value})
    if stage == "step":
        args = {"state": init(base["strain"]), "strain": None, name: value}
        return step(args["state"], strain=args["strain"])
    return init, step


@pytest.mark.slow
@settings(SETTINGS, max_examples=400)
@given(data=st.data())
def test_corrupted_arguments_are_refused_naming_them(data):
    m = _model(*data.draw(st.sampled_from(MODELS), label="model"))
    base = _base(m)
    stage, name, strategy = data.draw(st.sampled_from(_corruptions(m, base)), label="target")
    value = data.draw(strategy, label=name)
    bad.expect_refusal(lambda: _call(stage, name, value, base), name, stage, value)


@pytest.mark.parametrize("model", MODELS, ids=[f"{s}{c}" for s, c, _ in MODELS])
def test_every_base_call_is_valid(model):
    """The uncorrupted calls succeed, so a refusal above is caused by the corrupted argument."""
    base = _base(_model(*model))
    for stage in ("verlet", "kinetic", "adaptive", "init", "step", "relax", "relax-kinetic", "masses", "stable"):
        name, value = {"masses": ("density", 2700.0), "stable": ("damping", 0.0), "adaptive": ("threads", "auto"),
                       "init": ("strain", base["strain"]), "step": ("strain", None),
                       "relax": ("rtol", 1e-8), "relax-kinetic": ("dt", base["dt"])}.get(stage, ("dt", base["dt"]))
        try:
            _call(stage, name, value, base)
        except rve.errors.ConvergenceError as exc:  # relax with max_steps=1 on a composite
            assert stage.startswith("relax") and "did not converge in 1 steps" in str(exc)
