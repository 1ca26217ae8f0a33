"""Sphere composites (rve.composite): packing through the scene API, exact phase map, fractions,
estimates, voxelization and S2 of a scene."""

import math

import numpy as np
import pytest

import rve
import rve.correlation
import rve.scene
from rve import Isotropic
from rve.composite import (
    CompositeError,
    Spheres,
    nearest_neighbour_distance,
    spheres,
    two_point_correlation,
)
from rve.correlation import percus_yevick_s2, rve_size_criterion, two_point_correlation_bf
from rve.packing import PackingError, find_overlaps

MATRIX = rve.material("composite_matrix")  # Table 4.5.1
SPHERE = rve.material("composite_particle")


def naive_sphere_at(points, centers, radii, box):
    """Loop over every sphere with the minimum image: the reference for ``sphere_at``."""
    out = -np.ones(len(points), dtype=np.int64)
    for i, (c, r) in enumerate(zip(centers, radii)):
        d = points - c
        d -= box * np.round(d / box)
        inside = np.einsum("ij,ij->i", d, d) <= r * r
        assert not np.any(inside & (out >= 0)), "reference found a point inside two spheres"
        out[inside] = i
    return out


@pytest.fixture(scope="module")
def scene30():
    return spheres(0.3, n=30, matrix=MATRIX, inclusion=SPHERE, seed=1, mc_sweeps=200)


# ---------------------------------------------------------------------------------------------
# packing through the scene API


@pytest.mark.parametrize("phi, n, poly", [(0.1, 30, None), (0.3, 50, None), (0.45, 40, 0.2), (0.55, 30, None)])
def test_fraction_exact_no_overlaps_and_shapes(phi, n, poly):
    s = spheres(phi, n=n, matrix=MATRIX, inclusion=SPHERE, seed=2, polydispersity=poly, mc_sweeps=100)
    assert isinstance(s, Spheres) and isinstance(s, rve.scene.Scene)
    assert s.centers.shape == (n, 3) and s.radii.shape == (n,) and s.box.shape == (3,)
    assert abs(s.volume_fraction - phi) <= 1e-9
    assert abs(s.phase_fractions()[1] - phi) <= 1e-9 and abs(s.phase_fractions().sum() - 1) <= 1e-12
    assert len(find_overlaps(s.centers, s.radii, s.box)) == 0
    assert np.all((s.centers >= 0) & (s.centers < s.box))


def test_reproducible_from_seed_and_seed_dependent():
    a = spheres(0.3, n=20, matrix=MATRIX, inclusion=SPHERE, seed=5, mc_sweeps=50)
    b = spheres(0.3, n=20, matrix=MATRIX, inclusion=SPHERE, seed=5, mc_sweeps=50)
    c = spheres(0.3, n=20, matrix=MATRIX, inclusion=SPHERE, seed=6, mc_sweeps=50)
    np.testing.assert_array_equal(a.centers, b.centers)
    assert np.abs(a.centers - c.centers).max() > 1e-3
    assert a.packing.seed == 5


def test_given_centers_and_radii_and_box():
    c = np.array([[0.1, 0.2, 0.3], [1.5, 0.9, 0.4], [-0.2, 0.5, 0.9]])  # wrapped into the box
    s = spheres(centers=c, radii=[0.2, 0.25, 0.1], box=(2.0, 1.0, 1.0), matrix=MATRIX, inclusion=SPHERE)
    np.testing.assert_allclose(s.centers[2], [1.8, 0.5, 0.9])
    v = 4 / 3 * np.pi * (0.2**3 + 0.25**3 + 0.1**3) / 2.0
    assert s.volume_fraction == pytest.approx(v, rel=1e-12)
    assert s.packing.seed is None and s.packing.info["stages"] == ("arrays",)
    with pytest.raises(ValueError, match="non-overlapping"):
        spheres(centers=[[0.1, 0.1, 0.1], [0.3, 0.1, 0.1]], radii=0.15, matrix=MATRIX, inclusion=SPHERE)


