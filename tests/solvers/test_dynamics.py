"""Explicit dynamics with bond breaking (solvers.dynamics) on specimens, through the public API.

Independent routes: the modified energy velocity Verlet conserves exactly for a linear force
(derived in the module docstring), wave speeds against sqrt(C/rho) with C from solvers.homogenize
on the periodic cell, forces and the breaking set against lattice.Evaluator and the criterion
evaluated on the same displacement, momentum against the impulse of the applied force.
"""

import numpy as np
import pytest

import lattice
import rve
import solvers
from lattice import CriticalForce, CriticalStretch, Evaluator, FailureCriteria
from lattice.specimen import Box, Crack, specimen
from lattice.state import BondState, connectivity
from lattice.structures import get_structure
from rve.errors import InputError
from solvers.dynamics import Load, dynamics, run, specimen_masses
from solvers.explicit import stable_time_step

MAT = rve.Isotropic(E=70e9, nu=0.3, density=2700.0)
A = 1e-3


def _plate(mat=MAT, structure="hex", size=(10 * A, 8 * A), **kw):
    sp = specimen(mat, structure, size, A, **kw)
    return sp, specimen_masses(sp)


def _random_start(sp, m, seed=0):
    rng = np.random.default_rng(seed)
    n, d = sp.model.n_particles, sp.model.dim
    return 1e-7 * rng.standard_normal((n, d)), rng.standard_normal((n, d))


@pytest.mark.parametrize("structure,size", [("hex", (10 * A, 8 * A)), ("bcc", (3 * A, 3 * A, 3 * A))])
def test_undamped_verlet_conserves_its_energy_and_momentum(structure, size):
    sp, m = _plate(structure=structure, size=size)
    dt = 0.5 * stable_time_step(sp.model, m)
    init, step = dynamics(sp.model, m, dt)
    u0, v0 = _random_start(sp, m)
    s0 = init(u0, v0)
    s1 = step(s0, 10_000)
    assert s1.step == 10_000 and np.isclose(s1.time, 10_000 * dt)
    assert abs(s1.invariant - s0.invariant) <= 1e-6 * s0.invariant
    p0, p1 = (m[:, None] * s.v for s in (s0, s1))
    np.testing.assert_allclose(p1.sum(0), p0.sum(0), atol=1e-12 * np.abs(p0).sum())
    # the energy itself oscillates by O((omega dt)^2) around the invariant, it does not drift
    assert abs(s1.kinetic + s1.strain - s0.invariant) <= 0.2 * s0.invariant


def test_steps_in_one_call_equal_steps_one_by_one():
    sp, m = _plate()
    init, step = dynamics(sp.model, m, 0.5 * stable_time_step(sp.model, m))
    s = init(*_random_start(sp, m))
    one = step(s, 7)
    for _ in range(7):
        s = step(s)
    np.testing.assert_array_equal(one.u, s.u)
    np.testing.assert_array_equal(one.v, s.v)


def test_forces_equal_the_evaluator_and_breaking_follows_the_criterion_on_the_same_displacement():
    sp, m = _plate(size=(12 * A, 10 * A))
    model = sp.model
    rng = np.random.default_rng(3)
    u0 = 2e-6 * rng.standard_normal((model.n_particles, 2))
    alpha = 1.5e-3
    init, step = dynamics(model, m, 0.5 * stable_time_step(model, m), criteria=FailureCriteria(CriticalStretch(alpha)),
                          materials=sp.scene)
    s0 = init(u0)
    np.testing.assert_allclose(s0.force, Evaluator(model).forces(u0[None])[0], rtol=1e-12, atol=1e-9)
    s1 = step(s0)
    dl = Evaluator(model).half_elongations(s1.u[None])[0]
    expected = 2 * dl / np.linalg.norm(model.vectors, axis=1) >= alpha
    assert 0 < expected.sum() < model.n_bonds
    np.testing.assert_array_equal(s1.broken_at >= 0, expected)
    assert np.all(s1.broken_at[expected] == 1)
    after = Evaluator(model, BondState(~expected)).forces(s1.u[None])[0]
    np.testing.assert_allclose(s1.force, after, rtol=1e-10, atol=1e-9 * np.abs(after).max())


