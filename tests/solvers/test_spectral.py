"""FFT-Galerkin continuum homogenization (solvers.spectral) against independent references."""

import numpy as np
import pytest

import rve
from rve import Isotropic, estimates, tensors
from rve.errors import ConvergenceError, InputError
from rve.polycrystal import polycrystal
from solvers import spectral
from solvers.spectral import (
    SPECTRAL_DISCRETIZATIONS,
    compatibility_projection,
    spectral_homogenize,
    spectral_homogenize_scene,
    voxelize_scene,
)
from tests.conftest import METALS, PLY, rel_err, two_phase_labels

CU = METALS["Cu"].stiffness_for(3)
R1 = tensors.rotation_matrix([0.3, 0.7, 1.1])
CU_ROT = tensors.rotate_stiffness(CU, R1)
ISO = Isotropic(E=70e9, nu=0.3).stiffness
ISO_2D = Isotropic(E=70e9, nu=0.3).stiffness_2d("strain")


def _loewner_psd(M, scale):
    """Smallest eigenvalue of the symmetric part of M relative to ``scale`` (>= -tiny: PSD)."""
    return float(np.linalg.eigvalsh(0.5 * (M + M.T))[0] / scale)


def _voigt_reuss(labels, Cl):
    f = np.bincount(labels.ravel(), minlength=len(Cl)) / labels.size
    CV = np.einsum("l,lab->ab", f, Cl)
    CR = np.linalg.inv(np.einsum("l,lab->ab", f, np.linalg.inv(Cl)))
    return CV, CR


# --------------------------------------------------------------------------------------------
# the projection itself
# --------------------------------------------------------------------------------------------


def test_projection_keeps_rotated_scheme_strain_of_corner_displacements():
    """Independent route: voxel strains from the 8 corner displacements, built in real space."""
    rng = np.random.default_rng(3)
    shape, h = (6, 5, 4), np.array([1.0, 1.3, 0.8])
    u = rng.standard_normal((3,) + shape)  # u at corner (i, j, k) = lower corner of voxel (i, j, k)

    def corner(a, s):  # u_a at the corner offset s in {0,1}^3 of every voxel
        return np.roll(u[a], shift=tuple(-x for x in s), axis=(0, 1, 2))

    grad = np.zeros((3, 3) + shape)  # grad[a, j] = d u_a / d x_j at the voxel centre
    for a in range(3):
        for j in range(3):
            for s1 in (0, 1):
                for s2 in (0, 1):
                    lo, hi = [0, 0, 0], [0, 0, 0]
                    others = [l for l in range(3) if l != j]
                    lo[others[0]] = hi[others[0]] = s1
                    lo[others[1]] = hi[others[1]] = s2
                    hi[j] = 1
                    grad[a, j] += (corner(a, hi) - corner(a, lo)) / (4.0 * h[j])
    pairs = ((0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1))
    eps = np.array([0.5 * (grad[i, j] + grad[j, i]) * (1.0 if i == j else np.sqrt(2.0)) for i, j in pairs])
    n = spectral._unit_wave_vectors(shape, h, "rotated")
    assert np.abs(eps.mean(axis=(1, 2, 3))).max() < 1e-12
    assert rel_err(compatibility_projection(eps, n), eps) < 1e-12


@pytest.mark.parametrize("disc", SPECTRAL_DISCRETIZATIONS)
@pytest.mark.parametrize("shape", [(6, 5, 4), (8, 7)])
def test_projection_is_an_orthogonal_projection(disc, shape):
    rng = np.random.default_rng(5)
    nv = 6 if len(shape) == 3 else 3
    n = spectral._unit_wave_vectors(shape, np.ones(len(shape)), disc)
    x, y = rng.standard_normal((2, nv) + shape)
    Gx, Gy = compatibility_projection(x, n), compatibility_projection(y, n)
    assert rel_err(compatibility_projection(Gx, n), Gx) < 1e-12  # idempotent
    assert abs(np.vdot(Gx, y) - np.vdot(x, Gy)) < 1e-12 * np.linalg.norm(x) * np.linalg.norm(y)  # symmetric
    assert np.abs(Gx.mean(axis=tuple(range(1, len(shape) + 1)))).max() < 1e-12  # zero mean


