"""Reliability of ``solvers.explicit``: bad input refused (named) before any work, blow-ups raised
instead of NaN, equilibrated starts converge at once and agree with the implicit solver, the numba
thread guard, and inputs never mutated."""

import dataclasses
import functools

import numba
import numpy as np
import pytest
import scipy.sparse.linalg as spla

import lattice
import rve
import rve.errors
import solvers
from lattice import Evaluator
from solvers import explicit as ex
from solvers.operators import assemble_stiffness
from tests.conftest import two_phase_labels

MATS = [rve.Isotropic(E=70e9, nu=0.3), rve.Isotropic(E=450e9, nu=0.17)]
RHO = [2700.0, 3900.0]
two_threads = pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="numba has one thread only")


@functools.cache
def _composite(structure: str = "bcc"):
    if structure == "hex":
        return lattice.discretize(rve.voxels(two_phase_labels((8, 8), seed=4), MATS), "hex", cells=8)
    return lattice.discretize(rve.voxels(two_phase_labels((4, 4, 4), seed=2), MATS), structure, cells=4)


@functools.cache
def _homogeneous(structure: str):
    dim = 2 if structure in ("hex", "square") else 3
    return lattice.discretize(rve.homogeneous(MATS[0], dim=dim), structure, cells=3)


def _strain(model, amplitude=1e-3, seed=0):
    return np.random.default_rng(seed).standard_normal(lattice.energy.voigt_size(model.dim)) * amplitude


def _masses(model):
    return ex.particle_masses(model, RHO if int(model.phase.max()) else RHO[0])


def _nan_at(a, index):
    a = np.array(a, dtype=float)
    a[index] = np.nan
    return a


# -- 1. bad input refused, named, before any work -------------------------------------------------------

def _n(m):
    return m.n_particles


