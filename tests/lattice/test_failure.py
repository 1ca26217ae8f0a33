"""Failure criteria: calibration from a tensile strength against closed forms, thresholds of a model."""

import math
import warnings

import numpy as np
import pytest

import lattice
import rve
from lattice.failure import (
    CriticalForce,
    CriticalStretch,
    FailureCriteria,
    TensileStrength,
    Weibull,
    bond_thresholds,
    calibrate_threshold,
    perfect_lattice_measures,
)
from lattice.structures import get_structure
from rve.errors import InputError
from tests.conftest import METALS

AL = rve.Isotropic(E=70e9, nu=0.3)
LATTICES = [("sc", 2), ("bcc", 2), ("fcc", 2), ("hex", 1), ("hex", 2), ("hex", 3), ("hex", 4), ("square", 2)]


@pytest.mark.parametrize("structure,shells", LATTICES)
@pytest.mark.parametrize("nu", [0.2, 0.3, 0.45])
def test_stretch_calibration_along_an_axis_is_the_axial_strain(structure, shells, nu):
    # Every lattice has a bond along x; under uniaxial stress it is the most stretched bond (nu > 0) and carries
    # the axial strain sigma/E (3D) or sigma (1 - nu^2)/E (plane strain): the critical strain is exactly that.
    mat = rve.Isotropic(E=70e9, nu=nu)
    cal = calibrate_threshold(TensileStrength(50e6), mat, structure, shells=shells)
    dim = get_structure(structure, shells).dim
    expected = 50e6 / 70e9 * (1.0 if dim == 3 else 1.0 - nu**2)
    assert isinstance(cal, CriticalStretch)
    assert cal.alpha == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize("structure,shells", LATTICES)
def test_calibrated_threshold_is_reached_by_the_most_loaded_bond(structure, shells, rng):
    # generic route: any direction, the most loaded group's measure at sigma_t equals the threshold, the others stay below
    st = get_structure(structure, shells)
    n = rng.standard_normal(st.dim)
    n /= np.linalg.norm(n)
    for measure in ("stretch", "force"):
        cal = calibrate_threshold(TensileStrength(30e6, direction=n, measure=measure), AL, structure, shells=shells,
                                  spacing=2e-4, thickness=1e-3)
        params = lattice.calibrate(AL, structure, shells=shells, spacing=2e-4, thickness=1e-3)
        N = rve.tensors.stress_voigt_from_tensor(np.outer(n, n))
        eps = np.linalg.solve(params.stiffness, 30e6 * N)
        s, f = perfect_lattice_measures(st, params.k, params.tau, eps, 2e-4)
        m = s if measure == "stretch" else f
        t = np.atleast_1d(cal.values(st))
        assert np.max(m / t) == pytest.approx(1.0, rel=1e-12)


def test_hexagonal_critical_force_equals_eq_2_3_31():
    # eq. 2.3.31: F = 2 h R sigma / sqrt(3) for the inclined bonds under a stress perpendicular to a bond direction;
    # along a bond direction the axial bond carries sqrt(3) h R sigma (3/2 times more)
    a, h, sig = 1e-4, 2e-3, 40e6
    R = a / 2
    fy = calibrate_threshold(TensileStrength(sig, direction=(0, 1), measure="force"), AL, "hex", shells=1, spacing=a,
                             thickness=h, plane="stress")
    fx = calibrate_threshold(TensileStrength(sig, direction=(1, 0), measure="force"), AL, "hex", shells=1, spacing=a,
                             thickness=h, plane="stress")
    assert fy.force == pytest.approx(2 * h * R * sig / math.sqrt(3), rel=1e-12)
    assert fx.force == pytest.approx(math.sqrt(3) * h * R * sig, rel=1e-12)


def test_sc_threshold_against_the_fitted_factor_of_eq_2_4_22():
    # alpha_1 = c sigma_T R / k_1; the perfect-lattice calibration gives c = 2 / (1 + nu) (k_1 = 2 R E / (1 + nu),
    # eq. 2.4.8); the dissertation's notched-plate fit is c = 1.25 for the PMMA of its example (nu = 0.38)
    pmma = rve.Isotropic(E=2940e6, nu=0.38)
    a = 1e-3
    cal = calibrate_threshold(TensileStrength(48e6), pmma, "sc", spacing=a)
    k1 = lattice.calibrate(pmma, "sc", spacing=a).k[0]
    R = a / 2
    assert k1 == pytest.approx(2 * R * pmma.E / (1 + pmma.nu), rel=1e-12)
    c = cal.alpha / (48e6 * R / k1)
    assert c == pytest.approx(2 / (1 + 0.38), rel=1e-12)
    assert c / 1.25 - 1 == pytest.approx(0.159, abs=1e-3)