# --------------------------------------------------------------------------------------------
# exact references
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("disc", SPECTRAL_DISCRETIZATIONS)
def test_homogeneous_anisotropic_medium_is_exact(disc):
    r = spectral_homogenize((np.zeros((8, 8, 8), int), CU_ROT), discretization=disc)
    assert rel_err(r.C, CU_ROT) < 1e-10
    assert r.n_iter == (0,) * 6 and r.residual == 0.0
    C2 = tensors.rotate_stiffness(PLY.stiffness_for(2, "strain"), tensors.rotation_matrix_2d(0.4))
    r2 = spectral_homogenize(np.broadcast_to(C2, (6, 6, 3, 3)), discretization=disc)
    assert rel_err(r2.C, C2) < 1e-10


@pytest.mark.parametrize("disc,nz", [("rotated", 10), ("rotated", 9), ("fourier", 9)])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_grid_aligned_two_phase_laminate_is_exact(disc, nz, axis):
    shape = [6, 5, 4]
    shape[axis] = nz
    lab = np.zeros(shape, int)
    sl = [slice(None)] * 3
    sl[axis] = slice(0, 3)
    lab[tuple(sl)] = 1
    Cl = np.array([CU_ROT, 10.0 * ISO])
    r = spectral_homogenize((lab, Cl), discretization=disc, rtol=1e-10)
    exact = estimates.laminate_exact(list(Cl), [1 - 3 / nz, 3 / nz], normal=axis)
    assert rel_err(r.C, exact) < 1e-8


def test_0_90_ply_laminate_scene_matches_rve_bounds_exact():
    scene = rve.laminate([(PLY, 0.5, 0.0), (PLY, 0.5, 90.0)], normal="z")
    r = spectral_homogenize_scene(scene, (4, 4, 8), rtol=1e-10)
    assert rel_err(r.C, rve.bounds(scene)["C_exact"]) < 1e-8


def test_2d_plane_strain_laminate_is_exact():
    lab = np.zeros((4, 10), int)
    lab[:, 6:] = 1
    C_ply = tensors.rotate_stiffness(PLY.stiffness_for(2, "strain"), tensors.rotation_matrix_2d(0.6))
    Cl = np.array([C_ply, ISO_2D])
    r = spectral_homogenize((lab, Cl), rtol=1e-10)
    assert rel_err(r.C, estimates.laminate_exact(list(Cl), [0.6, 0.4], normal=1)) < 1e-8


def test_cubic_polycrystal_bulk_modulus_is_exact_and_scene_labels_are_the_grains():
    """Hydrostatic strain is an eigenvector of every rotated cubic C: K = (C11 + 2 C12) / 3 exactly."""
    scene = polycrystal(6, METALS["Fe"], seed=2)
    labels, Cl, hv = voxelize_scene(scene, 10)
    assert np.array_equal(labels, scene.label_image((10, 10, 10)))
    for g in (0, 5):
        assert rel_err(Cl[g], tensors.rotate_stiffness(METALS["Fe"].stiffness_for(3), scene.rotations[g])) < 1e-12
    r = spectral_homogenize_scene(scene, 10)
    b = rve.bounds(scene)
    KG_loading = np.array([1.0, 1, 1, 0, 0, 0]) @ r.C @ np.array([1.0, 1, 1, 0, 0, 0]) / 9.0
    assert KG_loading == pytest.approx(b["K_exact_cubic"], rel=1e-10)
    CV, CR = _voigt_reuss(labels, Cl)
    assert _loewner_psd(CV - r.C, CV[0, 0]) > -1e-10 and _loewner_psd(r.C - CR, CV[0, 0]) > -1e-10


@pytest.mark.slow
def test_voxels_scene_equals_direct_call():
    lab = two_phase_labels((8, 8, 8), seed=4)
    scene = rve.voxels(lab, [Isotropic(E=70e9, nu=0.3), Isotropic(E=450e9, nu=0.17)])
    r = spectral_homogenize_scene(scene)
    Cl = np.array([p.stiffness(3) for p in scene.phases])
    assert rel_err(r.C, spectral_homogenize((lab, Cl)).C) < 1e-14


