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


# ---------------------------------------------------------------------------------------------
# the numba twins used inside the hard-sphere kernels


def _kernel_wrap_all(x, L):
    from rve import _hardsphere_kernels as k

    return np.array([k.wrap(float(v), L) for v in x])


def test_kernel_wrap_equals_numpy_wrap_bitwise(rng):
    L = 0.7
    # the kernels wrap coordinates displaced by less than a box length: [-L, 2L]
    below_2L = np.nextafter(2 * L, 0.0)
    x = np.concatenate([rng.uniform(-L, 2 * L, 2000), [-1e-20, -0.0, 0.0, L, -L, 2 * L, L - 1e-17, -5e-17, below_2L]])
    got = _kernel_wrap_all(x, L)
    ref = wrap(x, L)
    assert got.tobytes() == ref.tobytes()
    assert np.all((got >= 0.0) & (got < L))


def test_kernel_wrap_positions_in_place(rng):
    from rve import _hardsphere_kernels as k

    box = np.array([1.0, 2.0, 0.5])
    x = rng.uniform(-2, 3, (50, 3))
    ref = wrap(x, box)
    k.wrap_positions(x, box)
    np.testing.assert_array_equal(x, ref)


def test_kernel_min_image_matches_numpy_away_from_ties(rng):
    from rve import _hardsphere_kernels as k

    L = 1.3
    a, b = rng.uniform(0, L, 2000), rng.uniform(0, L, 2000)  # differences of wrapped coordinates
    d = np.concatenate([a - b, [1.4 * L, -1.4 * L]])
    keep = np.abs(np.abs(d) - 0.5 * L) > 1e-12
    got = np.array([k.min_image(float(v), L) for v in d[keep]])
    np.testing.assert_array_equal(got, min_image(d[keep], L))
    assert k.min_image(0.5 * L, L) == 0.5 * L and k.min_image(-0.5 * L, L) == -0.5 * L  # ties keep d
