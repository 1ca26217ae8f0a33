"""The bound self-check of every homogenization (``lattice.references``), the default lattice of
polycrystals, the 'particle' interface rule and one-grain polycrystals (issue 18)."""

import dataclasses
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import lattice
import lattice.io
import lattice.model
import lattice.state
import rve
import rve.errors
import rve.materials
import solvers
from lattice.references import BOUNDS_RTOL, HS_RTOL, BoundsWarning, ModelBounds
from rve.tensors import bulk_shear_from_stiffness
from tests.conftest import METALS

MATRIX = rve.Isotropic(70e9, 0.3)
SPHERE = rve.Isotropic(450e9, 0.17)


def _spheres(nu_matrix=0.3, n=8, phi=0.3, seed=0):
    return rve.spheres(phi, n=n, matrix=rve.Isotropic(70e9, nu_matrix), inclusion=SPHERE, seed=seed)


def _quiet_homogenize(model, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BoundsWarning)
        return solvers.homogenize(model, **kw)


# -- the bounds themselves: independent of any lattice ------------------------------------------------


def _random_phase(draw):
    E = draw(st.floats(1e9, 500e9))
    nu = draw(st.floats(-0.9, 0.49))
    if draw(st.booleans()):
        return rve.Isotropic(E, nu)
    return rve.Orthotropic(E1=E, E2=E * draw(st.floats(0.05, 1.0)), E3=E * draw(st.floats(0.05, 1.0)),
                           nu12=0.25, nu13=0.2, nu23=0.3, G12=E / draw(st.floats(2.5, 20)),
                           G13=E / draw(st.floats(2.5, 20)), G23=E / draw(st.floats(2.5, 20)))


@pytest.mark.slow
@settings(derandomize=True, max_examples=60, deadline=None)
@given(st.data())
def test_exact_laminates_lie_inside_the_voigt_reuss_bounds_the_check_uses(data):
    """An exact effective stiffness (a laminate of random isotropic or orthotropic plies, turned
    about the normal) passes every Voigt/Reuss check: C_ii and the projected K, G. This proves the
    inequalities of the module docstring on an independent route (the exact laminate formula)."""
    draw = data.draw
    n = draw(st.integers(2, 4))
    try:
        plies = [(_random_phase(draw), draw(st.floats(0.05, 1.0)), draw(st.floats(0.0, 180.0))) for _ in range(n)]
    except rve.materials.MaterialError:
        return  # an inadmissible orthotropic ply (not positive definite)
    tot = sum(f for _, f, _ in plies)
    plies = [(m, f / tot, a) for m, f, a in plies]
    scene = rve.laminate(plies, normal=draw(st.sampled_from(["x", "y", "z"])))
    C = rve.bounds(scene)["C_exact"]
    K, G = bulk_shear_from_stiffness(C)
    b = rve.bounds(scene)
    mb = ModelBounds(fractions=b["fractions"], K_voigt=b["K_voigt"], K_reuss=b["K_reuss"], G_voigt=b["G_voigt"],
                     G_reuss=b["G_reuss"], C_voigt=b["C_voigt"], C_reuss=b["C_reuss"])
    check = mb.check(K, G, C, rtol=1e-9)
    assert check.inside, check.text()


def test_a_modulus_outside_is_reported_with_the_bound_and_the_amount():
    b = ModelBounds(fractions=[1.0], K_voigt=10.0, K_reuss=5.0, G_voigt=4.0, G_reuss=2.0,
                    C_voigt=np.diag([20.0, 20, 20, 4, 4, 4]), C_reuss=np.diag([10.0, 10, 10, 2, 2, 2]),
                    K_hs_lower=6.0, K_hs_upper=8.0, G_hs_lower=2.5, G_hs_upper=3.5, hs="test")
    check = b.check(9.0, 1.0, np.diag([21.0, 15, 15, 3, 3, 3]))
    assert [(v.quantity, v.bound) for v in check.violations] == [
        ("G", "Reuss"), ("K", "HS upper"), ("G", "HS lower"), ("C11", "Voigt")]
    assert check.excess == pytest.approx(0.6)  # (2.5 - 1) / 2.5
    assert check.text() == ("G below Reuss by 50 %; K above HS upper by 12.5 %; G below HS lower by 60 %; "
                            "C11 above Voigt by 5 %")
    assert [v.bound for v in check.rigorous] == ["Reuss", "Voigt"]
    assert b.check(9.0, 1.0, hs=False).text() == "G below Reuss by 50 %"
    assert b.check(7.0, 3.0).inside and b.check(7.0, 3.0).record()["bounds_violation"] == ""
    assert b.check(8.0 * (1 + 0.5 * HS_RTOL), 3.0).inside  # within the tolerances
    assert b.check(10.0 * (1 + 0.5 * BOUNDS_RTOL), 3.0, hs=False).inside
    assert not b.check(10.0 * (1 + 2 * BOUNDS_RTOL), 3.0, hs=False).inside


