"""``rve.polycrystal_from_labels``: polycrystals from grain-label images.

Physics against independent routes: a one-grain image of a rotated cubic crystal gives the
single-crystal C rotated by hand-built Bunge matrices (``Rz Rx Rz``, not scipy) and an explicit
4-index rotation; a Voronoi polycrystal and its own label image (labelled here by a periodic
cKDTree, not by ``rve.voronoi``) give the same K (the exact K of a cubic aggregate) and G within
the resolution error.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial import cKDTree

import lattice
import rve
import solvers
from rve.errors import InputError
from rve.labels import LabelPolycrystal, polycrystal_from_labels
from rve.polycrystal import Polycrystal

CU = rve.material("Cu")


def _rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rotated_by_hand(C, angles):
    """C'_ijkl = R_ip R_jq R_kr R_ls C_pqrs with R = Rz(phi1) Rx(Phi) Rz(phi2) (crystal -> sample)."""
    R = _rz(angles[0]) @ _rx(angles[1]) @ _rz(angles[2])
    T = rve.tensors.tensor_from_voigt(C)
    return rve.tensors.voigt_from_tensor(np.einsum("ip,jq,kr,ls,pqrs->ijkl", R, R, R, R, T))


ANGLES = np.array([0.4, 0.9, 1.3])


def one_grain(label=7):
    orients = np.zeros((label + 1, 3))
    orients[label] = ANGLES
    return polycrystal_from_labels(np.full((4, 4, 4), label), orients, CU, voxel_size=1e-6)


def test_one_grain_image_is_the_rotated_single_crystal():
    p = one_grain()
    C_ref = rotated_by_hand(CU.stiffness_for(3, "strain"), ANGLES)
    h = solvers.homogenize(lattice.discretize(p, "bcc", 6))
    assert np.abs(h.C - C_ref).max() <= 1e-9 * np.abs(C_ref).max()
    assert p.n_grains == 1 and p.label_ids.tolist() == [7]


def test_one_grain_image_on_the_global_lattice_is_the_rotated_single_crystal():
    """8 cells (about 1 s); at 6 cells the same solve takes 20-30 s (1296 DOF, CG), so not 6."""
    p = one_grain()
    C_ref = rotated_by_hand(CU.stiffness_for(3, "strain"), ANGLES)
    h = solvers.homogenize(lattice.discretize(p, "bcc", 8, boundaries={"lattice": "global"}))
    assert np.abs(h.C - C_ref).max() <= 1e-9 * np.abs(C_ref).max()


def periodic_voronoi_image(poly, n):
    """Label of every voxel centre: its nearest seed under the periodic metric (cKDTree boxsize)."""
    h = poly.box / n
    axes = [(np.arange(n) + 0.5) * h[a] for a in range(poly.dim)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, poly.dim)
    return cKDTree(poly.seeds.points, boxsize=poly.box).query(centres)[1].reshape((n,) * poly.dim), h


@pytest.mark.slow
def test_voronoi_polycrystal_and_its_label_image_agree_within_the_resolution_error():
    """Two 1,024-particle global-lattice solves (3-10 s on the shared machine)."""
    poly = rve.polycrystal(8, CU, seed=2)
    img, h = periodic_voronoi_image(poly, 20)
    assert np.array_equal(img, poly.label_image(20))
    lp = polycrystal_from_labels(img, poly.angles, CU, voxel_size=h)
    assert lp.n_grains == 8 and np.array_equal(lp.labels, img)
    out = []
    for scene in (poly, lp):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # 8 cells resolve the grains coarsely (the warning says so)
            m = lattice.discretize(scene, "bcc", 8, boundaries={"lattice": "global"})
            out.append((m, solvers.homogenize(m)))
    (m1, h1), (m2, h2) = out
    b = rve.bounds(poly)
    # K of a cubic aggregate is exact whatever the grain shapes: both geometries give it
    for hh in (h1, h2):
        assert abs(hh.K - b["K_exact_cubic"]) <= 1e-4 * b["K_exact_cubic"]
    # The two scenes differ only by the grain of the sites the voxels assign differently (same
    # lattice sites): a fraction f of the material changes crystal, which moves G by at most about
    # f times the spread of the grain moduli (first-order perturbation; the Voigt-Reuss gap).
    f = float(np.mean(m1.phase != m2.phase))
    assert 0.0 < f < 0.2
    assert abs(h1.G - h2.G) <= f * (b["G_voigt"] - b["G_reuss"])


def test_label_polycrystal_builds_on_rotated_lattices():
    poly = rve.polycrystal(4, CU, seed=5)
    img, h = periodic_voronoi_image(poly, 16)
    lp = polycrystal_from_labels(img, poly.angles, CU, voxel_size=h)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = lattice.discretize(lp, "bcc", 6, boundaries={"lattice": "rotated"})
    assert m.embedding is None  # one rotated lattice per grain (off-lattice model)
    assert set(np.unique(m.phase)) == set(range(4))
    # each particle sits in the voxel of its grain
    assert np.mean(lp.phase_at(m.positions) == m.phase) == 1.0


