"""Homogenization against exact references: calibrated C, rotated tensors, laminates, bounds."""

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import lattice
import lattice.memory
import rve
from rve import Isotropic, tensors
from rve.errors import ConvergenceError
from solvers import homogenize
from tests.conftest import METALS, PLY, POISSON, rel_err, two_phase_labels

MATRIX = Isotropic(E=70e9, nu=0.3)
SPHERE = Isotropic(E=450e9, nu=0.17)


@pytest.mark.parametrize("structure", ["sc", "bcc", "fcc"])
@pytest.mark.parametrize("nu", POISSON)
def test_homogeneous_isotropic_returns_calibrated_C(structure, nu):
    mat = Isotropic(E=70e9, nu=nu)
    h = homogenize(lattice.discretize(rve.homogeneous(mat), structure, cells=2))
    assert rel_err(h.C, mat.stiffness) < 1e-10
    assert h.info["virial_mismatch"] < 1e-9
    assert h.nu == pytest.approx(nu, abs=1e-9)  # Fig. 2.4.7: effective nu equals the input


@pytest.mark.parametrize("structure", ["hex", "square"])
@pytest.mark.parametrize("plane", ["strain", "stress"])
@pytest.mark.parametrize("nu", POISSON)
def test_homogeneous_2d_poisson_verification(structure, plane, nu):
    """Fig. 2.2.5: the effective Poisson ratio of the 2D lattice equals the input one."""
    if structure == "hex" and plane == "stress" and nu > 0.49:
        pass  # still admissible: plane-stress reduction of a 3D solid
    mat = Isotropic(E=70e9, nu=nu)
    h = homogenize(lattice.discretize(rve.homogeneous(mat, dim=2, plane=plane), structure, cells=2))
    assert rel_err(h.C, mat.stiffness_2d(plane)) < 1e-10
    assert h.nu == pytest.approx(nu, abs=1e-8)
    assert h.E == pytest.approx(mat.E, rel=1e-9)


@pytest.mark.parametrize("name", sorted(METALS))
def test_cubic_metals_bcc_random_rotations(name):
    mat = METALS[name]
    rng = np.random.default_rng(7)
    for R in Rotation.random(3, random_state=rng):
        angles = R.as_euler("ZXZ")
        h = homogenize(lattice.discretize(rve.homogeneous(mat, orientation=angles), "bcc", cells=1))
        expected = tensors.rotate_stiffness(mat.stiffness, tensors.rotation_matrix(angles))
        assert rel_err(h.C, expected) < 1e-10


def test_orthotropic_ply_sc_rotated():
    for angles in [(0.0, 0.0, 0.0), (0.4, 1.2, -0.7), (np.pi / 2, 0.0, 0.0)]:
        h = homogenize(lattice.discretize(rve.homogeneous(PLY, orientation=angles), "sc", cells=1))
        expected = tensors.rotate_stiffness(PLY.stiffness, tensors.rotation_matrix(angles))
        assert rel_err(h.C, expected) < 1e-10


def test_2d_anisotropic_hex_in_plane_rotation():
    C = np.array([[281e9, 133e9, 0], [133e9, 200e9, 0], [0, 0, 114e9]])  # eq. 3.2.11
    for theta in (0.3, 1.0, 2.5):
        sc_ = rve.homogeneous(rve.Anisotropic(C), dim=2, orientation=theta)
        h = homogenize(lattice.discretize(sc_, "hex", cells=2))
        assert rel_err(h.C, tensors.rotate_stiffness(C, tensors.rotation_matrix_2d(theta))) < 1e-10


@pytest.mark.slow
def test_C_symmetric_positive_definite_and_KG_consistent():
    """The energy route fills C symmetrically by construction, so symmetry is tested on the force
    route: the virial-stress stiffness (column a = stress of load case a, never symmetrized) is
    symmetric and equals the energy C only at equilibrium; an unrelaxed (affine) state is not."""
    lab = two_phase_labels((8, 8, 8), seed=1)
    model = lattice.discretize(rve.voxels(lab, [MATRIX, SPHERE]), "bcc", cells=8)
    h = homogenize(model, rtol=1e-9)
    Cv = h.C_virial
    assert np.abs(Cv - Cv.T).max() <= 1e-7 * np.abs(Cv).max() and h.info["virial_asymmetry"] < 1e-7
    assert h.info["virial_mismatch"] < 1e-7
    assert np.linalg.eigvalsh(h.C).min() > 0
    ev = lattice.Evaluator(model)
    e = np.eye(6) * 1e-3
    affine = ev.virial_stress(ev.half_elongations(np.zeros((6, model.n_particles, 3)), e)).T / 1e-3
    assert np.abs(affine - h.C).max() > 1e-2 * np.abs(h.C).max()  # relaxation matters here
    kg = homogenize(model, only="KG")
    e1 = np.array([1.0, 1, 1, 0, 0, 0])
    e2 = np.array([-1.0, 1, 1, 0, 0, 0])
    K = e1 @ h.C @ e1 / 9
    G = (9 * (e2 @ h.C @ e2) - e1 @ h.C @ e1) / 48
    assert kg.K == pytest.approx(K, rel=1e-8)
    assert kg.G == pytest.approx(G, rel=1e-8)
    assert kg.C is None and kg.solve_info is not None


