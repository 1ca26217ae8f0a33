"""Shared cell-list machinery of rve._hardsphere_kernels against brute force.

The generator kernels (RSA, relaxation, Monte Carlo, FIRE) have their loop-based twins in
test_voronoi.py and test_packing.py; this file checks the pieces they share.
"""

import itertools

import numpy as np
import pytest

from rve import _hardsphere_kernels as k


@pytest.mark.parametrize("nc", [(1, 1, 1), (2, 1, 1), (2, 2, 1), (3, 2, 1), (4, 5, 1), (3, 3, 3), (2, 4, 5)])
def test_neighbour_table_lists_each_adjacent_cell_once(nc):
    nc = np.array(nc, dtype=np.int64)
    nbr = k.neighbour_cells(nc)
    assert nbr.shape == (int(np.prod(nc)), int(np.prod(np.minimum(nc, 3))))
    for c0, c1, c2 in itertools.product(*(range(n) for n in nc)):
        # brute force: every cell whose index differs by -1, 0, +1 (periodically) along each axis
        want = {
            ((c0 + a) % nc[0] * nc[1] + (c1 + b) % nc[1]) * nc[2] + (c2 + e) % nc[2]
            for a, b, e in itertools.product((-1, 0, 1), repeat=3)
        }
        row = nbr[(c0 * nc[1] + c1) * nc[2] + c2]
        assert len(set(row.tolist())) == row.size  # no cell (hence no pair) visited twice
        assert set(row.tolist()) == want


def test_cell_index_is_the_floor_of_the_scaled_position_and_clamped():
    box = np.array([1.0, 2.0, 1.0])
    nc = np.array([4, 3, 1], dtype=np.int64)
    assert k.cell_index(0.0, 0.0, 0.0, box, nc) == 0
    assert k.cell_index(0.26, 0.7, 0.0, box, nc) == (1 * 3 + 1) * 1 + 0
    assert k.cell_index(1.0, 2.0, 0.9, box, nc) == (3 * 3 + 2) * 1 + 0  # the edge is clamped in
    assert k.cell_index(-1e-18, 0.0, 0.0, box, nc) == 0


def test_build_cells_lists_every_particle_in_its_cell(rng):
    box = np.array([1.0, 1.5, 0.8])
    nc = np.array([3, 4, 2], dtype=np.int64)
    x = rng.random((200, 3)) * box
    head, nxt, cell = np.empty(24, np.int64), np.empty(200, np.int64), np.empty(200, np.int64)
    k.build_cells(x, box, nc, head, nxt, cell)
    expect = (np.floor(x / box * nc).astype(np.int64) @ np.array([nc[1] * nc[2], nc[2], 1]))
    np.testing.assert_array_equal(cell, expect)
    for c in range(24):
        members, j = [], head[c]
        while j >= 0:
            members.append(j)
            j = nxt[j]
        assert sorted(members) == np.flatnonzero(expect == c).tolist()


@pytest.mark.parametrize("dim", [2, 3])
def test_monte_carlo_does_not_depend_on_the_cell_grid(dim):
    """The overlap test is exact, so any valid grid (one cell, two, or the finest) gives the same moves."""
    rng = np.random.default_rng(11)
    n = 120
    box = np.array([6.0, 5.0, 4.0 if dim == 3 else 1.0])
    rad = rng.uniform(0.12, 0.2, n)
    # an overlap-free start: a coarse lattice
    per = int(np.ceil(n ** (1.0 / dim))) + 1
    sites = np.array(list(itertools.product(*(range(per) for _ in range(dim)))))[:n]
    x = np.zeros((n, 3))
    x[:, :dim] = (sites + 0.5) * box[:dim] / per
    d = x[:, None, :] - x[None, :, :]
    d -= box * np.rint(d / box)
    r = np.linalg.norm(d, axis=-1) + np.eye(n) * 1e9
    assert np.all(r >= rad[:, None] + rad[None, :])
    m = 4000
    idx = rng.integers(0, n, m).astype(np.int64)
    disp = np.zeros((m, 3))
    disp[:, :dim] = rng.uniform(-1, 1, (m, dim))
    results = []
    width = 2 * rad.max()
    step = 0.3 if dim == 2 else 0.8
    for nc in ([1, 1, 1], [2, 2, 2], np.floor(box / width)):
        nc = np.array(nc, dtype=np.int64)
        if dim == 2:
            nc[2] = 1
        y = x.copy()
        acc = k.hard_sphere_mc(y, box, rad, 1.0, 1.0, nc, k.neighbour_cells(nc), idx, disp, step)
        results.append((acc, y))
    assert 0.2 * m < results[0][0] < 0.9 * m
    for acc, y in results[1:]:
        assert acc == results[0][0]
        np.testing.assert_array_equal(y, results[0][1])
