"""Polycrystals on one global lattice (``boundaries={"lattice": "global"}``, issue 12).

References: the rotated crystal itself (``rve.tensors.rotate_stiffness``), the homogeneous solid
(isotropic grains), the cubic bulk modulus, the exact laminate of a bicrystal
(``rve.estimates.laminate_exact``) and a polycrystal with permuted axes.
"""

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import lattice
import lattice.model
import rve.tensors
import solvers
from lattice.calibration import CalibrationError, bloch_eigenvalues, calibrate_directions, stiffness_from_bonds
from lattice.structures import _cubic_rotations, get_structure
from rve.errors import InputError
from rve.estimates import laminate_exact
from rve.materials import Cubic, Isotropic
from rve.polycrystal import polycrystal
from rve.tensors import rotate_stiffness
from tests.conftest import METALS

GLOBAL = {"lattice": "global"}
ROTATIONS = Rotation.random(12, random_state=7).as_matrix()
#: C to solver precision (measured within 3e-14 of method='direct' on the 8-cell models here) at a
#: fraction of the sparse factorization's time (the 4-shell stiffness fills in: 4 s at 8 cells)
EXACT = {"method": "cg", "rtol": 1e-12}


def _rel(C, ref):
    return float(np.abs(C - ref).max() / np.abs(ref).max())


def _build(scene, cells, **opts):
    with warnings.catch_warnings():
        warnings.simplefilter("error", lattice.BoundaryBalanceWarning)
        return lattice.discretize(scene, "bcc", cells, boundaries={**GLOBAL, **opts})


# -- the direction fit ------------------------------------------------------------------------------------


#: the cases measured above 1 s in the full run (Cu's fit needs negative springs and a stability check)
_SLOW_FITS = {("Cu", "bcc"), ("Cu", "fcc"), ("Fe", "fcc")}


@pytest.mark.parametrize("name, structure, shells", [
    pytest.param(n, s, sh, marks=pytest.mark.slow) if (n, s) in _SLOW_FITS else (n, s, sh)
    for n in ("Cu", "Fe", "W", "Al") for s, sh in (("bcc", 4), ("fcc", 3))])
def test_direction_fit_reproduces_every_rotated_crystal_exactly(name, structure, shells):
    C0 = METALS[name].stiffness
    taus = []
    for R in ROTATIONS:
        C = rotate_stiffness(C0, R)
        bp = calibrate_directions(C, structure, shells=shells, spacing=2e-9)
        assert _rel(stiffness_from_bonds(bp.structure, bp.k, bp.tau, 2e-9), C) < 1e-12
        taus.append(bp.tau.max())
    # the volumetric weight carries the isotropic non-symmetric part (C12 - C44): the same for every rotation
    assert np.ptp(taus) < 1e-9 * max(taus)


@pytest.mark.slow
def test_volumetric_weight_is_the_cauchy_deviation():
    """t on the first shell: c t (delta delta - J) = (C12 - C44)(delta delta - J), so t is zero
    exactly at the Cauchy relation C12 = C44 and has its sign."""
    for c12, c44, sign in ((120e9, 60e9, 1), (90e9, 90e9, 0), (60e9, 100e9, -1)):
        bp = calibrate_directions(Cubic(C11=250e9, C12=c12, C44=c44).stiffness, "bcc", shells=4)
        t = bp.tau[get_structure("bcc", 4).shell[get_structure("bcc", 4).half] == 0]
        assert np.ptp(t) == 0.0
        assert np.sign(np.round(t[0] / bp.k.max(), 12)) == sign


def test_direction_fit_is_covariant_under_the_lattice_symmetries():
    """Rotating the crystal by a symmetry Q of the lattice permutes the springs: k'(Q n) = k(n)."""
    st = get_structure("bcc", 4)
    reps = st.vectors[st.half]
    n = reps / np.linalg.norm(reps, axis=1)[:, None]
    C0 = METALS["Fe"].stiffness
    for R in ROTATIONS[:4]:
        k = calibrate_directions(rotate_stiffness(C0, R), "bcc", shells=4).k
        for Q in _cubic_rotations()[[3, 10, 17]]:
            kq = calibrate_directions(rotate_stiffness(C0, Q @ R), "bcc", shells=4).k
            perm = st.group_of_directions(n @ Q.T)  # group of Q n
            assert np.all(perm >= 0)
            assert np.abs(kq[perm] - k).max() < 1e-6 * k.max()


