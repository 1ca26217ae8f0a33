"""Calibration: closed forms of the dissertation, round trips, Bloch stability, refusals."""

import numpy as np
import pytest

import lattice
from lattice import calibrate
from lattice.calibration import CalibrationError, bloch_eigenvalues, calibrate_directions, stiffness_from_bonds
from lattice.structures import get_structure
from rve import Anisotropic, Cubic, Isotropic, tensors
from rve.materials import MaterialError
from tests.conftest import METALS, PLY, POISSON, rel_err

E = 70e9


def _R(st, a=1.0):
    return st.nn_distance * a / 2  # dissertation's particle radius


@pytest.mark.slow
@pytest.mark.parametrize("nu", POISSON)
def test_closed_forms_3d_isotropic(nu):
    """Eqs. 2.4.8 (sc), 2.4.10 (bcc), 2.4.12 (fcc); T identical for both shells."""
    a = 2.0e-3
    expected = {
        "sc": (2 / (1 + nu), 2 / (1 + nu), (4 * nu - 1) / (9 * (1 + nu) * (1 - 2 * nu))),
        "bcc": (2 * np.sqrt(3) / (1 + nu), 2 / 3 * 2 * np.sqrt(3) / (1 + nu),
                np.sqrt(3) * (4 * nu - 1) / (7 * (1 + nu) * (1 - 2 * nu))),
        "fcc": (2 * np.sqrt(2) / (1 + nu), 0.25 * 2 * np.sqrt(2) / (1 + nu),
                np.sqrt(2) * (4 * nu - 1) / (12 * (1 + nu) * (1 - 2 * nu))),
    }
    for name, (k1, k2, T) in expected.items():
        p = calibrate(Isotropic(E=E, nu=nu), name, spacing=a)
        st = p.structure
        R = _R(st, a)
        shell = st.shell[st.half]
        np.testing.assert_allclose(p.k[shell == 0], k1 * R * E, rtol=1e-10)
        np.testing.assert_allclose(p.k[shell == 1], k2 * R * E, rtol=1e-10)
        np.testing.assert_allclose(p.tau, T * R * E, rtol=1e-9, atol=1e-12 * R * E)


@pytest.mark.slow
def test_closed_form_bcc_cubic_3_5_7():
    """Eq. 3.5.7: (k1, k2, T) = R M (C11, C12, C44) for bcc."""
    s3 = np.sqrt(3)
    M = np.array([[0, 0, 4 * s3], [4 * s3 / 3, -4 * s3 / 3, 0], [0, 2 * s3 / 7, -2 * s3 / 7]])
    for mat in METALS.values():
        p = calibrate(mat, "bcc", spacing=1.0)
        R = _R(p.structure)
        k1, k2, T = R * M @ np.array([mat.C11, mat.C12, mat.C44])
        shell = p.structure.shell[p.structure.half]
        np.testing.assert_allclose(p.k[shell == 0], k1, rtol=1e-10)
        np.testing.assert_allclose(p.k[shell == 1], k2, rtol=1e-10)
        np.testing.assert_allclose(p.tau, T, rtol=1e-10)


@pytest.mark.parametrize("plane", ["strain", "stress"])
@pytest.mark.parametrize("shells", [1, 2, 3, 4])
@pytest.mark.parametrize("nu", [-0.5, 0.0, 0.3, 0.49])
def test_closed_forms_hex(plane, shells, nu):
    """Eqs. 2.3.9-2.3.26: k = 4hE/(sqrt3 H (1+nu)), T = sqrt3/9 hE(4nu-1)/(H(1+nu)(1-2nu)) (strain)
    and (3nu-1)/(H(1+nu)(1-nu)) (stress), H = sum R_i^2 / R_1^2 = 1, 4, 8, 22 (eq. 2.3.28)."""
    h = 1.0
    H = {1: 1, 2: 4, 3: 8, 4: 22}[shells]
    p = calibrate(Isotropic(E=E, nu=nu), "hex", shells=shells, plane=plane, thickness=h)
    k = 4 * h * E / (np.sqrt(3) * H * (1 + nu))
    if plane == "strain":
        T = np.sqrt(3) / 9 * h * E * (4 * nu - 1) / (H * (1 + nu) * (1 - 2 * nu))
    else:
        T = np.sqrt(3) / 9 * h * E * (3 * nu - 1) / (H * (1 + nu) * (1 - nu))
    np.testing.assert_allclose(p.k, k, rtol=1e-10)
    np.testing.assert_allclose(p.tau, T, rtol=1e-9, atol=1e-12 * E)