def test_model_bounds_are_the_scene_bounds_and_keep_the_particle_fractions():
    scene = _spheres()
    m = lattice.discretize(scene, "bcc", 8)
    b = rve.bounds(scene)
    assert np.array_equal(m.bounds.fractions, scene.phase_fractions())
    assert m.bounds.K_hs_lower == b["K_hs_lower"] and m.bounds.G_voigt == b["G_voigt"]
    assert m.bounds.hs.startswith("random spheres")
    f = m.bounds.model_fractions
    assert f.sum() == pytest.approx(1.0) and f[1] == pytest.approx(np.mean(m.phase == 1))
    assert abs(f[1] - 0.3) > 1e-3  # the voxelized fraction differs from the exact one
    assert rve.bounds(scene, fractions=f)["K_hs_lower"] != b["K_hs_lower"]
    porous = rve.spheres(0.2, n=4, matrix=MATRIX, inclusion=None, seed=1)
    mp = lattice.discretize(porous, "bcc", 8)
    assert mp.bounds.model_fractions[0] == pytest.approx(mp.n_particles / mp.embedding.n_sites)
    assert mp.bounds.K_reuss == 0.0 and mp.bounds.K_voigt == pytest.approx(0.8 * 70e9 / 1.2)


def test_bounds_survive_the_hdf5_round_trip(tmp_path):
    m = lattice.discretize(_spheres(), "bcc", 6)
    lattice.io.save_h5(m, tmp_path / "m.h5")
    b = lattice.io.load_h5(tmp_path / "m.h5").bounds
    assert isinstance(b, ModelBounds) and b.hs == m.bounds.hs
    assert np.array_equal(b.C_voigt, m.bounds.C_voigt) and b.G_hs_upper == m.bounds.G_hs_upper


# -- the check in homogenize -----------------------------------------------------------------------


@pytest.mark.slow
def test_an_auxetic_matrix_trips_the_check_with_the_series_rule_and_not_with_the_particle_rule():
    """nu = -0.95 matrix around stiff spheres (issue 18: K = 111 GPa against Voigt 73.8 GPa,
    silently). The series rule softens the negative volumetric term of interface particles more
    than their springs; the particle rule keeps each particle's own energy, so K <= Voigt."""
    scene = _spheres(-0.95)
    with pytest.warns(BoundsWarning, match=r"K above Voigt by \d+(\.\d+)? %.*auxetic"):
        h = solvers.homogenize(lattice.discretize(scene, "bcc", 8), only="KG")
    assert "K above Voigt" in h.info["bounds_violation"] and h.info["bounds_excess"] > 0.3
    mp = lattice.discretize(scene, "bcc", 8, interface="particle")
    hp = _quiet_homogenize(mp)
    voigt = rve.bounds(scene, fractions=mp.bounds.model_fractions)  # what each particle stores: its own phase
    assert hp.K <= voigt["K_voigt"] and np.all(np.diag(hp.C) <= np.diag(voigt["C_voigt"]))


@pytest.mark.slow
def test_a_deliberately_too_stiff_interface_trips_the_check():
    """A wrong interface rule (interface springs ten times too stiff) gives K above its HS upper bound."""
    m = lattice.discretize(_spheres(), "bcc", 8)
    bad = dataclasses.replace(m, k=np.where(m.kind == lattice.model.BOND_INTERFACE, 10.0 * m.k, m.k))
    with pytest.warns(BoundsWarning, match="HS upper"):
        h = solvers.homogenize(bad, only="KG")
    assert "above HS upper" in h.info["bounds_violation"]