_E = np.zeros(6)
#: (label, call(model, masses, dt), error type, message fragment)
BAD_CALLS = [
    ("relax nan strain", lambda m, w, dt: ex.relax(m, [np.nan, 0, 0, 0, 0, 0]), ValueError, "`strain` must be finite"),
    ("relax inf strain", lambda m, w, dt: ex.relax(m, [0, np.inf, 0, 0, 0, 0]), ValueError, "`strain` must be finite"),
    ("relax str strain", lambda m, w, dt: ex.relax(m, ["1e-3"] * 6), TypeError, "`strain`"),
    ("relax bool strain", lambda m, w, dt: ex.relax(m, [True] + [0] * 5), TypeError, "`strain`"),
    ("relax strain shape", lambda m, w, dt: ex.relax(m, [1e-3] * 3), ValueError, r"`strain` must have shape \(6,\)"),
    ("relax nan u0", lambda m, w, dt: ex.relax(m, _E, u0=_nan_at(np.zeros((_n(m), 3)), (3, 1))), ValueError, "`u0` must be finite"),
    ("relax u0 shape", lambda m, w, dt: ex.relax(m, _E, u0=np.zeros((_n(m), 2))), ValueError, "`u0` must have shape"),
    ("relax bool rtol", lambda m, w, dt: ex.relax(m, _E, rtol=True), TypeError, "`rtol`"),
    ("relax nan rtol", lambda m, w, dt: ex.relax(m, _E, rtol=np.nan), ValueError, "`rtol`"),
    ("relax nan f_scale", lambda m, w, dt: ex.relax(m, _E, f_scale=np.nan), ValueError, "`f_scale`"),
    ("relax neg f_scale", lambda m, w, dt: ex.relax(m, _E, f_scale=-1.0), ValueError, "`f_scale`"),
    ("relax bool max_steps", lambda m, w, dt: ex.relax(m, _E, max_steps=True), ValueError, "`max_steps`"),
    ("relax method type", lambda m, w, dt: ex.relax(m, _E, method=1), ValueError, "`method` must be one of"),
    ("relax progress", lambda m, w, dt: ex.relax(m, _E, progress="yes"), TypeError, "`progress`"),
    ("relax threads 0", lambda m, w, dt: ex.relax(m, _E, threads=0), ValueError, "`threads`"),
    ("relax threads str", lambda m, w, dt: ex.relax(m, _E, threads="two"), ValueError, "`threads`"),
    ("relax threads bool", lambda m, w, dt: ex.relax(m, _E, threads=True), TypeError, "`threads`"),
    ("relax nan dt", lambda m, w, dt: ex.relax(m, _E, method="kinetic", masses=w, dt=np.nan), ValueError, "`dt`"),
    ("relax str masses", lambda m, w, dt: ex.relax(m, _E, method="kinetic", masses=w.astype(str)), TypeError, "`masses`"),
    ("relax model", lambda m, w, dt: ex.relax("model", _E), TypeError, "`model`"),
    ("density str", lambda m, w, dt: ex.particle_masses(m, "2700"), TypeError, "`density`"),
    ("density bool", lambda m, w, dt: ex.particle_masses(m, True), TypeError, "`density`"),
    ("density list bool", lambda m, w, dt: ex.particle_masses(m, [2700.0, True]), TypeError, "`density`"),
    ("density inf", lambda m, w, dt: ex.particle_masses(m, np.inf), ValueError, "`density`"),
    ("density model", lambda m, w, dt: ex.particle_masses(None, 2700.0), TypeError, "`model`"),
    ("masses nan", lambda m, w, dt: ex.stable_time_step(m, _nan_at(w, 5)), ValueError, "`masses` must be finite"),
    ("masses shape", lambda m, w, dt: ex.stable_time_step(m, w[:-1]), ValueError, "`masses` must have shape"),
    ("masses zero", lambda m, w, dt: ex.stable_time_step(m, 0 * w), ValueError, "`masses` must be > 0"),
    ("masses negative", lambda m, w, dt: ex.verlet(m, -w, dt), ValueError, "`masses` must be > 0"),
    ("masses bool", lambda m, w, dt: ex.verlet(m, w > 0, dt), TypeError, "`masses`"),
    ("damping nan", lambda m, w, dt: ex.stable_time_step(m, w, damping=np.nan), ValueError, "`damping`"),
    ("damping negative", lambda m, w, dt: ex.verlet(m, w, dt, damping=-1.0), ValueError, "`damping`"),
    ("damping str", lambda m, w, dt: ex.verlet(m, w, dt, damping="0"), TypeError, "`damping`"),
    ("continuum K str", lambda m, w, dt: ex.continuum_time_step(m, "70e9", 26e9, 2700.0), TypeError, "`K`"),
    ("continuum G nan", lambda m, w, dt: ex.continuum_time_step(m, 58e9, np.nan, 2700.0), ValueError, "`G`"),
    ("continuum density 0", lambda m, w, dt: ex.continuum_time_step(m, 58e9, 26e9, 0.0), ValueError, "`density`"),
    ("dt nan", lambda m, w, dt: ex.verlet(m, w, np.nan), ValueError, "`dt`"),
    ("dt inf", lambda m, w, dt: ex.verlet(m, w, np.inf), ValueError, "`dt`"),
    ("dt zero", lambda m, w, dt: ex.verlet(m, w, 0.0), ValueError, "`dt` must be > 0"),
    ("dt bool", lambda m, w, dt: ex.verlet(m, w, True), TypeError, "`dt`"),
    ("dt str", lambda m, w, dt: ex.kinetic_damping(m, w, "1e-9"), TypeError, "`dt`"),
    ("dt_limit negative", lambda m, w, dt: ex.verlet(m, w, dt, dt_limit=-dt), ValueError, "`dt_limit`"),
    ("fixed float", lambda m, w, dt: ex.verlet(m, w, dt, fixed=np.zeros(_n(m))), TypeError, "`fixed`"),
    ("fixed shape", lambda m, w, dt: ex.adaptive_relaxation(m, fixed=np.zeros(_n(m) - 1, bool)), ValueError, "`fixed`"),
    ("bonds type", lambda m, w, dt: ex.verlet(m, w, dt, bonds=np.ones(m.n_bonds, bool)), TypeError, "`bonds`"),
    ("threads float", lambda m, w, dt: ex.adaptive_relaxation(m, threads=1.5), TypeError, "`threads`"),
]


