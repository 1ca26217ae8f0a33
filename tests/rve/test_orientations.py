"""Tests for rve.orientations and the Bunge convention of rve.tensors.rotation_matrix."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from scipy.spatial.transform import Rotation

from rve.orientations import (
    CUBIC_MAX_DISORIENTATION,
    CUBIC_SYMMETRY,
    MACKENZIE_CUBIC_MEAN,
    MisorientationStatistics,
    misorientation_angles,
    misorientation_statistics,
    random_angles_2d,
    random_orientations,
    textured_angles_2d,
    textured_orientations,
    wrap_bunge,
)
from rve.tensors import euler_from_matrix, rotation_matrix

DEG = math.pi / 180.0
P_MIN = 1e-3  # KS p-value threshold (fixed seeds, so each test is deterministic)


def _bunge_g(phi1, Phi, phi2):
    """Textbook Bunge orientation matrix g (sample -> crystal), written out element by element."""
    c1, s1, c, s, c2, s2 = np.cos(phi1), np.sin(phi1), np.cos(Phi), np.sin(Phi), np.cos(phi2), np.sin(phi2)
    return np.array(
        [
            [c1 * c2 - s1 * s2 * c, s1 * c2 + c1 * s2 * c, s2 * s],
            [-c1 * s2 - s1 * c2 * c, -s1 * s2 + c1 * c2 * c, c2 * s],
            [s1 * s, -c1 * s, c],
        ]
    )


# --------------------------------------------------------------------------------------------
# convention
# --------------------------------------------------------------------------------------------


def test_rotation_matrix_hand_computed_90_degree_cases():
    # phi1 = 90 deg: rotation by +90 deg about z; crystal x -> sample y, crystal y -> sample -x
    R = rotation_matrix(np.array([90.0, 0.0, 0.0]) * DEG)
    expected = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(R, expected, atol=1e-15)
    np.testing.assert_allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    # Phi = 90 deg: rotation by +90 deg about x; crystal y -> sample z
    R = rotation_matrix(np.array([0.0, 90.0, 0.0]) * DEG)
    np.testing.assert_allclose(R, [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]], atol=1e-15)
    # (90, 90, 0): Rz(90) Rx(90): crystal x -> sample y, y -> z, z -> x
    R = rotation_matrix(np.array([90.0, 90.0, 0.0]) * DEG)
    np.testing.assert_allclose(R, [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], atol=1e-15)


def test_rotation_matrix_is_transpose_of_bunge_g():
    ang = random_orientations(20, seed=3)
    R = rotation_matrix(ang)
    for a, r in zip(ang, R):
        np.testing.assert_allclose(r, _bunge_g(*a).T, atol=1e-14)


def test_euler_round_trip_through_matrices():
    ang = random_orientations(500, seed=4)
    back = wrap_bunge(euler_from_matrix(rotation_matrix(ang)))
    np.testing.assert_allclose(back, ang, atol=1e-10)
    assert np.all((ang[:, [0, 2]] >= 0) & (ang[:, [0, 2]] < 2 * np.pi))
    assert np.all((ang[:, 1] >= 0) & (ang[:, 1] <= np.pi))


def test_wrap_bunge_keeps_the_rotation():
    raw = np.random.default_rng(0).uniform(-10.0, 10.0, size=(300, 3))
    w = wrap_bunge(raw)
    np.testing.assert_allclose(rotation_matrix(w), rotation_matrix(raw), atol=1e-12)
    assert np.all((w[:, [0, 2]] >= 0) & (w[:, [0, 2]] < 2 * np.pi))
    assert np.all((w[:, 1] >= 0) & (w[:, 1] <= np.pi))
    np.testing.assert_allclose(wrap_bunge([0.0, 0.0, 0.0]), [[0.0, 0.0, 0.0]])


# --------------------------------------------------------------------------------------------
# random orientations
# --------------------------------------------------------------------------------------------


def test_random_orientations_are_haar_uniform():
    ang = random_orientations(20000, seed=1234)
    assert stats.kstest(ang[:, 0] / (2 * np.pi), "uniform").pvalue > P_MIN
    assert stats.kstest(ang[:, 2] / (2 * np.pi), "uniform").pvalue > P_MIN
    assert stats.kstest((1.0 - np.cos(ang[:, 1])) / 2.0, "uniform").pvalue > P_MIN
    # rotation angle: density (1 - cos w) / pi, CDF (w - sin w) / pi
    omega = Rotation.from_euler("ZXZ", ang).magnitude()
    assert stats.kstest(omega, lambda w: (w - np.sin(w)) / np.pi).pvalue > P_MIN


def test_uniformity_tests_reject_naive_euler_sampling():
    # power check of the tests above: Phi uniform (instead of cos Phi) must be rejected
    rng = np.random.default_rng(1234)
    naive = rng.uniform(0.0, [2 * np.pi, np.pi, 2 * np.pi], size=(20000, 3))
    assert stats.kstest((1.0 - np.cos(naive[:, 1])) / 2.0, "uniform").pvalue < 1e-6
    omega = Rotation.from_euler("ZXZ", naive).magnitude()
    assert stats.kstest(omega, lambda w: (w - np.sin(w)) / np.pi).pvalue < 1e-6


def test_random_orientations_reproducible():
    np.testing.assert_array_equal(random_orientations(10, seed=7), random_orientations(10, seed=7))
    assert not np.allclose(random_orientations(10, seed=7), random_orientations(10, seed=8))
    assert random_orientations(0).shape == (0, 3)


def test_random_angles_2d_uniform():
    th = random_angles_2d(5000, seed=2)
    assert th.shape == (5000,) and np.all((th >= 0) & (th < 2 * np.pi))
    assert stats.kstest(th / (2 * np.pi), "uniform").pvalue > P_MIN
    np.testing.assert_array_equal(th, random_angles_2d(5000, seed=2))


# --------------------------------------------------------------------------------------------
# texture
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("n, fraction, expected", [(10, 0.3, 3), (5, 0.5, 3), (7, 0.5, 4), (101, 0.25, 25),
                                                   (40, 0.0, 0), (40, 1.0, 40), (3, 0.49, 1)])
def test_textured_fraction_is_exact(n, fraction, expected):
    target = np.array([0.3, 0.7, 1.1])
    ang, mask = textured_orientations(n, fraction, target, seed=3, return_mask=True)
    assert mask.sum() == expected
    omega = misorientation_angles(ang, target, symmetry="none")
    assert np.all(omega[mask] < 1e-7)
    assert np.all(omega[~mask] > 1e-3)  # random grains are not at the target
    # untextured grains are exactly the random orientations of the same seed
    np.testing.assert_allclose(ang[~mask], random_orientations(n, seed=3)[~mask], atol=0.0)


def test_textured_subsets_are_nested():
    _, m1 = textured_orientations(50, 0.2, seed=4, return_mask=True)
    _, m2 = textured_orientations(50, 0.6, seed=4, return_mask=True)
    assert np.all(m2[m1]) and m2.sum() > m1.sum()


def test_textured_uniform_spread_bounds_the_scatter():
    target = np.array([0.2, 1.0, 2.5])
    ang, mask = textured_orientations(2000, 1.0, target, seed=5, spread_deg=5.0, return_mask=True)
    omega = misorientation_angles(ang, target, symmetry="none")
    assert omega.max() <= 5.0 * DEG * (1 + 1e-9)
    # uniform angle on [0, 5 deg]: mean 2.5 deg within 4 standard errors (5 / sqrt(12 n))
    assert abs(omega.mean() - 2.5 * DEG) <= 4 * 5.0 * DEG / math.sqrt(12 * 2000)


def test_textured_normal_spread_has_half_normal_angle():
    target = np.array([1.0, 0.5, 0.2])
    ang = textured_orientations(4000, 1.0, target, seed=6, spread_deg=3.0, scatter="normal")
    omega = misorientation_angles(ang, target, symmetry="none") / DEG
    # half-normal |N(0, 3)|: mean 3 sqrt(2/pi), std 3 sqrt(1 - 2/pi)
    sd = 3.0 * math.sqrt(1 - 2 / math.pi)
    assert abs(omega.mean() - 3.0 * math.sqrt(2 / math.pi)) <= 4 * sd / math.sqrt(4000)


def test_textured_angles_2d():
    th, mask = textured_angles_2d(20, 0.5, np.pi / 4, seed=1, return_mask=True)
    assert mask.sum() == 10
    np.testing.assert_allclose(th[mask], np.pi / 4, atol=1e-15)
    np.testing.assert_array_equal(th[~mask], random_angles_2d(20, seed=1)[~mask])


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"fraction": 1.5}, ValueError, r"`fraction` must be in \[0, 1\]; got 1.5"),
        ({"fraction": 0.5, "spread_deg": -1.0}, ValueError, "`spread_deg` must be >= 0"),
        ({"fraction": 0.5, "scatter": "cauchy"}, ValueError, "`scatter` must be one of 'uniform', 'normal'"),
        ({"fraction": 0.5, "orientation": (0.0, 1.0)}, ValueError, r"`orientation` must have shape \(3,\)"),
        ({"fraction": "half"}, TypeError, "`fraction` must be a real number"),
    ],
)
def test_textured_bad_inputs(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        textured_orientations(10, **kwargs)


# --------------------------------------------------------------------------------------------
# symmetry and misorientation
# --------------------------------------------------------------------------------------------


def test_cubic_symmetry_group():
    S = CUBIC_SYMMETRY
    assert S.shape == (24, 3, 3)
    np.testing.assert_array_equal(S[0], np.eye(3))
    np.testing.assert_allclose(np.einsum("sij,sik->sjk", S, S), np.broadcast_to(np.eye(3), S.shape), atol=0)
    np.testing.assert_allclose(np.linalg.det(S), 1.0)
    keys = {tuple(m.ravel()) for m in S}
    assert len(keys) == 24
    assert all(tuple((a @ b).ravel()) in keys for a in S for b in S)  # closed under products
    angles = np.round(np.degrees(Rotation.from_matrix(S).magnitude()))
    assert sorted(np.unique(angles, return_counts=True)[1]) == [1, 6, 8, 9]  # 0, 90, 120, 180 deg


def test_misorientation_after_symmetry_operation_is_zero():
    ang = random_orientations(5, seed=9)
    R = rotation_matrix(ang)
    for S in CUBIC_SYMMETRY:
        # S acts on the crystal frame: g -> S g, i.e. R -> R S.T
        twin = euler_from_matrix(R @ S.T)
        np.testing.assert_allclose(misorientation_angles(ang, twin), 0.0, atol=1e-7)
    # without symmetry the same pairs are misoriented by the angle of S (90, 120 or 180 deg)
    twin = euler_from_matrix(R @ CUBIC_SYMMETRY[5].T)
    np.testing.assert_allclose(
        misorientation_angles(ang, twin, symmetry="none"), Rotation.from_matrix(CUBIC_SYMMETRY[5]).magnitude(),
        atol=1e-7,
    )


def test_misorientation_hand_cases():
    zero = np.zeros(3)
    mis = lambda b, sym="cubic": float(np.degrees(misorientation_angles(zero, b, symmetry=sym))[0])  # noqa: E731
    assert mis(np.array([45.0, 0, 0]) * DEG) == pytest.approx(45.0, abs=1e-9)
    assert mis(np.array([60.0, 0, 0]) * DEG) == pytest.approx(30.0, abs=1e-9)  # 90 deg is a symmetry
    assert mis(np.array([60.0, 0, 0]) * DEG, "none") == pytest.approx(60.0, abs=1e-9)
    sigma3 = Rotation.from_rotvec(np.ones(3) / math.sqrt(3) * 60 * DEG).as_euler("ZXZ")
    assert mis(sigma3) == pytest.approx(60.0, abs=1e-9)
    # the largest cubic disorientation: 62.80 deg about <1, 1, sqrt(2) - 1>
    axis = np.array([1.0, 1.0, math.sqrt(2) - 1])
    worst = Rotation.from_rotvec(axis / np.linalg.norm(axis) * CUBIC_MAX_DISORIENTATION).as_euler("ZXZ")
    assert mis(worst) == pytest.approx(62.7994, abs=1e-4)


def test_misorientation_is_symmetric_and_pairs_consistent():
    a = random_orientations(30, seed=1)
    b = random_orientations(30, seed=2)
    np.testing.assert_allclose(misorientation_angles(a, b), misorientation_angles(b, a), atol=1e-12)
    allp = misorientation_angles(a)
    i, j = np.triu_indices(30, 1)
    np.testing.assert_allclose(allp, misorientation_angles(a[i], a[j]), atol=1e-12)
    pairs = np.array([[0, 5], [7, 3], [29, 1]])
    np.testing.assert_allclose(
        misorientation_angles(a, pairs=pairs), misorientation_angles(a[pairs[:, 0]], a[pairs[:, 1]]), atol=1e-12
    )


@pytest.mark.slow
def test_random_cubic_misorientation_follows_mackenzie():
    m = 20000
    omega = misorientation_angles(random_orientations(m, seed=11), random_orientations(m, seed=12))
    # independent pairs: mean within 4 standard errors of Mackenzie's 40.74 deg
    tol = 4 * omega.std() / math.sqrt(m)
    assert abs(omega.mean() - MACKENZIE_CUBIC_MEAN) <= tol
    assert omega.min() >= 0.0 and omega.max() <= CUBIC_MAX_DISORIENTATION + 1e-9
    assert omega.max() > 60.0 * DEG  # the tail up to 62.8 deg is populated
    # no symmetry: mean rotation angle of Haar rotations is pi/2 + 2/pi (126.48 deg)
    omega0 = misorientation_angles(random_orientations(m, seed=11), random_orientations(m, seed=12), symmetry="none")
    assert abs(omega0.mean() - (np.pi / 2 + 2 / np.pi)) <= 4 * omega0.std() / math.sqrt(m)


def test_misorientation_statistics():
    a = random_orientations(200, seed=3)
    st = misorientation_statistics(a)
    assert isinstance(st, MisorientationStatistics)
    omega = misorientation_angles(a)
    assert st.count == omega.size == 200 * 199 // 2
    assert st.mean == pytest.approx(omega.mean(), rel=1e-12)
    assert st.std == pytest.approx(omega.std(ddof=1), rel=1e-12)
    assert st.counts.sum() == st.count and st.counts.size == 63
    assert st.bin_edges[0] == 0.0 and st.bin_edges[-1] >= CUBIC_MAX_DISORIENTATION
    assert np.sum(st.density * np.diff(st.bin_edges)) == pytest.approx(1.0)
    # all-pairs mean of 200 random grains near Mackenzie (pairs are dependent: loose tolerance)
    assert abs(np.degrees(st.mean) - 40.74) < 1.5
    d = st.as_dict()
    assert d["mis_mean_deg"] == pytest.approx(np.degrees(st.mean)) and d["mis_symmetry"] == "cubic"
    st2 = misorientation_statistics(a[:10], bins=np.radians([0, 15, 63]))
    assert st2.counts.tolist() == np.histogram(misorientation_angles(a[:10]), np.radians([0, 15, 63]))[0].tolist()


@pytest.mark.parametrize(
    "args, kwargs, exc, match",
    [
        ((np.zeros((4, 3)),), {"symmetry": "hexagonal"}, ValueError, "`symmetry` must be one of 'cubic', 'none'"),
        ((np.zeros((4, 2)),), {}, ValueError, r"`angles_a` must have shape \(3,\) or \(n, 3\)"),
        ((np.zeros((4, 3)), np.zeros((3, 3))), {}, ValueError, "must have the same length"),
        ((np.zeros((4, 3)), np.zeros((4, 3))), {"pairs": [[0, 1]]}, ValueError, "`pairs` must be None"),
        ((np.zeros((4, 3)),), {"pairs": [[0, 4]]}, ValueError, r"`pairs` must index grains 0..3"),
        ((np.zeros((4, 3)),), {"pairs": [[0.0, 1.0]]}, TypeError, "`pairs` must be an integer array"),
    ],
)
def test_misorientation_bad_inputs(args, kwargs, exc, match):
    with pytest.raises(exc, match=match):
        misorientation_angles(*args, **kwargs)
