"""The cheaper path-solve iteration (issue 20): serial CG row kernels, the OpenMP wait policy, the
Hessian product's per-incidence particle passes."""


import numpy as np
import pytest

import lattice
from lattice import Evaluator
from lattice import _kernels as lk
from lattice.state import BondState
from rve import Isotropic, scene
from solvers import _kernels
from solvers.krylov import pcg
from tests.conftest import two_phase_labels
from tests.reference import bond_quantities_naive


def _rows(nr, n=1000, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.standard_normal((nr, n)) for _ in range(4)]


def test_serial_row_kernels_equal_the_parallel_ones_bit_for_bit():
    for nr in (1, 3):
        U, R, P, AP = _rows(nr)
        alpha, beta = np.linspace(0.3, 0.7, nr), np.linspace(-0.2, 0.9, nr)
        a, b = np.empty(nr), np.empty(nr)
        _kernels.dot_rows(R, P, a)
        _kernels.dot_rows_serial(R, P, b)
        assert np.array_equal(a, b)
        assert np.allclose(a, np.einsum("ri,ri->r", R, P), rtol=1e-13)
        U2, R2, P2 = U.copy(), R.copy(), P.copy()
        _kernels.cg_step(U, R, P, AP, alpha, a)
        _kernels.cg_step_serial(U2, R2, P2, AP, alpha, b)
        assert np.array_equal(U, U2) and np.array_equal(R, R2) and np.array_equal(a, b)
        assert np.allclose(a, np.einsum("ri,ri->r", R, R), rtol=1e-13)
        _kernels.direction_update(P, AP, beta)
        _kernels.direction_update_serial(P2, AP, beta)
        assert np.array_equal(P, P2)


class _Dense:
    def __init__(self, A):
        self.A = A

    def apply(self, X):  # row by row: the same BLAS call for every row
        return np.stack([self.A @ x for x in X])


def test_one_column_pcg_equals_the_same_column_in_a_batch():
    """A single right-hand side (serial kernels) gives the bits of that column solved in a batch
    (parallel kernels), and solves the system (against numpy's dense solve)."""
    rng = np.random.default_rng(1)
    Q = rng.standard_normal((60, 60))
    A = Q @ Q.T + 60 * np.eye(60)
    B = rng.standard_normal((3, 60))
    M = lambda R: R / np.diag(A)  # noqa: E731
    tol = np.full((3, 1), 1e-12)
    batch = pcg(_Dense(A), M, B, tol)
    one = pcg(_Dense(A), M, B[1:2], tol[1:2])
    assert one.converged and batch.converged
    assert np.allclose(one.x[0], np.linalg.solve(A, B[1]), rtol=1e-9, atol=1e-12)
    ref = pcg(_Dense(A), M, B[1:2].repeat(2, axis=0), tol[1:2].repeat(2, axis=0))  # parallel kernels
    assert np.array_equal(one.x[0], ref.x[0]) and one.iterations == ref.iterations


def _model(dim):
    mats = [Isotropic(E=70e9, nu=0.3), Isotropic(E=450e9, nu=0.17)]
    if dim == 3:
        return lattice.discretize(scene.voxels(two_phase_labels((4, 4, 4), seed=3), mats), "bcc", cells=4, shells=3)
    return lattice.discretize(scene.voxels(two_phase_labels((8, 8), seed=5), mats, plane="stress"), "hex", cells=8,
                              shells=2)