def test_force_breaking_follows_the_bond_force_of_the_same_displacement():
    """A critical force from a calibrated tensile strength (lattice.failure, on the specimen's scene):
    after one step the broken bonds are those whose bond force g / 2 (lattice.Evaluator) reached it."""
    from lattice import TensileStrength

    sp, m = _plate(size=(12 * A, 10 * A))
    model = sp.model
    u0 = 2e-6 * np.random.default_rng(4).standard_normal((model.n_particles, 2))
    criteria = FailureCriteria(TensileStrength(100e6, measure="force"))
    init, step = dynamics(model, m, 0.5 * stable_time_step(model, m), criteria=criteria, materials=sp.scene)
    s1 = step(init(u0))
    ev = Evaluator(model)
    force = 0.5 * ev.bond_gradient(ev.half_elongations(s1.u[None]))[0]
    F_c = lattice.failure.bond_thresholds(model, criteria, sp.scene)
    expected = force >= F_c
    assert 0 < expected.sum() < model.n_bonds
    np.testing.assert_array_equal(s1.broken_at >= 0, expected)


@pytest.mark.parametrize("criterion", [CriticalStretch(1e-6), CriticalForce(1e-3)])
def test_only_bonds_in_tension_break(criterion):
    sp, m = _plate()
    x = sp.model.positions - sp.model.positions.mean(0)
    init, step = dynamics(sp.model, m, 0.5 * stable_time_step(sp.model, m), criteria=FailureCriteria(criterion))
    squeezed = step(init(-1e-4 * x))  # every bond shorter: none breaks, however small the threshold
    assert squeezed.n_broken == 0
    stretched = step(init(1e-4 * x))  # every bond longer: all break in the first step
    assert stretched.n_broken == sp.model.n_bonds
    assert np.all(stretched.force == 0.0)


def test_a_time_step_above_the_stable_one_is_refused():
    sp, m = _plate()
    dt = stable_time_step(sp.model, m, damping=1e5)
    dynamics(sp.model, m, dt, damping=1e5)
    with pytest.raises(InputError, match=r"above the stable time step .* lower `dt`") as err:
        dynamics(sp.model, m, 1.01 * dt, damping=1e5)
    assert "\n" not in str(err.value)


def test_prescribed_velocity_displacement_and_force():
    sp, m = _plate()
    left, right, top = (Box((-1, -1), (1.2 * A, 1)), Box((8.8 * A, -1), (1, 1)), Box((-1, 7 * A), (1, 1)))
    dt = 0.5 * stable_time_step(sp.model, m)
    F = 3.0e4
    loads = [Load("left", left, "velocity", 0, lambda t: -2.0 * t / dt),
             Load("right", right, "displacement", 0, lambda t: 1e-3 * t),
             Load("top", top, "force", 1, F)]
    init, step = dynamics(sp.model, m, dt, loads=loads)
    s = step(init(), 50)
    il, ir, it = (sp.select(r) for r in (left, right, top))
    np.testing.assert_allclose(s.v[il, 0], -2.0 * 50, rtol=1e-12)
    np.testing.assert_allclose(s.u[ir, 0], 1e-3 * 50 * dt, rtol=1e-12)
    free = np.setdiff1d(np.arange(sp.model.n_particles), np.union1d(il, ir))
    # along y only the force load acts (the kinematic loads hold x): the y momentum is its impulse
    assert np.isclose((m * s.v[:, 1]).sum(), F * 50 * dt, rtol=1e-9)
    assert np.all(np.isfinite(s.u[free]))