@pytest.mark.parametrize("label, call, error, match", BAD_CALLS, ids=[c[0] for c in BAD_CALLS])
def test_bad_input_is_refused_naming_the_argument_before_any_work(monkeypatch, label, call, error, match):
    """No evaluator (the first piece of work of every driver) is built before the arguments pass."""
    m = _composite()
    w = _masses(m)
    dt = 0.5 * ex.stable_time_step(m, w)

    def no_work(*args, **kwargs):
        raise AssertionError(f"{label}: work started before the input check")

    monkeypatch.setattr(ex, "Evaluator", no_work)
    with pytest.raises(error, match=match):
        call(m, w, dt)


@pytest.mark.parametrize("where, kwargs, match", [
    ("init", dict(u="nan"), "`u` must be finite"),
    ("init", dict(v="inf"), "`v` must be finite"),
    ("init", dict(strain="nan"), "`strain` must be finite"),
    ("init", dict(u="shape"), "`u` must have shape"),
    ("init", dict(v="bool"), "`v`"),
    ("step", dict(strain="nan"), "`strain` must be finite"),
    ("step", dict(strain="shape"), "`strain` must have shape"),
    ("step", dict(state="str"), "`state` must be an ExplicitState"),
])
@pytest.mark.parametrize("driver", ["verlet", "kinetic", "adaptive"])
def test_init_and_step_refuse_non_finite_and_misshaped_arrays(driver, where, kwargs, match):
    m = _composite()
    w = _masses(m)
    n = m.n_particles
    if driver == "adaptive":
        init, step = ex.adaptive_relaxation(m)
    else:
        make = ex.verlet if driver == "verlet" else ex.kinetic_damping
        init, step = make(m, w, 0.5 * ex.stable_time_step(m, w))
    bad = {"nan": _nan_at(np.zeros((n, 3)), (2, 0)), "inf": np.full((n, 3), np.inf), "shape": np.zeros((n, 2)),
           "bool": np.zeros((n, 3), bool), "str": "state"}
    arrays = {k: (bad[v] if k != "strain" else {"nan": [np.nan] * 6, "shape": np.zeros(3)}[v]) for k, v in kwargs.items()}
    with pytest.raises((ValueError, TypeError), match=match):
        if where == "init":
            init(**arrays)
        elif "state" in arrays:
            step(arrays["state"])
        else:
            step(init(_strain(m)), **arrays)


def test_a_corrupted_state_is_reported_as_bad_input_not_as_a_blow_up():
    m = _composite()
    w = _masses(m)
    init, step = ex.verlet(m, w, 0.5 * ex.stable_time_step(m, w))
    s = init(_strain(m))
    bad = dataclasses.replace(s, mechanical=dataclasses.replace(s.mechanical, v=_nan_at(s.mechanical.v, (4, 2))))
    with pytest.raises(ValueError, match="`state` must be finite; its `v`"):
        step(bad)


# -- 1. time steps: refused above the stable one, a blow-up raises ----------------------------------------

@pytest.mark.parametrize("driver", ["verlet", "kinetic", "relax"])
def test_a_time_step_above_the_stable_one_is_refused_with_the_stable_step(driver):
    m = _composite()
    w = _masses(m)
    dts = ex.stable_time_step(m, w)
    match = f"`dt` must be <= the stable time step {dts:.6g} s"
    with pytest.raises(ValueError, match=match):
        if driver == "verlet":
            ex.verlet(m, w, 1.01 * dts)
        elif driver == "kinetic":
            ex.kinetic_damping(m, w, 1.01 * dts)
        else:
            ex.relax(m, _strain(m), method="kinetic", masses=w, dt=1.01 * dts)
    ex.verlet(m, w, dts)  # the bound itself is admitted