@pytest.mark.parametrize("structure,ratio", [("sc", 2.0), ("bcc", 3.0), ("fcc", 2.0)])
def test_shell_strain_ratio_under_uniaxial_strain(structure, ratio):
    # the exact first/second-shell bond-strain ratios behind eqs. 2.4.17-2.4.21 under a uniaxial [100] strain:
    # sc (100)/(110) = 2, bcc (100)/(111) = 3, fcc (100)/(110) = 2 (2nd shell / 1st shell for bcc and fcc)
    st = get_structure(structure, 2)
    p = lattice.calibrate(AL, structure)
    s, _ = perfect_lattice_measures(st, p.k, p.tau, np.array([1e-3, 0, 0, 0, 0, 0]), 1.0)
    by_shell = [s[st.shell[st.half] == k].max() for k in range(2)]
    big, small = max(by_shell), min(by_shell)
    assert big / small == pytest.approx(ratio, rel=1e-12)


def test_ratios_set_the_group_thresholds():
    st = get_structure("sc", 2)
    r = np.where(st.shell[st.half] == 0, math.sqrt(2), 1.0)  # eq. 2.4.17 style: alpha_1 = sqrt 2 alpha_2
    cal = calibrate_threshold(TensileStrength(50e6, ratios=tuple(r)), AL, "sc")
    v = np.asarray(cal.alpha)
    assert np.allclose(v / v.min(), r / r.min(), rtol=1e-12)


def test_negative_spring_lattice_is_refused():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # calibrate warns about the negative springs
        with pytest.raises(InputError, match="negative spring"):
            calibrate_threshold(TensileStrength(100e6), METALS["Cu"], "fcc")
        model = lattice.discretize(rve.homogeneous(METALS["Cu"]), "fcc", cells=2)
    with pytest.raises(InputError, match="negative spring"):
        bond_thresholds(model, FailureCriteria(CriticalStretch(1e-3)))


def _two_phase_model():
    lab = np.zeros((8, 8), dtype=np.int64)
    lab[2:6, 2:6] = 1
    return lattice.discretize(rve.voxels(lab, [AL, rve.Isotropic(E=400e9, nu=0.2)]), "hex", cells=8)


@pytest.mark.parametrize("rule", ["arithmetic", "harmonic", "weaker", "explicit"])
def test_interface_rules(rule):
    m = _two_phase_model()
    spec = CriticalStretch(5e-4) if rule == "explicit" else rule
    t = bond_thresholds(m, FailureCriteria((CriticalStretch(4e-4), CriticalStretch(8e-4)), interface=spec))
    kind = m.kind
    pi, pj = m.phase[m.bonds[:, 0]], m.phase[m.bonds[:, 1]]
    assert np.all(t[(kind == 0) & (pi == 0)] == 4e-4) and np.all(t[(kind == 0) & (pi == 1)] == 8e-4)
    iface = (kind == 1) & (pi != pj)
    assert iface.any()
    expected = {"arithmetic": 6e-4, "harmonic": 2 * 4e-4 * 8e-4 / 12e-4, "weaker": 4e-4, "explicit": 5e-4}[rule]
    assert np.allclose(t[iface], expected, rtol=1e-14)


