"""Tests for rve.voronoi: hard-core seeds, Voronoi/Laguerre labelling and grain statistics."""

from __future__ import annotations

import dataclasses
import itertools
import re

import numpy as np
import pytest
from scipy.spatial import cKDTree

from rve import _hardsphere_kernels as kern
from rve.voronoi import (
    DENSEST_PACKING,
    GenerationError,
    GrainStatistics,
    Seeds,
    grain_labels,
    grain_statistics,
    hard_core_seeds,
    label_image,
)

# --------------------------------------------------------------------------------------------
# helpers (independent of the implementation)
# --------------------------------------------------------------------------------------------


def _hard_core_violations(points, box, diameters):
    """Pairs closer than (d_i + d_j) / 2 under periodicity, and the number of pairs checked."""
    tree = cKDTree(points, boxsize=box)
    pairs = tree.query_pairs(r=1.1 * float(diameters.max()), output_type="ndarray")
    d = points[pairs[:, 0]] - points[pairs[:, 1]]
    d -= box * np.round(d / box)
    r = np.linalg.norm(d, axis=1)
    need = 0.5 * (diameters[pairs[:, 0]] + diameters[pairs[:, 1]])
    return pairs[r < need], r / need


def _brute_force_labels(x, seeds, box, weights=None):
    """Least (power) distance over all 3**dim periodic images of every seed."""
    dim = seeds.shape[1]
    w = np.zeros(seeds.shape[0]) if weights is None else np.asarray(weights)
    best = np.full((x.shape[0], seeds.shape[0]), np.inf)
    for shift in itertools.product((-1, 0, 1), repeat=dim):
        img = seeds + np.asarray(shift) * box
        d2 = ((x[:, None, :] - img[None, :, :]) ** 2).sum(axis=-1)
        best = np.minimum(best, d2)
    return np.argmin(best - w[None, :], axis=1)


def _fraction(diameters, box, dim):
    v = np.pi * diameters**3 / 6 if dim == 3 else np.pi * diameters**2 / 4
    return v.sum() / np.prod(box)


# --------------------------------------------------------------------------------------------
# hard-core seeds
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "dim, box, hard_core, poly",
    [
        (2, 1.0, 0.6, False),
        (2, (2e-3, 1e-3), 0.5, True),
        (3, 1.0, 0.45, False),
        (3, (1.0, 1.5, 0.8), 0.4, True),
    ],
)
def test_hard_core_distance_holds_under_periodicity(dim, box, hard_core, poly):
    n = 120
    rel = np.random.default_rng(5).lognormal(0.0, 0.35, n) if poly else None
    s = hard_core_seeds(n, box, dim=dim, hard_core=hard_core, diameters=rel, seed=11)
    b = np.broadcast_to(np.asarray(box, dtype=float), (dim,))
    assert s.points.shape == (n, dim)
    assert np.all(s.points >= 0.0) and np.all(s.points < b)
    bad, ratio = _hard_core_violations(s.points, b, s.diameters)
    assert bad.shape[0] == 0
    # the constraint is active: compression leaves near contacts (the check is not vacuous)
    assert ratio.min() < 1.05
    assert _fraction(s.diameters, b, dim) == pytest.approx(hard_core, rel=1e-12)
    assert s.hard_core_achieved == pytest.approx(hard_core, rel=1e-12)
    if poly:  # relative sizes are kept
        np.testing.assert_allclose(s.diameters / s.diameters[0], rel / rel[0], rtol=1e-12)


def test_seeds_are_reproducible_from_the_seed():
    a = hard_core_seeds(60, dim=3, hard_core=0.35, seed=4)
    b = hard_core_seeds(60, dim=3, hard_core=0.35, seed=4)
    c = hard_core_seeds(60, dim=3, hard_core=0.35, seed=5)
    # determinism is a bitwise property, so exact equality is the right check here
    np.testing.assert_array_equal(a.points, b.points)
    np.testing.assert_array_equal(a.diameters, b.diameters)
    assert not np.allclose(a.points, c.points)
    p1 = hard_core_seeds(30, dim=2, seed=9).points
    np.testing.assert_array_equal(p1, hard_core_seeds(30, dim=2, seed=9).points)
    assert a.seed == 4