def test_damping_lowers_the_stable_time_step_and_it_is_refused_above():
    m = _composite()
    w = _masses(m)
    dt0 = ex.stable_time_step(m, w)
    c = 2.0 / dt0
    dtc = ex.stable_time_step(m, w, damping=c)
    assert dtc == pytest.approx(4.0 / (c + np.sqrt(c**2 + 16.0 / dt0**2)), rel=1e-12)
    assert dtc < dt0
    with pytest.raises(ValueError, match=f"stable time step {dtc:.6g} s .*damping"):
        ex.verlet(m, w, 0.5 * (dtc + dt0), damping=c)
    ex.verlet(m, w, dtc, damping=c)


def _exact_omega_max(m, w):
    fixed = np.zeros(m.n_particles, dtype=bool)
    fixed[m.pinned] = True
    free = np.repeat(~fixed, m.dim)
    K = assemble_stiffness(m)[free][:, free]
    s = 1.0 / np.sqrt(np.repeat(w, m.dim)[free])
    lam = spla.eigsh(K.multiply(s[:, None]).multiply(s[None, :]).tocsr(), k=1, which="LA",
                     return_eigenvectors=False)[0]
    return float(np.sqrt(lam)), fixed


@pytest.mark.slow
def test_the_damped_stability_limit_is_sharp():
    """With ``C = c M`` Verlet is stable iff ``omega^2 dt^2 + 2 c dt < 4`` (module docstring): just below
    the exact damped limit the energy decays, above it the run blows up (and raises)."""
    m = _composite()
    w = _masses(m)
    omega, fixed = _exact_omega_max(m, w)
    c = 0.5 * omega
    dt_exact = 4.0 / (c + np.sqrt(c**2 + 4 * omega**2))
    assert ex.stable_time_step(m, w, damping=c) <= dt_exact
    u0 = np.random.default_rng(1).standard_normal((m.n_particles, 3)) * 1e-9
    u0[fixed] = 0
    init, step = ex.verlet(m, w, 0.97 * dt_exact, damping=c, dt_limit=dt_exact)
    s = init(u=u0)
    e0 = step.forces.energy(s.mechanical.u, s.mechanical.strain)
    for _ in range(300):
        s = step(s)
    assert step.forces.energy(s.mechanical.u, s.mechanical.strain) + s.kinetic < e0
    init, step = ex.verlet(m, w, 1.1 * dt_exact, damping=c, dt_limit=2 * dt_exact)
    s = init(u=u0)
    with pytest.raises(rve.errors.ConvergenceError, match="blew up at step .* probably above the stable one"):
        for _ in range(20_000):
            s = step(s)


@pytest.mark.parametrize("driver", ["verlet", "kinetic"])
def test_a_blow_up_raises_a_runtime_error_giving_the_stable_step_instead_of_nan(driver):
    m = _composite()
    w = _masses(m)
    dts = ex.stable_time_step(m, w)
    make = ex.verlet if driver == "verlet" else ex.kinetic_damping
    init, step = make(m, w, 4 * dts, dt_limit=4 * dts)
    s = init(_strain(m))
    with pytest.raises(RuntimeError, match=f"probably above the stable one: stable_time_step.* = {dts:.6g} s") as err:
        for _ in range(5000):
            s = step(s)
            assert np.all(np.isfinite(s.mechanical.u)) and np.all(np.isfinite(s.mechanical.v))
    assert isinstance(err.value, rve.errors.ConvergenceError)


# -- 2. convergence measured on the physical force scale -----------------------------------------------

@pytest.mark.parametrize("method", ["adaptive", "kinetic"])
@pytest.mark.parametrize("structure", ["sc", "bcc", "fcc", "hex", "square"])
def test_relax_of_a_homogeneous_block_returns_at_once(structure, method):
    """The affine field is the equilibrium of a homogeneous lattice: its force is round-off."""
    m = _homogeneous(structure)
    kw = {"masses": _masses(m)} if method == "kinetic" else {}
    state, info = ex.relax(m, _strain(m), method=method, max_steps=2000, **kw)
    assert info.converged and info.steps == 0 and info.residual_norm <= info.tolerance
    assert np.all(state.u == 0) and np.all(state.v == 0)