def _wave_speed(structure, shells, component):
    """Speed of a long-wavelength pulse along x in a bar periodic across, from the motion of the
    centroid of the right-going half."""
    st = get_structure(structure, shells)
    edge = np.diag(st.cell) * A
    cells = np.ones(st.dim, dtype=int) * (2 if st.dim == 2 else 1)
    cells[0] = 300
    sp = specimen(MAT, structure, cells * edge, A, shells=shells, periodic=(False,) + (True,) * (st.dim - 1))
    m = specimen_masses(sp)
    x = sp.model.positions[:, 0]
    x0, w = 120 * edge[0], 6 * edge[0]  # neither half meets a free end
    u0 = np.zeros((sp.model.n_particles, st.dim))
    u0[:, component] = 1e-9 * np.exp(-(((x - x0) / w) ** 2))
    dt = 0.9 * stable_time_step(sp.model, m)
    init, step = dynamics(sp.model, m, dt)
    right = x > x0

    def centroid(s):
        a = s.u[right, component] ** 2
        return float((x[right] * a).sum() / a.sum())

    s = step(init(u0), int(30 * edge[0] / 5000.0 / dt))  # the halves have parted
    t1, c1 = s.time, centroid(s)
    s = step(s, int(80 * edge[0] / 6000.0 / dt))  # the faster half stays clear of the free end
    return (centroid(s) - c1) / (s.time - t1), sp


@pytest.mark.parametrize("structure,shells,component,voigt", [
    ("hex", 1, 0, 0), ("hex", 1, 1, 2), ("bcc", 2, 0, 0), ("bcc", 2, 1, 5)])
def test_long_wavelength_pulse_travels_at_sqrt_c_over_rho(structure, shells, component, voigt):
    """c = sqrt(C11 / rho) (longitudinal) and sqrt(C66 / rho) (transverse) with C of the periodic
    cell from solvers.homogenize and rho the particle mass over the particle volume."""
    c, sp = _wave_speed(structure, shells, component)
    dim = sp.dim
    cell = lattice.discretize(rve.homogeneous(MAT, dim=dim), structure, cells=2, shells=shells)
    C = solvers.homogenize(cell).C
    st = get_structure(structure, shells)
    rho = specimen_masses(sp)[0] / (st.particle_volume * A**dim * sp.model.thickness ** (dim == 2))
    assert c == pytest.approx(np.sqrt(C[voigt, voigt] / rho), rel=0.01)


def _double_notched_bar(v=0.5, ramp=2e-5):
    """A 30 x 8 mm bar with two edge cracks leaving a 2 mm ligament, pulled apart by grips at both ends."""
    L, H = 30 * A, 8 * A
    cracks = [Crack((L / 2, -1e-9), (0.0, 3 * A)), Crack((L / 2, H + 1e-9), (0.0, -3 * A))]
    sp = specimen(MAT, "hex", (L, H), 0.5 * A, cracks=cracks)
    loads = [Load("left", Box((-1, -1), (1 * A, 1)), "velocity", 0, lambda t: -min(t / ramp, 1.0) * v),
             Load("right", Box((L - 1 * A, -1), (1, 1)), "velocity", 0, lambda t: min(t / ramp, 1.0) * v)]
    return sp, loads


