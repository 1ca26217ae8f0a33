"""Tests of rve.correlation: FFT vs brute force, limits, penetrable spheres, Percus-Yevick, RVE size."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rve.correlation import (
    RVESizeCheck,
    TwoPointCorrelation,
    penetrable_spheres_s2,
    percus_yevick_s2,
    percus_yevick_structure_factor,
    rve_size_criterion,
    two_point_correlation,
    two_point_correlation_bf,
)
from rve.packing import pack_spheres, voxelize_spheres

# ---------------------------------------------------------------------------------------------
# image S2


@pytest.mark.parametrize(
    "shape, voxel_size",
    [((17,), 1.0), ((9, 12), 0.5), ((9, 12), (1.0, 0.7)), ((6, 7, 8), 1.0), ((8, 6, 7), (0.9, 1.0, 1.3))],
)
def test_fft_matches_brute_force(shape, voxel_size):
    rng = np.random.default_rng(1234)
    labels = rng.integers(0, 3, size=shape)
    for phase in (0, 2):
        fast = two_point_correlation(labels, phase=phase, voxel_size=voxel_size)
        slow = two_point_correlation_bf(labels, phase=phase, voxel_size=voxel_size)
        np.testing.assert_array_equal(fast.counts, slow.counts)
        np.testing.assert_allclose(fast.bin_edges, slow.bin_edges, rtol=1e-14)
        ok = fast.counts > 0
        np.testing.assert_allclose(fast.S2[ok], slow.S2[ok], rtol=0, atol=1e-12)
        np.testing.assert_allclose(fast.r[ok], slow.r[ok], rtol=1e-12)
    assert fast.counts.sum() > 1


def test_fft_matches_brute_force_explicit_bins_and_bool():
    rng = np.random.default_rng(5)
    img = rng.random((10, 11)) < 0.35
    edges = [0.0, 1.2, 2.0, 3.1, 4.9]
    fast = two_point_correlation(img, phase=False, bins=edges)
    slow = two_point_correlation_bf(img, phase=False, bins=edges)
    np.testing.assert_allclose(fast.S2, slow.S2, rtol=0, atol=1e-12)
    assert math.isclose(fast.phi, 1 - img.mean(), rel_tol=1e-15)


def test_s2_at_zero_is_volume_fraction_and_bins():
    rng = np.random.default_rng(0)
    img = (rng.random((32, 32, 32)) < 0.3).astype(np.int8)
    s2 = two_point_correlation(img, voxel_size=0.1)
    assert s2.counts[0] == 1 and s2.r[0] == 0.0
    assert abs(s2.S2[0] - img.mean()) <= 1e-12 and abs(s2.phi - img.mean()) <= 1e-15
    assert s2.bin_edges[-1] <= 0.5 * 3.2 + 1e-12 and s2.r_valid == pytest.approx(1.6)
    np.testing.assert_allclose(np.diff(s2.bin_edges[1:]), 0.1)
    assert np.all(s2.r[1:] >= s2.bin_edges[1:-1]) and np.all(s2.r[1:] < s2.bin_edges[2:])


def test_s2_of_bernoulli_image_tends_to_phi_squared():
    """Independent voxels (probability p). Given the number K of phase voxels, the phase voxels
    are a uniform random K-subset, so E[S2(m != 0) | K] = K (K - 1) / (N (N - 1)), i.e. phi**2 of
    the sample up to O(1/N). One displacement then has variance ~ p**2 (1 - p)**2 / N (the iid
    value p**2 (1 - p)(1 + 3p) / N minus the var(phi_hat**2) part), and a bin averages c
    displacements of which c/2 are independent (S2(m) = S2(-m)). 5 sigma per bin."""
    p = 0.3
    shape = (64, 64, 64)
    rng = np.random.default_rng(42)
    img = rng.random(shape) < p
    s2 = two_point_correlation(img, bins=np.arange(1.0, 32.0, 2.0))
    N = img.size
    K = int(img.sum())
    expected = K * (K - 1) / (N * (N - 1))
    assert abs(expected - s2.phi**2) < 1.0 / N
    sigma = np.sqrt(p**2 * (1 - p) ** 2 / N / (s2.counts / 2))
    assert np.all(np.abs(s2.S2 - expected) <= 5 * sigma)
    # the test has teeth: a correlated image (2x2x2 blocks) is far from phi**2 at r = 1..3
    blocks = np.kron(rng.random((32, 32, 32)) < p, np.ones((2, 2, 2), bool))
    s2b = two_point_correlation(blocks, bins=np.arange(1.0, 32.0, 2.0))
    assert abs(s2b.S2[0] - s2b.phi**2) > 50 * sigma[0]


def test_matrix_and_inclusion_s2_identity():
    p = pack_spheres(0.4, n=40, seed=4, mc_sweeps=50)
    img = voxelize_spheres(p.centers, p.radii, p.box, 48)
    inc = two_point_correlation(img > 0, voxel_size=1 / 48)
    mat = two_point_correlation(img, phase=0, voxel_size=1 / 48)
    np.testing.assert_allclose(mat.S2, 1 - 2 * inc.phi + inc.S2, atol=1e-12)


@pytest.mark.slow
def test_penetrable_spheres_match_exp_minus_rho_v2():
    """Fully penetrable spheres: matrix S2 = exp(-rho V2(r)) (Torquato). Voxel centres sample the
    continuous structure exactly, so the voxel S2 is unbiased; the tolerance is 4 standard errors
    over independent realisations plus 5e-4 for the averaging of the curve over a bin of one voxel
    and the fixed-N (binomial) versus Poisson difference (< 2e-4 here)."""
    grid, R, m = 64, 0.05, 40
    v = 4 / 3 * math.pi * R**3
    n = int(round(-math.log(0.7) / v))  # matrix fraction 0.7
    samples = []
    for seed in range(m):
        rng = np.random.default_rng(seed)
        img = voxelize_spheres(rng.random((n, 3)), R, 1.0, grid)
        samples.append(two_point_correlation(img, phase=0, voxel_size=1 / grid).S2)
    s2 = two_point_correlation(img, phase=0, voxel_size=1 / grid)
    samples = np.array(samples)
    mean = samples.mean(axis=0)
    se = samples.std(axis=0, ddof=1) / math.sqrt(m)
    theory = penetrable_spheres_s2(s2.r, R, n / 1.0)
    assert np.all(np.abs(mean - theory) <= 4 * se + 5e-4)
    # hard-sphere-like theory (no union) would fail: exp(-rho V2) differs from the nonoverlap form
    assert np.max(np.abs(mean - (1 - 2 * 0.3 + percus_yevick_s2(s2.r, R, 0.3)))) > 10 * se.max()


def test_penetrable_spheres_limits():
    R, rho = 1.0, 0.1
    v = 4 / 3 * math.pi
    r = np.array([0.0, 2.0, 5.0])
    s = penetrable_spheres_s2(r, R, rho)
    want = [math.exp(-rho * v), math.exp(-2 * rho * v), math.exp(-2 * rho * v)]
    np.testing.assert_allclose(s, want, rtol=1e-14)
    s_inc = penetrable_spheres_s2(r, R, rho, phase="inclusion")
    phi = 1 - math.exp(-rho * v)
    np.testing.assert_allclose(s_inc[[0, 2]], [phi, phi**2], rtol=1e-13)
    s2d = penetrable_spheres_s2([0.0, 3.0], R, rho, dim=2)
    np.testing.assert_allclose(s2d, [math.exp(-rho * math.pi), math.exp(-2 * rho * math.pi)], rtol=1e-14)


# ---------------------------------------------------------------------------------------------
# Percus-Yevick


@pytest.mark.parametrize("phi", [0.1, 0.3, 0.5])
def test_percus_yevick_limits_and_slope(phi):
    R = 0.7
    s0, s_eps, s_far = percus_yevick_s2([0.0, 1e-5 * R, 25 * R], R, phi)
    assert abs(s0 - phi) <= 1e-5  # truncation of the k integral at 150/R, ~ k_max**-3
    assert abs(s_far - phi**2) <= 1e-5  # decayed (PY h(r) at 12.5 diameters, phi = 0.5: 2e-6)
    slope = (s_eps - s0) / (1e-5 * R)
    assert slope == pytest.approx(-3 * phi / (4 * R), rel=1e-4)  # -s/4, s = 3 phi / R
    sm = percus_yevick_s2([0.0, 2 * R], R, phi, phase="matrix")
    assert sm[0] == pytest.approx(1 - phi, abs=1e-5)
    assert sm[1] == pytest.approx(1 - 2 * phi + percus_yevick_s2(2 * R, R, phi), abs=1e-14)


def test_percus_yevick_converges_in_k_max():
    r = np.array([0.0, 1.0, 2.1, 3.3])
    a = percus_yevick_s2(r, 1.0, 0.4, k_max=150.0)
    b = percus_yevick_s2(r, 1.0, 0.4, k_max=600.0)
    np.testing.assert_allclose(a, b, atol=1e-6)
    assert abs(b[0] - 0.4) < abs(a[0] - 0.4)


@pytest.mark.slow
def test_percus_yevick_integral_of_covariance():
    """int chi(r) d^3r = chi_hat(0) = rho m_hat(0)**2 S(0) = phi v S(0): checks the inverse
    transform against the PY compressibility S(0) = (1 - phi)**4 / (1 + 2 phi)**2."""
    phi, R = 0.3, 1.0
    r = np.linspace(0.0, 30.0, 1501)
    chi = percus_yevick_s2(r, R, phi) - phi**2
    integral = np.trapezoid(4 * math.pi * r**2 * chi, r)
    v = 4 / 3 * math.pi * R**3
    s0 = (1 - phi) ** 4 / (1 + 2 * phi) ** 2
    assert integral == pytest.approx(phi * v * s0, rel=1e-5)
    np.testing.assert_allclose(percus_yevick_structure_factor([0.0, 1e-4], R, phi), s0, rtol=1e-7)
    assert percus_yevick_structure_factor(200.0, R, phi) == pytest.approx(1.0, abs=1e-3)


def test_percus_yevick_validation():
    with pytest.raises(ValueError, match=r"`phi` must be in \(0, 0\.64\)"):
        percus_yevick_s2([1.0], 1.0, 0.7)
    with pytest.raises(ValueError, match="`radius` must be a finite number > 0"):
        percus_yevick_s2([1.0], -1.0, 0.3)
    with pytest.raises(ValueError, match="`phase` must be one of"):
        percus_yevick_s2([1.0], 1.0, 0.3, phase="pores")
    with pytest.raises(ValueError, match="`r` must be finite and >= 0"):
        percus_yevick_s2([-1.0], 1.0, 0.3)


def _packing_s2(phi, n, grid, sweeps, seeds):
    curves = []
    for seed in seeds:
        p = pack_spheres(phi, n=n, seed=seed, mc_sweeps=sweeps)
        s2 = two_point_correlation(p.voxelize(grid) > 0, voxel_size=p.box[0] / grid)
        curves.append(s2.S2)
    return s2, np.mean(curves, axis=0), float(p.radii[0])


@pytest.mark.slow
@pytest.mark.parametrize("phi, atol", [(0.3, 0.002), (0.5, 0.004)])
def test_equilibrated_packing_matches_percus_yevick(phi, atol):
    """250 spheres, 2000 MC sweeps, 3 seeds, R = 5-6 voxels. Measured max deviations for r >= R
    are 5e-4 (phi = 0.3) and 1.5e-3 (phi = 0.5, where PY itself underestimates the contact
    value); the tolerances leave room for other seeds but not for a quenched structure."""
    s2, mean, R = _packing_s2(phi, n=250, grid=80, sweeps=2000, seeds=(0, 1, 2))
    sel = s2.r >= R
    dev = np.abs(mean[sel] - percus_yevick_s2(s2.r[sel], R, phi))
    assert dev.max() <= atol


def test_quenched_packing_does_not_match_percus_yevick():
    """Negative control for the test above: without MC the overlap-removal quench is contact rich
    and its S2 differs visibly from equilibrium (measured max deviation 0.010)."""
    s2, mean, R = _packing_s2(0.5, n=250, grid=80, sweeps=0, seeds=(0, 1, 2))
    sel = s2.r >= R
    dev = np.abs(mean[sel] - percus_yevick_s2(s2.r[sel], R, 0.5))
    assert dev.max() > 0.006


# ---------------------------------------------------------------------------------------------
# RVE size criterion, result object


def test_rve_criterion_dissertation_case_passes():
    p = pack_spheres(0.3, n=30, seed=1, mc_sweeps=1000)  # Chen (2015) Fig. 4.5.3: 30 spheres, 30 %
    s2 = two_point_correlation(p.voxelize(64) > 0, voxel_size=1 / 64)
    check = rve_size_criterion(s2, radius=float(p.radii[0]))
    assert isinstance(check, RVESizeCheck) and check.passed and bool(check)
    assert check.decay_passed and check.theory_passed
    assert check.correlation_length < 0.8 * check.half_box
    assert check.half_box == pytest.approx(0.5)
    assert check.max_theory_deviation < 0.01
    assert "RVE size adequate" in check.message and f"{check.correlation_length:.4g}" in check.message


def test_rve_criterion_fails_for_too_few_spheres_and_laminate():
    p = pack_spheres(0.3, n=8, seed=1, mc_sweeps=1000)
    s2 = two_point_correlation(p.voxelize(64) > 0, voxel_size=1 / 64)
    check = rve_size_criterion(s2)
    assert not check.passed and not check.decay_passed and check.theory_passed is None
    assert check.correlation_length > 0.8 * check.half_box
    lam = np.zeros((64, 64), dtype=int)
    lam[:32] = 1
    check = rve_size_criterion(two_point_correlation(lam))
    assert not check.passed and math.isinf(check.correlation_length)
    assert "has not decayed" in check.message


def test_rve_criterion_theory_mismatch_fails():
    rng = np.random.default_rng(3)
    img = voxelize_spheres(rng.random((60, 3)), 0.08, 1.0, 48)  # overlapping spheres
    s2 = two_point_correlation(img > 0, voxel_size=1 / 48)
    check = rve_size_criterion(s2, radius=0.08, theory_atol=0.002)
    assert check.theory_passed is False and not check.passed
    with pytest.raises(TypeError, match="must be a TwoPointCorrelation"):
        rve_size_criterion(np.zeros(3))
    with pytest.raises(ValueError, match="`tol` must be a positive number"):
        rve_size_criterion(s2, tol=0)


def test_result_object_frame_plot_and_frozen():
    rng = np.random.default_rng(1)
    s2 = two_point_correlation(rng.random((20, 20)) < 0.4)
    df = s2.to_frame()
    assert list(df.columns) == ["r", "r_lo", "r_hi", "S2", "counts"] and len(df) == len(s2.S2)
    with pytest.raises(ValueError, match="read-only"):
        s2.S2[0] = 1.0
    import matplotlib

    matplotlib.use("Agg")
    ax = s2.plot()
    assert len(ax.lines) == 2
    import matplotlib.pyplot as plt

    plt.close(ax.figure)
    with pytest.raises(ValueError, match="must have shape"):
        TwoPointCorrelation(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), 0.1, np.ones(2))


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(image=np.zeros((4, 4))), TypeError, "integer label image or a boolean"),
        (dict(image=np.zeros((4, 4), int), phase=1), ValueError, "does not occur"),
        (dict(image=np.ones((4, 4), int), phase=1.5), TypeError, "`phase` must be an int"),
        (dict(image=np.ones((8, 8), int), r_max=5.0), ValueError, r"`r_max` must be <= half"),
        (dict(image=np.ones((8, 8), int), bins=[0.0, 2.0, 1.0]), ValueError, "strictly increasing"),
        (dict(image=np.ones((8, 8), int), voxel_size=(1.0, 1.0, 1.0)), ValueError, r"shape \(2,\)"),
        (dict(image=np.ones((2, 2, 2, 2), int)), ValueError, "1D, 2D or 3D"),
    ],
)
def test_s2_bad_inputs(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        two_point_correlation(**kwargs)
