"""Discretization error from successive resolutions (Richardson extrapolation).

A lattice model of a fixed scene at ``cells`` cells per box edge has spacing ``h = box / cells``.
Where the error comes from a layer of fixed thickness in lattice units (a staircase interface, a
disordered grain-boundary zone), its volume fraction, and so the error of any modulus, is
``e(h) = c h + o(h)``. Two resolutions ``h1 > h2`` then eliminate the first-order term:

    X_inf = X2 + (X2 - X1) h2 / (h1 - h2),

with ``|X_inf - X2|`` the error estimate of the finer run. A third resolution checks the
assumption: the observed order ``p`` of ``X(h) = X_inf + c h^p`` from three runs (1 when the
error is first order) and the change of the limit between the two pairs (an estimate of the
limit's own error).
"""

from __future__ import annotations

import numpy as np

__all__ = ["richardson", "observed_order"]


def richardson(coarse, fine, cells_coarse: int, cells_fine: int):
    """First-order Richardson limit and the error estimate of the finer value.

    Parameters
    ----------
    coarse, fine : float or array
        The quantity at the coarser and the finer resolution (arrays elementwise, e.g. ``C``).
    cells_coarse, cells_fine : int
        Cells per box edge of the two runs, ``cells_coarse < cells_fine``.

    Returns
    -------
    limit, error : float (or arrays like the inputs)
        ``fine + (fine - coarse) h2 / (h1 - h2)`` and ``|limit - fine|``.

    Raises
    ------
    ValueError
        When ``cells_coarse >= cells_fine``.

    Examples
    --------
    >>> [round(v, 12) for v in richardson(1.0 - 0.5 / 10, 1.0 - 0.5 / 20, 10, 20)]  # X = 1 - 0.5 h
    [1.0, 0.025]
    """
    if not cells_coarse < cells_fine:
        raise ValueError(f"`cells_coarse` must be smaller than `cells_fine`; got {cells_coarse} and {cells_fine}.")
    h1, h2 = 1.0 / cells_coarse, 1.0 / cells_fine
    coarse, fine = np.asarray(coarse, float), np.asarray(fine, float)
    limit = fine + (fine - coarse) * h2 / (h1 - h2)
    err = np.abs(limit - fine)
    if limit.ndim == 0:
        return float(limit), float(err)
    return limit, err


def observed_order(values, cells) -> float:
    """Order ``p`` of ``X(h) = X_inf + c h^p`` through three runs (any three resolutions).

    Solves ``(X1 - X2) / (X2 - X3) = (h1^p - h2^p) / (h2^p - h3^p)`` for ``p`` in [0.05, 8] by
    bisection; ``nan`` when the changes do not have one sign (no monotone convergence) or no
    order in that range fits.

    Examples
    --------
    >>> round(observed_order([1 + 0.3 / 12, 1 + 0.3 / 16, 1 + 0.3 / 24], [12, 16, 24]), 6)
    1.0
    """
    x = np.asarray(values, float)
    c = np.asarray(cells, float)
    if x.shape != (3,) or c.shape != (3,) or not (c[0] < c[1] < c[2]):
        raise ValueError("`observed_order` needs three values at three increasing resolutions; "
                         f"got values {x.tolist()} at cells {c.tolist()}.")
    d1, d2 = x[0] - x[1], x[1] - x[2]
    if d1 == 0.0 or d2 == 0.0 or np.sign(d1) != np.sign(d2):
        return float("nan")
    target = d1 / d2
    h = 1.0 / c

    def f(p):
        return (h[0] ** p - h[1] ** p) / (h[1] ** p - h[2] ** p) - target

    lo, hi = 0.05, 8.0
    if np.sign(f(lo)) == np.sign(f(hi)):
        return float("nan")
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if np.sign(f(mid)) == np.sign(f(lo)):
            lo = mid
        else:
            hi = mid
    return float(0.5 * (lo + hi))