@pytest.mark.slow
def test_a_specimen_that_breaks_in_two_keeps_both_pieces():
    """The ligament breaks and the halves leave with their grips: every particle is kept and finite,
    each half moves rigidly at its grip's velocity (kinetic energy 1/2 M v^2), and nothing is left
    to carry load across the crack (strain energy and reactions vanish against their peaks).

    Connectivity of the intact bonds is not the test: in the linearized kinematics of the model a
    bond only measures the relative displacement along its reference direction, so a chain of
    bonds turned by the opening can span a crack without stretching (see solvers.dynamics)."""
    v = 0.5
    sp, loads = _double_notched_bar(v)
    m = specimen_masses(sp)
    c = 3e4
    dt = 0.9 * stable_time_step(sp.model, m, damping=c)
    res = run(sp, dt, 8000, every=500, loads=loads, damping=c, criteria=FailureCriteria(CriticalStretch(2e-3)),
              crack_direction=(0.0, 1.0), crack_region=Box((5 * A, -1), (25 * A, 1)))
    s, h = res.state, res.history
    assert s.u.shape == (sp.model.n_particles, 2)
    assert np.all(np.isfinite(s.u)) and np.all(np.isfinite(s.v))
    assert s.n_broken > 0 and 3 * A <= h["crack_tip_m"].iloc[-1] <= 5 * A  # the ligament broke
    x = sp.model.positions[:, 0]
    left, right = x < 15 * A, x > 15 * A
    np.testing.assert_allclose([s.v[left, 0].mean(), s.v[right, 0].mean()], [-v, v], rtol=0.02)
    assert s.kinetic == pytest.approx(0.5 * m.sum() * v**2, rel=0.05)
    assert s.strain < 1e-3 * h["strain_J"].max()
    for side in ("left", "right"):
        r = h[f"reaction_{side}_N"]
        assert abs(r.iloc[-1]) < 0.05 * r.abs().max()
    assert h["broken_bonds"].is_monotonic_increasing and h["broken_bonds"].iloc[-1] == s.n_broken


@pytest.mark.slow
def test_with_the_finite_stretch_the_two_pieces_part_in_the_bond_graph_too():
    sp, loads = _double_notched_bar(0.5)
    m = specimen_masses(sp)
    c = 3e4
    dt = 0.9 * stable_time_step(sp.model, m, damping=c)
    res = run(sp, dt, 4000, every=1000, loads=loads, damping=c, stretch="finite",
              criteria=FailureCriteria(CriticalStretch(2e-3)))
    sizes = np.bincount(connectivity(sp.model, res.state.bonds).component)
    assert np.count_nonzero(sizes > 0.3 * sp.model.n_particles) == 2, sizes
    assert np.all(np.isfinite(res.state.u))


def test_finite_stretch_breaks_the_bonds_whose_current_length_reached_the_threshold():
    sp, m = _plate(size=(12 * A, 10 * A))
    model = sp.model
    u0 = 2e-6 * np.random.default_rng(5).standard_normal((model.n_particles, 2))
    alpha = 1.5e-3
    init, step = dynamics(model, m, 0.5 * stable_time_step(model, m), stretch="finite",
                          criteria=FailureCriteria(CriticalStretch(alpha)))
    s1 = step(init(u0))
    i, j = model.bonds.T
    L = np.linalg.norm(model.vectors, axis=1)
    current = np.linalg.norm(model.vectors + s1.u[j] - s1.u[i], axis=1)
    expected = current / L - 1 >= alpha
    assert 0 < expected.sum() < model.n_bonds
    np.testing.assert_array_equal(s1.broken_at >= 0, expected)
    with pytest.raises(InputError, match="applies to stretch criteria"):
        dynamics(model, m, 1e-9, stretch="finite", criteria=FailureCriteria(CriticalForce(1.0)))
    with pytest.raises(InputError, match="`stretch` must be one of"):
        dynamics(model, m, 1e-9, stretch="exact")


@pytest.mark.parametrize("case", ["nu045", "contrast1e3"])
def test_nearly_incompressible_and_high_contrast_specimens_run_stably(case):
    if case == "nu045":
        sp, m = _plate(rve.Isotropic(E=70e9, nu=0.45, density=2700.0), size=(12 * A, 10 * A))
    else:
        labels = np.zeros((4, 4), dtype=np.int64)
        labels[1:3, 1:3] = 1
        soft, stiff = rve.Isotropic(E=1e9, nu=0.3, density=1000.0), rve.Isotropic(E=1e12, nu=0.2, density=4000.0)
        scene = rve.voxels(labels, [soft, stiff], voxel_size=1.5 * A)
        sp, m = _plate(scene, size=(12 * A, 12 * A))
        assert set(np.unique(sp.model.phase)) == {0, 1}
    dt = 0.9 * stable_time_step(sp.model, m)
    init, step = dynamics(sp.model, m, dt)
    s0 = init(*_random_start(sp, m))
    s1 = step(s0, 10_000)  # an unstable mode would grow by orders of magnitude over these steps
    assert np.all(np.isfinite(s1.u))
    assert abs(s1.invariant - s0.invariant) <= 1e-6 * s0.invariant
    assert s1.kinetic + s1.strain <= 2.0 * s0.invariant