def test_hex_chapter_2_2_convention_differs_by_volume_factor():
    """Eq. 2.2.14 writes U_v = 1/2 V T_h eps_v^2 (a different T). Eq. 2.2.17 converts it to
    sqrt3/9 T_h (sum dl)^2, i.e. our T = 2 sqrt3/9 T_h; k is the same (4E / (sqrt3 (1+nu)))."""
    nu = 0.3
    Th = E * (4 * nu - 1) / (2 * (1 + nu) * (1 - 2 * nu))
    p = calibrate(Isotropic(E=E, nu=nu), "hex", shells=1)
    np.testing.assert_allclose(p.k, 4 * E / (np.sqrt(3) * (1 + nu)), rtol=1e-12)
    np.testing.assert_allclose(p.tau, 2 * np.sqrt(3) / 9 * Th, rtol=1e-12)


def test_hex_anisotropic_3_3_5():
    """Eq. 3.3.5 (= 3.2.6): per-direction k and T of the 6-neighbour hex lattice for a general
    2D stiffness, directions n1 = (1, 0), n2 = (1/2, sqrt3/2), n3 = (-1/2, sqrt3/2)."""
    s3 = np.sqrt(3)
    M = np.array([
        [s3, s3, -4 * s3 / 3, 0, 0, -2 * s3],
        [0, 0, 8 * s3 / 3, 4, -4, 0],
        [0, 0, 8 * s3 / 3, -4, 4, 0],
        [0, -4 * s3 / 9, 2 * s3 / 3, 0, 0, 2 * s3 / 3],
        [0, 2 * s3 / 9, -2 * s3 / 3, -2 / 3, 2, 0],
        [0, 2 * s3 / 9, -2 * s3 / 3, 2 / 3, -2, 0],
    ])
    C = np.array([[281e9, 133e9, 9e9], [133e9, 200e9, -7e9], [9e9, -7e9, 114e9]])
    p = calibrate(Anisotropic(C), "hex", shells=1)
    assert p.scheme == "direction"
    st = p.structure
    reps = st.vectors[st.half]
    dirs = {(1.0, 0.0): 0, (0.5, s3 / 2): 1, (-0.5, s3 / 2): 2}
    order = []
    for key in dirs:
        v = np.array(key)
        order.append(int(np.argmax(np.abs(reps @ v) / np.linalg.norm(reps, axis=1))))
    vec = np.array([C[0, 0], C[1, 1], C[2, 2], C[1, 2], C[0, 2], C[0, 1]])
    kT = M @ vec
    np.testing.assert_allclose(p.k[order], kT[:3], rtol=1e-9)
    np.testing.assert_allclose(p.tau[order], kT[3:], rtol=1e-9, atol=1e-9 * np.abs(kT).max())