def test_2d_label_polycrystal_with_gap_filling_matches_its_voronoi_twin():
    poly = rve.polycrystal(5, CU, dim=2, seed=1)
    img, h = periodic_voronoi_image(poly, 64)
    lp = polycrystal_from_labels(img, poly.angles, CU, voxel_size=h)
    res = []
    for scene in (poly, lp):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = lattice.discretize(scene, "square", 24)
        res.append(m)
    # gap filling adds a few sites along the boundaries, never a sheet of them inside a grain
    for m in res:
        assert 0 < m.report.gap_sites_added < 0.1 * m.n_particles
    assert abs(res[0].n_particles - res[1].n_particles) <= 0.03 * res[0].n_particles


def test_bounds_have_the_polycrystal_keys_and_fractions_of_the_image():
    poly = rve.polycrystal(6, CU, seed=0)
    img, h = periodic_voronoi_image(poly, 16)
    lp = polycrystal_from_labels(img, poly.angles, CU, voxel_size=h)
    b, bl = rve.bounds(poly), rve.bounds(lp)
    assert sorted(b) == sorted(bl)
    assert np.allclose(lp.phase_fractions(), np.bincount(img.ravel()) / img.size, rtol=0, atol=1e-15)
    assert bl["K_exact_cubic"] == pytest.approx(b["K_exact_cubic"], rel=1e-14)
    stats = lp.misorientation_statistics()
    assert stats.count == lp.grain_statistics().neighbour_pairs.shape[0] > 0


def test_periodic_connectivity_split_keep_raise():
    img = np.zeros((8, 8), dtype=int)
    img[0, 2:5] = 1
    img[7, 2:5] = 1      # touches row 0 across the periodic face: one piece
    img[3:5, 6] = 1      # a second piece of label 1
    ori = [0.1, 0.7]
    split = polycrystal_from_labels(img, ori, CU)
    assert split.n_grains == 3 and split.label_ids.tolist() == [0, 1, 1]
    assert np.allclose(split.angles, [0.1, 0.7, 0.7])
    assert split.labels[0, 2] == split.labels[7, 2] != split.labels[3, 6]
    keep = polycrystal_from_labels(img, ori, CU, disconnected="keep")
    assert keep.n_grains == 2 and np.array_equal(keep.labels, img)
    with pytest.raises(InputError, match="label 1 of `labels` is not connected: it has 2 separate pieces"):
        polycrystal_from_labels(img, ori, CU, disconnected="raise")


def test_label_ids_need_not_be_contiguous_and_grains_keep_their_order():
    img = np.array([[5, 5, 2, 2], [5, 5, 2, 2], [9, 9, 9, 9], [9, 9, 9, 9]])
    ori = np.arange(10) * 0.1
    p = polycrystal_from_labels(img, ori, CU, voxel_size=[1e-6, 2e-6])
    assert p.label_ids.tolist() == [2, 5, 9]
    assert np.allclose(p.angles, [0.2, 0.5, 0.9])
    assert p.box.tolist() == [4e-6, 8e-6]
    assert np.array_equal(p.phase_at(np.array([[0.5e-6, 1e-6], [2.5e-6, 7e-6]])), [1, 2])


def test_2d_bunge_angles_about_z_become_in_plane_angles_and_tilts_are_refused():
    img = np.array([[0, 1]]).repeat(4, 0).repeat(4, 1)  # two stripes
    p = polycrystal_from_labels(img, [[0.2, 0.0, 0.3], [1.0, 2 * np.pi, 0.5]], CU)
    assert np.allclose(p.angles, [0.5, 1.5])
    with pytest.raises(InputError, match="rotations about z"):
        polycrystal_from_labels(img, [[0.2, 0.1, 0.3], [0.0, 0.0, 0.0]], CU)


def test_angles_are_stored_wrapped_with_the_same_rotations():
    img = np.zeros((4, 4, 4), dtype=int)
    img[2:] = 1
    raw = np.array([[-1.0, 4.0, 7.5], [10.0, -0.5, -3.0]])
    p = polycrystal_from_labels(img, raw, CU)
    assert np.all((p.angles[:, [0, 2]] >= 0) & (p.angles[:, [0, 2]] < 2 * np.pi))
    assert np.all((p.angles[:, 1] >= 0) & (p.angles[:, 1] <= np.pi))
    for g in range(2):
        R = _rz(raw[g, 0]) @ _rx(raw[g, 1]) @ _rz(raw[g, 2])
        assert np.abs(p.rotations[g] - R).max() <= 1e-12


def test_phases_select_crystals():
    img = np.array([[0, 1]]).repeat(4, 0).repeat(2, 1)  # two stripes
    al = rve.material("Al")
    p = polycrystal_from_labels(img, [0.0, 1.0], [al, CU], phases=[1, 1])
    assert p.crystal is CU and p.grain_phases.tolist() == [1, 1]
    two = polycrystal_from_labels(img, [0.0, 1.0], [al, CU], phases=[0, 1])
    assert two.crystal is None and [ph.material for ph in two.phases] == [al, CU]