@pytest.mark.slow
def test_the_crack_tip_can_follow_only_the_crack_grown_from_the_pre_crack():
    sp, loads = _double_notched_bar(v=2.0, ramp=1e-6)
    dt = 0.9 * stable_time_step(sp.model, specimen_masses(sp))
    kw = dict(every=100, loads=loads, criteria=FailureCriteria(CriticalStretch(1e-3)), crack_direction=(0.0, 1.0))
    tips = [run(sp, dt, 300, crack_origin=o, **kw).history["crack_tip_m"].iloc[-1]
            for o in (None, (15 * A, 3 * A), (2 * A, 6 * A))]
    assert np.isfinite(tips[0]) and np.isfinite(tips[1]) and 3 * A < tips[1] <= tips[0]
    assert np.isnan(tips[2])  # nothing broke near that point


@pytest.mark.slow
def test_run_records_every_n_steps_and_writes_vtk_frames(tmp_path):
    sp, loads = _double_notched_bar()
    dt = 0.5 * stable_time_step(sp.model, specimen_masses(sp))
    res = run(sp, dt, 45, every=20, loads=loads, vtk_dir=tmp_path, vtk_every=2)
    assert res.history["step"].tolist() == [0, 20, 40, 45]
    assert [p.name for p in res.frames] == ["frame_00000.vtp", "frame_00001.vtp"]
    assert all(p.exists() for p in res.frames)
    assert res.particle_steps_per_s > 0


def test_bad_loads_and_states_are_refused():
    sp, m = _plate()
    dt = 0.5 * stable_time_step(sp.model, m)
    box = Box((-1, -1), (1.2 * A, 1))
    with pytest.raises(InputError, match="both act on component 0"):
        dynamics(sp.model, m, dt, loads=[Load("a", box, "velocity", 0, 1.0), Load("b", box, "force", 0, 1.0)])
    with pytest.raises(InputError, match="selects no particle"):
        dynamics(sp.model, m, dt, loads=[Load("a", Box((5, 5), (6, 6)), "velocity", 0, 1.0)])
    with pytest.raises(InputError, match="`kind` must be one of"):
        Load("a", box, "pressure", 0, 1.0)
    init, step = dynamics(sp.model, m, dt, loads=[Load("a", box, "velocity", 0, lambda t: float("nan"))])
    with pytest.raises(InputError, match="must return finite numbers"):
        init()
    with pytest.raises(InputError, match="`masses` must be given"):
        run(sp.model, dt, 10)


