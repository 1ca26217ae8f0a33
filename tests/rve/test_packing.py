"""Tests of rve.packing: exact fraction, no overlaps, reproducibility, gaps, validation."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import time
from pathlib import Path

import numpy as np
import pytest

from rve.packing import (
    MAX_VOLUME_FRACTION,
    Packing,
    PackingError,
    find_overlaps,
    pack_spheres,
    packing_from_arrays,
    sphere_volume,
    voxelize_spheres,
)

# ---------------------------------------------------------------------------------------------
# naive references (independent of cKDTree and of the numba kernels)


def naive_overlaps(centers, radii, box, gap=0.0):
    """All pairs by brute force over the 3**dim nearest periodic images."""
    c = np.asarray(centers, float)
    n, dim = c.shape
    box = np.broadcast_to(np.asarray(box, float), (dim,))
    r = np.broadcast_to(np.asarray(radii, float), (n,))
    shifts = np.array(np.meshgrid(*[[-1, 0, 1]] * dim, indexing="ij")).reshape(dim, -1).T * box
    out = []
    for i in range(n):
        for j in range(i + 1, n):
            d = (c[j] - c[i]) % box
            dist = np.min(np.linalg.norm(d[None, :] + shifts, axis=1))
            if dist < r[i] + r[j] + gap:
                out.append((i, j))
    return np.array(out, dtype=np.int64).reshape(-1, 2)


def min_surface_gap(p: Packing) -> float:
    c, r, box = p.centers, p.radii, p.box
    d = c[:, None, :] - c[None, :, :]
    d -= box * np.rint(d / box)
    dist = np.linalg.norm(d, axis=-1)
    gap = dist - r[:, None] - r[None, :]
    np.fill_diagonal(gap, np.inf)
    return float(gap.min())


def voxel_shell_bound(p: Packing, shape) -> float:
    """Rigorous bound on |phi_voxel - phi|: only voxels whose centre lies within half a voxel
    diagonal of a sphere surface can be misclassified."""
    h = p.box / np.asarray(shape)
    delta = 0.5 * float(np.linalg.norm(h))
    outer = sphere_volume(p.radii + delta, p.dim)
    inner = sphere_volume(np.maximum(p.radii - delta, 0.0), p.dim)
    return float(np.sum(outer - inner) / np.prod(p.box))


# ---------------------------------------------------------------------------------------------
# packings

CASES = [
    # phi, n, dim, box
    (0.30, 30, 3, 1.0),
    (0.55, 30, 3, 1.0),
    (0.60, 150, 3, 1.0),
    (0.45, 80, 3, (1.0, 1.5, 0.8)),
    (0.70, 200, 2, 1.0),
    (0.50, 60, 2, (2.0, 1.0)),
]


@pytest.fixture(scope="module", params=CASES, ids=lambda c: f"phi{c[0]}-n{c[1]}-{c[2]}d")
def case(request):
    phi, n, dim, box = request.param
    return request.param, pack_spheres(phi, n=n, dim=dim, box=box, seed=7, mc_sweeps=300)


def test_exact_volume_fraction(case):
    (phi, n, dim, box), p = case
    assert p.n == n and p.dim == dim
    assert abs(p.volume_fraction - phi) <= 1e-9 * phi
    recomputed = np.sum(sphere_volume(p.radii, dim)) / np.prod(p.box)
    assert abs(recomputed - phi) <= 1e-9 * phi
    np.testing.assert_allclose(p.box, np.broadcast_to(box, (dim,)), rtol=1e-15)


def test_no_overlaps_exact(case):
    _, p = case
    assert np.all(p.centers >= 0) and np.all(p.centers < p.box)
    assert find_overlaps(p.centers, p.radii, p.box).shape == (0, 2)
    assert naive_overlaps(p.centers, p.radii, p.box).shape == (0, 2)
    assert min_surface_gap(p) >= 0.0


def test_monte_carlo_ran(case):
    _, p = case
    assert p.info["stages"] == ("random", "fire", "mc")
    assert p.info["mc_sweeps"] == 300
    assert 0.05 < p.info["mc_acceptance"] < 0.9
    assert p.info["wall_time"] > 0


def test_voxel_fraction_within_resolution(case):
    _, p = case
    for res in (64, 160) if p.dim == 3 else (128, 512):
        shape = tuple(int(round(res * b / p.box.max())) for b in p.box)
        img = voxelize_spheres(p.centers, p.radii, p.box, shape)
        assert img.shape == shape
        phi_vox = np.count_nonzero(img) / img.size
        assert abs(phi_vox - p.volume_fraction) <= voxel_shell_bound(p, shape)
    # every sphere label is present at the finer resolution
    assert set(np.unique(img)) == set(range(p.n + 1))


def test_reproducible_and_seed_dependent():
    a = pack_spheres(0.4, n=40, seed=11, mc_sweeps=50)
    b = pack_spheres(0.4, n=40, seed=11, mc_sweeps=50)
    c = pack_spheres(0.4, n=40, seed=12, mc_sweeps=50)
    np.testing.assert_allclose(a.centers, b.centers, rtol=0, atol=1e-14)
    assert a.seed == 11 and c.seed == 12
    assert np.max(np.abs(a.centers - c.centers)) > 0.1


def test_lognormal_polydispersity():
    cv = 0.25
    p = pack_spheres(0.5, n=300, polydispersity=cv, seed=3, mc_sweeps=100)
    assert abs(p.volume_fraction - 0.5) <= 1e-9
    assert find_overlaps(p.centers, p.radii, p.box).shape == (0, 2)
    measured = p.radii.std() / p.radii.mean()
    # sampling error of a std estimate ~ cv / sqrt(2n) ~ 0.01, plus lognormal tail: 5 sigma
    assert abs(measured - cv) <= 5 * cv / math.sqrt(2 * 300)
    assert p.info["polydispersity"] == "lognormal"


def test_explicit_relative_radii():
    rel = np.repeat([1.0, 2.0], [40, 10])
    p = pack_spheres(0.35, polydispersity=rel, seed=5, mc_sweeps=100)
    assert p.n == 50
    np.testing.assert_allclose(p.radii / p.radii[0], rel, rtol=1e-12)
    assert abs(p.volume_fraction - 0.35) <= 1e-9 * 0.35
    assert naive_overlaps(p.centers, p.radii, p.box).shape == (0, 2)


@pytest.mark.slow
def test_min_gap_honoured():
    p0 = pack_spheres(0.5, n=100, seed=2, mc_sweeps=200)
    gap = 0.1 * float(p0.radii[0])
    # the test can fail: without a gap, close pairs exist
    assert len(find_overlaps(p0.centers, p0.radii, p0.box, min_gap=gap)) > 0
    p = pack_spheres(0.5, n=100, seed=2, mc_sweeps=200, min_gap=gap)
    assert p.min_gap == gap
    assert find_overlaps(p.centers, p.radii, p.box, min_gap=gap).shape == (0, 2)
    assert naive_overlaps(p.centers, p.radii, p.box, gap).shape == (0, 2)
    assert min_surface_gap(p) >= gap
    assert abs(p.volume_fraction - 0.5) <= 1e-9


def test_radius_instead_of_count():
    radius = 0.05
    p = pack_spheres(0.3, radius=radius, seed=1, mc_sweeps=20)
    n_expected = round(0.3 / (4 / 3 * math.pi * radius**3))
    assert p.n == n_expected
    assert abs(p.volume_fraction - 0.3) <= 1e-9
    assert abs(p.info["radius_scale"] - 1) < 1.0 / p.n  # rounding n changes the volume by < 1 sphere
    np.testing.assert_allclose(p.radii, p.radii[0] * np.ones(p.n), rtol=1e-14)


def test_packing_is_frozen():
    p = pack_spheres(0.2, n=10, seed=0, mc_sweeps=10)
    with pytest.raises(ValueError, match="read-only"):
        p.centers[0, 0] = 0.5
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.radii = p.radii * 2


def test_feasible_target_beyond_budget_raises_packing_error():
    with pytest.raises(PackingError, match=r"not reached.*reached 0\.\d+") as err:
        pack_spheres(0.6, n=200, seed=0, max_relax_steps=20)
    assert isinstance(err.value, ValueError)
    assert 0 < err.value.reached < 0.6


def test_jammed_target_raises_packing_error():
    with pytest.raises(PackingError, match="jammed") as err:
        pack_spheres(0.635, n=60, seed=0)
    assert 0.5 < err.value.reached < 0.635


def test_unreachable_target_refused_up_front():
    t = time.perf_counter()
    with pytest.raises(ValueError, match=r"`volume_fraction` must be < 0\.64 .*; got 0\.7\."):
        pack_spheres(0.7, n=10**8)
    assert time.perf_counter() - t < 1.0  # nothing was allocated for 1e8 spheres
    with pytest.raises(ValueError, match=r"must be < 0\.84"):
        pack_spheres(0.85, n=100, dim=2)
    assert MAX_VOLUME_FRACTION == {3: 0.64, 2: 0.84}


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(volume_fraction=0.0, n=10), ValueError, "must be > 0"),
        (dict(volume_fraction=-0.1, n=10), ValueError, "must be > 0"),
        (dict(volume_fraction="0.3", n=10), TypeError, "must be a real number"),
        (dict(volume_fraction=0.3), ValueError, "exactly one of `n` and `radius`.*neither"),
        (dict(volume_fraction=0.3, n=10, radius=0.1), ValueError, "exactly one.*both"),
        (dict(volume_fraction=0.3, n=0), ValueError, "`n` must be >= 1"),
        (dict(volume_fraction=0.3, n=2.5), TypeError, "`n` must be an integer"),
        (dict(volume_fraction=0.3, radius=-0.1), ValueError, "`radius` must be > 0"),
        (dict(volume_fraction=0.3, radius=2.0), ValueError, "too large: fewer than one sphere"),
        (dict(volume_fraction=0.3, n=3), ValueError, "radius too large for the box"),
        (dict(volume_fraction=0.3, n=10, box=-1.0), ValueError, "must be finite and > 0"),
        (dict(volume_fraction=0.3, n=10, box=(1.0, 1.0)), ValueError, r"scalar or have shape \(3,\)"),
        (dict(volume_fraction=0.3, n=10, dim=4), ValueError, "`dim` must be 2 or 3"),
        (dict(volume_fraction=0.3, n=50, min_gap=-0.01), ValueError, "`min_gap` must be >= 0"),
        (dict(volume_fraction=0.5, n=50, min_gap=0.06), ValueError, "`min_gap` 0.06 too large"),
        (dict(volume_fraction=0.3, n=50, polydispersity=1.5), ValueError, r"must be in \[0, 1\]"),
        (dict(volume_fraction=0.3, n=5, polydispersity=[1.0, 2.0]), ValueError, "must equal len"),
        (dict(volume_fraction=0.3, radius=0.1, polydispersity=[1.0, 2.0]), ValueError, "`radius` must be"),
        (dict(volume_fraction=0.3, polydispersity=[1.0, -2.0]), ValueError, "finite and > 0"),
        (dict(volume_fraction=0.3, n=10, seed=None), TypeError, "explicit seeds"),
        (dict(volume_fraction=0.3, n=10, seed=-1), ValueError, "`seed` must be a non-negative integer"),
        (dict(volume_fraction=0.3, n=10, mc_sweeps=-1), ValueError, "`mc_sweeps` must be >= 0"),
    ],
)
def test_bad_inputs(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        pack_spheres(**kwargs)


# ---------------------------------------------------------------------------------------------
# find_overlaps, packing_from_arrays, voxelize_spheres


def test_find_overlaps_hand_cases():
    # across the periodic boundary: distance 0.1 < 0.12
    np.testing.assert_array_equal(find_overlaps([[0.05, 0.5], [0.95, 0.5]], 0.06, 1.0), [[0, 1]])
    # exactly touching is not an overlap (0.25 + 0.25 = 0.5 apart); a gap turns it into one
    c = [[0.125, 0.5, 0.5], [0.375, 0.5, 0.5]]
    assert find_overlaps(c, 0.125, 1.0).shape == (0, 2)
    np.testing.assert_array_equal(find_overlaps(c, 0.125, 1.0, min_gap=1e-6), [[0, 1]])
    # per-axis box: the same separation overlaps along the short axis only
    c = [[0.1, 0.1], [0.1, 1.9], [1.9, 0.1]]
    np.testing.assert_array_equal(find_overlaps(c, 0.15, (4.0, 2.0)), [[0, 1]])


def test_find_overlaps_matches_naive_on_random_spheres():
    rng = np.random.default_rng(1234)
    c = rng.random((120, 3)) * [1.0, 1.2, 0.9]
    r = rng.uniform(0.02, 0.08, 120)
    got = find_overlaps(c, r, (1.0, 1.2, 0.9), min_gap=0.01)
    want = naive_overlaps(c, r, (1.0, 1.2, 0.9), 0.01)
    assert len(want) > 10
    np.testing.assert_array_equal(got, want)


def test_find_overlaps_validation():
    with pytest.raises(ValueError, match=r"`radii` must have shape \(2,\)"):
        find_overlaps([[0, 0, 0], [0.5, 0.5, 0.5]], [0.1, 0.1, 0.1], 1.0)
    with pytest.raises(ValueError, match=r"must have shape \(n, 2\) or \(n, 3\)"):
        find_overlaps(np.zeros((4, 4)), 0.1, 1.0)
    with pytest.raises(ValueError, match="radius too large for the box"):
        find_overlaps([[0, 0, 0], [0.5, 0.5, 0.5]], 0.26, 1.0)  # 2 R = 0.52 > L / 2


def test_packing_from_arrays_roundtrip_and_wrapping():
    p = pack_spheres(0.4, n=50, seed=9, mc_sweeps=50)
    shifted = p.centers + np.array([3.0, -2.0, 1.0]) * p.box  # whole periods away
    q = packing_from_arrays(shifted, p.radii, p.box)
    np.testing.assert_allclose(q.centers, p.centers, atol=1e-12)
    assert abs(q.volume_fraction - 0.4) <= 1e-9 and q.seed is None


def test_packing_from_arrays_rejects_overlaps_and_bad_shapes():
    with pytest.raises(ValueError, match=r"non-overlapping.*1 overlapping pairs, e\.g\. \(0, 1\)"):
        packing_from_arrays([[0.1, 0.1, 0.1], [0.2, 0.1, 0.1], [0.6, 0.6, 0.6]], 0.06, 1.0)
    with pytest.raises(ValueError, match=r"`box` must be a scalar or have shape \(2,\)"):
        packing_from_arrays([[0.1, 0.1], [0.6, 0.6]], 0.1, (1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="gap >= 0.1"):
        packing_from_arrays([[0.1, 0.1], [0.35, 0.1]], 0.1, 1.0, min_gap=0.1)


def test_packing_constructor_checks_fraction():
    with pytest.raises(ValueError, match="`volume_fraction` must equal"):
        Packing(np.zeros((1, 3)), np.array([0.1]), np.ones(3), 0.5)


def test_voxelize_single_sphere_matches_brute_force_and_wraps():
    shape = (20, 24, 16)
    box = np.array([1.0, 1.2, 0.8])
    h = box / shape
    centre = np.array([0.02, 1.15, 0.4])  # straddles two faces
    R = 0.23
    img = voxelize_spheres([centre], R, box, shape)
    grids = np.meshgrid(*[(np.arange(n) + 0.5) * ha for n, ha in zip(shape, h)], indexing="ij")
    d2 = 0.0
    for g, c, L in zip(grids, centre, box):
        d = g - c
        d -= L * np.rint(d / L)
        d2 = d2 + d**2
    np.testing.assert_array_equal(img, (d2 <= R * R).astype(np.int32))
    assert img.dtype == np.int32


def test_voxelize_labels_and_2d():
    img = voxelize_spheres([[0.25, 0.25], [0.75, 0.75]], [0.1, 0.2], 1.0, 40, labels=[5, 9])
    assert img.shape == (40, 40)
    assert set(np.unique(img)) == {0, 5, 9}
    assert np.count_nonzero(img == 9) > 3 * np.count_nonzero(img == 5)
    with pytest.raises(ValueError, match="`labels` must be >= 1"):
        voxelize_spheres([[0.5, 0.5]], 0.1, 1.0, 8, labels=[0])
    with pytest.raises(ValueError, match="`shape` must be 2 positive ints"):
        voxelize_spheres([[0.5, 0.5]], 0.1, 1.0, (8, 8, 8))


def test_benchmark_measures_what_it_prints():
    """The benchmark's measurement function: the two 30-sphere cases reach their fraction exactly,
    with the requested sweeps and no overlap."""
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_packing.py"
    spec = importlib.util.spec_from_file_location("bench_packing", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    for phi, n, dim, poly in bench.CASES[:2]:
        r = bench.measure(phi, n, dim, poly, sweeps=20)
        assert r["achieved_phi"] == pytest.approx(phi, rel=1e-9)
        assert r["mc_sweeps"] == 20 and r["overlaps"] == 0 and r["time_s"] > 0 and 0 < r["mc_acceptance"] < 1


# ---------------------------------------------------------------------------------------------
# kernels against naive references


def _naive_soft(x, box, rad):
    d = x[None, :, :] - x[:, None, :]  # d[i, j] = x_j - x_i
    d -= box * np.rint(d / box)
    r = np.linalg.norm(d, axis=-1)
    s = rad[:, None] + rad[None, :]
    iu = np.triu_indices(len(x), 1)
    ov = np.where(r < s, 1 - r / s, 0.0)
    energy = 0.5 * np.sum(ov[iu] ** 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        fm = np.where((r < s) & (r > 0), ov / (s * r), 0.0)
    forces = -np.einsum("ij,ijk->ik", fm, d)
    return energy, forces


def _random_soft_spheres(dim, n, edges, radius_range, seed):
    """Overlapping random spheres embedded in 3D: positions, box, radii and a valid cell grid."""
    rng = np.random.default_rng(seed)
    box = np.array([edges[0], edges[1], edges[2] if dim == 3 else 1.0])
    x = np.zeros((n, 3))
    x[:, :dim] = rng.random((n, dim)) * box[:dim]
    rad = rng.uniform(*radius_range, n)
    nc = np.maximum(1, np.floor(box / (2 * rad.max()))).astype(np.int64)
    if dim == 2:
        nc[2] = 1
    return x, box, rad, nc


@pytest.mark.parametrize("dim", [2, 3])
def test_soft_forces_kernel_matches_naive_and_finite_differences(dim):
    from rve import _hardsphere_kernels as k

    x, box, rad, nc = _random_soft_spheres(dim, 60, (4.0, 3.0, 3.5), (0.3, 0.6), seed=99)
    nbr = k.neighbour_cells(nc)
    n = len(x)
    head, nxt, cell = np.empty(nc.prod(), np.int64), np.empty(n, np.int64), np.empty(n, np.int64)
    f = np.zeros((n, 3))
    energy, n_close, _ = k.soft_forces(x, box, rad, nc, nbr, 1.0, head, nxt, cell, f)
    e_ref, f_ref = _naive_soft(x, box, rad)
    assert n_close > 10
    assert energy == pytest.approx(e_ref, rel=1e-12)
    np.testing.assert_allclose(f, f_ref, atol=1e-12)
    # forces are -dU/dx (central differences on a few coordinates)
    eps = 1e-6
    for i, a in [(0, 0), (7, 1), (31, dim - 1)]:
        xp, xm = x.copy(), x.copy()
        xp[i, a] += eps
        xm[i, a] -= eps
        fd = -(_naive_soft(xp, box, rad)[0] - _naive_soft(xm, box, rad)[0]) / (2 * eps)
        assert f[i, a] == pytest.approx(fd, rel=1e-5, abs=1e-9)


def test_hard_sphere_mc_kernel_matches_naive_loop():
    from rve import _hardsphere_kernels as k

    p = pack_spheres(0.45, n=40, seed=8, mc_sweeps=0)
    unit = 2 * p.radii[0]
    box = p.box / unit
    x0 = p.centers / unit
    rad = p.radii / unit
    rng = np.random.default_rng(3)
    m = 3000
    idx = rng.integers(0, 40, m).astype(np.int64)
    disp = rng.uniform(-1, 1, (m, 3))
    step = 0.08
    x = x0.copy()
    nc = np.floor(box / (2 * rad.max() * 1.001)).astype(np.int64)
    accepted = k.hard_sphere_mc(x, box, rad, 1.0, 1.0, nc, k.neighbour_cells(nc), idx, disp, step)
    xr = x0.copy()
    acc_ref = 0
    for i, dv in zip(idx, disp):
        trial = np.mod(xr[i] + step * dv, box)
        d = xr - trial
        d -= box * np.rint(d / box)
        dist = np.linalg.norm(d, axis=1)
        dist[i] = np.inf
        if np.all(dist >= rad + rad[i]):
            xr[i] = trial
            acc_ref += 1
    assert 0.1 * m < accepted < 0.9 * m
    assert accepted == acc_ref
    np.testing.assert_allclose(x, xr, atol=1e-12)


def _naive_fire(x, box, rad, steps, dt0=0.1, dt_max=1.0):
    """FIRE (Bitzek et al. 2006) in array form on the naive soft forces; returns positions."""
    x = x.copy()
    v = np.zeros_like(x)
    dt, alpha, n_pos = dt0, 0.1, 0
    for _ in range(steps):
        f = _naive_soft(x, box, rad)[1]
        if np.sum(f * v) > 0.0:
            v = (1 - alpha) * v + alpha * np.sqrt(np.sum(v * v) / np.sum(f * f)) * f
            if n_pos > 5:
                dt, alpha = min(1.1 * dt, dt_max), 0.99 * alpha
            n_pos += 1
        else:
            dt, alpha, n_pos = 0.5 * dt, 0.1, 0
            v[:] = 0.0
        v += dt * f
        x = np.mod(x + dt * v, box)
    return x


@pytest.mark.parametrize("dim", [2, 3])
def test_fire_kernel_matches_naive_loop(dim):
    from rve import _hardsphere_kernels as k

    x, box, rad, nc = _random_soft_spheres(dim, 50, (5.0, 4.0, 4.5), (0.35, 0.55), seed=5)
    stats = np.zeros(4)
    y = x.copy()
    status = k.fire_relax(y, box, rad, nc, k.neighbour_cells(nc), 1.0, 25, 0.1, 1.0, 1e-12, stats)
    assert status == k.RELAX_MAX_STEPS and stats[0] == 25 and stats[2] > 0  # still overlapping
    ref = _naive_fire(x, box, rad, 25)
    d = y - ref
    d -= box * np.rint(d / box)
    assert np.abs(d).max() < 1e-10
    assert np.abs(y - x).max() > 1e-2  # the particles did move