def test_poisson_seeds_are_uniform():
    s = hard_core_seeds(4000, (2.0, 1.0), dim=2, seed=1)
    assert s.hard_core_achieved == 0.0 and np.all(s.diameters == 0.0)
    assert s.weights is None
    # mean of U(0, L) within 4 standard errors L / sqrt(12 n)
    se = np.array([2.0, 1.0]) / np.sqrt(12 * 4000)
    assert np.all(np.abs(s.points.mean(axis=0) - [1.0, 0.5]) <= 4 * se)


def test_laguerre_weights_are_squared_radii():
    rel = np.linspace(1.0, 2.0, 40)
    s = hard_core_seeds(40, dim=2, hard_core=0.4, diameters=rel, laguerre=True, seed=2)
    np.testing.assert_allclose(s.weights, (0.5 * s.diameters) ** 2, rtol=1e-15)
    # a core centre always lies in its own power cell (non-overlapping cores)
    np.testing.assert_array_equal(grain_labels(s.points, s), np.arange(40))


@pytest.mark.parametrize("dim, target", [(3, 0.7), (2, 0.89)])
def test_unreachable_hard_core_raises_naming_the_fraction_reached(dim, target):
    with pytest.raises(GenerationError, match=r"reached 0\.\d+") as info:
        hard_core_seeds(40, dim=dim, hard_core=target, seed=0, sweeps=800)
    reached = float(re.search(r"reached (0\.\d+)", str(info.value)).group(1))
    assert 0.3 < reached < target
    assert "`sweeps`" in str(info.value) or "Lower `hard_core`" in str(info.value)
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("dim", [2, 3])
def test_hard_core_at_densest_packing_raises(dim):
    with pytest.raises(GenerationError, match="densest packing"):
        hard_core_seeds(10, dim=dim, hard_core=DENSEST_PACKING[dim] + 1e-3)


def test_sweep_budget_exhaustion_raises():
    with pytest.raises(GenerationError, match=r"within `sweeps`=5 \(reached 0\.\d+\)"):
        hard_core_seeds(200, dim=3, hard_core=0.5, seed=0, sweeps=5)


def test_single_grain_scene():
    s = hard_core_seeds(1, (1.0, 2.0, 1.0), hard_core=0.2, seed=3)
    assert s.n == 1 and s.points.shape == (1, 3)
    labels = grain_labels(np.random.default_rng(0).random((50, 3)), s)
    np.testing.assert_array_equal(labels, 0)
    st = grain_statistics(s, resolution=8)
    assert st.volumes[0] == pytest.approx(2.0, rel=1e-12)
    assert st.volume_cv == 0.0
    assert st.n_neighbours[0] == 0 and st.neighbour_pairs.shape == (0, 2)
    # one core larger than the box edge would overlap its own image
    with pytest.raises(GenerationError, match=r"caps the fraction at 0\.5236"):
        hard_core_seeds(1, 1.0, hard_core=0.6)