@pytest.mark.slow
def test_direct_equals_cg_fft_and_amg():
    lab = two_phase_labels((6, 6, 6), seed=2)
    model = lattice.discretize(rve.voxels(lab, [MATRIX, SPHERE]), "bcc", cells=6)
    hd = homogenize(model, method="direct")
    for pre in ("fft", "amg", "jacobi"):
        hc = homogenize(model, method="cg", preconditioner=pre, rtol=1e-9)
        assert rel_err(hc.C, hd.C) < 1e-9, pre


def test_laminate_0_90_converges_to_exact(capsys):
    lam = rve.laminate([(PLY, 0.5, 0), (PLY, 0.5, 90)])
    C_exact = rve.bounds(lam)["C_exact"]
    errs = []
    for cells in (4, 8, 16, 32):
        h = homogenize(lattice.discretize(lam, "sc", cells=cells))
        errs.append(np.max(np.abs(np.diag(h.C) - np.diag(C_exact)) / np.diag(C_exact)))
    with capsys.disabled():
        print("\n0/90 laminate (sc, series rule): cells, max relative error of C_ii")
        for c, e in zip((4, 8, 16, 32), errs):
            print(f"  {c:3d}  {e:.3e}")
    assert errs[-1] < 2e-3
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all(ratios > 1.8)  # first-order convergence of the interface error
    assert np.isclose(C_exact[0, 0], C_exact[1, 1])


@pytest.mark.slow
def test_kubc_stiffer_than_periodic():
    lab = two_phase_labels((8, 8, 8), seed=4)
    model = lattice.discretize(rve.voxels(lab, [MATRIX, SPHERE]), "bcc", cells=8)
    hp = homogenize(model)
    hk = homogenize(model, bc="kubc")
    w = np.linalg.eigvalsh(hk.C - hp.C)
    assert w.min() > -1e-9 * np.abs(hp.C).max()
    assert hk.K > hp.K and hk.G > hp.G


def test_kubc_that_fixes_every_particle_warns_and_returns_the_affine_stiffness():
    from lattice.energy import Evaluator

    lab = two_phase_labels((2, 2, 2), seed=4)
    model = lattice.discretize(rve.voxels(lab, [MATRIX, SPHERE]), "bcc", cells=2)  # every particle on the box
    with pytest.warns(UserWarning, match="fixes every particle"):
        h = homogenize(model, bc="kubc")
    ev = Evaluator(model)
    u0 = np.zeros((1, model.n_particles, 3))
    eye = np.eye(6)

    def U(e):  # energy of the affine state with Voigt strain e
        return ev.energy(u0, e[None])[0]

    V = model.volume
    C_aff = np.array([[(U(eye[i] + eye[j]) - U(eye[i]) - U(eye[j])) / V for j in range(6)] for i in range(6)])
    assert rel_err(h.C, C_aff) < 1e-10
    lab4 = two_phase_labels((4, 4, 4), seed=4)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # interior particles exist: no warning
        homogenize(lattice.discretize(rve.voxels(lab4, [MATRIX, SPHERE]), "bcc", cells=4), bc="kubc")


def test_kubc_exact_for_homogeneous():
    h = homogenize(lattice.discretize(rve.homogeneous(MATRIX), "bcc", cells=4), bc="kubc")
    assert rel_err(h.C, MATRIX.stiffness) < 1e-10


@pytest.mark.slow
def test_near_incompressible_nu_04999_composite_solves():
    """nu = 0.4999 next to a compressible phase: the solvers agree and C is positive definite."""
    mat = Isotropic(E=1e9, nu=0.4999)
    lab = two_phase_labels((6, 6, 6), seed=5)
    model = lattice.discretize(rve.voxels(lab, [mat, Isotropic(E=1e9, nu=0.3)]), "bcc", cells=6)
    hd = homogenize(model, method="direct")
    hc = homogenize(model, method="cg", rtol=1e-10)
    assert rel_err(hc.C, hd.C) < 1e-7
    assert np.linalg.eigvalsh(hd.C).min() > 0


def test_near_incompressible_laminate_converges_with_series_rule():
    """A nu = 0.4999 / 0.3 laminate: the series rule converges to the exact C at first order.
    (The arithmetic and harmonic rules average the huge volumetric weight onto the compressible
    side and are off by orders of magnitude here; see benchmarks/bench_interface_rules.py.)"""
    lam = rve.laminate([(Isotropic(E=1e9, nu=0.4999), 0.5, 0), (Isotropic(E=1e9, nu=0.3), 0.5, 0)])
    C_exact = rve.bounds(lam)["C_exact"]
    errs = []
    for cells in (8, 16, 32):
        h = homogenize(lattice.discretize(lam, "sc", cells=cells))
        errs.append(np.max(np.abs(np.diag(h.C) - np.diag(C_exact)) / np.diag(C_exact)))
    assert errs[2] < 0.07
    assert errs[0] / errs[1] > 1.7 and errs[1] / errs[2] > 1.7