@pytest.mark.slow
def test_a_slowly_pulled_bar_breaks_at_the_quasi_static_strength():
    """A bar periodic across (uniaxial strain), its ends pulled apart over 400 us (about 120 wave
    transits), breaks at the peak stress solvers.fracture finds for the periodic cell under
    uniaxial strain, within 2 % (measured +0.1 %; +0.7 % over 200 us, +11 % over 100 us). The grips
    hold one cell at each end; six cells at each end get a ten times larger critical stretch so
    that the bar breaks in its uniform gauge section, not at the grips' edges, where the rigid grip
    concentrates the stress (like the shoulders of a dog-bone specimen)."""
    st = get_structure("hex", 1)
    a = 0.5e-3
    edge = np.diag(st.cell) * a
    size = np.array([40, 2]) * edge
    labels = np.zeros((40, 1), dtype=np.int64)
    labels[:6] = labels[-6:] = 1
    sp = specimen(rve.voxels(labels, [MAT, MAT], voxel_size=(edge[0], 2 * edge[1])), "hex", size, a,
                  periodic=(False, True))
    criteria = FailureCriteria((CriticalStretch(1e-3), CriticalStretch(1e-2)), interface="weaker")
    T, ramp, L = 400e-6, 20e-6, size[0]
    rate = 1.5e-3 * L / T

    def pull(t):  # the grip's velocity ramps up smoothly over `ramp`
        return rate * (t - ramp / 2) if t > ramp else rate * t * t / (2 * ramp)

    loads = [Load("left", Box((-1, -1), (1.2 * edge[0], 1)), "displacement", 0, 0.0),
             Load("right", Box((L - 1.2 * edge[0], -1), (1, 1)), "displacement", 0, pull)]
    m = specimen_masses(sp)
    c = 1e5  # damps the start-up waves (decay time 2 / c = 20 us); its drag is 0.2 % of the stress
    dt = 0.9 * stable_time_step(sp.model, m, damping=c)
    res = run(sp, dt, int(T / dt), every=5, loads=loads, criteria=criteria, damping=c)
    h = res.history
    peak = h["reaction_right_N"].max() / (size[1] * sp.model.thickness)
    assert h["broken_bonds"].iloc[-1] > 0
    cell = lattice.discretize(rve.homogeneous(MAT, dim=2), "hex", cells=4)
    quasi_static = solvers.fracture.run(cell, FailureCriteria(CriticalStretch(1e-3)),
                                        solvers.uniaxial_strain([1, 0], dim=2)).strength
    assert peak == pytest.approx(quasi_static, rel=0.02)


def test_a_run_continued_from_its_state_equals_one_run():
    sp, loads = _double_notched_bar(v=2.0, ramp=1e-6)
    dt = 0.9 * stable_time_step(sp.model, specimen_masses(sp))
    kw = dict(every=25, loads=loads, criteria=FailureCriteria(CriticalStretch(1e-3)))
    whole = run(sp, dt, 100, **kw)
    half = run(sp, dt, 50, **kw)
    rest = run(sp, dt, 50, start=half.state, **kw)
    assert whole.state.n_broken > 0
    np.testing.assert_array_equal(rest.state.u, whole.state.u)
    np.testing.assert_array_equal(rest.state.broken_at, whole.state.broken_at)
    assert rest.history["step"].tolist() == [50, 75, 100]


def test_a_macroscopic_strain_on_a_periodic_lattice_gives_the_affine_state_and_its_stress():
    """A perfect periodic lattice under a constant macroscopic strain is in equilibrium at zero
    fluctuation (a Bravais lattice deforms affinely): nothing moves and the virial stress is C e
    with C from solvers.homogenize."""
    model = lattice.discretize(rve.homogeneous(MAT, dim=2), "hex", cells=4)
    from solvers.explicit import particle_masses

    m = particle_masses(model, 2700.0)
    e = np.array([1e-4, -3e-5, 2e-5])
    init, step = dynamics(model, m, 0.5 * stable_time_step(model, m), strain=e)
    s = step(init(), 100)
    assert np.abs(s.u).max() < 1e-12 * A
    C = solvers.homogenize(model).C
    np.testing.assert_allclose(s.macro_stress, C @ e, rtol=1e-9, atol=1e-9 * np.abs(C @ e).max())
    with pytest.raises(InputError, match="needs a periodic model"):
        sp, ms = _plate()
        dynamics(sp.model, ms, 1e-9, strain=e)


