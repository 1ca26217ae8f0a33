"""The fracture driver's caches (``solvers.fracture.caches``) give exactly what a full computation gives.

Independent route: the constraints from ``solvers.constraints.periodic`` (a graph search of the
whole bond state) and the affine gradients / forces from ``lattice.energy.Evaluator`` on the whole
model, compared with ``==`` (bit for bit) over sequences of bond states that only break bonds,
including states that cut particles and slabs loose and states that restore bonds.
"""

import warnings

import numpy as np
import pytest

import lattice
import rve
from lattice.state import BondState
from solvers import constraints
from solvers.fracture.caches import AffineForces, Mechanics


@pytest.fixture(scope="module")
def model():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        s = rve.spheres(0.2, n=5, matrix=rve.Isotropic(E=70e9, nu=0.3), inclusion=rve.Isotropic(E=450e9, nu=0.17),
                        seed=0, box=1e-3)
        return lattice.discretize(s, "bcc", cells=4, shells=3, interface="arithmetic")


def _states(model, rng):
    """Bond states that break bonds step by step: random bonds, every bond of one particle (it floats),
    then every bond across a plane (the box is cut in two and stops wrapping along x), then all intact."""
    intact = np.ones(model.n_bonds, bool)
    yield intact.copy()
    for _ in range(6):
        intact[rng.choice(np.flatnonzero(intact), 5, replace=False)] = False
        yield intact.copy()
    p = 7
    intact[(model.bonds[:, 0] == p) | (model.bonds[:, 1] == p)] = False
    yield intact.copy()
    intact[rng.choice(np.flatnonzero(intact), 3, replace=False)] = False
    yield intact.copy()
    yield intact.copy()  # the same state again
    x = model.positions[:, 0] / model.cell[0, 0]
    xi, xj = x[model.bonds[:, 0]], x[model.bonds[:, 1]] + model.shifts[:, 0]
    intact[(np.minimum(xi, xj) < 0.5) & (np.maximum(xi, xj) > 0.5)] = False
    yield intact.copy()
    yield np.ones(model.n_bonds, bool)


def test_mechanics_equal_the_graph_search_and_skip_it_when_bypassed(model):
    cache = Mechanics(model)
    n_states = 0
    for intact in _states(model, np.random.default_rng(0)):
        bonds = BondState(intact)
        active, fixed, floating = cache(bonds)
        c = constraints.periodic(model, bonds)
        ref_active = c.active if c.active is not None else bonds
        np.testing.assert_array_equal(active.intact, ref_active.intact)
        np.testing.assert_array_equal(fixed, np.asarray(c.fixed))
        np.testing.assert_array_equal(floating, np.asarray(c.floating))
        n_states += 1
    # the random breaks are bypassed: fewer searches than states; the cut ones are searched
    assert 0 < cache.searches < n_states - 5


def test_cut_slab_is_searched_and_floats(model):
    """A bond whose ends lose every common neighbour is not bypassed: the state is searched."""
    cache = Mechanics(model)
    intact = np.ones(model.n_bonds, bool)
    intact[0] = False
    cache(BondState(intact))
    p = model.bonds[0, 0]
    intact[(model.bonds[:, 0] == p) | (model.bonds[:, 1] == p)] = False
    before = cache.searches
    _, fixed, floating = cache(BondState(intact))
    assert cache.searches == before + 1
    assert floating[p] and fixed[p]


def test_affine_forces_equal_the_full_evaluation_bit_for_bit(model):
    ev0 = lattice.energy.Evaluator(model)
    dl = np.ascontiguousarray(ev0.A.T)
    cache = AffineForces(dl)
    for intact in _states(model, np.random.default_rng(1)):
        ev = ev0.with_bonds(BondState(intact))
        g, F = cache(ev)
        g_ref = ev.bond_gradient(dl)
        assert np.array_equal(g, g_ref)
        assert np.array_equal(F, ev.forces_from_gradient(g_ref))
    assert cache.full < 5  # the local updates were used