def test_coinciding_seeds_are_rejected():
    with pytest.raises(ValueError, match="seeds 0 and 1 coincide"):
        Seeds.from_points([[0.1, 0.2], [0.1, 0.2]], 1.0)
    # coinciding through the periodic wrap
    with pytest.raises(ValueError, match="coincide"):
        Seeds.from_points([[0.0, 0.5], [1.0, 0.5], [0.3, 0.3]], 1.0)
    with pytest.raises(ValueError, match="coincide"):
        grain_labels([[0.5, 0.5]], [[0.2, 0.3], [0.7, 0.1], [1.2, 0.3]], 1.0)


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"n": 0}, ValueError, "`n` must be >= 1; got 0"),
        ({"n": 2.5}, TypeError, "`n` must be an integer"),
        ({"n": 5, "dim": 4}, ValueError, "`dim` must be 2 or 3; got 4"),
        ({"n": 5, "hard_core": -0.1}, ValueError, "`hard_core` must be >= 0"),
        ({"n": 5, "hard_core": float("nan")}, ValueError, "`hard_core` must be finite"),
        ({"n": 5, "box": -1.0}, ValueError, "`box` edges must be finite and > 0"),
        ({"n": 5, "box": (1.0, 1.0)}, ValueError, r"`box` must be a scalar or have shape \(3,\)"),
        ({"n": 5, "hard_core": 0.3, "diameters": [1, 2]}, ValueError, r"`diameters` must have shape \(5,\)"),
        ({"n": 2, "hard_core": 0.3, "diameters": [1, -2]}, ValueError, "`diameters` must be finite and > 0"),
        ({"n": 2, "diameters": [1, 2]}, ValueError, "`diameters` needs `hard_core` > 0"),
        ({"n": 5, "rsa_fraction": 0.7, "hard_core": 0.3}, ValueError, r"`rsa_fraction` must be in \(0, 0.5\)"),
        ({"n": 5, "sweeps": -1}, ValueError, "`sweeps` must be >= 0"),
    ],
)
def test_bad_inputs_raise(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        hard_core_seeds(**kwargs)


def test_seeds_are_read_only():
    s = hard_core_seeds(10, dim=2, hard_core=0.3, seed=1)
    with pytest.raises(ValueError, match="read-only"):
        s.points[0, 0] = 0.5
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.hard_core_achieved = 0.1
    assert s.info["compression_sweeps"] >= 0 and s.info["method"] == "hard_core_mc"
    with pytest.raises(ValueError, match=r"must lie in \[0, box\)"):
        Seeds(points=np.array([[1.5, 0.2]]), box=np.array([1.0, 1.0]))


# --------------------------------------------------------------------------------------------
# labelling
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("kind", ["poisson", "voronoi", "laguerre"])
def test_grain_labels_match_brute_force(dim, kind):
    box = np.array([1.0, 0.7, 1.3][:dim])
    n = 40
    if kind == "poisson":
        s = hard_core_seeds(n, box, dim=dim, seed=3)
    else:
        rel = np.random.default_rng(1).uniform(0.5, 2.0, n) if kind == "laguerre" else None
        s = hard_core_seeds(n, box, dim=dim, hard_core=0.4, diameters=rel, laguerre=kind == "laguerre", seed=3)
    x = np.random.default_rng(7).uniform(-0.5, 1.5, size=(3000, dim)) * box  # includes outside points
    expected = _brute_force_labels(np.mod(x, box), s.points, box, s.weights)
    np.testing.assert_array_equal(grain_labels(x, s.points, box, s.weights), expected)
    np.testing.assert_array_equal(grain_labels(x, s), expected)


@pytest.mark.slow
@pytest.mark.parametrize("dim", [2, 3])
def test_laguerre_labels_exact_with_large_weight_spread(dim):
    # weights far beyond the seed spacing (and negative ones): many cells are empty, the
    # winners are far from the query points
    rng = np.random.default_rng(2)
    box = np.array([1.0, 0.8, 1.2][:dim])
    seeds = rng.random((200, dim)) * box
    w = rng.uniform(-0.1, 0.3, 200)
    x = rng.random((3000, dim)) * box
    got = grain_labels(x, seeds, box, w)
    np.testing.assert_array_equal(got, _brute_force_labels(x, seeds, box, w))
    assert np.unique(got).size < 200  # the regime with empty cells is really exercised


def test_equal_weights_give_the_voronoi_diagram():
    s = hard_core_seeds(30, dim=2, hard_core=0.3, laguerre=True, seed=8)
    img_l = label_image(s, (64, 48))
    img_v = label_image(dataclasses.replace(s, weights=None), (64, 48))
    np.testing.assert_array_equal(img_l, img_v)


def test_label_image_round_trip_and_layout():
    s = hard_core_seeds(25, (1.0, 2.0, 0.5), dim=3, hard_core=0.3, seed=6)
    shape = (10, 20, 6)
    img = label_image(s, shape)
    assert img.shape == shape and img.dtype == np.int64
    h = s.box / np.array(shape)
    i, j, k = 3, 17, 4  # first index along x, voxel centre at (i + 0.5) h
    centre = (np.array([i, j, k]) + 0.5) * h
    assert img[i, j, k] == grain_labels(centre[None], s)[0]
    grid = np.stack(np.meshgrid(*[(np.arange(m) + 0.5) * h[a] for a, m in enumerate(shape)], indexing="ij"), -1)
    np.testing.assert_array_equal(img, grain_labels(grid.reshape(-1, 3), s).reshape(shape))


def test_label_image_bad_inputs():
    s = hard_core_seeds(5, dim=2, seed=0)
    with pytest.raises(ValueError, match="`shape` must be an int or a tuple of 2 ints"):
        label_image(s, (4, 4, 4))
    with pytest.raises(TypeError, match="`seeds` must be a Seeds"):
        label_image(s.points, 8)
    with pytest.raises(ValueError, match=r"`points` must have shape \(n, 2\)"):
        grain_labels(np.zeros((3, 3)), s)
    with pytest.raises(ValueError, match="`box` is required"):
        grain_labels(np.zeros((3, 2)), s.points)


# --------------------------------------------------------------------------------------------
# grain statistics
# --------------------------------------------------------------------------------------------


def test_statistics_of_a_cubic_arrangement_are_exact():
    # 8 seeds on a 2x2x2 grid, shifted so that every grain straddles the periodic boundary:
    # each grain is a cube of volume 1/8 with 3 distinct face neighbours (+-x, +-y, +-z images
    # are the same grain), centred on its seed.
    pts = np.array(list(itertools.product((0.0, 0.5), repeat=3)))
    s = Seeds.from_points(pts, 1.0)  # grain 0 spans [-0.25, 0.25)**3 across the box faces
    st = grain_statistics(s, resolution=16)
    np.testing.assert_allclose(st.volumes, 1 / 8, rtol=1e-12)
    assert st.volume_cv == pytest.approx(0.0, abs=1e-12)
    d = st.centroids - s.points
    d -= np.round(d)
    np.testing.assert_allclose(d, 0.0, atol=1e-12)
    np.testing.assert_array_equal(st.n_neighbours, 3)
    for i in range(8):
        # neighbours differ from i in exactly one grid coordinate
        diff = (np.abs(s.points[st.neighbours(i)] - s.points[i]) > 0.25).sum(axis=1)
        np.testing.assert_array_equal(diff, 1)
    # contact area: two faces of 1/4 between each pair (both sides of the periodic box)
    np.testing.assert_allclose(st.contact_areas, 2 * 0.25, rtol=1e-12)


def test_statistics_volumes_sum_and_symmetric_neighbours():
    s = hard_core_seeds(60, (1.0, 1.2, 0.9), hard_core=0.3, seed=12)
    st = grain_statistics(s, resolution=(30, 36, 27))
    assert isinstance(st, GrainStatistics)
    assert st.volumes.sum() == pytest.approx(np.prod(s.box), rel=1e-12)
    assert st.voxel_volume == pytest.approx(np.prod(s.box) / (30 * 36 * 27), rel=1e-12)
    pairs = {(i, int(j)) for i in range(st.n) for j in st.neighbours(i)}
    assert all((j, i) in pairs for (i, j) in pairs)
    assert all(i != j for (i, j) in pairs)
    np.testing.assert_array_equal(st.neighbour_pairs, sorted((i, j) for (i, j) in pairs if i < j))
    # each centroid lies within its own grain (cells are convex and much smaller than the box)
    np.testing.assert_array_equal(grain_labels(st.centroids, s), np.arange(st.n))
    df = st.to_dataframe()
    assert list(df.columns[:2]) == ["volume", "equivalent_diameter"] and len(df) == 60


@pytest.mark.slow
@pytest.mark.parametrize("dim, n, res", [(2, 300, 240), (3, 150, 40)])
def test_cell_volume_spread_decreases_with_hard_core(dim, n, res):
    cv = [grain_statistics(hard_core_seeds(n, dim=dim, hard_core=hc, seed=21), resolution=res).volume_cv
          for hc in (0.0, 0.2, 0.4)]
    assert cv[0] > cv[1] > cv[2]
    assert cv[2] < 0.6 * cv[0]


def test_poisson_voronoi_area_spread_matches_the_known_value():
    # Poisson-Voronoi cells in 2D: area variance 0.280 (mean 1), i.e. CV = 0.529; mean number of
    # edges is exactly 6. Tolerance: about 4 sampling standard deviations for 1000 cells.
    s = hard_core_seeds(1000, dim=2, seed=5)
    st = grain_statistics(s, resolution=400)
    assert st.volume_cv == pytest.approx(0.529, abs=0.05)
    assert st.n_neighbours.mean() == pytest.approx(6.0, abs=0.15)


@pytest.mark.slow
def test_laguerre_grain_sizes_follow_core_sizes():
    rel = np.random.default_rng(0).lognormal(0.0, 0.3, 200)
    s = hard_core_seeds(200, dim=3, hard_core=0.45, diameters=rel, laguerre=True, seed=2)
    core = s.diameters**3
    r_lag = np.corrcoef(grain_statistics(s, resolution=40).volumes, core)[0, 1]
    r_vor = np.corrcoef(grain_statistics(dataclasses.replace(s, weights=None), resolution=40).volumes, core)[0, 1]
    assert r_lag > 0.95 and r_lag > r_vor


def test_unresolved_grain_warns():
    # a seed on every pixel centre of a 4x4 image plus one at a pixel corner: the last grain
    # owns no pixel centre
    centres = (np.array(list(itertools.product(range(4), repeat=2))) + 0.5) / 4
    s = Seeds.from_points(np.vstack([centres, [[0.25, 0.25]]]), 1.0)
    with pytest.warns(RuntimeWarning, match="no voxel"):
        st = grain_statistics(s, resolution=4)
    assert st.volumes[16] == 0.0 and np.isnan(st.centroids[16]).all()
    assert not np.isnan(st.centroids[:16]).any()


# --------------------------------------------------------------------------------------------
# numba kernels against loop-based reference twins
# --------------------------------------------------------------------------------------------


def _ref_overlaps(i, p, x, others, rel, scale, tol, box3):
    for j in others:
        if j != i:
            d = p - x[j]
            d = d - box3 * np.floor(d / box3 + 0.5)
            dij = scale * 0.5 * (rel[i] + rel[j]) * (1.0 + tol)
            if d @ d < dij * dij:
                return True
    return False


def _ref_wrap(p, box3):
    p = p - box3 * np.floor(p / box3)
    return np.where((p >= box3) | (p < 0.0), 0.0, p)


def _ref_mc_sweep(x, rel, scale, tol, box3, step, order, disp):
    x = x.copy()
    accepted = 0
    for k, i in enumerate(order):
        p = _ref_wrap(x[i] + step * disp[k], box3)
        if not _ref_overlaps(i, p, x, range(len(x)), rel, scale, tol, box3):
            x[i] = p
            accepted += 1
    return x, accepted


def _ref_rsa(x, order, rel, scale, tol, box3, candidates):
    x = x.copy()
    placed, used = [], 0
    for c in candidates:
        if len(placed) == len(order):
            break
        i = order[len(placed)]
        used += 1
        if not _ref_overlaps(i, c, x, placed, rel, scale, tol, box3):
            x[i] = c
            placed.append(i)
    return x, len(placed), used


def _ref_relax(x, rel, scale, margin, overshoot, box3, max_iter):
    x = x.copy()
    for it in range(max_iter + 1):
        disp = np.zeros_like(x)
        n_over = 0
        for i in range(len(x)):
            for j in range(len(x)):
                if i == j:
                    continue
                d = x[i] - x[j]
                d = d - box3 * np.floor(d / box3 + 0.5)
                dij = scale * 0.5 * (rel[i] + rel[j]) * (1.0 + margin)
                if d @ d < dij * dij:
                    n_over += 1
                    r = np.sqrt(d @ d)
                    disp[i] += 0.5 * (dij * (1.0 + overshoot) - r) / r * d
        if n_over == 0:
            return x, it
        if it == max_iter:
            break
        x = _ref_wrap(x + disp, box3)
    return x, -1


def _kernel_setup(dim, width, n):
    """Box, grid, neighbour table and empty cell-list arrays (head = -1)."""
    box3 = np.array([1.0, 0.8, 1.0])  # in 2D the third edge is the dummy 1 of the embedding
    nc = np.maximum(1, np.floor(box3 / width)).astype(np.int64)
    if dim == 2:
        nc[2] = 1
    lists = (np.full(int(np.prod(nc)), -1, np.int64), np.full(n, -1, np.int64), np.full(n, -1, np.int64))
    return box3, nc, kern.neighbour_cells(nc), lists


def _random_x3(rng, n, dim, box3):
    x = rng.random((n, 3)) * box3
    if dim == 2:
        x[:, 2] = 0.0
    return x


@pytest.mark.parametrize("n", [40, pytest.param(150, marks=pytest.mark.slow)])  # 3D: 40 gives two cells per axis
# (all visited), 150 the stencil
@pytest.mark.parametrize("dim", [2, 3])
def test_kernel_mc_sweep_matches_reference(dim, n):
    rng = np.random.default_rng(3)
    rel = rng.uniform(0.5, 1.5, n)
    s = hard_core_seeds(n, (1.0, 0.8, 1.0)[:dim], dim=dim, hard_core=0.35, diameters=rel, seed=1)
    scale = s.diameters[0] / rel[0]
    step = 0.3 * scale
    box3, nc, nbr, _ = _kernel_setup(dim, scale * rel.max() * 1.01, n)
    if dim == 3:
        assert (nc.min() >= 3) == (n == 150)  # both cell-visiting regimes are exercised
    x = np.zeros((n, 3))
    x[:, :dim] = s.points
    order = rng.permutation(n).astype(np.int64)
    disp = rng.uniform(-1, 1, (n, 3))
    if dim == 2:
        disp[:, 2] = 0.0
    x_ref, acc_ref = _ref_mc_sweep(x, rel, scale, 1e-9, box3, step, order, disp)
    acc = kern.hard_sphere_mc(x, box3, rel, 0.5 * scale, 1.0 + 1e-9, nc, nbr, order, disp, step)
    assert acc == acc_ref and 0 < acc < n
    np.testing.assert_allclose(x, x_ref, atol=1e-15)


@pytest.mark.parametrize("dim", [2, 3])
def test_kernel_rsa_matches_reference(dim):
    rng = np.random.default_rng(4)
    n = 40
    rel = rng.uniform(0.5, 1.5, n)
    scale = 0.12
    box3, nc, nbr, (head, nxt, cell) = _kernel_setup(dim, scale * rel.max() * (1 + 1e-9), n)
    order = np.argsort(-rel).astype(np.int64)
    cand = _random_x3(rng, 400, dim, box3)
    x = np.zeros((n, 3))
    x_ref, placed_ref, used_ref = _ref_rsa(x, order, rel, scale, 1e-9, box3, cand)
    placed, used = kern.rsa_place(x, 0, order, rel, 0.5 * scale, 1 + 1e-9, box3, nc, nbr, head, nxt, cell, cand)
    assert (placed, used) == (placed_ref, used_ref) and used > placed  # some rejections happened
    np.testing.assert_array_equal(x, x_ref)


@pytest.mark.slow
@pytest.mark.parametrize("dim", [2, 3])
def test_kernel_relax_matches_reference(dim):
    rng = np.random.default_rng(5)
    n = 30
    rel = rng.uniform(0.5, 1.5, n)
    scale = 0.15 if dim == 3 else 0.1
    box3, nc, nbr, (head, nxt, cell) = _kernel_setup(dim, scale * rel.max() * (1 + 1e-6), n)
    x = _random_x3(rng, n, dim, box3)
    x_ref, it_ref = _ref_relax(x, rel, scale, 1e-6, 1e-3, box3, 200)
    it = kern.relax_overlaps(x, rel, 0.5 * scale, 1 + 1e-6, 1e-3, box3, nc, nbr, head, nxt, cell, 200)
    assert it == it_ref and it > 0
    np.testing.assert_allclose(x, x_ref, atol=1e-9)