def test_radius_instead_of_count():
    s = spheres(0.2, radius=0.1, matrix=MATRIX, inclusion=SPHERE, seed=0, mc_sweeps=10)
    assert s.n == round(0.2 / (4 / 3 * np.pi * 0.1**3)) and abs(s.volume_fraction - 0.2) < 1e-9


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(volume_fraction=0.7, n=30), ValueError, r"`volume_fraction` must be < 0.64 .*got 0.7"),
        (dict(), CompositeError, "give `volume_fraction`"),
        (dict(volume_fraction=0.3, n=5, centers=[[0.5, 0.5, 0.5]], radii=0.1), CompositeError,
         "`volume_fraction`, `n` must be None"),
        (dict(centers=[[0.5, 0.5, 0.5]]), CompositeError, "`radii` must be given"),
        (dict(volume_fraction=0.3, n=5, radii=0.1), CompositeError, "`radii` must come with `centers`"),
        (dict(centers=[[0.5, 0.5]], radii=0.1), CompositeError, r"shape \(n, 3\)"),
        (dict(volume_fraction=0.3, n=5, min_gap=0.01, min_gap_spacings=1.0, cells=8), CompositeError,
         "give the gap once"),
        (dict(volume_fraction=0.3, n=5, min_gap_spacings=1.0), CompositeError, "needs `cells`"),
        (dict(volume_fraction=0.3, n=5, min_gap_spacings=1.0, cells=8, structure="hex"), CompositeError,
         "2D lattice"),
        (dict(volume_fraction=0.3, n=5, min_gap_spacings=-1.0, cells=8), CompositeError, ">= 0"),
        (dict(volume_fraction=0.3, n=5, inclusion_phase=[0, 1, 0, 0, 0]), CompositeError, "must index"),
        (dict(volume_fraction=0.3, n=5, inclusion_phase=[0, 0]), CompositeError, r"shape \(5,\)"),
        (dict(volume_fraction=0.3, n=5, inclusion_phase=[0.0] * 5), TypeError, "integer indices"),
        (dict(volume_fraction=0.3, n=5, seed=1.5), TypeError, "`seed` must be a non-negative integer"),
        (dict(volume_fraction=0.3, n=5, matrix=None), CompositeError, "void matrix"),
        (dict(volume_fraction=0.3, n=5, inclusion="glass"), TypeError, "`inclusion` must be a material"),
        (dict(volume_fraction=0.3, n=5, dim=4), ValueError, "`dim` must be 2 or 3"),
    ],
)
def test_bad_inputs(kwargs, exc, match):
    args = dict(matrix=MATRIX, inclusion=SPHERE, mc_sweeps=0)
    args.update(kwargs)
    with pytest.raises(exc, match=match):
        spheres(**args)


def test_jammed_target_reports_fraction_reached():
    with pytest.raises(PackingError, match="reached") as err:
        spheres(0.4, n=30, matrix=MATRIX, inclusion=None, seed=0, min_gap_spacings=1.2, cells=24)
    assert 0.3 < err.value.reached < 0.4


# ---------------------------------------------------------------------------------------------
# minimum gap in lattice spacings


@pytest.mark.parametrize("structure", ["sc", "bcc", "fcc", "hex", "square"])
def test_nearest_neighbour_distance_matches_lattice_structures(structure):
    from lattice.structures import get_structure

    st = get_structure(structure)
    cells = 12
    box = 0.3
    a = box / (cells * st.cell[0, 0])  # the spacing lattice.discretize uses
    assert nearest_neighbour_distance(structure, cells, box) == pytest.approx(a * st.shell_lengths()[0], rel=1e-12)


def test_min_gap_spacings_is_honoured_and_recorded():
    s = spheres(0.3, n=30, matrix=MATRIX, inclusion=SPHERE, seed=0, min_gap_spacings=1.2, cells=32,
                structure="bcc", mc_sweeps=200)
    g = 1.2 * math.sqrt(3) / 2 / 32
    assert s.min_gap == pytest.approx(g, rel=1e-12)
    assert len(find_overlaps(s.centers, s.radii, s.box, g * (1 - 1e-9))) == 0
    # the plain packing at the same seed has pairs closer than that gap (the option does something)
    p = spheres(0.3, n=30, matrix=MATRIX, inclusion=SPHERE, seed=0, mc_sweeps=200)
    assert len(find_overlaps(p.centers, p.radii, p.box, g)) > 0


def test_min_gap_spacings_keeps_spheres_apart_after_discretization():
    """With a gap above the longest bond (bcc: a = 1.155 d_nn), no bond joins two spheres."""
    import lattice

    cells = 16
    s = spheres(0.3, n=20, matrix=MATRIX, inclusion=[SPHERE, SPHERE], seed=3, min_gap_spacings=1.2,
                cells=cells, mc_sweeps=100, inclusion_phase=np.arange(20) % 2)
    m = lattice.discretize(s, "bcc", cells=cells)
    x = m.positions[m.site >= 0]
    owner = s.sphere_at(x)
    i, j = m.bonds.T
    both = (owner[i] >= 0) & (owner[j] >= 0)
    assert both.sum() > 100 and np.all(owner[i][both] == owner[j][both])


