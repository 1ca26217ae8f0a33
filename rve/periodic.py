"""Periodic box helpers: wrapping into the box and the minimum-image convention (numpy).

A periodic box ``[0, L_1) x ... x [0, L_d)`` identifies ``x`` with ``x + k L`` (``k`` integer)
along every axis. The two helpers here are the one numpy source of that convention in the
package; the numba kernels use the scalar twins ``wrap`` and ``min_image`` of
``rve._hardsphere_kernels``, which follow the same rules (tested against these):

    wrap(x)      = x mod L                   in [0, L)
    min_image(d) = d - L rint(d / L)         in [-L/2, L/2]

``x mod L`` is ``np.mod``: the remainder ``fmod(x, L)`` is exact, and a negative remainder gets
``L`` added. That addition can round up to exactly ``L`` for a tiny negative ``x`` (``x = -1e-20``,
``L = 1`` gives ``-1e-20 + 1 == 1.0``), so :func:`wrap` maps that case to 0: its result always lies
in ``[0, L)``, never on ``L`` itself, which the box-membership checks and the cell lookups rely on.

:func:`min_image` gives the shortest periodic image of a difference vector; it is exact for any
``d``. At a tie ``|d| = L/2`` both images are equally short and ``d`` is kept (``rint`` rounds half
to even, so ``rint(+-0.5) = 0``).

Examples
--------
>>> wrap([-0.25, 1.5, -1e-20], 1.0)
array([0.75, 0.5 , 0.  ])
>>> min_image([0.9, -0.7, 0.5], 1.0)
array([-0.1,  0.3,  0.5])
"""

from __future__ import annotations

import numpy as np

__all__ = ["wrap", "min_image"]


def _as_box(box) -> np.ndarray:
    b = np.asarray(box, dtype=np.float64)
    if not np.all(np.isfinite(b)) or np.any(b <= 0.0):
        raise ValueError(f"`box` must hold finite edge lengths > 0; got {b.tolist()}.")
    return b


def wrap(x, box) -> np.ndarray:
    """Coordinates mapped into the periodic box ``[0, box)``.

    Parameters
    ----------
    x : array_like
        Coordinates [m], any shape broadcasting against ``box`` (e.g. (n, dim) with a (dim,) box).
    box : float or array_like
        Box edge lengths [m], > 0.

    Returns
    -------
    float64 ndarray
        ``x mod box``, every entry in ``[0, box)`` (the rounding case ``== box`` is mapped to 0).
    """
    b = _as_box(box)
    y = np.mod(np.asarray(x, dtype=np.float64), b)
    return np.where(y >= b, 0.0, y)


def min_image(d, box) -> np.ndarray:
    """Shortest periodic image of difference vectors, ``d - box * rint(d / box)``.

    Parameters
    ----------
    d : array_like
        Differences of coordinates [m], any shape broadcasting against ``box``.
    box : float or array_like
        Box edge lengths [m], > 0.

    Returns
    -------
    float64 ndarray
        Entries in ``[-box/2, box/2]``; ``d`` itself at the tie ``|d| = box/2``.
    """
    b = _as_box(box)
    d = np.asarray(d, dtype=np.float64)
    return d - b * np.rint(d / b)