def test_sc_orthotropic_3_4_8_forward_map():
    """Eq. 3.4.8 gives sc parameters for an orthotropic C with the ties T1 = T7, T3 = T15, T5 = T11.
    Its parameters, fed to our forward map with their per-bond T, must reproduce C (eq. 3.4.5)."""
    C = PLY.stiffness
    R = 0.5
    M = np.array([
        [4, 0, 0, -4, 0, 0, -4, -4, 4], [0, 4, 0, 0, -4, 0, 4, -4, -4], [0, 0, 4, 0, 0, -4, -4, 4, -4],
        [0, 0, 0, 0, 0, 4, 0, 0, 0], [0, 0, 0, 0, 4, 0, 0, 0, 0], [0, 0, 0, 4, 0, 0, 0, 0, 0],
        [0, 0, 0, 58 / 189, 22 / 189, -122 / 189, -22 / 189, 122 / 189, -58 / 189],
        [0, 0, 0, -122 / 189, 58 / 189, 22 / 189, -58 / 189, -22 / 189, 122 / 189],
        [0, 0, 0, 22 / 189, -122 / 189, 58 / 189, 122 / 189, -58 / 189, -22 / 189],
    ])
    vec = np.array([C[0, 0], C[1, 1], C[2, 2], C[3, 3], C[4, 4], C[5, 5], C[0, 2], C[0, 1], C[1, 2]])
    k1, k3, k5, k7, k11, k15, T1, T3, T5 = R * M @ vec
    st = get_structure("sc")
    reps = st.vectors[st.half]
    k = np.zeros(st.n_groups)
    tau = np.zeros(st.n_groups)
    for g, v in enumerate(reps):
        nz = tuple(np.flatnonzero(np.abs(v) > 0))
        kk, tt = {(0,): (k1, T1), (1,): (k3, T3), (2,): (k5, T5),
                  (0, 1): (k7, T1), (0, 2): (k11, T5), (1, 2): (k15, T3)}[nz]
        k[g], tau[g] = kk, tt
    assert rel_err(stiffness_from_bonds(st, k, tau, spacing=1.0), C) < 1e-10


def test_forward_map_has_no_extra_half():
    """Eq. 3.5.6 prints l^2/(2 V1); with it the closed forms 2.4.8 would give C/2. Our map
    (without the 1/2) reproduces E and nu from the closed-form parameters."""
    nu = 0.25
    st = get_structure("sc")
    R = 0.5
    k = np.full(st.n_groups, 2 * R * E / (1 + nu))
    T = R * E * (4 * nu - 1) / (9 * (1 + nu) * (1 - 2 * nu))
    C = stiffness_from_bonds(st, k, np.full(st.n_groups, T), spacing=1.0)
    assert rel_err(C, Isotropic(E=E, nu=nu).stiffness) < 1e-12


@pytest.mark.parametrize("structure", ["sc", "bcc", "fcc"])
@pytest.mark.parametrize("nu", POISSON)
def test_round_trip_isotropic_3d(structure, nu):
    mat = Isotropic(E=E, nu=nu)
    p = calibrate(mat, structure, spacing=3e-6)
    assert rel_err(p.stiffness, mat.stiffness) < 1e-10


@pytest.mark.parametrize("name", sorted(METALS))
def test_round_trip_metals_bcc(name):
    mat = METALS[name]
    assert rel_err(calibrate(mat, "bcc").stiffness, mat.stiffness) < 1e-10


def test_round_trip_orthotropic_sc_and_square():
    p = calibrate(PLY, "sc")
    assert p.scheme == "orthotropic"
    assert rel_err(p.stiffness, PLY.stiffness) < 1e-10
    q = calibrate(PLY, "square", plane="stress")
    assert rel_err(q.stiffness, PLY.stiffness_2d("stress")) < 1e-10


def test_orthotropic_scheme_reduces_to_shell_scheme():
    """For a cubic target the orthotropic ties have the shell-scheme solution (uniqueness)."""
    mat = Cubic(C11=200e9, C12=100e9, C44=90e9)
    from lattice.calibration import _solve_scheme

    st = get_structure("sc")
    k, tau, resid, unique = _solve_scheme(st, "orthotropic", mat.stiffness, 1.0, 1.0)
    p = calibrate(mat, "sc")
    assert unique and resid < 1e-12
    np.testing.assert_allclose(k, p.k, rtol=1e-10)
    np.testing.assert_allclose(tau, p.tau, rtol=1e-10)