@pytest.mark.parametrize("method", ["adaptive", "kinetic"])
@pytest.mark.parametrize("structure", ["bcc", "hex"])
def test_relax_started_from_the_implicit_solution_returns_at_once(structure, method):
    m = _composite(structure)
    e = _strain(m)
    ev = Evaluator(m)
    u_ref, _ = solvers.solve(m, ev.forces(np.zeros((1, m.n_particles, m.dim)), e[None]), rtol=1e-10, method="direct")
    kw = {"masses": _masses(m)} if method == "kinetic" else {}
    state, info = ex.relax(m, e, method=method, u0=u_ref[0], max_steps=2000, **kw)
    assert info.converged and info.steps <= 2
    np.testing.assert_allclose(state.u, u_ref[0], rtol=0, atol=1e-9 * np.abs(u_ref).max())


@pytest.mark.slow
@pytest.mark.parametrize("method", [pytest.param("adaptive", marks=pytest.mark.slow), "kinetic"])
@pytest.mark.parametrize("structure", ["bcc", "hex"])
def test_relaxed_energy_matches_the_homogenized_stiffness(structure, method):
    """U(relaxed fluctuation at e) = V/2 e.C.e with C from solvers.homogenize (implicit, rtol 1e-10)."""
    m = _composite(structure)
    e = _strain(m, seed=3)
    C = solvers.homogenize(m, rtol=1e-10, method="direct").C
    kw = {"masses": _masses(m)} if method == "kinetic" else {}
    state, info = ex.relax(m, e, method=method, **kw)
    assert info.converged and 0 < info.steps < 20_000
    U = Evaluator(m).energy(state.u[None], e[None])[0]
    assert U == pytest.approx(0.5 * m.volume * e @ C @ e, rel=1e-10)


@pytest.mark.slow
def test_relax_tolerance_is_the_affine_bond_force_scale():
    m = _composite()
    e = _strain(m)
    ev = Evaluator(m)
    g = ev.bond_gradient(ev.half_elongations(np.zeros((1, m.n_particles, 3)), e[None]))
    f0 = ev.forces_from_gradient(g)[0]
    f0[m.pinned] = 0
    scale = max(np.linalg.norm(g), np.linalg.norm(f0))
    kw = dict(method="kinetic", masses=_masses(m))
    _, info = ex.relax(m, e, rtol=1e-6, **kw)
    assert info.tolerance == pytest.approx(1e-6 * scale, rel=1e-12)
    _, info = ex.relax(m, e, rtol=1e-6, f_scale=0.0, **kw)  # the affine force alone
    assert info.tolerance == pytest.approx(1e-6 * np.linalg.norm(f0), rel=1e-12)
    # at zero strain both scales vanish: the start's force sets it
    u0 = np.random.default_rng(2).standard_normal((m.n_particles, 3)) * 1e-9
    u0[m.pinned] = 0
    f_start = ev.forces(u0[None])[0]
    f_start[m.pinned] = 0
    _, info = ex.relax(m, None, rtol=1e-3, u0=u0, **kw)
    assert info.tolerance == pytest.approx(1e-3 * np.linalg.norm(f_start), rel=1e-12)


# -- 3. numba threads -------------------------------------------------------------------------------------

def _record_threads(step):
    """Wrap the evaluator's force call to record numba's thread count during it."""
    seen = []
    ev = step.forces.ev
    inner = ev.forces

    def forces(*args, **kwargs):
        seen.append(numba.get_num_threads())
        return inner(*args, **kwargs)

    ev.forces = forces
    return seen