# --------------------------------------------------------------------------------------------
# bounds, symmetry, voids, equivariance
# --------------------------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("disc", SPECTRAL_DISCRETIZATIONS)
def test_random_two_phase_contrast_1e3_is_symmetric_pd_and_inside_voigt_reuss(disc):
    lab = two_phase_labels((10, 10, 10), seed=1, fraction=0.4)
    Cl = np.array([ISO, 1e3 * tensors.isotropic_stiffness(70e9, 0.2)])
    r = spectral_homogenize((lab, Cl), discretization=disc, rtol=1e-7)  # default maxiter suffices
    CV, CR = _voigt_reuss(lab, Cl)
    assert r.asymmetry < 1e-6
    assert np.linalg.eigvalsh(r.C)[0] > 0
    assert _loewner_psd(CV - r.C, CV[0, 0]) > -1e-10
    assert _loewner_psd(r.C - CR, CV[0, 0]) > -1e-10
    # far from both bounds: the test would fail for the Voigt or the Reuss average
    assert r.C[0, 0] < 0.9 * CV[0, 0] and r.C[0, 0] > 1.5 * CR[0, 0]


@pytest.mark.slow
@pytest.mark.parametrize("dim", [2, 3])
def test_void_phase_is_the_limit_of_a_vanishing_phase(dim):
    """Void (zero stiffness, and label -1) = limit of a compliant phase of relative stiffness 1e-7."""
    shape = (16, 16) if dim == 2 else (10, 10, 10)
    lab = two_phase_labels(shape, seed=3, fraction=0.3)
    C0 = ISO if dim == 3 else ISO_2D
    r_void = spectral_homogenize((lab, np.array([C0, 0.0 * C0])), maxiter=5000)
    r_minus = spectral_homogenize((np.where(lab == 1, -1, 0), C0[None]), maxiter=5000)
    r_soft = spectral_homogenize((lab, np.array([C0, 1e-7 * C0])), maxiter=5000)
    assert rel_err(r_minus.C, r_void.C) < 1e-6
    assert rel_err(r_void.C, r_soft.C) < 1e-4
    assert r_void.info["void_fraction"] == pytest.approx(lab.mean())
    CV = (1 - lab.mean()) * C0
    assert np.linalg.eigvalsh(r_void.C)[0] > 0  # the solid percolates
    assert _loewner_psd(CV - r_void.C, CV[0, 0]) > -1e-10
    assert r_void.C[0, 0] < 0.95 * CV[0, 0]


def test_void_band_cutting_the_solid_gives_a_singular_stiffness():
    """Seed 2 at 16 x 16: a void band crosses the whole cell along y, so the solid is disconnected."""
    lab = two_phase_labels((16, 16), seed=2, fraction=0.3)
    assert np.all(lab[:, 7:10] == 1)  # the band (columns 7..9 are void in every row)
    r = spectral_homogenize((lab, np.array([ISO_2D, 0.0 * ISO_2D])), maxiter=5000)
    w = np.linalg.eigvalsh(r.C) / ISO_2D[0, 0]
    # no normal (22) or shear (12) stress crosses the band: two zero eigenvalues, C22 = C66 = 0
    assert np.abs(w[:2]).max() < 1e-8 and w[2] > 0.1
    assert max(abs(r.C[1, 1]), abs(r.C[2, 2])) < 1e-8 * ISO_2D[0, 0]


@pytest.mark.slow
@pytest.mark.parametrize("disc", SPECTRAL_DISCRETIZATIONS)
def test_rotating_the_image_90_degrees_about_z_rotates_C(disc):
    rng = np.random.default_rng(7)
    lab = rng.integers(0, 3, size=(6, 8, 4))
    Cl = np.array([tensors.rotate_stiffness(CU, tensors.rotation_matrix(a)) for a in rng.uniform(0, np.pi, (3, 3))])
    r = spectral_homogenize((lab, Cl), discretization=disc, rtol=1e-10)
    # rot90 over axes (0, 1): new voxel (i, j) <- old (j, n-1-i), i.e. x' = Rz x with Rz = +90 deg about z
    Rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    lab_r = np.rot90(lab, 1, axes=(0, 1))
    Cl_r = np.array([tensors.rotate_stiffness(C, Rz) for C in Cl])
    r_rot = spectral_homogenize((np.ascontiguousarray(lab_r), Cl_r), discretization=disc, rtol=1e-10)
    expected = tensors.rotate_stiffness(r.C, Rz)
    assert rel_err(r_rot.C, expected) < 1e-8
    assert rel_err(r_rot.C, r.C) > 1e-3  # the rotation does change C (an anisotropic aggregate)