def _bloch_vs_assembled(structure, mat, N, plane="strain"):
    from rve.scene import homogeneous
    from solvers.operators import assemble_stiffness

    dim = 3 if structure in ("sc", "bcc", "fcc") else 2
    model = lattice.discretize(homogeneous(mat, dim=dim, plane=plane), structure, cells=N)
    K = assemble_stiffness(model).toarray()
    wK = np.sort(np.linalg.eigvalsh(K))
    p = calibrate(mat, structure, plane=plane, spacing=model.spacing)
    st = p.structure
    # commensurate wave vectors q = 2 pi m / (N a), m in [0, N)^d (sc / square: one particle per cell)
    recip = 2 * np.pi * np.linalg.inv(st.cell * model.spacing).T
    ms = np.stack(np.meshgrid(*[np.arange(N)] * dim, indexing="ij"), -1).reshape(-1, dim) / N
    v = st.vectors * model.spacing
    n = v / np.linalg.norm(v, axis=1)[:, None]
    wD = []
    for f in ms:
        q = f @ recip
        a = 0.5 * (np.exp(1j * (v @ q)) - 1)[:, None] * n
        D = np.einsum("b,bi,bj->ij", p.k[st.group], a.conj(), a)
        for c in range(st.n_vcells):
            inc = st.vcell == c
            beta, alpha = a[inc].sum(0), (a[inc] * p.tau[st.group][inc][:, None]).sum(0)
            X = np.outer(beta.conj(), alpha)
            D += 0.5 * (X + X.conj().T)
        wD.extend(np.linalg.eigvalsh(D))
    return wK, np.sort(np.array(wD))


@pytest.mark.parametrize("structure,mat", [("sc", Isotropic(E=E, nu=0.3)), ("sc", Cubic(C11=2e11, C12=1e11, C44=0.9e11)),
                                           ("square", Isotropic(E=E, nu=-0.3))])
def test_bloch_matrix_matches_assembled_stiffness(structure, mat):
    """Independent route: the eigenvalues of D(q) at the commensurate q of an N-cell periodic model
    are the eigenvalues of its assembled stiffness (a mode u_p = U exp(i q.x_p) has
    u^H K u = N U^H D U)."""
    wK, wD = _bloch_vs_assembled(structure, mat, 4)
    np.testing.assert_allclose(wK, wD, rtol=1e-8, atol=1e-8 * wK.max())


@pytest.mark.slow
def test_sc_cubic_zener_limit():
    """sc with a cubic crystal: stable below Zener ratio 2, refused above (negative axial spring)."""
    C11, C12 = 200e9, 100e9
    ok = Cubic(C11=C11, C12=C12, C44=0.95 * (C11 - C12))  # A = 1.9
    assert np.all(calibrate(ok, "sc").k > 0)
    bad = Cubic(C11=C11, C12=C12, C44=1.05 * (C11 - C12))  # A = 2.1
    with pytest.raises(CalibrationError, match="unstable.*Bloch"):
        calibrate(bad, "sc")


def test_copper_on_sc_refused_with_suggestion():
    with pytest.raises(CalibrationError, match="Try structure='bcc'"):
        calibrate(METALS["Cu"], "sc")


def test_copper_on_fcc_negative_spring_is_stable_but_warned():
    """The issue expected fcc/Cu to be refused because C11 < C12 + C44 makes k2 < 0. The Bloch test
    shows the lattice is nevertheless stable, so we accept it (elastic results are exact) and warn
    that negative springs make bond-breaking criteria meaningless."""
    with pytest.warns(UserWarning, match="negative spring"):
        p = calibrate(METALS["Cu"], "fcc")
    assert np.any(p.k < 0)
    w = bloch_eigenvalues(p.structure, p.k, p.tau)
    assert w.min() > -1e-9 * np.abs(w).max()
    assert rel_err(p.stiffness, METALS["Cu"].stiffness) < 1e-10


def test_highly_anisotropic_crystal_zener_8():
    """C11=100, C12=80, C44=80 GPa (A = 8): bcc represents it exactly and stably."""
    mat = Cubic(C11=100e9, C12=80e9, C44=80e9)
    assert mat.zener_ratio == pytest.approx(8.0)
    p = calibrate(mat, "bcc")
    assert rel_err(p.stiffness, mat.stiffness) < 1e-10


def test_orthotropic_on_bcc_not_representable():
    with pytest.raises(CalibrationError, match="cannot be represented.*sc"):
        calibrate(PLY, "bcc")


def test_rotated_lattice_reproduces_rotated_tensor(rng):
    """Rotating the bond directions rotates C: the forward map evaluated on rotated vectors."""
    from scipy.spatial.transform import Rotation

    for name, mat in [("bcc", METALS["Fe"]), ("sc", PLY), ("fcc", Isotropic(E=E, nu=0.2))]:
        p = calibrate(mat, name)
        R = Rotation.random(random_state=rng).as_matrix()
        st = p.structure
        rotated = type(st)(st.name, st.dim, st.n_shells, st.cell, st.basis, st.vectors @ R.T, st.shell,
                           st.group, st.vcell, st.half, st.particle_volume, st.nn_distance)
        C_rot = stiffness_from_bonds(rotated, p.k, p.tau)
        assert rel_err(C_rot, tensors.rotate_stiffness(mat.stiffness, R)) < 1e-10


