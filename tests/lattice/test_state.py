"""Bond and mechanical state beside the immutable model: a broken bond drops out exactly."""

import dataclasses

import numpy as np
import pytest

import lattice
import rve
from lattice import Evaluator
from lattice.state import BondState, MechanicalState, connectivity, effective_parameters
from solvers.operators import StiffnessOperator, assemble_stiffness
from tests.conftest import METALS, discretize_rotated, two_phase_labels

MATS = [rve.Isotropic(E=70e9, nu=0.3), rve.Isotropic(E=450e9, nu=0.17)]


def _models():
    lab3 = two_phase_labels((4, 4, 4), seed=3)
    yield "bcc-voxels", lattice.discretize(rve.voxels(lab3, MATS), "bcc", cells=4)  # interface bonds: w != 1
    lab2 = two_phase_labels((8, 8), seed=5)
    yield "hex2-voxels", lattice.discretize(rve.voxels(lab2, MATS, plane="stress"), "hex", cells=8, shells=2)
    poly = rve.polycrystal(3, METALS["Cu"], seed=2)
    yield "bcc-polycrystal", discretize_rotated(poly, "bcc", cells=5)


MODELS = dict(_models())


def _without(model, keep):
    """The same model built without the bonds ``~keep`` (an independent route to a broken bond)."""
    fields = {f: getattr(model, f)[keep] for f in ("bonds", "shifts", "vectors", "k", "tau", "w", "vcell", "group", "kind", "end_groups")}
    return dataclasses.replace(model, **fields)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_broken_bonds_drop_out_of_energy_forces_and_hessian_exactly(name, rng):
    m = MODELS[name]
    broken = rng.choice(m.n_bonds, size=max(3, m.n_bonds // 7), replace=False)
    state = BondState.intact_all(m).with_broken(broken)
    ref = _without(m, state.intact)
    nv = 6 if m.dim == 3 else 3
    u = rng.standard_normal((2, m.n_particles, m.dim)) * 1e-3 * m.spacing
    e = rng.standard_normal((2, nv)) * 1e-3
    ev, ev_ref = Evaluator(m, state), Evaluator(ref)
    np.testing.assert_allclose(ev.energy(u, e), ev_ref.energy(u, e), rtol=1e-12)
    np.testing.assert_allclose(ev.forces(u, e), ev_ref.forces(u, e), rtol=1e-11, atol=1e-12 * np.abs(ev_ref.forces(u, e)).max())
    Kv, Kv_ref = ev.hessian_apply(u), ev_ref.hessian_apply(u)
    np.testing.assert_allclose(Kv, Kv_ref, rtol=1e-11, atol=1e-12 * np.abs(Kv_ref).max())
    K, K_ref = assemble_stiffness(m, state), assemble_stiffness(ref)
    assert abs(K - K_ref).max() <= 1e-12 * abs(K_ref).max()
    # virial stress: broken bonds carry none
    dl = ev.half_elongations(u, e)
    np.testing.assert_allclose(ev.virial_stress(dl), ev_ref.virial_stress(ev_ref.half_elongations(u, e)), rtol=1e-11,
                               atol=1e-12 * np.abs(ev_ref.virial_stress(ev_ref.half_elongations(u, e))).max())
    # breaking changes the energy (the test would notice a state that is ignored)
    assert not np.allclose(ev.energy(u, e), Evaluator(m).energy(u, e), rtol=1e-6)


def test_matrix_free_operator_with_state_equals_assembled(rng):
    m = MODELS["bcc-voxels"]
    state = BondState.intact_all(m).with_broken(rng.choice(m.n_bonds, 40, replace=False))
    v = rng.standard_normal(m.n_dof)
    np.testing.assert_allclose(StiffnessOperator(m, bonds=state) @ v, assemble_stiffness(m, state) @ v, rtol=1e-10,
                               atol=1e-12 * np.abs(assemble_stiffness(m, state) @ v).max())


def test_bond_state_is_immutable_and_indices_stable():
    m = MODELS["bcc-voxels"]
    s0 = BondState.intact_all(m)
    s1 = s0.with_broken([3, 5])
    s2 = s1.with_broken(np.arange(m.n_bonds) == 7)
    assert s0.n_broken == 0 and s1.n_broken == 2 and s2.n_broken == 3
    assert s2.broken.tolist() == [3, 5, 7]
    with pytest.raises(ValueError):
        s1.intact[0] = False
    assert s2.n_bonds == m.n_bonds
    k, tau, w = effective_parameters(m, s2)
    assert k[[3, 5, 7]].tolist() == [0.0, 0.0, 0.0] and np.array_equal(k[:3], m.k[:3])
    assert m.k[3] != 0.0  # the model itself never changes


@pytest.mark.parametrize("bad, err", [(np.ones(4, dtype=int), TypeError), (np.ones((2, 2), dtype=bool), ValueError)])
def test_bond_state_rejects_bad_masks(bad, err):
    with pytest.raises(err, match="intact"):
        BondState(bad)


def test_bond_state_of_another_model_is_refused():
    m = MODELS["bcc-voxels"]
    with pytest.raises(ValueError, match="bonds but the model has"):
        Evaluator(m, BondState.intact_all(m.n_bonds + 1))
    with pytest.raises(ValueError, match="indices must lie"):
        BondState.intact_all(m).with_broken([m.n_bonds])


def test_connectivity_finds_a_cluster_cut_loose():
    """Breaking every bond out of a cube of 2 x 2 x 2 sites leaves an island that does not wrap; a
    slab cut off by two planes still wraps (in-plane) and is not floating."""
    model = lattice.discretize(rve.homogeneous(MATS[0]), "sc", cells=6)
    x = model.positions
    a = model.spacing
    inside = np.all((x > 1.0 * a) & (x < 3.0 * a), axis=1)
    cut = inside[model.bonds[:, 0]] != inside[model.bonds[:, 1]]
    conn = connectivity(model, BondState(~cut))
    assert conn.n_components == 2 and inside.sum() == 8
    assert np.array_equal(conn.floating, inside)
    assert conn.wraps.tolist().count(True) == 1
    zi = x[model.bonds[:, 0], 2]
    zj = zi + model.vectors[:, 2]
    slab_cut = np.zeros(model.n_bonds, dtype=bool)
    for plane in (1.0 * a, 3.0 * a):
        slab_cut |= (np.minimum(zi, zj) < plane) & (np.maximum(zi, zj) > plane)
    slabs = connectivity(model, BondState(~slab_cut))
    assert slabs.n_components == 2 and slabs.n_floating == 0 and slabs.wraps.all()
    assert connectivity(model).n_floating == 0


def test_mechanical_state_validates_and_freezes():
    m = MODELS["bcc-voxels"]
    st = MechanicalState.initial(m)
    assert st.u.shape == (m.n_particles, 3) and st.strain.shape == (6,) and st.bonds.n_broken == 0
    with pytest.raises(ValueError):
        st.u[0, 0] = 1.0
    with pytest.raises(ValueError, match="strain"):
        MechanicalState(st.u, st.v, np.zeros(3), st.bonds)
    with pytest.raises(TypeError, match="BondState"):
        MechanicalState(st.u, st.v, st.strain, np.ones(m.n_bonds, dtype=bool))
    st2 = dataclasses.replace(st, strain=np.full(6, 1e-3), step=1)
    assert st.strain.max() == 0.0 and st2.step == 1