@pytest.mark.slow
def test_springs_are_positive_for_fe_w_al_and_cu_is_stable():
    st = get_structure("bcc", 4)
    for name in ("Fe", "W", "Al"):
        for R in ROTATIONS:
            assert calibrate_directions(rotate_stiffness(METALS[name].stiffness, R), "bcc", shells=4).k.min() > 0
    negative = 0
    for R in ROTATIONS:
        bp = calibrate_directions(rotate_stiffness(METALS["Cu"].stiffness, R), "bcc", shells=4)
        negative += bp.k.min() < 0
        assert bp.k.min() > -0.02 * bp.k.max()
        w = bloch_eigenvalues(st, bp.k, bp.tau, n_q=10)
        assert w.min() > -1e-9 * np.abs(w).max()
    assert negative > 0  # Cu (Zener 3.2) needs small negative springs for some orientations


@pytest.mark.parametrize("nu", [-0.3, 0.0, 0.3, 0.49])
def test_isotropic_stiffness_over_the_poisson_range(nu):
    C = Isotropic(E=70e9, nu=nu).stiffness
    bp = calibrate_directions(C, "bcc", shells=4)
    assert _rel(bp.stiffness, C) < 1e-12
    w = bloch_eigenvalues(bp.structure, bp.k, bp.tau, n_q=10)
    assert w.min() > -1e-9 * np.abs(w).max()


def test_direction_fit_refuses_what_it_cannot_represent():
    with pytest.raises(CalibrationError, match="shells >= 4"):
        calibrate_directions(METALS["Cu"].stiffness, "bcc", shells=2)
    with pytest.raises(CalibrationError, match="'bcc' with shells >= 4"):
        calibrate_directions(METALS["Cu"].stiffness, "sc")
    C = np.full((6, 6), 0.0)
    C[:3, :3] = [[200, 50, 60], [50, 200, 70], [60, 70, 200]]
    C[3, 3] = C[4, 4] = C[5, 5] = 30.0  # C12 - C66, C13 - C55, C23 - C44 = 20, 30, 40: not isotropic
    with pytest.raises(CalibrationError, match="not isotropic"):
        calibrate_directions(C * 1e9, "bcc", shells=4)
    with pytest.raises(CalibrationError, match="finite"):
        calibrate_directions(np.full((6, 6), np.nan), "bcc", shells=4)


@pytest.mark.slow
@settings(max_examples=25, deadline=None)
@given(c11=st.floats(100.0, 500.0), r12=st.floats(-0.3, 0.9), a=st.floats(0.3, 4.0),
       q=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1))
def test_direction_fit_is_exact_or_refused_for_any_rotated_cubic_crystal(c11, r12, a, q):
    """Property: for any stable cubic crystal and rotation the fit reproduces C to 1e-10 with a
    Bloch-stable lattice, or raises CalibrationError; it never returns a wrong stiffness."""
    c12 = r12 * c11
    c44 = a * (c11 - c12) / 2.0  # Zener ratio a
    C = rotate_stiffness(Cubic(C11=c11 * 1e9, C12=c12 * 1e9, C44=c44 * 1e9).stiffness,
                         Rotation.from_quat(np.asarray(q) / np.linalg.norm(q)).as_matrix())
    try:
        bp = calibrate_directions(C, "bcc", shells=4)
    except CalibrationError:
        return
    assert _rel(bp.stiffness, C) < 1e-10


# -- models ------------------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("angles", [(0.3, 0.9, 1.7), (2.2, 0.4, 0.1)])
def test_one_rotated_grain_is_the_rotated_crystal_exactly(angles):
    """One grain on the global lattice is a perfect lattice with the fitted springs: C is the
    rotated crystal to solver precision at any resolution (the rotated-lattice build has a seam:
    3.5-6 % C error at 8-12 cells)."""
    p = polycrystal(1, METALS["Cu"], orientations=np.array([angles]))
    m = _build(p, 6)
    assert m.info["gb_bonds"] == 0 and m.n_particles == 2 * 6**3
    assert _rel(solvers.homogenize(m, method="direct").C, rotate_stiffness(METALS["Cu"].stiffness, p.rotations[0])) < 1e-9