def test_bad_inputs():
    with pytest.raises(MaterialError, match="nu"):
        Isotropic(E=E, nu=0.5)
    with pytest.raises(MaterialError, match="positive definite"):
        Anisotropic(np.diag([1.0, 1, 1, 1, 1, -1]) * 1e9)
    with pytest.raises(ValueError, match="must be one of 'sc', 'bcc'"):
        calibrate(Isotropic(E=E, nu=0.3), "hcp")
    with pytest.raises(ValueError, match="shells"):
        calibrate(Isotropic(E=E, nu=0.3), "bcc", shells=5)
    with pytest.raises(CalibrationError, match="2D lattice"):
        calibrate(np.eye(6) * 1e9, "hex")


# -- messages that say what is wrong and what to use (issue 18 defect 3) -------------------------------------


def test_bcc_3_takes_the_shell_fit_with_equal_bond_strain_stiffness():
    """An isotropic stiffness fixes 3 constants; bcc 3 has one spring per shell (<111>, <100>, <110>)
    and T, so its exact fits form a family (it was refused as not unique). At nu = 1/4 (T = 0) they
    are k = (3 t, 28e9 + t, 28e9 - t) * E / 70e9 N/m (cell edge 1 m): every member reproduces the
    stiffness (checked here by the inverse map). calibrate takes the member whose k_s l_s^2 are
    closest to equal (least squares over t and the common value), here minimised by hand."""
    mat = Isotropic(E=70e9, nu=0.25)
    st = get_structure("bcc", 3)
    shells = st.shell[st.half]
    member = lambda t: np.array([3 * t, 28e9 + t, 28e9 - t])
    for t in (0.0, 10e9, 28e9):
        assert rel_err(stiffness_from_bonds(st, member(t)[shells], np.zeros(st.n_groups)), mat.stiffness) < 1e-12
    l2 = (0.5 * np.array([np.sqrt(3) / 2, 1.0, np.sqrt(2)])) ** 2
    # k_s l_s^2 = u_s + t v_s; min over t, K of sum (u_s + t v_s - K)^2: centre over s, then 1-D least squares
    u, v = np.array([0.0, 28e9, 28e9]) * l2, np.array([3.0, 1.0, -1.0]) * l2
    t_best = -np.dot(u - u.mean(), v - v.mean()) / np.dot(v - v.mean(), v - v.mean())
    p = calibrate(mat, "bcc", shells=3)
    assert p.scheme == "shell-equal"
    assert rel_err(p.k, member(t_best)[shells]) < 1e-10 and np.abs(p.tau).max() < 1e-6 * p.k.max()


@pytest.mark.parametrize("structure, shells", [("bcc", 3), ("bcc", 4), ("fcc", 3)])
@pytest.mark.parametrize("nu", [0.0, 0.25, 0.3, 0.45])
def test_shells_whose_fit_is_not_unique_calibrate_exactly_with_positive_springs(structure, shells, nu):
    mat = Isotropic(E=E, nu=nu)
    p = calibrate(mat, structure, shells=shells, spacing=2e-4)
    assert p.scheme == "shell-equal" and p.k.min() > 0
    assert rel_err(p.stiffness, mat.stiffness) < 1e-10
    assert lattice.calibration._is_stable(p.structure, p.k, p.tau, 2e-4)[0]


def test_cu_on_bcc_4_falls_back_on_the_direction_fit():
    """Cu's equal-k l^2 shell fit has a negative <100> spring; the direction fit of calibrate_directions
    (the springs of a global-lattice grain) is non-negative."""
    p = calibrate(METALS["Cu"], "bcc", shells=4, spacing=2e-4)
    q = calibrate_directions(METALS["Cu"].stiffness, "bcc", shells=4, spacing=2e-4)
    assert p.scheme == "direction" and np.array_equal(p.k, q.k) and np.array_equal(p.tau, q.tau)
    assert p.k.min() >= 0 and rel_err(p.stiffness, METALS["Cu"].stiffness) < 1e-10


