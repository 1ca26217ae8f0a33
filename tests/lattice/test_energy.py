"""Energy kernels: finite-difference forces, naive reference, Hessian properties, assembled == matrix-free."""

import numpy as np
import pytest

import lattice
from lattice import Evaluator
from rve import Isotropic, scene
from solvers.operators import StiffnessOperator, assemble_stiffness
from tests.conftest import PLY, two_phase_labels
from tests.reference import energy_naive


def _models():
    mats = [Isotropic(E=70e9, nu=0.3), Isotropic(E=450e9, nu=0.17)]
    lab3 = two_phase_labels((4, 4, 4), seed=3)
    lab3[0, 0, 0] = -1
    yield "bcc-voxels", lattice.discretize(scene.voxels(lab3, mats + [None]), "bcc", cells=4)
    lab2 = two_phase_labels((8, 8), seed=5)
    yield "hex-voxels", lattice.discretize(scene.voxels(lab2, mats, plane="stress"), "hex", cells=8, shells=2)
    yield "sc-laminate", lattice.discretize(scene.laminate([(PLY, 0.5, 0), (PLY, 0.5, 90)]), "sc", cells=4)
    yield "square", lattice.discretize(scene.voxels(lab2, mats), "square", cells=8)


MODELS = dict(_models())


def _random_state(name, rng):
    """A model of MODELS, its evaluator and a random small state (u, e)."""
    m = MODELS[name]
    u = rng.standard_normal((1, m.n_particles, m.dim)) * 1e-3 * m.spacing
    e = rng.standard_normal((1, 6 if m.dim == 3 else 3)) * 1e-3
    return m, Evaluator(m), u, e