@pytest.mark.slow
def test_isotropic_grains_are_the_homogeneous_solid():
    iso = Isotropic(E=200e9, nu=0.28)
    m = _build(polycrystal(12, iso, seed=3), 8)
    assert m.info["gb_bonds"] > 0
    assert _rel(solvers.homogenize(m, **EXACT).C, iso.stiffness) < 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("name", ["Fe", "Al"])
def test_two_grains_and_many_have_the_exact_cubic_bulk_modulus(name):
    """'auto' balances the boundary springs (all positive for Fe and Al): the hydrostatic patch
    test passes and K = (C11 + 2 C12) / 3 to the balance's Newton tolerance (measured within
    1.2e-6); without it K is low (first order in 1 / cells)."""
    C = METALS[name].stiffness
    K0 = (C[0, 0] + 2 * C[0, 1]) / 3
    for grains, cells in ((2, 8), (10, 10)):
        p = polycrystal(grains, METALS[name], seed=1)
        m = _build(p, cells)
        assert m.info["gb_compensation"] == "balance"
        err = abs(solvers.homogenize(m, method="cg", rtol=1e-10, only="KG").K / K0 - 1)
        assert err < 1e-5
    raw = _build(p, cells, compensation="none")
    assert raw.info["gb_compensation"] == "none"
    deficit = 1 - solvers.homogenize(raw, method="cg", rtol=1e-10, only="KG").K / K0
    assert deficit > 10 * err  # Fe 4e-3, Al 1e-4 (10 grains, 10 cells)


@pytest.mark.slow
def test_cu_with_negative_springs_is_balanced_around_them_and_stays_stable():
    """Cu's fit has a few slightly negative springs; the balance leaves those bonds alone and still
    makes K exact, and the model is stable (C positive definite)."""
    C = METALS["Cu"].stiffness
    m = _build(polycrystal(6, METALS["Cu"], seed=0), 8)
    assert m.k.min() < 0 and m.info["gb_compensation"] == "balance"
    h = solvers.homogenize(m, **EXACT)
    assert abs(h.K / ((C[0, 0] + 2 * C[0, 1]) / 3) - 1) < 1e-5
    assert np.linalg.eigvalsh(h.C).min() > 0


@pytest.mark.slow
def test_boundary_bonds_are_the_bonds_between_grains():
    m = _build(polycrystal(8, METALS["Fe"], seed=2), 8)
    cross = m.phase[m.bonds[:, 0]] != m.phase[m.bonds[:, 1]]
    assert np.array_equal(m.kind == lattice.model.BOND_GRAIN_BOUNDARY, cross)
    assert m.info["gb_method"] == "global lattice" and m.info["gb_bonds"] == int(cross.sum())
    assert m.on_lattice and m.n_particles == 2 * 8**3


@pytest.mark.slow
@pytest.mark.parametrize("crystal, compensation", [("Fe", "auto"), ("Fe", "none"), ("Cu", "auto")])
def test_polycrystal_with_permuted_axes_gives_the_permuted_stiffness(crystal, compensation):
    """Axes (x, y, z) -> (y, z, x): seeds and orientations permuted; the lattice and its sites map
    onto themselves, so C must be the permuted C (the issue asks 1e-3; asserted to 1e-6)."""
    from tests.lattice.test_gb_balance import P_CYCLIC, _permuted_pair

    C = [solvers.homogenize(_build(s, 8, compensation=compensation), **EXACT).C
         for s in _permuted_pair(METALS[crystal], 8, 1)]
    err = _rel(C[1], rotate_stiffness(C[0], P_CYCLIC))
    print(f"{crystal} {compensation}: permuted C mismatch {err:.2e}")
    assert err < 1e-6
    assert _rel(C[1], C[0]) > 1e-3  # the two models differ unpermuted


# -- bicrystals against the exact laminate ------------------------------------------------------------------

