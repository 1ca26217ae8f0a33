"""Explicit solvers: Verlet energy conservation and stability limit, wave speeds against the
continuum, dynamic relaxation against the implicit solution."""

import numpy as np
import pytest
import scipy.sparse.linalg as spla

import lattice
import rve
import rve.errors
import solvers
from lattice import Evaluator
from solvers.explicit import continuum_time_step, particle_masses, relax, stable_time_step, stiffness_row_sums, verlet
from solvers.operators import assemble_stiffness
from tests.conftest import two_phase_labels

MATS = [rve.Isotropic(E=70e9, nu=0.3), rve.Isotropic(E=450e9, nu=0.17)]
RHO = [2700.0, 3900.0]


def _composite():
    return lattice.discretize(rve.voxels(two_phase_labels((4, 4, 4), seed=2), MATS), "bcc", cells=4)


def _affine_load(model, amplitude=1e-3, seed=0):
    return np.random.default_rng(seed).standard_normal(6 if model.dim == 3 else 3) * amplitude


def test_row_sums_bound_the_assembled_gershgorin_sums():
    m = _composite()
    K = assemble_stiffness(m)
    exact = np.asarray(abs(K).sum(axis=1)).ravel().reshape(m.n_particles, m.dim)
    bound = stiffness_row_sums(m)
    assert np.all(bound >= exact * (1 - 1e-12))
    assert np.median(bound / exact) < 3.0  # a useful bound, not a huge one


@pytest.mark.slow
def test_stable_time_step_is_below_the_exact_limit_and_the_limit_is_sharp():
    """dt_safe <= 2 / omega_max (exact, from the eigenvalues of M^-1 K); Verlet stays bounded just
    below the exact limit and blows up just above it."""
    m = _composite()
    mass = particle_masses(m, RHO)
    fixed = np.zeros(m.n_particles, dtype=bool)
    fixed[m.pinned] = True
    free = np.repeat(~fixed, 3)
    K = assemble_stiffness(m)[free][:, free]
    Minv = 1.0 / np.repeat(mass, 3)[free]
    lam = spla.eigsh(K.multiply(np.sqrt(Minv)[:, None]).multiply(np.sqrt(Minv)[None, :]).tocsr(), k=1,
                     which="LA", return_eigenvectors=False)[0]
    dt_exact = 2.0 / np.sqrt(lam)
    dt_safe = stable_time_step(m, mass)
    assert 0.3 * dt_exact < dt_safe <= dt_exact
    u0 = np.random.default_rng(1).standard_normal((m.n_particles, 3)) * 1e-9
    u0[fixed] = 0
    for factor in (0.98, 1.05):  # above stable_time_step: admitted through the exact `dt_limit`
        init, step = verlet(m, mass, factor * dt_exact, dt_limit=1.1 * dt_exact)
        s = init(np.zeros(6), u=u0)
        e0 = step.forces.energy(s.mechanical.u, s.mechanical.strain)
        for _ in range(600 if factor < 1 else 300):
            s = step(s)
        e = step.forces.energy(s.mechanical.u, s.mechanical.strain) + s.kinetic
        assert bool(e < 10 * e0) == (factor < 1), (factor, e / e0)
        if factor > 1:  # the growing run ends in an error that names the stable step, never in NaN
            with pytest.raises(rve.errors.ConvergenceError, match=f"probably above the stable one.*{dt_safe:.6g}"):
                for _ in range(5000):
                    s = step(s)
    # eq. 4.3.3 (2 R / v_p, continuum) is of the same order as the exact lattice limit
    K0, G0 = MATS[0].bulk_modulus, MATS[0].stiffness[3, 3]
    assert 0.2 < continuum_time_step(m, K0, G0, RHO[0]) / dt_exact < 5


@pytest.mark.slow
def test_verlet_conserves_energy_without_damping():
    m = _composite()
    mass = particle_masses(m, RHO)
    dt = 0.2 * stable_time_step(m, mass)
    init, step = verlet(m, mass, dt)
    s = init(_affine_load(m))  # released from the affine state: it oscillates about equilibrium
    total = []
    for _ in range(800):
        s = step(s)
        total.append(step.forces.energy(s.mechanical.u, s.mechanical.strain) + s.kinetic)
    total = np.array(total)
    assert np.ptp(total) / total.mean() < 2e-3  # symplectic: bounded O(dt^2) oscillation
    assert abs(total[-100:].mean() - total[:100].mean()) / total.mean() < 5e-4  # no drift
    assert s.kinetic > 0 and s.mechanical.time == pytest.approx(800 * dt)