def test_per_voxel_input_and_block_law_agree_with_label_input(monkeypatch):
    rng = np.random.default_rng(8)
    lab = rng.integers(0, 2, size=(6, 6, 6))
    Cl = np.array([CU_ROT, 3.0 * ISO])
    ref = spectral_homogenize((lab, Cl))
    assert rel_err(spectral_homogenize(Cl[lab]).C, ref.C) < 1e-12
    monkeypatch.setattr(spectral, "_DENSE_LAW_BYTES", 0)
    assert rel_err(spectral_homogenize((lab, Cl)).C, ref.C) < 1e-12


@pytest.mark.slow
def test_voxel_size_scale_does_not_matter_but_aspect_does():
    lab = two_phase_labels((8, 8, 8), seed=3)
    Cl = np.array([ISO, 20.0 * ISO])
    a = spectral_homogenize((lab, Cl)).C
    assert rel_err(spectral_homogenize((lab, Cl), voxel_size=1e-6).C, a) < 1e-12
    assert rel_err(spectral_homogenize((lab, Cl), voxel_size=(1.0, 1.0, 2.0)).C, a) > 1e-3


# --------------------------------------------------------------------------------------------
# errors
# --------------------------------------------------------------------------------------------


def test_non_convergence_raises():
    lab = two_phase_labels((10, 10, 10), seed=1, fraction=0.4)
    with pytest.raises(ConvergenceError, match="did not converge"):
        spectral_homogenize((lab, np.array([ISO, 1e3 * ISO])), maxiter=3)


@pytest.mark.parametrize("image,match", [
    ((np.zeros((4, 4, 4), int), np.ones((6, 6))), "positive definite"),
    ((np.zeros((4, 4, 4), int), CU + np.triu(np.ones((6, 6)), 1) * 1e9), "not symmetric"),
    ((np.zeros((4, 4, 4), int), -CU), "positive definite"),
    ((np.zeros((4, 4, 4), int), ISO_2D), r"\(n_labels, 6, 6\)"),
    ((np.zeros((4, 4), int), CU), r"\(n_labels, 3, 3\)"),
    ((np.full((4, 4, 4), 2), np.array([CU, CU])), "must lie in -1..1"),
    ((np.zeros((4, 4, 4)), CU), "integer image"),
    ((np.zeros(4, int), CU), "2D or 3D"),
    ((np.zeros((4, 4, 4), int), np.zeros((6, 6))), "all void"),
    ((np.full((4, 4, 4), -1), CU), "only void"),
    ((np.zeros((4, 4, 4), int), np.full((6, 6), np.nan)), "finite"),
    (np.zeros((4, 4, 4, 6, 5)), "per-voxel stiffness"),
    ((np.zeros((4, 4, 4), int),), r"\(labels, C_per_label\)"),
    ("abc", "per-voxel stiffness array"),
])
def test_bad_images_raise_input_error(image, match):
    with pytest.raises(InputError, match=match):
        spectral_homogenize(image)


@pytest.mark.parametrize("kw,match", [
    ({"discretization": "staggered"}, "discretization"),
    ({"rtol": 0.0}, "rtol"),
    ({"rtol": 2.0}, "rtol"),
    ({"maxiter": 0}, "maxiter"),
    ({"maxiter": 2.5}, "maxiter"),
    ({"voxel_size": -1.0}, "voxel_size"),
    ({"voxel_size": (1.0, 1.0)}, "voxel_size"),
])
def test_bad_options_raise_input_error(kw, match):
    with pytest.raises(InputError, match=match):
        spectral_homogenize((np.zeros((4, 4, 4), int), CU), **kw)


def test_scene_helper_input_errors():
    with pytest.raises(TypeError, match="rve scene"):
        voxelize_scene(np.zeros((4, 4, 4)), 4)
    with pytest.raises(InputError, match="required"):
        spectral_homogenize_scene(polycrystal(4, METALS["Cu"], seed=0))
    with pytest.raises(InputError, match="positive integer"):
        voxelize_scene(polycrystal(4, METALS["Cu"], seed=0), 0)
    vox = rve.voxels(np.zeros((4, 4, 4), int), [METALS["Cu"]])
    with pytest.raises(InputError, match="differs"):
        voxelize_scene(vox, 8)
    with pytest.raises(InputError, match="voxel_size"):
        spectral_homogenize_scene(vox, voxel_size=2.0)