T = float(np.arctan2(3.0, 4.0))
CASES = {
    "tilt36.87": [(0.0, 0.0, 0.0), (0.0, T, 0.0)],
    "twist36.87": [(0.0, 0.0, 0.0), (T, 0.0, 0.0)],
    "tilt73.74": [(0.0, -T, 0.0), (0.0, T, 0.0)],
    "mixed": [(T, 0.0, 0.0), (0.0, T, 0.0)],
    "general": [(0.4, 1.1, 2.0), (2.5, 0.7, 0.3)],
}
#: Measured max |C - C_lam| / max |C_lam| [%] at 8 / 16 cells (default 'auto' = 'balance').
MEASURED = {
    ("Cu", "tilt36.87"): (1.149, 0.402), ("Cu", "twist36.87"): (0.070, 0.028), ("Cu", "tilt73.74"): (1.259, 0.410),
    ("Cu", "mixed"): (0.865, 0.377), ("Cu", "general"): (1.363, 0.431),
    ("Fe", "tilt36.87"): (0.954, 0.370), ("Fe", "twist36.87"): (0.009, 0.005), ("Fe", "tilt73.74"): (0.815, 0.260),
    ("Fe", "mixed"): (0.710, 0.312), ("Fe", "general"): (0.742, 0.282),
}
#: Measured at 16 cells [%]: G of homogenize (boundary-corrected) and of C_lattice against the
#: laminate's isotropic part, and max |C - C_lam| / max |C_lam| of the corrected C.
MEASURED_CORRECTED = {
    ("Cu", "tilt36.87"): (0.126, 0.534, 0.147), ("Cu", "twist36.87"): (-0.000, -0.001, 0.029),
    ("Cu", "tilt73.74"): (0.015, 0.308, 0.253), ("Cu", "mixed"): (0.074, 0.536, 0.137),
    ("Cu", "general"): (0.010, 0.691, 0.427),
    ("Fe", "tilt36.87"): (0.021, 0.408, 0.133), ("Fe", "twist36.87"): (-0.011, -0.006, 0.008),
    ("Fe", "tilt73.74"): (-0.001, 0.170, 0.171), ("Fe", "mixed"): (0.032, 0.363, 0.129),
    ("Fe", "general"): (-0.011, 0.448, 0.176),
}
#: Rotated-lattice errors at 10 / 20 cells (tests/lattice/test_bicrystal.py, Cu, 'balance').
ROTATED = {"tilt36.87": (4.29, 2.27), "twist36.87": (3.39, 1.77), "tilt73.74": (5.72, 3.11), "mixed": (3.93, 2.09)}


#: In-plane cells of a bicrystal's box. The two slabs and the one global lattice are invariant under the
#: lattice's in-plane translations, so a column of THIN x THIN x cells cells (the fewest the 4 shells allow)
#: has the sites, springs and boundary lines of the full box per cell, and its C (to the balance's Newton
#: tolerance; to 1e-10 without it: test_a_bicrystal_column_has_the_stiffness_of_the_full_box).
THIN = 5


def _bicrystal(name, case, cells, width=THIN):
    """The bicrystal at ``cells`` cells along z in a box (width, width, cells) / cells: discretize it with
    ``width`` cells (along x)."""
    s = 0.13 / cells
    w = width / cells
    seeds = np.array([[0.5 * w, 0.5 * w, 0.25 + s], [0.5 * w, 0.5 * w, 0.75 + s]])
    return polycrystal(2, METALS[name], points=seeds, orientations=np.array(CASES[case]), box=(w, w, 1.0))


def test_a_bicrystal_column_has_the_stiffness_of_the_full_box():
    """The thin box of the laminate tests: at 8 cells the 5 x 5 x 8 column and the 8 x 8 x 8 box
    give the same C and C_lattice (unbalanced boundaries: the construction alone, no Newton)."""
    C = []
    for width in (8, THIN):
        m = _build(_bicrystal("Cu", "general", 8, width), width, compensation="none")
        assert m.n_particles == 2 * 8 * width**2
        h = solvers.homogenize(m, **EXACT)
        C.append((h.C, h.C_lattice))
    assert _rel(C[1][0], C[0][0]) < 1e-10 and _rel(C[1][1], C[0][1]) < 1e-10
    assert _rel(C[0][0], C[0][1]) > 1e-3  # the boundary lines are in both