@pytest.mark.parametrize("polarization", ["longitudinal", "transverse"])
def test_standing_wave_frequency_matches_the_continuum_wave_speed(polarization):
    """A long-wavelength standing wave u = U sin(q z) in one column of a homogeneous sc lattice
    oscillates as cos(omega t) with omega = c q, c = sqrt(C33 / rho) (longitudinal) or
    sqrt(C44 / rho) (transverse): the masses, the springs and the volumetric term together give
    the continuum's dynamics. Lattice dispersion at q a = 2 pi / 32 is below 0.2 %."""
    mat, rho, n = MATS[0], RHO[0], 32
    m = lattice.discretize(rve.laminate([(mat, 1.0, 0.0)]), "sc", cells=n)
    mass = particle_masses(m, rho)
    L = m.cell[2, 2]
    q = 2 * np.pi / L
    z = m.positions[:, 2]
    comp = 2 if polarization == "longitudinal" else 0
    C = mat.stiffness
    c = np.sqrt((C[2, 2] if comp == 2 else C[4, 4]) / rho)
    omega = c * q
    u0 = np.zeros((m.n_particles, 3))
    u0[:, comp] = 1e-9 * np.sin(q * z)
    dt = 0.05 * stable_time_step(m, mass)
    init, step = verlet(m, mass, dt, fixed=np.zeros(m.n_particles, dtype=bool))
    s = init(np.zeros(6), u=u0)
    amp, t = [], []
    while s.mechanical.time < 1.2 * np.pi / omega:
        s = step(s)
        amp.append(2.0 / m.n_particles * np.sum(s.mechanical.u[:, comp] * np.sin(q * z)) / 1e-9)
        t.append(s.mechanical.time)
    amp, t = np.array(amp), np.array(t)
    k = np.flatnonzero(np.diff(np.sign(amp)) != 0)[0]  # first zero crossing: omega t = pi / 2
    t0 = t[k] - amp[k] * (t[k + 1] - t[k]) / (amp[k + 1] - amp[k])
    assert t0 == pytest.approx(0.5 * np.pi / omega, rel=4e-3)


@pytest.mark.slow
@pytest.mark.parametrize("method", [pytest.param("adaptive", marks=pytest.mark.slow), "kinetic"])
def test_dynamic_relaxation_reaches_the_implicit_solution(method):
    m = _composite()
    e = _affine_load(m)
    ev = Evaluator(m)
    f = ev.forces(np.zeros((1, m.n_particles, 3)), e[None])
    u_ref, _ = solvers.solve(m, f, rtol=1e-12, method="direct")
    kw = {"masses": particle_masses(m, RHO)} if method == "kinetic" else {}
    state, info = relax(m, e, method=method, rtol=1e-9, max_steps=200_000, **kw)
    assert info.converged and info.residual_norm <= info.tolerance
    du = np.abs(state.u - u_ref[0]).max() / np.abs(u_ref).max()
    assert du < 1e-6
    U = ev.energy(state.u[None], e[None])[0]
    assert U == pytest.approx(ev.energy(u_ref, e[None])[0], rel=1e-10)
    if method == "kinetic":
        assert info.resets > 0


def test_dynamic_relaxation_raises_when_it_does_not_converge():
    m = _composite()
    with pytest.raises(rve.errors.ConvergenceError, match="did not converge in 20 steps"):
        relax(m, _affine_load(m), max_steps=20)


def test_unstable_time_step_is_refused_up_front():
    m = _composite()
    mass = particle_masses(m, RHO)
    dt = stable_time_step(m, mass)
    with pytest.raises(ValueError, match=f"`dt` must be <= the stable time step {dt:.6g} s"):
        relax(m, _affine_load(m), method="kinetic", masses=mass, dt=5 * dt, max_steps=5000)


@pytest.mark.parametrize("kw, match", [
    (dict(method="fire"), "`method` must be one of"),
    (dict(method="kinetic"), "needs `masses`"),
    (dict(method="adaptive", dt=1e-9), "chooses its own"),
    (dict(rtol=2.0), "`rtol` must lie in"),
    (dict(max_steps=0), "`max_steps` must be an integer >= 1"),
])
def test_bad_relaxation_options(kw, match):
    m = _composite()
    with pytest.raises(ValueError, match=match):
        relax(m, _affine_load(m), **kw)


@pytest.mark.parametrize("density, match", [([1.0, 2.0, 3.0], "one per phase"), (-1.0, "> 0"), (np.nan, "> 0")])
def test_bad_densities(density, match):
    with pytest.raises(ValueError, match=match):
        particle_masses(_composite(), density)