def test_a_rotated_crystal_is_not_taken_by_the_rules_of_a_fit_that_is_not_unique():
    """The rules apply where one spring per shell is exact; a rotated crystal needs calibrate_directions."""
    from scipy.spatial.transform import Rotation

    C = tensors.rotate_stiffness(METALS["Cu"].stiffness, Rotation.from_euler("ZXZ", [0.3, 0.2, 0.1]).as_matrix())
    with pytest.raises(CalibrationError, match="cannot be represented"):
        calibrate(C, "bcc", shells=4)
    with pytest.raises(CalibrationError, match="cannot be represented"):  # not cubic: no direction fit either
        calibrate(PLY, "fcc", shells=3)


def test_suggestions_are_lattices_of_the_same_dimension():
    with pytest.raises(CalibrationError) as err:
        calibrate(Isotropic(E=E, nu=0.3), "sc", shells=1)
    assert "Try shells=2 on 'sc' (the default), or structure='bcc', or structure='fcc'." in str(err.value)
    with pytest.raises(CalibrationError) as err:
        calibrate(METALS["Cu"], "sc")
    assert "unstable" in str(err.value) and "'hex'" not in str(err.value) and "'square'" not in str(err.value)
    with pytest.raises(CalibrationError, match=r"Try shells=2 on 'square' \(the default\), or structure='hex'\."):
        calibrate(Isotropic(E=E, nu=0.3), "square", shells=1)


def test_a_rotated_stiffness_is_named_by_shape_and_told_to_use_the_crystal_frame():
    from scipy.spatial.transform import Rotation

    C = tensors.rotate_stiffness(METALS["Cu"].stiffness, Rotation.from_euler("ZXZ", [0.3, 0.2, 0.1]).as_matrix())
    with pytest.raises(CalibrationError, match=r"The stiffness of the \(6, 6\) Voigt stiffness cannot be represented"
                                              r".*principal \(crystal\) frame and orient it with Euler angles"):
        calibrate(C, "bcc")


@pytest.mark.parametrize("make", [lambda: calibrate(Isotropic(E=1e-300, nu=0.3), "bcc"),
                                  lambda: calibrate(np.eye(6) * 1e-300, "bcc"),
                                  lambda: Cubic(C11=3e-200, C12=1e-200, C44=1e-200)])
def test_moduli_that_underflow_are_called_a_units_error(make):
    """E = 1e-300 Pa was "not representable" (its misfit was NaN: the squares underflow)."""
    with pytest.raises(MaterialError, match=r"at least 1e-30 Pa.*units error.*underflow float64.*Give moduli in Pa"):
        make()


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(spacing=True), TypeError, "`spacing` must be a real number; got bool"),
    (dict(spacing="1e-3"), TypeError, "`spacing` must be a real number; got str"),
    (dict(spacing=float("inf")), ValueError, "`spacing` must be finite"),
    (dict(spacing=1e-40), ValueError, r"`spacing` must be a positive length in m within \[1e-30, 1e\+30\]"),
    (dict(spacing=0.0), ValueError, "`spacing` must be a positive length"),
    (dict(thickness=-1.0), ValueError, "`thickness` must be a positive length"),
    (dict(check_stability="no"), TypeError, "`check_stability` must be True or False; got str 'no'"),
    (dict(check_stability=1), TypeError, "`check_stability` must be True or False; got int 1"),
    (dict(plane="strains"), ValueError, "`plane` must be one of 'strain', 'stress'"),
    (dict(shells=2.0), TypeError, "`shells` must be an integer; got float 2.0"),
])
def test_bools_strings_and_non_finite_lengths_are_refused(kwargs, error, match):
    get_structure("bcc", 2)  # cached: 2.0 == 2 would hit this entry
    with pytest.raises(error, match=match):
        calibrate(Isotropic(E=E, nu=0.3), "bcc", **kwargs)
    with pytest.raises(TypeError, match="`material` must be a Material"):
        calibrate("steel", "bcc")
