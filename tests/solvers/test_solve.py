"""Solver battery (the SciPy ``Case`` pattern): x0 untouched, maxiter honoured, breakdown reported,
options checked, singular direct factorizations (mechanisms at pores) handled."""

import dataclasses

import numpy as np
import pytest

import lattice
import rve
import solvers
from lattice import Evaluator
from lattice.state import BondState
from rve.errors import ConvergenceError
from solvers import solve
from solvers.errors import SolverInputError
from solvers.operators import assemble_stiffness
from tests.conftest import two_phase_labels

MATS = [rve.Isotropic(E=70e9, nu=0.3), rve.Isotropic(E=450e9, nu=0.17)]


def _case(name):
    if name == "spd":
        return lattice.discretize(rve.voxels(two_phase_labels((4, 4, 4), seed=1), MATS), "bcc", cells=4)
    if name == "contrast-1e3":
        m = [MATS[0], rve.Isotropic(E=70e12, nu=0.3)]
        return lattice.discretize(rve.voxels(two_phase_labels((4, 4, 4), seed=2), m), "bcc", cells=4)
    if name == "2d-hex":
        return lattice.discretize(rve.voxels(two_phase_labels((8, 8), seed=4), MATS), "hex", cells=8)
    raise KeyError(name)


def _load(model, rng, nr=2):
    e = rng.standard_normal((nr, 6 if model.dim == 3 else 3)) * 1e-3
    ev = Evaluator(model)
    g = ev.bond_gradient(ev.half_elongations(np.zeros((nr, model.n_particles, model.dim)), e))
    return ev.forces_from_gradient(g)


CASES = ["spd", "contrast-1e3", "2d-hex"]
#: pyamg's setup makes the AMG cases the slow ones (above 1 s in the full run)
METHODS = [("direct", "auto"), pytest.param("cg", "grain-amg", marks=pytest.mark.slow),
           pytest.param("cg", "amg", marks=pytest.mark.slow), ("cg", "jacobi"), ("cg", "fft")]


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("method, pre", METHODS)
def test_residual_meets_the_stated_criterion_and_x0_is_untouched(case, method, pre, rng):
    model = _case(case)
    F = _load(model, rng)
    x0 = rng.standard_normal(F.shape) * 1e-12
    x0_copy = x0.copy()
    kw = {} if method == "direct" else {"preconditioner": pre, "x0": x0}
    U, info = solve(model, F, method=method, rtol=1e-9, **kw)
    np.testing.assert_array_equal(x0, x0_copy)
    fixed = np.zeros(model.n_particles, dtype=bool)
    fixed[model.pinned] = True
    free = np.repeat(~fixed, model.dim)
    K = assemble_stiffness(model)
    r = (F.reshape(2, -1) - (K @ U.reshape(2, -1).T).T)[:, free]
    assert info.converged
    res = np.linalg.norm(r, axis=1)
    assert np.all(res <= np.asarray(info.tolerance) * (1 + 1e-6)), (res, info.tolerance)
    assert np.all(U[:, fixed] == 0.0)


@pytest.mark.slow
def test_warm_start_from_the_solution_takes_no_iteration(rng):
    model = _case("spd")
    F = _load(model, rng)
    U, info = solve(model, F, method="cg", preconditioner="grain-amg", rtol=1e-9)
    U2, info2 = solve(model, F, method="cg", preconditioner="grain-amg", rtol=1e-9, x0=U)
    assert info.n_iter > 3 and info2.n_iter == 0
    np.testing.assert_array_equal(U, U2)


def test_maxiter_is_honoured(rng):
    model = _case("contrast-1e3")
    F = _load(model, rng)
    U, info = solve(model, F, method="cg", preconditioner="jacobi", rtol=1e-12, maxiter=3, check=False)
    assert info.n_iter == 3 and not info.converged
    with pytest.raises(ConvergenceError, match="did not converge in 3 iterations"):
        solve(model, F, method="cg", preconditioner="jacobi", rtol=1e-12, maxiter=3)