AL = rve.material("Al")
LAM_ANGLES = np.array([[0.3, 0.5, 0.2], [1.1, 0.4, 2.0]])


def two_crystal_laminate(cells_per_layer):
    """Cu | Al layers normal to z, each rotated, on a box of 5 x 5 x 2k lattice cells (an image of 1 x 1 x 2)."""
    return polycrystal_from_labels(np.array([0, 1]).reshape(1, 1, 2), LAM_ANGLES, [CU, AL], phases=[0, 1],
                                   voxel_size=[5.0, 5.0, float(cells_per_layer)])


@pytest.mark.slow
def test_a_laminate_of_two_rotated_crystals_converges_at_first_order_to_its_exact_C():
    """Independent route: the exact laminate C (rve.estimates.laminate_exact) of the two crystals rotated
    by hand-built Bunge matrices. The global lattice's boundary error falls as 1 / cells per layer."""
    Cs = [rotated_by_hand(m.stiffness_for(3, "strain"), a) for m, a in zip((CU, AL), LAM_ANGLES)]
    C_ex = rve.estimates.laminate_exact(Cs, [0.5, 0.5], normal=2)
    C = {k: solvers.homogenize(lattice.discretize(two_crystal_laminate(k), "bcc", 5)).C for k in (8, 16)}
    err = {k: np.abs(C[k] - C_ex).max() / np.abs(C_ex).max() for k in C}
    assert 1.7 < err[8] / err[16] < 2.3            # first order
    assert err[16] < 1e-3
    richardson = np.abs(2 * C[16] - C[8] - C_ex).max() / np.abs(C_ex).max()
    assert richardson < 0.3 * err[16]              # the first-order term is most of the error


def test_several_crystals_take_the_global_lattice_by_default_and_build_on_rotated_lattices_too():
    p = two_crystal_laminate(4)
    b = rve.bounds(p)
    Cs = [rotated_by_hand(m.stiffness_for(3, "strain"), a) for m, a in zip((CU, AL), LAM_ANGLES)]
    assert np.allclose(b["C_voigt"], 0.5 * (Cs[0] + Cs[1]), rtol=1e-12, atol=0) and "K_exact_cubic" not in b
    rot = lattice.discretize(p, "bcc", 5, boundaries={"lattice": "rotated"})  # tests/lattice/test_several_crystals.py
    assert rot.embedding is None and rot.report.compensation == "none"
    with pytest.raises(InputError, match="compensation='auto' or 'none'"):
        lattice.discretize(p, "bcc", 5, boundaries={"lattice": "global", "compensation": "balance"})
    m = lattice.discretize(p, "bcc", 5)
    assert m.report.compensation == "none" and m.embedding is not None


def test_resampled_label_image_and_type():
    img = np.zeros((6, 6, 6), dtype=int)
    img[:3] = 1
    p = polycrystal_from_labels(img, np.zeros((2, 3)), CU)
    assert isinstance(p, LabelPolycrystal) and isinstance(p, Polycrystal)
    assert np.array_equal(p.label_image(12), img.repeat(2, 0).repeat(2, 1).repeat(2, 2))
    assert np.array_equal(p.label_image(6), p.labels)


@pytest.mark.parametrize("kwargs,error,match", [
    ({"labels": np.zeros(5, int)}, InputError, "2D or 3D integer image"),
    ({"labels": np.zeros((0, 3), int)}, InputError, "at least one voxel"),
    ({"labels": np.zeros((2, 2))}, TypeError, "integer array"),
    ({"labels": np.full((2, 2), True)}, TypeError, "integer array"),
    ({"labels": -np.ones((2, 2), int)}, InputError, ">= 0"),
    ({"labels": "img"}, TypeError, "integer array"),
    ({"orientations": [0.1]}, InputError, "label ids up to 1"),
    ({"orientations": [[0.1, 0.2]]}, InputError, "must be"),
    ({"orientations": [np.nan, 0.0]}, InputError, "finite"),
    ({"orientations": ["a", "b"]}, TypeError, "real array"),
    ({"voxel_size": -1.0}, ValueError, "voxel_size"),
    ({"voxel_size": [1.0, 2.0, 3.0]}, ValueError, "voxel_size"),
    ({"crystal": None}, InputError, "material"),
    ({"crystal": "Cu"}, TypeError, "material"),
    ({"disconnected": "merge"}, InputError, "disconnected"),
    ({"phases": [0, 3]}, InputError, "phases"),
    ({"phases": [0.0, 1.0]}, TypeError, "phases"),
    ({"max_memory": 100}, InputError, "GiB"),
])
def test_bad_inputs_name_the_argument(kwargs, error, match):
    args = {"labels": np.array([[0, 1], [0, 1]]), "orientations": [0.1, 0.2], "crystal": CU}
    args.update(kwargs)
    with pytest.raises(error, match=match):
        polycrystal_from_labels(args.pop("labels"), args.pop("orientations"), args.pop("crystal"), **args)