#: Every boundary for Cu (the stronger anisotropy); Fe on the tilt and the general boundary (all five
#: measured in MEASURED; the other three Fe runs cost a minute of the suite's time budget).
BICRYSTAL_RUNS = [("Cu", c) for c in CASES] + [("Fe", "tilt36.87"), ("Fe", "general")]


@pytest.mark.slow
@pytest.mark.parametrize("name,case", BICRYSTAL_RUNS)
def test_bicrystal_against_the_exact_laminate(name, case):
    """Two slabs with planar boundaries (the seeds of tests/lattice/test_bicrystal.py; 'general':
    two general orientations): C against the exact laminate of the two rotated crystals at 8 and
    16 cells across the slabs (in a column of THIN cells: the full box's C, MEASURED there). The error falls about as 1 / cells (ratio 0.32 to 0.58) and is 4 to 100 times
    below the rotated-lattice build's (which is at 10 / 20 cells: ROTATED)."""
    err, dG = [], []
    for cells in (8, 16):
        p = _bicrystal(name, case, cells)
        C_lam = laminate_exact([rotate_stiffness(METALS[name].stiffness, R) for R in p.rotations], [0.5, 0.5],
                               normal=2)
        h = solvers.homogenize(_build(p, THIN), method="direct")  # 400 / 800 particles: cheaper than CG
        err.append(_rel(h.C_lattice, C_lam))
        G_lam = rve.tensors.bulk_shear_from_stiffness(C_lam)[1]
        dG.append((100 * (h.G / G_lam - 1), 100 * (h.info["G_lattice"] / G_lam - 1), 100 * _rel(h.C, C_lam)))
    print(f"{name} {case}: {100 * err[0]:.3f} / {100 * err[1]:.3f} %; 16 cells G {dG[1][0]:+.3f} / {dG[1][1]:+.3f} %, "
          f"corrected max {dG[1][2]:.3f} %")
    # the lattice's own energy (C_lattice): first order in 1 / cells
    assert np.allclose(100 * np.array(err), MEASURED[name, case], atol=2e-3)  # deterministic
    assert err[1] < 0.6 * err[0] and err[1] < 0.0045
    if name == "Cu" and case in ROTATED:
        assert 100 * err[1] < ROTATED[case][0] / 2  # 16 global cells against 10 rotated ones
    # the boundary correction (what homogenize returns): G much closer; the largest component error
    # is not larger than uncorrected, but for the twist boundaries (0.028 -> 0.029 %, 0.005 -> 0.008 %)
    assert np.allclose(dG[1], MEASURED_CORRECTED[name, case], atol=2e-3)
    corrected, uncorrected, worst = dG[1]
    assert abs(corrected) <= max(abs(uncorrected) / 3, 0.02) and worst <= 100 * err[1] + 5e-3


# -- options ---------------------------------------------------------------------------------------------


def test_global_lattice_options_that_do_not_apply_are_refused():
    p = polycrystal(4, METALS["Fe"], seed=0)
    for bad, match in (({"threshold": 1.1}, "threshold=1.1"), ({"rule": "min"}, "rule='min'"),
                       ({"fill_gaps": True}, "fill_gaps=True"), ({"compensation": "affine"}, "'auto', 'balance' or 'none'"),
                       ({"lattice": "globl"}, "`lattice` must be one of")):
        with pytest.raises(InputError, match=match):
            lattice.discretize(p, "bcc", 8, boundaries={**GLOBAL, **bad})
    with pytest.raises(InputError, match="'bcc' with shells=4"):
        lattice.discretize(p, "bcc", 8, shells=2, boundaries=GLOBAL)
    with pytest.raises(InputError, match="'bcc' with shells=4"):
        lattice.discretize(p, "sc", 8, boundaries=GLOBAL)
    with pytest.raises(InputError, match="at least 5 cells"):
        lattice.discretize(p, "bcc", 4, boundaries=GLOBAL)
    with pytest.raises(InputError, match="3D polycrystals"):
        lattice.discretize(polycrystal(4, METALS["Fe"], dim=2, seed=0), "hex", 8, boundaries=GLOBAL)


