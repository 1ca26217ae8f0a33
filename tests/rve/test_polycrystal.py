"""Polycrystal scenes: construction, orientations, fractions, bounds, error handling."""

import numpy as np
import pytest

import rve
from rve import Isotropic, estimates, tensors
from rve.polycrystal import Polycrystal, polycrystal
from tests.conftest import METALS


def test_scene_has_one_phase_per_grain_and_fractions_sum_to_one():
    p = polycrystal(12, METALS["Cu"], seed=3, hard_core=0.3)
    assert isinstance(p, Polycrystal)
    assert len(p.phases) == 12 and p.angles.shape == (12, 3)
    assert p.phase_fractions().sum() == pytest.approx(1.0, abs=1e-12)
    assert np.all(p.phase_fractions() > 0)
    for ph, a in zip(p.phases, p.angles):
        np.testing.assert_allclose(ph.rotation, tensors.rotation_matrix(a), atol=1e-14)


def test_phase_at_is_the_label_image():
    p = polycrystal(6, METALS["Al"], seed=0)
    img = p.label_image(8)
    h = 1.0 / 8
    pts = (np.stack(np.meshgrid(*[np.arange(8)] * 3, indexing="ij"), -1).reshape(-1, 3) + 0.5) * h
    np.testing.assert_array_equal(p.phase_at(pts), img.ravel())


def test_is_deterministic_and_positions_independent_of_orientations():
    a = polycrystal(10, METALS["Fe"], seed=5)
    b = polycrystal(10, METALS["Fe"], seed=5)
    np.testing.assert_array_equal(a.angles, b.angles)
    np.testing.assert_array_equal(a.seeds.points, b.seeds.points)
    c = polycrystal(10, METALS["Fe"], seed=5, orientations={"fraction": 1.0})
    np.testing.assert_array_equal(a.seeds.points, c.seeds.points)
    assert np.allclose(c.angles, 0.0) and c.textured.all()


def test_bounds_of_a_random_cubic_polycrystal():
    Cu = METALS["Cu"]
    b = rve.bounds(polycrystal(20, Cu, seed=1))
    K = (Cu.C11 + 2 * Cu.C12) / 3
    assert b["K_exact_cubic"] == pytest.approx(K, rel=1e-12)
    assert b["K_voigt"] == pytest.approx(K, rel=1e-12) and b["K_reuss"] == pytest.approx(K, rel=1e-12)
    assert b["G_reuss"] < b["G_hs_lower"] < b["G_sc"] < b["G_hs_upper"] < b["G_voigt"]
    assert b["G_voigt"] == pytest.approx((Cu.C11 - Cu.C12 + 3 * Cu.C44) / 5, rel=1e-12)


def test_fully_textured_bounds_are_the_rotated_crystal():
    o = np.radians([30.0, 40.0, 50.0])
    p = polycrystal(5, METALS["Cu"], seed=2, orientations={"fraction": 1.0, "orientation": tuple(o)})
    b = rve.bounds(p)
    C = tensors.rotate_stiffness(METALS["Cu"].stiffness, tensors.rotation_matrix(o))
    np.testing.assert_allclose(b["C_voigt"], C, rtol=0, atol=1e-6 * np.abs(C).max())
    np.testing.assert_allclose(b["C_reuss"], C, rtol=0, atol=1e-6 * np.abs(C).max())


def test_2d_square_crystal_bounds():
    C = rve.material("Al_2D").stiffness  # eq. 3.3.14
    p = polycrystal(30, C, dim=2, seed=0)
    b = rve.bounds(p)
    assert b["K_exact_cubic"] == pytest.approx((108.24 + 62.16) / 2 * 1e9, rel=1e-12)
    hs = estimates.hashin_shtrikman_cubic_polycrystal(108.24e9, 62.16e9, 28.41e9, dim=2)
    assert b["G_hs_lower"] == pytest.approx(hs["G_hs_lower"], rel=1e-12)
    assert b["G_reuss"] <= b["G_hs_lower"] <= b["G_sc"] <= b["G_hs_upper"] <= b["G_voigt"]
    assert p.angles.shape == (30,)


def test_isotropic_crystal_has_no_spread():
    b = rve.bounds(polycrystal(4, Isotropic(E=100e9, nu=0.3), seed=0))
    assert b["G_hs_lower"] == pytest.approx(b["G_hs_upper"], rel=1e-12)


def test_misorientation_statistics_of_random_grains():
    p = polycrystal(60, METALS["Cu"], seed=4)
    s = p.misorientation_statistics(neighbours=False)
    assert s.count == 60 * 59 // 2
    assert 36 < np.degrees(s.mean) < 46  # Mackenzie 40.7 deg, 1770 correlated pairs


def test_explicit_points_and_coinciding_seeds():
    pts = [[0.1, 0.2, 0.3], [0.6, 0.7, 0.8]]
    p = polycrystal(2, METALS["Cu"], points=pts, orientations=np.zeros((2, 3)))
    np.testing.assert_allclose(p.seeds.points, pts)
    with pytest.raises(ValueError, match="coincide.*drop one"):
        polycrystal(2, METALS["Cu"], points=[[0.1, 0.2, 0.3], [1.1, 0.2, 0.3]])


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"n_grains": 0}, ValueError, "n_grains"),
        ({"orientations": "cube"}, ValueError, "orientations"),
        ({"orientations": {"fraction": 0.5, "angle": 1.0}}, ValueError, "texture specification"),
        ({"orientations": np.zeros((3, 3))}, ValueError, "shape"),
        ({"dim": 4}, ValueError, "dim"),
        ({"seed": -1}, ValueError, "seed"),
    ],
)
def test_bad_inputs(kwargs, exc, match):
    args = {"n_grains": 4, "crystal": METALS["Cu"], **kwargs}
    with pytest.raises(exc, match=match):
        polycrystal(**args)