@pytest.mark.slow
def test_a_good_composite_passes_and_the_record_says_what_was_checked():
    m = lattice.discretize(_spheres(), "bcc", 12)
    with warnings.catch_warnings():
        warnings.simplefilter("error", BoundsWarning)
        h = solvers.homogenize(m)
        hk = solvers.homogenize(m, only="KG")
    assert h.info["bounds_violation"] == "" and h.info["bounds_excess"] == 0.0
    assert h.info["bounds_checked"] == "K,G,C11,C22,C33,C44,C55,C66" and hk.info["bounds_checked"] == "K,G"


@pytest.mark.slow
def test_kubc_is_checked_against_voigt_reuss_only_and_damaged_models_not_at_all():
    m = lattice.discretize(_spheres(), "bcc", 8)
    h = _quiet_homogenize(m, bc="kubc", only="KG")  # an apparent stiffness: above the effective one, so no HS
    assert h.info["bounds_checked"] == "K,G" and h.info["bounds"].hs == ""
    assert _quiet_homogenize(m, only="KG").info["bounds"].hs.startswith("random spheres")
    bad = dataclasses.replace(m, k=np.where(m.kind == lattice.model.BOND_INTERFACE, 10.0 * m.k, m.k))
    bonds = lattice.state.BondState.intact_all(m).with_broken(np.arange(10))
    with warnings.catch_warnings():
        warnings.simplefilter("error", BoundsWarning)
        hd = solvers.homogenize(bad, only="KG", bonds=bonds)  # the bounds are the intact microstructure's
    assert hd.info["bounds_checked"] == "" and hd.info["bounds_violation"] == ""


# -- polycrystals: the default lattice, one grain ------------------------------------------------------


@pytest.mark.parametrize("kw, expect", [
    ({}, "global lattice"),
    ({"structure": "fcc"}, "global lattice"),
    ({"structure": "sc"}, "overlap deletion"),
    ({"shells": 2}, "overlap deletion"),
    ({"boundaries": {"threshold": 1.0}}, "overlap deletion"),
    ({"boundaries": {"lattice": "rotated"}}, "overlap deletion"),
])
def test_a_3d_cubic_polycrystal_goes_on_the_global_lattice_where_it_applies(kw, expect):
    p = rve.polycrystal(6, METALS["W"], seed=0)
    kw = {"structure": "bcc", "cells": 6, **kw}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = lattice.discretize(p, **kw)
    assert m.info["gb_method"] == expect


def test_the_default_lattice_does_not_change_with_the_resolution():
    """Every resolution of a study is the same kind of lattice: a box too small for the global
    lattice's bonds is refused with the remedy, not silently built on rotated lattices."""
    p = rve.polycrystal(6, METALS["W"], seed=0)
    with pytest.raises(ValueError, match="Raise `cells`, or put the grains on rotated lattices"):
        lattice.discretize(p, "bcc", 4)


def test_other_polycrystals_stay_on_rotated_lattices():
    ortho = rve.Orthotropic(E1=140e9, E2=10e9, E3=10e9, nu12=0.3, nu13=0.3, nu23=0.45, G12=5e9, G13=5e9, G23=3.4e9)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m3 = lattice.discretize(rve.polycrystal(4, ortho, seed=0), "sc", 6)
        m2 = lattice.discretize(rve.polycrystal(4, rve.material("Al"), seed=0, dim=2), "hex", 8)
    assert m3.info["gb_method"] == "overlap deletion" and m2.info["gb_method"] == "cluster replacement"


@pytest.mark.slow
def test_rotated_lattices_of_a_3d_cubic_polycrystal_fall_below_the_bounds_and_say_so():
    """Issue 18: with defaults, Fe (40 grains) had G below the HS lower bound up to 48 cells (rotated
    lattices); the default is now the global lattice, inside HS from 16 cells (BENCHMARKS.md; the
    defaults of Cu and Fe at 16 cells are checked against their bounds by
    tests/lattice/test_boundary_lines.py::test_polycrystal_g_against_the_continuum_limit)."""
    p = rve.polycrystal(40, METALS["Fe"], seed=0, hard_core=0.3)
    with pytest.warns(BoundsWarning, match="G below HS lower.*global lattice"):
        solvers.homogenize(lattice.discretize(p, "bcc", 16, boundaries={"lattice": "rotated"}), only="KG")