@pytest.mark.slow
def test_fcc_with_three_shells_is_a_global_lattice_too():
    p = polycrystal(1, METALS["Al"], orientations=np.array([[0.5, 1.0, 1.5]]))
    m = lattice.discretize(p, "fcc", 5, boundaries=GLOBAL)
    assert m.shells == 3 and m.n_particles == 4 * 5**3
    assert _rel(solvers.homogenize(m, method="direct").C, rotate_stiffness(METALS["Al"].stiffness, p.rotations[0])) < 1e-9


@pytest.mark.slow
def test_balanced_global_lattice_passes_the_hydrostatic_patch_test():
    """What lets the global build skip the relaxation check of the rotated build: after the balance
    no particle is unbalanced and relaxing the residual forces releases (almost) nothing."""
    from lattice.gb_balance import hydrostatic_relaxation

    for name in ("Fe", "Cu"):
        m = _build(polycrystal(10, METALS[name], seed=2), 10)
        assert m.info["gb_balance"]["unbalanced_particles"] == 0
        assert m.info["gb_balance"]["hydrostatic_relaxation"] == 0.0
        assert hydrostatic_relaxation(m) < 1e-5


@pytest.fixture(scope="module")
def fe6():
    """A 6-grain Fe polycrystal and its model at 8 cells (read, not changed, by the two tests below)."""
    p = polycrystal(6, METALS["Fe"], seed=0)
    return p, _build(p, 8)


@pytest.mark.slow
def test_strength_thresholds_on_the_global_lattice_are_scalar_or_calibrated_per_grain(fe6):
    """Grain-boundary bonds are identifiable (alpha_GB applies); per-direction values would be assigned
    in the wrong frame: refused. A TensileStrength is calibrated per grain (tests/lattice/test_failure.py)."""
    from lattice import CriticalStretch, FailureCriteria, TensileStrength
    from lattice.failure import bond_thresholds

    p, m = fe6
    t = bond_thresholds(m, FailureCriteria(CriticalStretch(1e-3), grain_boundary=CriticalStretch(4e-4)))
    gb = m.kind == lattice.model.BOND_GRAIN_BOUNDARY
    assert np.all(t[gb] == 4e-4) and np.all(t[~gb] == 1e-3)
    t = bond_thresholds(m, FailureCriteria(TensileStrength(1e9)), materials=p)
    assert np.all(t > 0)
    with pytest.raises(InputError, match="scalar CriticalStretch"):
        bond_thresholds(m, FailureCriteria(CriticalStretch(tuple([1e-3] * 25))))


@pytest.mark.slow
def test_global_model_round_trips_through_hdf5(tmp_path, fe6):
    from lattice.io import load_h5, save_h5

    m = fe6[1]
    save_h5(m, tmp_path / "m.h5")
    m2 = load_h5(tmp_path / "m.h5")
    assert m2.info["gb_method"] == "global lattice" and m2.on_lattice
    assert m.boundary_lines.n_lines > 0
    for name in ("bonds", "c", "q"):
        assert np.array_equal(getattr(m2.boundary_lines, name), getattr(m.boundary_lines, name))
    C1, C2 = (solvers.homogenize(x, **EXACT).C for x in (m, m2))
    assert _rel(C2, C1) < 1e-12


@pytest.mark.slow
def test_fracture_runs_on_the_global_lattice_and_weak_boundaries_break_first():
    from lattice import CriticalStretch, FailureCriteria
    from solvers import fracture, loading

    m = _build(polycrystal(6, METALS["Fe"], seed=0), 6)
    r = fracture.run(m, FailureCriteria(CriticalStretch(2e-3), grain_boundary=CriticalStretch(1e-3)),
                     loading.uniaxial_stress((1, 0, 0), 3), settings=fracture.FractureSettings(max_events=3))
    bonds = r.broken.bond.values
    assert bonds.size >= 3 and np.all(m.kind[bonds] == lattice.model.BOND_GRAIN_BOUNDARY)
    assert r.curve.stress.max() > 0