@two_threads
@pytest.mark.parametrize("threads, inside", [("auto", 1), (1, 1), (None, 2), (2, 2)])
def test_threads_are_set_during_each_call_and_restored(threads, inside):
    m = _homogeneous("sc")
    w = _masses(m)
    old = numba.get_num_threads()
    numba.set_num_threads(2)
    try:
        init, step = ex.verlet(m, w, 0.5 * ex.stable_time_step(m, w), threads=threads)
        seen = _record_threads(step)
        s = step(init(_strain(m)))
        assert numba.get_num_threads() == 2
        assert seen == [inside, inside]
        with pytest.raises(ValueError):
            step(s, strain=[np.nan] * 6)
        assert numba.get_num_threads() == 2
        with pytest.raises(rve.errors.ConvergenceError):  # restored after a failed run too
            ex.relax(_composite(), _strain(m), max_steps=3, threads=threads)
        assert numba.get_num_threads() == 2
    finally:
        numba.set_num_threads(old)


def test_auto_threads_follow_the_dof_threshold(monkeypatch):
    m = _homogeneous("sc")
    assert ex._as_threads(m, "auto") == 1
    monkeypatch.setattr(ex, "SERIAL_MAX_DOF", m.n_dof - 1)
    assert ex._as_threads(m, "auto") is None


@two_threads
@pytest.mark.parametrize("driver", ["verlet", "kinetic", "adaptive", pytest.param("relax", marks=pytest.mark.slow)])
def test_results_do_not_depend_on_the_thread_count(driver):
    m = _composite("hex")
    w = _masses(m)
    e = _strain(m)
    dt = 0.5 * ex.stable_time_step(m, w)
    runs = []
    for threads in (1, 2):
        if driver == "relax":
            state, info = ex.relax(m, e, method="kinetic", masses=w, rtol=1e-5, threads=threads)
            runs.append((state.u, info.steps))
            continue
        if driver == "adaptive":
            init, step = ex.adaptive_relaxation(m, threads=threads)
        else:
            init, step = (ex.verlet if driver == "verlet" else ex.kinetic_damping)(m, w, dt, threads=threads)
        s = init(e)
        for _ in range(30):
            s = step(s)
        runs.append((np.concatenate([s.mechanical.u, s.mechanical.v, s.force]), s.mechanical.step))
    (a, na), (b, nb) = runs
    assert na == nb
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * np.abs(a).max())


# -- 4. inputs never mutated; the state is immutable ------------------------------------------------------

@pytest.mark.parametrize("driver", ["verlet", "kinetic", "adaptive", pytest.param("relax", marks=pytest.mark.slow)])
def test_inputs_are_not_mutated(driver):
    m = _composite()
    rng = np.random.default_rng(5)
    w = _masses(m)
    e = _strain(m)
    u0 = rng.standard_normal((m.n_particles, 3)) * 1e-9
    v0 = rng.standard_normal((m.n_particles, 3)) * 1e-6
    fixed = np.zeros(m.n_particles, dtype=bool)
    fixed[m.pinned] = True
    given = {"masses": w, "strain": e, "u0": u0, "v0": v0, "fixed": fixed}
    copies = {k: a.copy() for k, a in given.items()}
    if driver == "relax":
        ex.relax(m, e, method="kinetic", masses=w, fixed=fixed, u0=u0)
    else:
        if driver == "adaptive":
            init, step = ex.adaptive_relaxation(m, fixed=fixed)
        else:
            make = ex.verlet if driver == "verlet" else ex.kinetic_damping
            init, step = make(m, w, 0.5 * ex.stable_time_step(m, w), fixed=fixed)
        s = init(e, u=u0, v=v0)
        before = [a.copy() for a in (s.mechanical.u, s.mechanical.v, s.force, s.accel)]
        for _ in range(5):
            new = step(s, strain=1.1 * e)
            for a, b in zip(before, (s.mechanical.u, s.mechanical.v, s.force, s.accel)):
                np.testing.assert_array_equal(a, b)  # the step returned a new state
            s, before = new, [a.copy() for a in (new.mechanical.u, new.mechanical.v, new.force, new.accel)]
        for a in (s.mechanical.u, s.mechanical.v, s.mechanical.strain, s.force, s.accel):
            assert not a.flags.writeable
    for k, a in given.items():
        np.testing.assert_array_equal(a, copies[k], err_msg=k)
        assert a.flags.writeable, k