@pytest.mark.slow
@pytest.mark.parametrize("contrast", [1e3, 1e-3])
def test_stiffness_contrast(contrast):
    inc = Isotropic(E=70e9 * contrast, nu=0.25)
    lab = two_phase_labels((8, 8, 8), seed=6)
    scene = rve.voxels(lab, [MATRIX, inc])
    model = lattice.discretize(scene, "bcc", cells=8)
    h = homogenize(model, method="cg")
    hd = homogenize(model, method="direct")
    assert rel_err(h.C, hd.C) < 1e-6
    b = rve.bounds(scene)
    assert b["K_reuss"] < h.K < b["K_voigt"]
    assert b["G_reuss"] < h.G < b["G_voigt"]


@pytest.mark.slow
def test_voids_and_floating_island_removed():
    lab = two_phase_labels((10, 10, 10), seed=8, fraction=0.2)
    lab = np.where(lab == 1, -1, 0)
    lab[3:8, 3:8, 3:8] = -1
    lab[5, 5, 5] = 0  # an island inside a void: must be removed, not left singular
    scene = rve.voxels(lab, [MATRIX])
    with pytest.warns(UserWarning, match="floating"):
        model = lattice.discretize(scene, "bcc", cells=10)
    assert model.info["removed_floating"] >= 2
    h = homogenize(model)
    b = rve.bounds(scene)
    assert 0 < h.K < b["K_hs_upper"] and 0 < h.G < b["G_hs_upper"]
    assert np.linalg.eigvalsh(h.C).min() > 0


def test_convergence_error_is_raised():
    lab = two_phase_labels((8, 8, 8), seed=9)
    model = lattice.discretize(rve.voxels(lab, [MATRIX, SPHERE]), "bcc", cells=8)
    with pytest.raises(ConvergenceError, match="did not converge"):
        homogenize(model, method="cg", maxiter=3)


def test_bad_inputs():
    mat = MATRIX
    with pytest.raises(ValueError, match="must be one of 'sc', 'bcc'"):
        lattice.discretize(rve.homogeneous(mat), "hcp")
    with pytest.raises(ValueError, match="2D lattice but the scene is 3D"):
        lattice.discretize(rve.homogeneous(mat), "hex")
    lab = two_phase_labels((4, 4, 4))
    with pytest.raises(ValueError, match="too small for 2 neighbour shell"):
        lattice.discretize(rve.voxels(lab, [mat, SPHERE]), "sc", cells=2)
    with pytest.raises(ValueError, match="add a material"):
        rve.voxels(lab, [mat])
    with pytest.raises(lattice.memory.ModelTooLargeError, match="GiB"):
        lattice.discretize(rve.voxels(lab, [mat, SPHERE]), "bcc", cells=64, max_memory=1e6)
    model = lattice.discretize(rve.homogeneous(mat), "bcc")
    with pytest.raises(ValueError, match="`bc` must be one of"):
        homogenize(model, bc="dirichlet")
    with pytest.raises(ValueError, match="`only` must be"):
        homogenize(model, only="K")
    with pytest.raises(ValueError, match="`preconditioner` must be one of"):
        homogenize(model, method="cg", preconditioner="ilu")
    with pytest.raises(TypeError, match="ParticleModel"):
        homogenize("model")


def test_auto_preconditioner_choice():
    from solvers.implicit import auto_preconditioner

    lab = two_phase_labels((6, 6, 6), seed=2)
    moderate = lattice.discretize(rve.voxels(lab, [MATRIX, SPHERE]), "bcc", cells=6)
    stiff = lattice.discretize(rve.voxels(lab, [MATRIX, Isotropic(E=70e12, nu=0.3)]), "bcc", cells=6)
    porous = lattice.discretize(rve.voxels(lab, [MATRIX, None]), "bcc", cells=6)
    assert auto_preconditioner(moderate) == "fft"
    assert auto_preconditioner(stiff) == "grain-amg"
    assert auto_preconditioner(porous) == "grain-amg"


def test_angle_ply_plus_minus_45_converges_to_exact():
    """+45/-45 plies share one lattice turned by 45 degrees; 0/45 cannot and is refused."""
    lam = rve.laminate([(PLY, 0.5, 45.0), (PLY, 0.5, -45.0)])
    C_exact = rve.bounds(lam)["C_exact"]
    errs = [np.max(np.abs(np.diag(homogenize(lattice.discretize(lam, "sc", cells=c)).C) - np.diag(C_exact))
                   / np.diag(C_exact)) for c in (8, 16)]
    assert errs[1] < 5e-3 and errs[0] / errs[1] > 1.8
    with pytest.raises(ValueError, match="multiples of 90 degrees"):
        lattice.discretize(rve.laminate([(PLY, 0.5, 0.0), (PLY, 0.5, 45.0)]), "sc", cells=8)