@pytest.mark.parametrize("dim, structure, cells", [(3, "bcc", 8), (2, "hex", 12)])
def test_one_grain_polycrystal_is_its_rotated_crystal_in_stiffness_and_strength(dim, structure, cells):
    """Issue 18: one rotated grain broke at 40-85 % of its calibrated sigma_t (the seam of a rotated
    lattice against its own image); it is now the crystal's own lattice."""
    from lattice import FailureCriteria, TensileStrength
    from solvers import fracture, loading

    crystal = METALS["Fe"] if dim == 3 else rve.material("Al")
    p = rve.polycrystal(1, crystal, seed=0, dim=dim)
    m = lattice.discretize(p, structure, cells)
    h = solvers.homogenize(m)
    C = p.phases[0].stiffness(dim)
    assert np.abs(h.C - C).max() <= 1e-9 * np.abs(C).max()
    n = p.phases[0].rotation @ np.eye(dim)[0]  # the crystal's [100] in the sample frame
    r = fracture.run(m, FailureCriteria(TensileStrength(50e6)), loading.uniaxial_stress(n, dim), materials=p,
                     settings=fracture.FractureSettings(max_events=1))
    assert r.curve.stress.max() == pytest.approx(50e6, rel=1e-8)


def test_indefinite_stiffness_is_named_as_such():
    """nu = -0.99 matrix with the series rule: CG meets negative curvature; the message says the model
    is unstable and points at the interface rule (issue 18: it spoke of a loose fragment)."""
    m = lattice.discretize(_spheres(-0.99), "bcc", 8)
    with pytest.raises(rve.errors.ConvergenceError, match="indefinite.*interface='particle'"):
        solvers.homogenize(m, only="KG", preconditioner="none")


@pytest.mark.parametrize("kw, err, match", [
    ({"boundary_correction": "yes"}, TypeError, "`boundary_correction` must be True or False"),
    ({"progress": 1}, TypeError, "`progress` must be True or False"),
    ({"strain": True}, ValueError, "`strain` must be a positive number"),
    ({"strain": float("nan")}, ValueError, "`strain` must be a positive number"),
    ({"bonds": "none"}, TypeError, "`bonds` must be a lattice.state.BondState"),
    ({"rtol": "1e-6"}, ValueError, "`rtol` must be a finite number"),
    ({"maxiter": 1.5}, ValueError, "`maxiter` must be None or an integer"),
    ({"preconditioner": "ilu"}, ValueError, "`preconditioner` must be one of"),
])
def test_homogenize_refuses_bad_options_before_any_work(kw, err, match):
    """Issue 18 (low): `homogenize(boundary_correction="yes")` was accepted."""
    m = lattice.discretize(rve.homogeneous(MATRIX), "bcc", 2)
    with pytest.raises(err, match=match):
        solvers.homogenize(m, **kw)


@pytest.mark.slow
def test_g_of_the_two_loadings_is_checked_as_an_estimate_and_the_warning_says_why():
    """G of only='KG' (eq. 4.5.4) is the isotropic G only for an isotropic RVE: 40 random Cu grains
    give 7 % less than the projection of the full C, below the HS lower bound, which the full C is
    not. The warning points at the full C instead of blaming the lattice."""
    p = rve.polycrystal(40, METALS["Cu"], seed=0, hard_core=0.3)
    m = lattice.discretize(p, "bcc", 12)
    with pytest.warns(BoundsWarning, match=r"G below HS lower.*only='KG'.*Use the full C"):
        h = solvers.homogenize(m, only="KG")
    with warnings.catch_warnings():
        warnings.simplefilter("error", BoundsWarning)
        full = solvers.homogenize(m)
    assert h.G < 0.95 * full.G and full.info["bounds_violation"] == ""
    b = m.bounds  # an estimate within the HS tolerance of a Voigt bound is not reported
    assert b.check(b.K_voigt, b.G_voigt * (1 + 0.5 * HS_RTOL), g_projection=False, hs=False).inside
    assert not b.check(b.K_voigt, b.G_voigt * (1 + 0.5 * HS_RTOL), hs=False).inside