@pytest.mark.parametrize("name", sorted(MODELS))
def test_energy_matches_naive_reference(name, rng):
    m, ev, u, e = _random_state(name, rng)
    U = ev.energy(u, e)[0]
    assert U == pytest.approx(energy_naive(m, u[0], e[0]), rel=1e-12)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_forces_are_minus_energy_gradient(name, rng):
    m, ev, u, e = _random_state(name, rng)
    f = ev.forces(u, e)[0]
    h = 1e-4 * m.spacing
    for p, a in [(0, 0), (m.n_particles // 2, 1), (m.n_particles - 1, m.dim - 1)]:
        up, um = u.copy(), u.copy()
        up[0, p, a] += h
        um[0, p, a] -= h
        fd = -(ev.energy(up, e)[0] - ev.energy(um, e)[0]) / (2 * h)
        assert f[p, a] == pytest.approx(fd, rel=1e-6, abs=1e-9 * np.abs(f).max())
    assert np.abs(f.sum(axis=0)).max() <= 1e-10 * np.abs(f).max()  # Newton's third law


@pytest.mark.parametrize("name", sorted(MODELS))
def test_hessian_symmetric_translation_free_and_matrix_free_equals_assembled(name, rng):
    m = MODELS[name]
    K = assemble_stiffness(m)
    assert abs(K - K.T).max() <= 1e-12 * abs(K).max()
    for a in range(m.dim):
        t = np.zeros((m.n_particles, m.dim))
        t[:, a] = 1.0
        assert np.abs(K @ t.ravel()).max() <= 1e-10 * abs(K).max()
    op = StiffnessOperator(m)
    V = rng.standard_normal((3, m.n_particles, m.dim))
    fused = op.apply(V)
    ref = op.evaluator.hessian_apply_reference(V)
    assembled = (K @ V.reshape(3, -1).T).T.reshape(V.shape)
    np.testing.assert_allclose(fused, assembled, rtol=1e-10, atol=1e-10 * np.abs(assembled).max())
    np.testing.assert_allclose(ref, assembled, rtol=1e-10, atol=1e-10 * np.abs(assembled).max())
    np.testing.assert_allclose(op @ V[0].ravel(), assembled[0].ravel(), rtol=1e-10, atol=1e-10 * np.abs(assembled).max())


@pytest.mark.parametrize("name", sorted(MODELS))
def test_hessian_positive_semidefinite_with_translation_nullspace(name):
    m = MODELS[name]
    w = np.linalg.eigvalsh(assemble_stiffness(m).toarray())
    assert w.min() > -1e-9 * w.max()
    n_zero = int((w < 1e-9 * w.max()).sum())
    assert n_zero == m.dim * int(m.component.max() + 1)


@pytest.mark.slow
def test_kernels_match_naive_loops_and_their_python_twins(rng):
    """Each numba kernel against explicit loops written independently (``tests.reference``), and
    its pure-Python body (``.py_func``, what a NUMBA_DISABLE_JIT coverage run executes) against both."""
    from lattice import _kernels
    from tests.reference import bond_quantities_naive

    m = MODELS["hex-voxels"]
    ev = Evaluator(m)
    nr = 2
    u = rng.standard_normal((nr, m.n_particles, m.dim))
    e = rng.standard_normal((nr, 3))
    ref = [bond_quantities_naive(m, u[r], e[r]) for r in range(nr)]
    dl_ref, S_ref, P_ref, g_ref, f_ref = (np.stack([q[k] for q in ref]) for k in range(5))
    aff = np.ascontiguousarray(e @ ev.A.T)
    out_c, out_p = np.empty((nr, m.n_bonds)), np.empty((nr, m.n_bonds))
    _kernels.bond_dl(u, m.bonds, ev.nvec, aff, out_c)
    _kernels.bond_dl.py_func(u, m.bonds, ev.nvec, aff, out_p)
    scale = np.abs(dl_ref).max()
    np.testing.assert_allclose(out_c, dl_ref, rtol=1e-12, atol=1e-13 * scale)
    np.testing.assert_allclose(out_p, dl_ref, rtol=1e-12, atol=1e-13 * scale)
    S, P = ev.sums(out_c)
    S2, P2 = np.empty_like(S), np.empty_like(P)
    _kernels.cell_sums.py_func(out_c, m.tau, m.w, m.vcell, ev.inc_ptr, ev.inc_bond, ev.inc_end, S2, P2)
    for got in (S, S2):
        np.testing.assert_allclose(got, S_ref, rtol=1e-11, atol=1e-12 * np.abs(S_ref).max())
    for got in (P, P2):
        np.testing.assert_allclose(got, P_ref, rtol=1e-11, atol=1e-12 * np.abs(P_ref).max())
    g = ev.bond_gradient(out_c)
    g2 = np.empty_like(g)
    _kernels.bond_gradient.py_func(out_c, m.k, m.tau, m.w, m.vcell, m.bonds, S, P, g2)
    for got in (g, g2):
        np.testing.assert_allclose(got, g_ref, rtol=1e-11, atol=1e-12 * np.abs(g_ref).max())
    f = ev.forces_from_gradient(g)
    f2 = np.empty_like(f)
    _kernels.particle_forces.py_func(g, ev.nvec, ev.inc_ptr, ev.inc_bond, ev.inc_end, f2)
    for got in (f, f2):
        np.testing.assert_allclose(got, f_ref, rtol=1e-11, atol=1e-12 * np.abs(f_ref).max())
    # Hessian action: the energy is quadratic, so K v = -f(v) at zero strain (naive loops)
    Kv_ref = -np.stack([bond_quantities_naive(m, u[r])[4] for r in range(nr)])
    for got in (ev.hessian_apply(u),):
        np.testing.assert_allclose(got, Kv_ref, rtol=1e-11, atol=1e-12 * np.abs(Kv_ref).max())
    e_out = np.empty(nr)
    _kernels.energies.py_func(out_c, m.k, S, P, e_out)
    U_ref = [energy_naive(m, u[r], e[r]) for r in range(nr)]
    np.testing.assert_allclose(e_out, U_ref, rtol=1e-12)
    np.testing.assert_allclose(ev.energy_of(out_c), U_ref, rtol=1e-12)


def test_solver_kernels_python_twins_agree(rng):
    from solvers import _kernels as sk

    A, B = rng.standard_normal((3, 50)), rng.standard_normal((3, 50))
    o1, o2 = np.empty(3), np.empty(3)
    sk.dot_rows(A, B, o1)
    sk.dot_rows.py_func(A, B, o2)
    np.testing.assert_allclose(o1, (A * B).sum(1), rtol=1e-13)
    np.testing.assert_allclose(o2, o1, rtol=1e-13)
    K = rng.standard_normal((7, 4, 4)) + 1j * rng.standard_normal((7, 4, 4))
    F = rng.standard_normal((2, 7, 4)) + 0j
    out1, out2 = np.empty_like(F), np.empty_like(F)
    sk.block_apply(K, F, out1)
    sk.block_apply.py_func(K, F, out2)
    np.testing.assert_allclose(out1, np.einsum("qij,rqj->rqi", K, F), rtol=1e-12)
    np.testing.assert_allclose(out2, out1, rtol=1e-12)