# ---------------------------------------------------------------------------------------------
# phase map


def test_phase_at_matches_naive_reference_polydisperse(rng):
    s = spheres(0.5, n=120, matrix=MATRIX, inclusion=SPHERE, seed=4, polydispersity=0.4, mc_sweeps=100)
    pts = rng.random((20000, 3)) * 3.0 - 1.0  # outside the box too: periodic
    ref = naive_sphere_at(pts, s.centers, s.radii, s.box)
    np.testing.assert_array_equal(s.sphere_at(pts), ref)
    np.testing.assert_array_equal(s.phase_at(pts), (ref >= 0).astype(int))
    assert 0.4 < np.mean(ref >= 0) < 0.6


def test_phase_at_big_sphere_next_to_small_one():
    """The point is inside the big sphere but closer to the small sphere's centre."""
    s = spheres(centers=[[0.3, 0.5, 0.5], [0.62, 0.5, 0.5]], radii=[0.2, 0.1], matrix=MATRIX,
                inclusion=[SPHERE, Isotropic(200e9, 0.2)], inclusion_phase=[0, 1])
    p = np.array([[0.49, 0.5, 0.5], [0.51, 0.5, 0.5], [0.53, 0.5, 0.5], [0.5, 0.5, 0.5], [0.72, 0.5, 0.5]])
    # 0.49: in big (d=0.19 < 0.2), closer to the small centre (0.13); 0.51: gap; 0.53: in small;
    # 0.5 on the big sphere's surface (closed ball); 0.72 on the small one's.
    np.testing.assert_array_equal(s.sphere_at(p), [0, -1, 1, 0, 1])
    np.testing.assert_array_equal(s.phase_at(p), [1, 0, 2, 1, 2])


def test_phase_at_periodic_images_and_validation(scene30, rng):
    pts = rng.random((500, 3))
    shifted = pts + rng.integers(-3, 4, size=(500, 3)) * scene30.box
    np.testing.assert_array_equal(scene30.phase_at(pts), scene30.phase_at(shifted))
    np.testing.assert_array_equal(scene30.phase_at(scene30.centers), np.ones(30))
    assert scene30.phase_at(np.zeros((0, 3))).shape == (0,)
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):
        scene30.phase_at(np.zeros((4, 2)))


def test_several_phases_and_voids_fractions_and_labels():
    glass = Isotropic(E=70e9, nu=0.22)
    s = spheres(0.4, n=30, matrix=MATRIX, inclusion=[SPHERE, None, glass], seed=0, mc_sweeps=50)
    assert len(s.phases) == 4 and s.phases[2] is None
    np.testing.assert_array_equal(s.sphere_phase, np.arange(30) % 3 + 1)
    v = 4 / 3 * np.pi * s.radii**3
    f_all = s.inclusion_fractions()
    np.testing.assert_allclose(f_all[1:], [v[s.sphere_phase == p].sum() for p in (1, 2, 3)], rtol=1e-12)
    f = s.phase_fractions()
    assert f[2] == 0.0 and f[0] == pytest.approx(0.6, abs=1e-12)
    assert f.sum() == pytest.approx(1 - f_all[2], abs=1e-12)
    lab = s.phase_at(s.centers)
    np.testing.assert_array_equal(lab, np.where(s.sphere_phase == 2, -1, s.sphere_phase))
    img = s.voxelize(32)
    assert set(np.unique(img)) == {-1, 0, 1, 3}


def test_voxelize_equals_phase_at_at_voxel_centres(scene30):
    shape = (20, 24, 16)
    img = scene30.voxelize(shape)
    h = scene30.box / np.array(shape)
    axes = [(np.arange(n) + 0.5) * hh for n, hh in zip(shape, h)]
    pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    np.testing.assert_array_equal(img.ravel(), scene30.phase_at(pts))
    assert img.dtype == np.int64 and img.shape == shape


def test_voxel_fraction_approaches_analytic(scene30):
    """Voxel fractions scatter around phi with an error ~ (surface voxels) / N, shrinking with h."""
    errs = [abs(np.mean(scene30.voxelize(n) == 1) - 0.3) for n in (16, 64)]
    assert errs[1] < 0.005
    assert errs[1] < errs[0] or errs[0] < 0.005


def test_scene_is_frozen(scene30):
    with pytest.raises(ValueError, match="read-only"):
        scene30.centers[0, 0] = 0.0
    with pytest.raises(ValueError, match="read-only"):
        scene30.radii[0] = 1.0
    with pytest.raises(AttributeError):
        scene30.centers = np.zeros((30, 3))