@pytest.mark.parametrize("dim", [2, 3])
def test_hessian_product_equals_the_composed_kernels_bit_for_bit_and_the_naive_loops(dim, rng):
    m = _model(dim)
    broken = np.zeros(m.n_bonds, dtype=bool)
    broken[rng.choice(m.n_bonds, m.n_bonds // 10, replace=False)] = True
    bonds = BondState(~broken)
    base = Evaluator(m)
    for ev in (Evaluator(m, bonds), base.with_bonds(bonds), base):
        for nr in (1, 3):
            v = rng.standard_normal((nr, m.n_particles, m.dim))
            got = ev.hessian_apply(v)
            assert np.array_equal(got, ev.hessian_apply_reference(v))
            assert np.array_equal(ev.hessian_apply(v), got)  # buffers and incidence data reused
    v = rng.standard_normal((2, m.n_particles, m.dim))
    ref = -np.stack([bond_quantities_naive(m, v[r])[4] for r in range(2)])  # intact bonds, explicit loops
    np.testing.assert_allclose(base.hessian_apply(v), ref, rtol=1e-11, atol=1e-12 * np.abs(ref).max())
    assert base.with_bonds(bonds)._inc_geometry is base._inc_geometry  # built once per model


@pytest.mark.parametrize("broken", [False, True])
def test_typed_kernels_python_twins_equal_the_per_bond_kernels(broken, rng):
    """The type-table kernels (run as plain Python) against the per-bond-array kernels, bit for bit
    (signed zeros included), on a damaged state: a broken bond reads the zeroed half of the tables."""
    m = _model(2)
    intact = np.ones(m.n_bonds, dtype=bool)
    if broken:
        intact[rng.choice(m.n_bonds, m.n_bonds // 7, replace=False)] = False
    ev = Evaluator(m, BondState(intact))
    ntype, ntab, ftype, ptype, ptab, pcell, ctype, ctab, cell_ptr, cell_bond, bonds, inc_bond, inc_end = \
        ev._tables()
    u = rng.standard_normal((2, m.n_particles, m.dim))
    dl = ev.half_elongations(u)
    dl2 = np.empty_like(dl)
    lk.bond_dl_typed.py_func(u, bonds, ntype, ntab, dl2)
    assert np.array_equal(dl, dl2)
    S, P = ev.sums(dl)
    S2, P2 = np.empty_like(S), np.empty_like(P)
    lk.cell_sums_typed.py_func(dl, ctype, ctab, cell_ptr, cell_bond, S2, P2)
    assert np.array_equal(S.view(np.uint64), S2.view(np.uint64)) and np.array_equal(P.view(np.uint64),
                                                                                   P2.view(np.uint64))
    g = ev.bond_gradient(dl)
    g2 = np.empty_like(g)
    lk.bond_gradient_typed.py_func(dl, ptype, ptab, pcell, bonds, S, P, g2)
    assert np.array_equal(g.view(np.uint64), g2.view(np.uint64))
    f = ev.forces_from_gradient(g)
    f2 = np.empty_like(f)
    lk.particle_forces_typed.py_func(g, ftype, ntab, ev.inc_ptr, inc_bond, inc_end, f2)
    assert np.array_equal(f.view(np.uint64), f2.view(np.uint64))


@pytest.mark.parametrize("dim", [2, 3])
def test_matrix_free_fine_level_product_equals_the_assembled_auxiliary_matrix(dim, rng):
    from solvers.grain_preconditioner import GrainAMGPreconditioner, auxiliary_matrix

    m = _model(dim)
    intact = np.ones(m.n_bonds, dtype=bool)
    intact[rng.choice(m.n_bonds, m.n_bonds // 10, replace=False)] = False
    bonds = BondState(intact)
    fixed = np.zeros(m.n_particles, dtype=bool)
    fixed[rng.choice(m.n_particles, 3, replace=False)] = True
    pc = GrainAMGPreconditioner(m, fixed, bonds=bonds, max_coarse=8, smoother="chebyshev")
    A = auxiliary_matrix(m, fixed=fixed, bonds=bonds)  # assembled block by block (an independent route)
    for nr in (1, 3):
        X = rng.standard_normal((A.shape[0], nr))
        ref = A @ X
        got = pc._product(0, X)
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-13 * np.abs(ref).max())
        twin = np.empty_like(X)
        _kernels.pair_matvec.py_func(X, *pc._pair, twin)
        np.testing.assert_allclose(twin, ref, rtol=1e-12, atol=1e-13 * np.abs(ref).max())