def test_grain_boundary_bonds_take_their_own_value():
    poly = rve.polycrystal(3, METALS["Fe"], seed=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        m = lattice.discretize(poly, "bcc", cells=5)
    gb = m.kind == 2
    assert gb.any()
    t = bond_thresholds(m, FailureCriteria(CriticalStretch(5e-4), grain_boundary=CriticalStretch(1e-4)))
    assert np.all(t[gb] == 1e-4) and np.all(t[~gb] == 5e-4)
    t2 = bond_thresholds(m, FailureCriteria(CriticalStretch(5e-4)))  # no GB value: the interface rule (mean of equal)
    assert np.all(t2 == 5e-4)


def test_tensile_strength_needs_the_materials_and_matches_the_calibration():
    scene = rve.homogeneous(AL, dim=2)
    m = lattice.discretize(scene, "hex", cells=4)
    crit = FailureCriteria(TensileStrength(50e6))
    with pytest.raises(InputError, match="materials"):
        bond_thresholds(m, crit)
    t = bond_thresholds(m, crit, scene)
    assert np.allclose(t, calibrate_threshold(TensileStrength(50e6), AL, "hex").alpha, rtol=1e-14)


def test_weibull_disorder_is_seeded_and_has_mean_one():
    m = lattice.discretize(rve.homogeneous(AL), "bcc", cells=8)
    crit = FailureCriteria(CriticalStretch(1e-3), disorder=Weibull(modulus=4.0, seed=7))
    t1, t2 = bond_thresholds(m, crit), bond_thresholds(m, crit)
    assert np.array_equal(t1, t2)
    t3 = bond_thresholds(m, FailureCriteria(CriticalStretch(1e-3), disorder=Weibull(modulus=4.0, seed=8)))
    assert not np.array_equal(t1, t3)
    x = t1 / 1e-3
    # mean 1 within 5 standard errors (Weibull m = 4: cv = sqrt(G(1+2/m) / G(1+1/m)^2 - 1))
    cv = math.sqrt(math.gamma(1.5) / math.gamma(1.25) ** 2 - 1)
    assert abs(x.mean() - 1) < 5 * cv / math.sqrt(x.size)
    assert x.std() == pytest.approx(cv, rel=0.05)


def test_bad_input_is_refused():
    with pytest.raises(InputError, match="positive"):
        CriticalStretch(-1e-3)
    with pytest.raises(TypeError):
        FailureCriteria("stretch")
    with pytest.raises(InputError, match="interface"):
        FailureCriteria(CriticalStretch(1e-3), interface="geometric")
    with pytest.raises(InputError, match="one measure"):
        FailureCriteria((CriticalStretch(1e-3), CriticalForce(1.0)))
    with pytest.raises(TypeError, match="seed"):
        Weibull(3.0, seed=None)
    with pytest.raises(InputError, match="direction groups"):
        bond_thresholds(lattice.discretize(rve.homogeneous(AL), "bcc", cells=2),
                        FailureCriteria(CriticalStretch((1e-3, 2e-3))))


@pytest.mark.parametrize("structure,shells", LATTICES)
def test_bond_forces_of_the_perfect_lattice_sum_to_the_applied_stress(structure, shells, rng):
    # virial of one particle's bonds (each bond once): sigma = 1/V_p sum_g f_g L_g n_g (x) n_g. For square packing
    # along x this is the unit-cell balance of eqs. 2.2.46-2.2.47, sigma a h = f_(10) + sqrt(2) f_(11).
    st = get_structure(structure, shells)
    a, h = 3e-4, 2e-3
    p = lattice.calibrate(AL, structure, shells=shells, spacing=a, thickness=h)
    sig = rng.standard_normal(6 if st.dim == 3 else 3) * 1e7
    eps = np.linalg.solve(p.stiffness, sig)
    s, f = perfect_lattice_measures(st, p.k, p.tau, eps, a)
    v = st.vectors[st.half] * a
    L = np.linalg.norm(v, axis=1)
    n = v / L[:, None]
    from lattice.failure import _c

    Vp = st.particle_volume * a**st.dim * (h if st.dim == 2 else 1.0)
    assert np.allclose((f * L) @ _c(n) / Vp, sig, rtol=1e-10, atol=1e-6 * np.abs(sig).max())
    assert np.allclose(s, _c(n) @ eps, rtol=1e-12)
    if structure == "square":
        sx = np.array([1e7, 0.0, 0.0])
        _, fx = perfect_lattice_measures(st, p.k, p.tau, np.linalg.solve(p.stiffness, sx), a)
        g10 = st.group_of_directions(np.array([[1.0, 0.0]]))[0]
        g11 = st.group_of_directions(np.array([[1.0, 1.0]]) / np.sqrt(2))[0]
        assert sx[0] * a * h == pytest.approx(fx[g10] + np.sqrt(2) * fx[g11], rel=1e-12)


@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (1.0, 1.0, 0.0), (1.0, 1.0, 1.0)])
def test_tensile_strength_on_the_global_lattice_is_calibrated_per_grain(direction):
    """A 3D cubic polycrystal goes on the global lattice by default (issue 18), so a TensileStrength
    is calibrated per grain on its rotated crystal: one rotated grain first breaks exactly at sigma_t
    along its crystal direction, as the rotated crystal's own lattice does."""
    from solvers import fracture, loading

    p = rve.polycrystal(1, METALS["Fe"], seed=3)
    m = lattice.discretize(p, "bcc", 6, boundaries={"lattice": "global"})
    assert m.info["gb_method"] == "global lattice"
    n = p.rotations[0] @ np.asarray(direction) / np.linalg.norm(direction)
    r = fracture.run(m, FailureCriteria(TensileStrength(50e6, direction=direction)), loading.uniaxial_stress(n),
                     materials=p, settings=fracture.FractureSettings(max_events=1))
    assert r.curve.stress.max() == pytest.approx(50e6, rel=1e-8)


def test_global_lattice_refuses_what_refers_to_crystal_direction_groups():
    p = rve.polycrystal(4, METALS["Fe"], seed=0)
    m = lattice.discretize(p, "bcc", 6)
    assert m.info["gb_method"] == "global lattice"
    with pytest.raises(ValueError, match="`ratios` of a TensileStrength.*boundaries=\\{'lattice': 'rotated'\\}"):
        bond_thresholds(m, FailureCriteria(TensileStrength(50e6, ratios=(1, 2, 1, 1, 1, 1, 1))), p)
    with pytest.raises(ValueError, match="per-direction values.*boundaries=\\{'lattice': 'rotated'\\}"):
        bond_thresholds(m, FailureCriteria(CriticalStretch(tuple(np.linspace(1e-4, 2e-4, 10)))), p)
    with pytest.raises(ValueError, match="pass the polycrystal scene as `materials`"):
        bond_thresholds(m, FailureCriteria(TensileStrength(50e6)), [METALS["Fe"]] * 4)
    t = bond_thresholds(m, FailureCriteria(TensileStrength(50e6)), p)
    per_grain = [np.unique(np.round(t[(m.kind == 0) & (m.phase[m.bonds[:, 0]] == g)], 18)) for g in range(4)]
    assert all(v.size == 1 for v in per_grain) and len({float(v[0]) for v in per_grain}) > 1  # one value per grain