@pytest.mark.slow
def test_rate_dependent_rve_strength_approaches_the_quasi_static_one():
    """solvers.rate_strength on a two-phase periodic RVE under uniaxial strain at rates over three
    decades: the peak path stress approaches the strength of solvers.fracture.run on the same
    model and path (measured -12.7, +1.8, -0.01, -0.01 %), through the same FractureResult."""
    from solvers.explicit import particle_masses
    from solvers.rate_strength import rate_strength

    labels = (np.random.default_rng(0).random((8, 5)) < 0.3).astype(np.int64)
    scene = rve.voxels(labels, [MAT, rve.Isotropic(E=400e9, nu=0.2, density=4000.0)],
                       voxel_size=(A, np.sqrt(3) * A))
    model = lattice.discretize(scene, "hex", cells=8)
    criteria = FailureCriteria((CriticalStretch(1e-3), CriticalStretch(2e-3)))
    path = solvers.uniaxial_strain([1, 0], dim=2)
    qs = solvers.fracture.run(model, criteria, path).to_record()
    m = particle_masses(model, [2700.0, 4000.0])
    errors = []
    for rate in (2e3, 2e2, 2e1, 2e0):  # 1/s; the RVE fails after about 20, 85, 680, 6,400 steps
        res = rate_strength(model, criteria, path, rate, masses=m, ramp=1e-4 / rate, every=5)
        rec = res.to_record()
        assert set(rec) == set(qs) and rec["status"] == "failed" and "strength (peak stress)" in res.summary()
        errors.append(rec["strength_Pa"] / qs["strength_Pa"] - 1)
    assert all(abs(b) <= abs(a) + 1e-4 for a, b in zip(errors, errors[1:])), errors
    assert abs(errors[0]) > 0.05 and abs(errors[-1]) < 0.002, errors
    assert rec["initial_stiffness_Pa"] == pytest.approx(qs["initial_stiffness_Pa"], rel=1e-3)
    with pytest.raises(InputError, match="pure strain path"):
        rate_strength(model, criteria, solvers.uniaxial_stress([1, 0], dim=2), 1.0, masses=m)


def test_a_checkpoint_file_resumes_the_run_bit_for_bit(tmp_path):
    from solvers.dynamics_checkpoints import CheckpointError, load_state, save_state

    sp, loads = _double_notched_bar(v=2.0, ramp=1e-6)
    dt = 0.9 * stable_time_step(sp.model, specimen_masses(sp))
    kw = dict(every=25, loads=loads, criteria=FailureCriteria(CriticalStretch(1e-3)))
    whole = run(sp, dt, 100, **kw)
    half = run(sp, dt, 50, **kw)
    path = save_state(half.state, sp.model, tmp_path / "state.npz")
    rest = run(sp, dt, 50, start=load_state(path, sp.model), **kw)
    np.testing.assert_array_equal(rest.state.u, whole.state.u)
    np.testing.assert_array_equal(rest.state.broken_at, whole.state.broken_at)
    other, _ = _plate()
    with pytest.raises(CheckpointError, match="another model"):
        load_state(path, other.model)
    (tmp_path / "bad.npz").write_bytes(b"not a file")
    with pytest.raises(CheckpointError, match="not a state file"):
        load_state(tmp_path / "bad.npz", sp.model)


@pytest.mark.slow
def test_results_do_not_depend_on_the_thread_count():
    """Every pass gathers per bond or per particle in a fixed order, so one and two numba threads
    give the same bits, breaking included."""
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba has one thread")
    sp = specimen(MAT, "hex", (20 * A, 10 * A), 0.5 * A, cracks=[Crack((0.0, 5 * A), (5 * A, 0.0))])
    m = specimen_masses(sp)
    loads = [Load("top", Box((-1, 9.5 * A), (1, 1)), "velocity", 1, 2.0),
             Load("bottom", Box((-1, -1), (1, 0.5 * A)), "velocity", 1, -2.0)]
    states = []
    for threads in (1, 2):
        init, step = dynamics(sp.model, m, 0.9 * stable_time_step(sp.model, m), loads=loads,
                              criteria=FailureCriteria(CriticalStretch(1e-3)), threads=threads)
        states.append(step(init(), 100))
    assert states[0].n_broken > 0
    np.testing.assert_array_equal(states[0].u, states[1].u)
    np.testing.assert_array_equal(states[0].broken_at, states[1].broken_at)