def test_disks_2d():
    s = spheres(0.5, n=40, dim=2, matrix=MATRIX, inclusion=SPHERE, seed=0, mc_sweeps=50, plane="stress")
    assert s.dim == 2 and s.centers.shape == (40, 2) and s.box.shape == (2,)
    assert s.volume_fraction == pytest.approx(0.5, abs=1e-9)
    img = s.voxelize(128)
    assert abs(np.mean(img == 1) - 0.5) < 0.01
    b = rve.bounds(s)
    assert b["K_hs_lower"] <= b["K_mt"] * (1 + 1e-12) and b["K_sc"] <= b["K_hs_upper"]


# ---------------------------------------------------------------------------------------------
# bounds and estimates


def test_extra_bounds_merged_into_rve_bounds_and_ordered(scene30):
    b = rve.bounds(scene30)
    for key in ("K_mt", "G_mt", "K_sc", "G_sc", "K_dilute", "G_dilute", "K_hs_lower", "G_hs_upper"):
        assert key in b
    # matrix softest in K and G: Mori-Tanaka is the HS lower bound
    assert b["K_mt"] == pytest.approx(b["K_hs_lower"], rel=1e-12)
    assert b["G_mt"] == pytest.approx(b["G_hs_lower"], rel=1e-12)
    for m in ("K", "G"):
        assert b[f"{m}_reuss"] <= b[f"{m}_hs_lower"] <= b[f"{m}_sc"] <= b[f"{m}_hs_upper"] <= b[f"{m}_voigt"]
    # dilute Eshelby by hand (Hill's constraint moduli)
    Km, Gm, Ki, Gi, phi = MATRIX.K, MATRIX.G, SPHERE.K, SPHERE.G, 0.3
    ks = 4 * Gm / 3
    z = Gm * (9 * Km + 8 * Gm) / (6 * (Km + 2 * Gm))
    assert b["K_dilute"] == pytest.approx(Km + phi * (Ki - Km) * (Km + ks) / (Ki + ks), rel=1e-12)
    assert b["G_dilute"] == pytest.approx(Gm + phi * (Gi - Gm) * (Gm + z) / (Gi + z), rel=1e-12)


def test_mori_tanaka_hand_formula_and_split_phases():
    """MT by the HS form with the matrix as reference; splitting a phase in two changes nothing."""
    one = spheres(0.3, n=30, matrix=MATRIX, inclusion=SPHERE, seed=0, mc_sweeps=0)
    two = spheres(centers=one.centers, radii=one.radii, matrix=MATRIX, inclusion=[SPHERE, SPHERE])
    b1, b2 = one.extra_bounds(), two.extra_bounds()
    for k in ("K_mt", "G_mt", "K_sc", "G_sc", "K_dilute", "G_dilute"):
        assert b2[k] == pytest.approx(b1[k], rel=1e-10)
    Km, Gm, Ki = MATRIX.K, MATRIX.G, SPHERE.K
    ks = 4 * Gm / 3
    assert b1["K_mt"] == pytest.approx(1 / (0.7 / (Km + ks) + 0.3 / (Ki + ks)) - ks, rel=1e-12)


def test_voids_estimates_and_self_consistent_percolation():
    s = spheres(0.2, n=30, matrix=MATRIX, inclusion=None, seed=0, mc_sweeps=0)
    b = rve.bounds(s)
    assert b["K_hs_lower"] == 0.0 and b["G_hs_lower"] == 0.0
    assert b["K_mt"] == pytest.approx(b["K_hs_upper"], rel=1e-12)  # matrix stiffest: MT = HS upper
    assert 0 < b["K_sc"] < b["K_mt"] and 0 < b["G_sc"] < b["G_mt"]
    ks = 4 * MATRIX.G / 3
    assert b["K_dilute"] == pytest.approx(MATRIX.K * (1 - 0.2 * (MATRIX.K + ks) / ks), rel=1e-12)


def test_extra_bounds_empty_for_anisotropic_phase():
    s = spheres(0.2, n=10, matrix=MATRIX, inclusion=rve.Cubic(C11=168e9, C12=121e9, C44=75e9), seed=0,
                mc_sweeps=0)
    assert set(s.extra_bounds()) == {"phi"}
    assert "K_mt" not in rve.bounds(s)


# ---------------------------------------------------------------------------------------------
# S2 of a scene


