"""Numba kernels of the ellipsoid and capped-cylinder packer (private; the wrapper is ``rve.ellipsoids``).

Shapes
    Every inclusion ``i`` is described at unit scale by its *exclusion shape* (the physical shape,
    enlarged by the wrapper's gap rule), and the packer scales it by a factor ``s``:

    * kind 0, ellipsoid: ``E_i = R_i diag(a_i**2) R_i^T`` (the inverse of the quadratic form, so
      that ``x^T E_i^-1 x <= 1`` is the body centred at 0); at scale ``s`` it is ``s**2 E_i``;
    * kind 1, capped cylinder (spherocylinder): unit axis ``p_i``, half-length ``h_i`` of the
      core segment and radius ``rad_i``; at scale ``s`` both times ``s``.

    For an ellipsoid ``(p, h, rad)`` describe a *bounding* capped cylinder (axis along the longest
    semi-axis ``a_l``, ``h = a_l``, ``rad`` = the middle semi-axis: it contains the cylinder
    ``|x.p| <= a_l``, ``|x - (x.p) p| <= a_m``, which contains the ellipsoid), a cheap exact
    "apart" test before the contact function.

    ``bound_i`` is the radius of the bounding sphere and ``inner_i`` that of the inscribed sphere
    (both at unit scale).

Contact rules (exact)
    Ellipsoids: the Perram-Wertheim contact function
    ``F(A, B) = max_{0 <= lam <= 1} lam (1 - lam) r^T [(1 - lam) E_A + lam E_B]^-1 r``
    (``r`` the minimum-image centre difference) is < 1 when the bodies overlap, 1 at contact and
    > 1 when they are apart; scaling both bodies by ``s`` divides it by ``s**2`` (Perram and
    Wertheim 1985). The function of ``lam`` is concave; its maximum is found by bisection on the
    derivative ``f'(lam) = (1 - 2 lam) r.y - lam (1 - lam) y^T (E_B - E_A) y``, ``y = G^-1 r``
    (50 halvings: ``lam`` to 1e-15). A separation test stops as soon as some ``f(lam) >= 1``.
    Capped cylinders: they overlap when the distance between the core segments is below
    ``s (rad_i + rad_j)``; the segment distance is the closest-point algorithm of Ericson (2005,
    section 5.1.9), exact up to rounding.

Periodicity
    Pairs are taken by the minimum image: the wrapper guarantees ``2 bound_max + skin`` below
    half the smallest box edge, so that no body meets a second image of another (or its own).

Growth
    During packing every shape has its own scale ``sc_i <= 1`` (1 = its final size) and grows
    when its neighbours leave room (:func:`mc_sweep`); the pair tests take the two scales.

Randomness is drawn by the wrapper and passed in (``moves``, ``order``); kernels write in place
and return counts. Loop-based twins of the contact tests live in ``tests/rve/test_ellipsoids.py``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["pw_contact", "segment_distance", "pair_overlaps", "pair_scale", "mc_sweep", "contact_scale"]

_BISECTIONS = 50


@njit(cache=True)
def _min_image(d, box):
    out = np.empty(3)
    for a in range(3):
        v = d[a]
        L = box[a]
        v -= L * np.floor(v / L + 0.5)
        out[a] = v
    return out


@njit(cache=True)
def _solve3(G, r):
    """y = G^-1 r for a symmetric positive definite 3x3 G (cofactors)."""
    c00 = G[1, 1] * G[2, 2] - G[1, 2] * G[2, 1]
    c01 = G[1, 2] * G[2, 0] - G[1, 0] * G[2, 2]
    c02 = G[1, 0] * G[2, 1] - G[1, 1] * G[2, 0]
    c11 = G[0, 0] * G[2, 2] - G[0, 2] * G[2, 0]
    c12 = G[0, 1] * G[2, 0] - G[0, 0] * G[2, 1]
    c22 = G[0, 0] * G[1, 1] - G[0, 1] * G[1, 0]
    det = G[0, 0] * c00 + G[0, 1] * c01 + G[0, 2] * c02
    y = np.empty(3)
    y[0] = (c00 * r[0] + c01 * r[1] + c02 * r[2]) / det
    y[1] = (c01 * r[0] + c11 * r[1] + c12 * r[2]) / det
    y[2] = (c02 * r[0] + c12 * r[1] + c22 * r[2]) / det
    return y


@njit(cache=True)
def pw_contact(r, Ea, Eb, stop_above):
    """Perram-Wertheim ``F`` of ellipsoids ``Ea``, ``Eb`` (3, 3) at centre difference ``r`` (3,).

    Returns the maximum over ``lam`` of ``f(lam) = lam (1 - lam) r^T G^-1 r``. With a finite
    ``stop_above`` it returns early: the first value ``>= stop_above`` met (then ``F >= stop_above``),
    or an upper bound of ``F`` below ``stop_above`` (then ``F < stop_above``). The bound is the
    tangent at the bracket's lower end, ``f(lo) + f'(lo) (hi - lo)``, valid because ``f`` is concave.
    """
    D = Eb - Ea
    lo, hi = 0.0, 1.0
    f_lo, d_lo = 0.0, np.inf  # f and f' at the bracket's lower end (none yet)
    best = 0.0
    G = np.empty((3, 3))
    for _ in range(_BISECTIONS):
        lam = 0.5 * (lo + hi)
        for a in range(3):
            for b in range(3):
                G[a, b] = Ea[a, b] + lam * D[a, b]
        y = _solve3(G, r)
        ry = r[0] * y[0] + r[1] * y[1] + r[2] * y[2]
        f = lam * (1.0 - lam) * ry
        if f > best:
            best = f
            if best >= stop_above:
                return best
        yDy = 0.0
        for a in range(3):
            for b in range(3):
                yDy += y[a] * D[a, b] * y[b]
        df = (1.0 - 2.0 * lam) * ry - lam * (1.0 - lam) * yDy
        if df > 0.0:
            lo, f_lo, d_lo = lam, f, df
        else:
            hi = lam
        if stop_above < np.inf and d_lo < np.inf and f_lo + d_lo * (hi - lo) < stop_above:
            return f_lo + d_lo * (hi - lo)
    return best


@njit(cache=True)
def segment_distance(r, p, hp, q, hq):
    """Distance between segments ``c1 + t p`` (|t| <= hp) and ``c2 + u q`` (|u| <= hq), ``r = c2 - c1``.

    ``p`` and ``q`` are unit vectors (Ericson 2005, closest points of two segments).
    """
    b = p[0] * q[0] + p[1] * q[1] + p[2] * q[2]
    c = p[0] * r[0] + p[1] * r[1] + p[2] * r[2]
    f = q[0] * r[0] + q[1] * r[1] + q[2] * r[2]
    den = 1.0 - b * b
    t = (c - b * f) / den if den > 1e-14 else 0.0
    t = min(max(t, -hp), hp)
    u = b * t - f
    if u < -hq or u > hq:
        u = min(max(u, -hq), hq)
        t = min(max(b * u + c, -hp), hp)
    s = 0.0
    for a in range(3):
        d = r[a] + u * q[a] - t * p[a]
        s += d * d
    return np.sqrt(s)


@njit(cache=True)
def pair_overlaps(kind, r, i, j, si, sj, E, p, h, rad, bound, inner):
    """True when exclusion shapes ``i`` (at scale ``si``) and ``j`` (``sj``) at centre difference ``r`` overlap."""
    d2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
    reach = si * bound[i] + sj * bound[j]
    if d2 >= reach * reach:
        return False
    core = si * inner[i] + sj * inner[j]
    if d2 < core * core:
        return True
    apart = segment_distance(r, p[i], si * h[i], p[j], sj * h[j]) >= si * rad[i] + sj * rad[j]
    if kind == 1 or apart:  # an ellipsoid lies inside its bounding capped cylinder (p, h, rad)
        return not apart
    return pw_contact(r, (si * si) * E[i], (sj * sj) * E[j], 1.0) < 1.0


@njit(cache=True)
def pair_scale(kind, r, i, j, s, E, p, h, rad):
    """Factor ``k`` by which both shapes (now at scale ``s``) may grow before they touch.

    Ellipsoids: ``sqrt(F) / s`` exactly. Capped cylinders: the conservative
    ``(d + s (h_i + h_j)) / (s (h_i + h_j + rad_i + rad_j))`` (the segments move by at most
    ``(k - 1) s h`` each when scaled about their centres).
    """
    if kind == 1:
        d = segment_distance(r, p[i], s * h[i], p[j], s * h[j])
        hh = h[i] + h[j]
        return (d + s * hh) / (s * (hh + rad[i] + rad[j]))
    return np.sqrt(pw_contact(r, E[i], E[j], np.inf)) / s


@njit(cache=True)
def contact_scale(kind, x, box, s, E, p, h, rad, pairs, cap):
    """Smallest :func:`pair_scale` over ``pairs`` (m, 2), at most ``cap``."""
    k = cap
    for m in range(pairs.shape[0]):
        i = pairs[m, 0]
        j = pairs[m, 1]
        r = _min_image(x[j] - x[i], box)
        v = pair_scale(kind, r, i, j, s, E, p, h, rad)
        if v < k:
            k = v
    return k


@njit(cache=True)
def _blocked(kind, x, box, i, pos, si, sc, E, p, h, rad, bound, inner, nbr_ptr, nbr_idx):
    """True when shape ``i`` at ``pos`` and scale ``si`` overlaps a neighbour of its list."""
    for q in range(nbr_ptr[i], nbr_ptr[i + 1]):
        j = nbr_idx[q]
        r = _min_image(x[j] - pos, box)
        if pair_overlaps(kind, r, i, j, si, sc[j], E, p, h, rad, bound, inner):
            return True
    return False


@njit(cache=True)
def mc_sweep(kind, x, box, sc, grow, E, p, h, rad, bound, inner, nbr_ptr, nbr_idx, x_ref, max_shift, order, moves):
    """Hard-body Monte Carlo with growth; updates ``x`` (n, 3), ``sc`` and ``grow`` (n,) in place.

    Move ``m`` works on shape ``i = order[m]``: if ``sc[i] < 1`` it first tries the scale
    ``min(1, sc[i] (1 + grow[i]))`` in place (accepted: ``grow[i]`` doubles, at most 0.5; refused:
    it halves, at least 1e-9), then the displacement ``moves[m]``. A trial is refused when the
    shape would overlap a neighbour of the list (CSR ``nbr_ptr``, ``nbr_idx``) or, for a
    displacement, leave the ball of radius ``max_shift`` around ``x_ref`` (its position when the
    list was built, which keeps the list valid). Returns the number of accepted displacements.
    """
    accepted = 0
    trial = np.empty(3)
    for m in range(order.shape[0]):
        i = order[m]
        if sc[i] < 1.0:
            t = min(1.0, sc[i] * (1.0 + grow[i]))
            if _blocked(kind, x, box, i, x[i], t, sc, E, p, h, rad, bound, inner, nbr_ptr, nbr_idx):
                grow[i] = max(0.5 * grow[i], 1e-9)
            else:
                sc[i] = t
                grow[i] = min(2.0 * grow[i], 0.5)
        for a in range(3):
            v = x[i, a] + moves[m, a]
            trial[a] = v - box[a] * np.floor(v / box[a])
        dr = _min_image(trial - x_ref[i], box)
        if dr[0] * dr[0] + dr[1] * dr[1] + dr[2] * dr[2] > max_shift * max_shift:
            continue
        if not _blocked(kind, x, box, i, trial, sc[i], sc, E, p, h, rad, bound, inner, nbr_ptr, nbr_idx):
            for a in range(3):
                x[i, a] = trial[a]
            accepted += 1
    return accepted