def test_breakdown_is_reported_at_once(rng):
    """A negative-definite operator: CG meets p.K p < 0 in its first iteration and says so."""
    model = _case("spd")
    flipped = dataclasses.replace(model, k=-model.k, tau=-model.tau)
    F = _load(model, rng)
    with pytest.raises(ConvergenceError, match="curvature p.K p = .*the stiffness is indefinite") as err:
        solve(flipped, F, method="cg", preconditioner="none", rtol=1e-9, maxiter=10_000)
    assert "iteration 1 " in str(err.value)
    _, info = solve(flipped, F, method="cg", preconditioner="none", rtol=1e-9, check=False)
    assert info.breakdown is not None and info.breakdown[1] <= 0 and info.n_iter == 1 and not info.converged
    assert info.breakdown[2] < -0.1  # relative curvature: a negative-energy direction, not round-off


@pytest.mark.parametrize("kw, match", [
    (dict(rtol=10.0), "`rtol` must be < 1"),
    (dict(rtol=float("nan")), "`rtol` must be a finite number"),
    (dict(rtol=0.0, atol=0.0), "`rtol` or `atol` must be > 0"),
    (dict(atol=-1.0), "`atol` must be a finite number >= 0"),
    (dict(maxiter=0), "`maxiter` must be None or an integer >= 1"),
    (dict(maxiter=2.5), "`maxiter` must be None or an integer >= 1"),
    (dict(method="lu"), "`method` must be one of"),
    (dict(preconditioner="ilu"), "`preconditioner` must be one of"),
    (dict(method="direct", preconditioner="amg"), "apply only to method='cg'"),
    (dict(method="direct", maxiter=10), "apply only to method='cg'"),
])
def test_bad_options_are_refused_before_any_work(kw, match, rng):
    model = _case("spd")
    with pytest.raises(SolverInputError, match=match):
        solve(model, _load(model, rng), **kw)


def test_auto_with_cg_options_runs_cg(rng):
    model = _case("spd")  # small: auto alone would pick the direct solver
    F = _load(model, rng)
    assert solve(model, F)[1].method == "direct"
    assert solve(model, F, preconditioner="jacobi")[1].method == "cg"
    _, info = solve(model, F, maxiter=500)
    assert info.method == "cg"


def test_free_particle_without_bonds_is_refused(rng):
    model = _case("spd")
    p = 5
    own = np.any(model.bonds == p, axis=1)
    with pytest.raises(SolverInputError, match="no intact bond"):
        solve(model, _load(model, rng), bonds=BondState(~own))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_porous_composites_solve_with_the_default_solver(seed):
    """Issue 9 defect 3: pores leave particles held by too few bonds (mechanisms); the direct
    factorization was exactly singular. The tethered, refined direct solve equals CG."""
    scene = rve.spheres(0.45, n=8, matrix=MATS[0], inclusion=None, seed=seed)
    with pytest.warns(UserWarning, match="lattice cells across"):  # 2.9 cells per diameter
        model = lattice.discretize(scene, "bcc", cells=6)
    direct = solvers.homogenize(model, only="KG")
    assert direct.solve_info.method == "direct"  # what 'auto' picks at this size
    cg = solvers.homogenize(model, only="KG", method="cg", rtol=1e-10)
    assert direct.K == pytest.approx(cg.K, rel=1e-6) and direct.G == pytest.approx(cg.G, rel=1e-6)
    assert 0 < direct.K < MATS[0].bulk_modulus


def test_singular_direct_solve_with_an_inconsistent_load_raises():
    """A load on a mechanism cannot be balanced: the refined direct solve must raise, not return."""
    model = lattice.discretize(rve.homogeneous(MATS[0]), "sc", cells=4)
    # break every bond of particle 1 but one and push it sideways (perpendicular to that bond)
    p = 1
    own = np.flatnonzero(np.any(model.bonds == p, axis=1))
    keep_one = own[0]
    state = BondState.intact_all(model).with_broken(own[1:])
    n = model.unit_vectors[keep_one]
    side = np.cross(n, [0.3, 0.5, 0.7])
    F = np.zeros((1, model.n_particles, 3))
    F[0, p] = side / np.linalg.norm(side)
    F[0, 0] -= F[0, p]
    with pytest.raises(ConvergenceError, match="mechanism"):
        solve(model, F, method="direct", bonds=state)