def test_s2_of_scene_equals_image_route_and_brute_force():
    s = spheres(0.3, n=8, matrix=MATRIX, inclusion=SPHERE, seed=2, mc_sweeps=20)
    c = two_point_correlation(s, grid=10)
    img = s.voxelize(10)
    bf = two_point_correlation_bf(img, 1, voxel_size=0.1)
    np.testing.assert_allclose(c.S2, bf.S2, atol=1e-12)
    np.testing.assert_array_equal(c.counts, bf.counts)
    assert c.S2[0] == pytest.approx(np.mean(img == 1), abs=1e-12)
    c2 = two_point_correlation(img, phase=1, voxel_size=0.1)  # array: passed through
    np.testing.assert_allclose(c2.S2, c.S2, atol=1e-14)
    with pytest.raises(ValueError, match="`grid` applies to scenes only"):
        two_point_correlation(img, grid=10)
    with pytest.raises(TypeError, match="`grid` must be an int"):
        two_point_correlation(s, grid=2.5)


def test_s2_limits_matrix_phase_and_label_union(scene30):
    c = two_point_correlation(scene30, grid=48)
    phi_vox = c.phi
    assert c.S2[0] == pytest.approx(phi_vox, abs=1e-12) and abs(phi_vox - 0.3) < 0.01
    far = c.S2[c.r > 0.35]
    assert np.abs(far - phi_vox**2).max() < 0.02
    m = two_point_correlation(scene30, grid=48, phase=0)
    np.testing.assert_allclose(m.S2, 1 - 2 * phi_vox + c.S2, atol=1e-12)  # two-phase identity
    u = two_point_correlation(scene30, grid=48, phase=[0, 1])
    np.testing.assert_allclose(u.S2, 1.0, atol=1e-12)
    with pytest.raises(ValueError, match="do not occur"):
        two_point_correlation(scene30, grid=16, phase=[5])


def test_s2_of_generic_scene_through_phase_at():
    lam = rve.laminate([(MATRIX, 0.5, 0.0), (SPHERE, 0.5, 0.0)], normal="x")
    c = two_point_correlation(lam, grid=(16, 8, 8), phase=1)
    img = np.zeros((16, 8, 8), dtype=int)
    img[8:] = 1  # voxel centres (i + 1/2)/16 >= 1/2 lie in the second ply
    ref = rve.correlation.two_point_correlation(img, 1, voxel_size=(1 / 16, 1 / 8, 1 / 8))
    np.testing.assert_allclose(c.S2, ref.S2, atol=1e-12)
    assert c.S2[0] == pytest.approx(0.5)


@pytest.mark.slow
def test_s2_plot_one_call(scene30):
    import matplotlib

    matplotlib.use("Agg")
    ax = two_point_correlation(scene30, grid=24).plot()
    assert ax.get_ylabel() == "$S_2(r)$"


@pytest.mark.slow
@pytest.mark.parametrize("phi, atol", [(0.3, 0.005), (0.5, 0.005)])
def test_scene_s2_matches_percus_yevick(phi, atol):
    """Three seeds of 250 equilibrated spheres, R = 5-6 voxels on an 80**3 grid, through the scene
    API: max |S2 - S2_PY| for r >= R (measured about 5e-4 at phi = 0.3 and 1.5e-3 at 0.5)."""
    curves = []
    for seed in (0, 1, 2):
        s = spheres(phi, n=250, matrix=MATRIX, inclusion=SPHERE, seed=seed, mc_sweeps=2000)
        c = two_point_correlation(s, grid=80)
        curves.append(c.S2)
    R = float(s.radii[0])
    sel = c.r >= R
    dev = np.abs(np.mean(curves, axis=0)[sel] - percus_yevick_s2(c.r[sel], R, phi))
    print(f"phi = {phi}: max |S2 - S2_PY| (r >= R) = {dev.max():.2e}")
    assert dev.max() <= atol


def test_rve_size_criterion_of_dissertation_rve_passes_and_small_rve_fails():
    """Chen (2015) Fig. 4.5.3: 30 spheres at 30 % are an adequate RVE by Torquato's criterion;
    8 spheres are not (S2 has not decayed within the criterion's fraction of half the box)."""
    s = spheres(0.3, n=30, matrix=MATRIX, inclusion=SPHERE, seed=1, mc_sweeps=1000)
    check = rve_size_criterion(two_point_correlation(s, grid=64), radius=float(s.radii[0]))
    print(check.message)
    assert check.passed and check.max_theory_deviation < 0.01
    small = spheres(0.3, n=8, matrix=MATRIX, inclusion=SPHERE, seed=1, mc_sweeps=1000)
    check = rve_size_criterion(two_point_correlation(small, grid=64))
    assert not check.passed
