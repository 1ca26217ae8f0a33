"""Periodic helpers: rve.periodic (numpy) and the numba twins in rve._hardsphere_kernels."""

import numpy as np
import pytest

from rve.periodic import min_image, wrap


def test_wrap_hand_cases_and_rounding_guard():
    box = np.array([1.0, 2.0])
    x = np.array([[-0.25, 4.5], [1.0, -2.0], [-1e-20, 2.0 - 1e-17]])
    y = wrap(x, box)
    # -1e-20 + 1 rounds to exactly 1.0: the guard maps it to 0, never to the box edge itself
    np.testing.assert_array_equal(y, [[0.75, 0.5], [0.0, 0.0], [0.0, 0.0]])
    assert np.all((y >= 0.0) & (y < box))


def test_wrap_is_periodic_and_in_range(rng):
    box = np.array([1.0, 0.3, 7.0])
    x = rng.uniform(-20, 20, (2000, 3))
    y = wrap(x, box)
    assert np.all((y >= 0.0) & (y < box))
    k = np.rint((x - y) / box)  # x - y is an integer number of box lengths
    np.testing.assert_allclose(x - y, k * box, atol=1e-13)


def test_min_image_is_the_shortest_image(rng):
    box = np.array([1.0, 2.5])
    d = rng.uniform(-6, 6, (500, 2))
    m = min_image(d, box)
    # brute force over the images d + k L, k in -8..8
    k = np.arange(-8, 9)
    cand = d[:, :, None] + k[None, None, :] * box[None, :, None]
    best = np.take_along_axis(cand, np.abs(cand).argmin(axis=2)[..., None], axis=2)[..., 0]
    np.testing.assert_allclose(np.abs(m), np.abs(best), atol=1e-12)
    assert np.all(np.abs(m) <= 0.5 * box + 1e-15)


def test_min_image_keeps_ties_and_is_odd():
    np.testing.assert_array_equal(min_image([0.5, -0.5, 1.5], 1.0), [0.5, -0.5, -0.5])
    d = np.array([0.3, 0.7, -0.9, 2.2])
    np.testing.assert_array_equal(min_image(-d, 1.0), -min_image(d, 1.0))


@pytest.mark.parametrize("box", [0.0, -1.0, np.inf, [1.0, 0.0]])
def test_bad_box_is_refused(box):
    with pytest.raises(ValueError, match="`box` must hold finite edge lengths > 0"):
        wrap([0.1, 0.2], box)
    with pytest.raises(ValueError, match="`box` must hold finite edge lengths > 0"):
        min_image([0.1, 0.2], box)
