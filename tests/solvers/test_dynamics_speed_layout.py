"""The compact kernel layout of solvers.dynamics (constants by type, unsigned indices, the kick fused
with the next drift) changes nothing in the physics.

Independent routes: the type tables against the model's own per-bond arrays, bit for bit; a few
steps with bond breaking against a plain numpy velocity Verlet written bond by bond here (np.add.at
scatters instead of the kernels' incidence gathers); one thread against two, bit for bit.
"""

import numpy as np
import pytest

import rve
from lattice import CriticalStretch, FailureCriteria
from lattice.specimen import specimen
from lattice.tables import distinct_rows
from solvers.dynamics import _topology, dynamics, specimen_masses
from solvers.explicit import stable_time_step

MAT = rve.Isotropic(E=70e9, nu=0.3, density=2700.0)
A = 1e-3
CASES = [("hex", (8 * A, 6 * A), 2), ("bcc", (3 * A, 3 * A, 3 * A), 2)]


def _setup(structure, size, shells, alpha=1.2e-3):
    sp = specimen(MAT, structure, size, A, shells=shells)
    m = specimen_masses(sp)
    dt = 0.5 * stable_time_step(sp.model, m)
    crit = FailureCriteria(CriticalStretch(alpha))
    rng = np.random.default_rng(7)
    n, d = sp.model.n_particles, sp.model.dim
    return sp, m, dt, crit, 3e-6 * rng.standard_normal((n, d)), 2.0 * rng.standard_normal((n, d))


def test_types_keep_every_row_bit_for_bit_numbered_by_first_use():
    rows = np.array([[1.0, 2.0], [0.0, 1.0], [1.0, 2.0], [-0.0, 1.0], [0.0, 1.0]])
    kind, table = distinct_rows(rows)
    np.testing.assert_array_equal(table[kind].view(np.uint64), rows.view(np.uint64))  # -0.0 kept apart from 0.0
    assert kind.tolist() == [0, 1, 0, 2, 1]


@pytest.mark.parametrize("structure,size,shells", CASES)
def test_type_tables_hold_the_models_constants(structure, size, shells):
    sp, *_ = _setup(structure, size, shells)
    model = sp.model
    crit = np.linspace(1.0, 2.0, model.n_bonds)  # a threshold per bond: as many bond types as bonds
    bonds, btype, btab, vcell, inc_ptr, cell_ptr, inc_bond, inc_type, etab = _topology(model, crit)
    d = model.dim
    np.testing.assert_array_equal(bonds, model.bonds)
    np.testing.assert_array_equal(vcell, model.vcell)
    row = btab[btype]
    np.testing.assert_array_equal(row[:, :d], model.unit_vectors)
    np.testing.assert_array_equal(row[:, 3], 2.0 * model.k)
    np.testing.assert_array_equal(row[:, [4, 6]], model.tau)
    np.testing.assert_array_equal(row[:, [5, 7]], model.w)
    np.testing.assert_array_equal(row[:, 8], crit)
    end = np.where(model.bonds[inc_bond, 0] == np.repeat(np.arange(model.n_particles), np.diff(inc_ptr)), 0, 1)
    ent = etab[inc_type]
    np.testing.assert_array_equal(ent[:, :d], np.where(end == 0, 0.5, -0.5)[:, None] * model.unit_vectors[inc_bond])
    np.testing.assert_array_equal(ent[:, 3], model.w[inc_bond, end])
    np.testing.assert_array_equal(ent[:, 4], model.tau[inc_bond, end])
    assert etab.shape[0] <= 2 * btab.shape[0]


def _reference_steps(model, m, dt, alpha, u, v, nsteps):
    """Velocity Verlet with a linear critical stretch, bond by bond in numpy (module docstring of solvers.dynamics)."""
    b0, b1 = model.bonds[:, 0], model.bonds[:, 1]
    nvec, c = model.unit_vectors, model.vcell
    L = np.linalg.norm(model.vectors, axis=1)
    broken = -np.ones(model.n_bonds, dtype=np.int64)

    def forces(u, stamp):
        dl = 0.5 * np.sum(nvec * (u[b1] - u[b0]), axis=1)
        if stamp > 0:
            broken[(broken < 0) & (2.0 * dl / L >= alpha)] = stamp
        dl[broken >= 0] = 0.0
        S = np.zeros((model.n_particles, model.n_vcells))
        P = np.zeros_like(S)
        for e, ends in ((0, b0), (1, b1)):
            np.add.at(S, (ends, c), model.w[:, e] * dl)
            np.add.at(P, (ends, c), model.tau[:, e] * dl)
        g = (2.0 * model.k * dl + 0.5 * (model.tau[:, 0] * S[b0, c] + model.w[:, 0] * P[b0, c])
             + 0.5 * (model.tau[:, 1] * S[b1, c] + model.w[:, 1] * P[b1, c]))
        g[broken >= 0] = 0.0
        f = np.zeros_like(u)
        np.add.at(f, b0, 0.5 * g[:, None] * nvec)
        np.add.at(f, b1, -0.5 * g[:, None] * nvec)
        return f

    a = forces(u, 0) / m[:, None]
    for s in range(1, nsteps + 1):
        v = v + 0.5 * dt * a
        u = u + dt * v
        a = forces(u, s) / m[:, None]
        v = v + 0.5 * dt * a
    return u, v, broken


@pytest.mark.parametrize("structure,size,shells", CASES)
def test_steps_with_breaking_equal_a_plain_numpy_verlet(structure, size, shells):
    sp, m, dt, crit, u0, v0 = _setup(structure, size, shells)
    init, step = dynamics(sp.model, m, dt, criteria=crit, threads=1)
    s = step(init(u0, v0), 12)
    u, v, broken = _reference_steps(sp.model, m, dt, 1.2e-3, u0, v0, 12)
    assert 0 < s.n_broken < sp.model.n_bonds
    np.testing.assert_array_equal(s.broken_at, broken)
    scale = np.abs(u).max()
    np.testing.assert_allclose(s.u, u, rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(s.v, v, rtol=0, atol=1e-11 * np.abs(v).max())


@pytest.mark.parametrize("structure,size,shells", CASES)
def test_one_thread_and_two_give_the_same_bits(structure, size, shells):
    sp, m, dt, crit, u0, v0 = _setup(structure, size, shells)
    out = []
    for threads in (1, 2):
        init, step = dynamics(sp.model, m, dt, criteria=crit, threads=threads)
        out.append(step(step(init(u0, v0), 7), 5))  # two calls: the fused drift restarts at a call's first step
    a, b = out
    for name in ("u", "v", "accel", "force", "broken_at"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.strain == b.strain and a.n_broken > 0
