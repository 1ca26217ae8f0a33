"""Richardson extrapolation (solvers.convergence) and the polycrystal resolution study."""

import numpy as np
import pytest

import rve
from solvers.convergence import observed_order, richardson
from tests.conftest import METALS


def test_richardson_is_exact_for_a_first_order_error_and_works_elementwise():
    X = lambda c: 3.0 - 7.0 / c  # noqa: E731
    lim, err = richardson(X(12), X(24), 12, 24)
    assert lim == pytest.approx(3.0, rel=1e-14) and err == pytest.approx(7.0 / 24, rel=1e-12)
    C = np.array([[1.0, 2.0], [2.0, 5.0]])
    limC, errC = richardson(C * (1 - 0.4 / 10), C * (1 - 0.4 / 30), 10, 30)
    assert np.allclose(limC, C, rtol=1e-13) and np.allclose(errC, C * 0.4 / 30, rtol=1e-12)
    # a second-order error is not removed: the limit overshoots by a known amount
    Y = lambda c: 1.0 + 1.0 / c**2  # noqa: E731
    assert richardson(Y(10), Y(20), 10, 20)[0] == pytest.approx(1.0 - 1.0 / 200, rel=1e-12)
    with pytest.raises(ValueError, match="smaller than `cells_fine`"):
        richardson(1.0, 1.0, 24, 12)


@pytest.mark.parametrize("p", [0.5, 1.0, 2.0, 3.0])
def test_observed_order_recovers_the_exponent_at_uneven_resolutions(p):
    cells = [10, 14, 25]
    vals = [2.0 + 0.8 * c ** (-p) for c in cells]
    assert observed_order(vals, cells) == pytest.approx(p, abs=1e-9)


def test_observed_order_of_non_monotone_data_is_nan_and_bad_input_raises():
    assert np.isnan(observed_order([1.0, 0.9, 1.1], [8, 16, 32]))
    with pytest.raises(ValueError, match="three values at three increasing resolutions"):
        observed_order([1.0, 0.9], [8, 16])
    with pytest.raises(ValueError, match="three values at three increasing resolutions"):
        observed_order([1.0, 0.9, 0.8], [16, 8, 32])


@pytest.mark.slow
def test_resolution_study_columns_and_limits():
    import studies.polycrystal as sp

    p = rve.polycrystal(2, METALS["Cu"], seed=0, hard_core=0.3)
    df = sp.resolution(p, cells=(8, 4, 6), only="KG", boundaries={"compensation": "none", "lattice": "rotated"})
    assert df.cells.tolist() == [4, 6, 8]
    assert np.isnan(df.G_limit_Pa.iloc[0]) and np.isnan(df.G_limit_change_Pa.iloc[1])
    for i in (1, 2):
        c0, c1 = df.cells.iloc[i - 1], df.cells.iloc[i]
        lim, err = richardson(df.G_Pa.iloc[i - 1], df.G_Pa.iloc[i], c0, c1)
        assert df.G_limit_Pa.iloc[i] == pytest.approx(lim) and df.G_err_Pa.iloc[i] == pytest.approx(err)
    assert df.G_limit_change_Pa.iloc[2] == pytest.approx(abs(df.G_limit_Pa.iloc[2] - df.G_limit_Pa.iloc[1]))
    assert (df.gb_compensation == "none").all() and "C_Pa" not in df
    with pytest.raises(ValueError, match="at least two distinct resolutions"):
        sp.resolution(p, cells=(6, 6))


def test_extrapolation_figure_draws_the_limit_from_the_table():
    import pandas as pd

    from studies.figures import plot_extrapolation

    df = pd.DataFrame({"cells": [12, 24], "G_GPa": [90.0, 95.0], "G_limit_GPa": [np.nan, 100.0]})
    ax = plot_extrapolation(df, band=(99.0, 101.0), reference=100.0)
    pts, line = ax.lines[0], ax.lines[1]
    assert np.allclose(pts.get_xdata(), [1 / 12, 1 / 24]) and np.allclose(pts.get_ydata(), [90.0, 95.0])
    assert line.get_xdata()[0] == 0.0 and line.get_ydata()[0] == 100.0
    import matplotlib.pyplot as plt

    plt.close(ax.figure)
