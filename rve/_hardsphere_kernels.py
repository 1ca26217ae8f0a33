"""Numba kernels for hard-sphere configurations (private; wrappers in ``rve.voronoi``, ``rve.packing``).

One module serves both generators: the hard-core seeds of Voronoi polycrystals (random sequential
addition, collective overlap relaxation, Monte Carlo sweeps) and the sphere packings of particle
composites (soft-sphere FIRE, Monte Carlo, voxelization). They share the cell lists, the periodic
helpers, the contact rule and the one hard-sphere Monte Carlo move kernel :func:`hard_sphere_mc`.
(Keeping everything in one file also keeps numba's on-disk cache honest: a cached kernel is
recompiled when its own file changes, not when a kernel it calls from another file does.)

Embedding
    Every kernel works in 3D on plain arrays: ``x`` (n, 3) float64 with coordinates in
    ``[0, box[a])``, ``box`` (3,) float64, ``nc`` (3,) int64 cells per axis. Discs (2D) are
    embedded with ``x[:, 2] = 0``, a dummy third edge (1), ``nc[2] = 1`` and zero z-moves, so the
    z-distance is always 0 and one code path serves both dimensions.

Contact rule (one physics for both generators)
    Particles ``i`` and ``j`` overlap when their minimum-image distance satisfies

        r_ij < sigma_ij,      sigma_ij = scale * (rad_i + rad_j) * inflate,

    evaluated in this order. The Voronoi seeds pass relative core diameters ``rel`` with
    ``scale = s / 2`` (``s`` the current size factor) and ``inflate = 1 + tol``, a relative margin
    that keeps the final cores strictly apart in floating point; the packing passes hard-core
    radii with ``scale = 1`` and ``inflate = 1 + 1e-9``.

Periodicity
    :func:`wrap` is ``v mod L`` in ``[0, L)`` with the rounding guard of ``rve.periodic.wrap``
    (the same result for ``-L <= v <= 2 L``, which covers every displaced coordinate here). :func:`min_image` takes differences of wrapped coordinates
    (``|d| < 1.5 L``) and returns ``d - L`` above ``L/2``, ``d + L`` below ``-L/2``; it picks the
    same image as ``rve.periodic.min_image`` except within rounding of the tie ``|d| = L/2``,
    where both images are equally short.

Cell lists
    Singly linked lists: ``head[c]`` is the first particle of cell ``c``, ``nxt[i]`` the next one
    and ``cell[i]`` the cell of ``i``, with ``c = (c0 nc1 + c1) nc2 + c2``. The caller chooses a
    grid whose cells are at least as wide as the largest ``sigma_ij``; then every partner of a
    particle lies in the cells of :func:`neighbour_cells`: per axis the particle's cell and its
    two periodic neighbours, or every cell of the axis (in ascending order) when it has fewer than
    three, so that no cell, and hence no pair, is visited twice in small boxes.

Randomness is never drawn here: moves and candidates arrive as arrays drawn by the wrappers from
``numpy.random.default_rng(seed)``. Kernels write in place and return counts or status codes; the
wrappers raise. Every kernel has a loop-based reference twin in ``tests/rve/test_voronoi.py``,
``tests/rve/test_packing.py``, ``tests/rve/test_periodic.py`` or
``tests/rve/test_hardsphere_kernels.py``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = [
    "RELAX_CONVERGED",
    "RELAX_MAX_STEPS",
    "RELAX_JAMMED",
    "wrap",
    "wrap_positions",
    "min_image",
    "cell_index",
    "neighbour_cells",
    "build_cells",
    "overlaps_any",
    "hard_sphere_mc",
    "rsa_place",
    "relax_overlaps",
    "soft_forces",
    "fire_relax",
    "voxelize",
]

RELAX_CONVERGED = 0
RELAX_MAX_STEPS = 1
RELAX_JAMMED = 2


# --------------------------------------------------------------------------------------------
# periodic helpers and cell lists
# --------------------------------------------------------------------------------------------


@njit(cache=True)
def wrap(v, L):
    """``v mod L`` in ``[0, L)``, equal to ``rve.periodic.wrap`` for ``-L <= v <= 2 L``.

    ``v - L floor(v / L)`` is several times cheaper than ``fmod``; the two guards repair its
    rounding cases (``v / L`` rounding up to an integer leaves a tiny negative remainder, a tiny
    negative ``v`` gives ``L`` itself), after which it is ``np.mod`` bit for bit in that range,
    which is all the kernels need (a move or relaxation step is shorter than a box length).
    """
    y = v - L * np.floor(v / L)
    if y < 0.0:
        y += L
    if y >= L:
        y = 0.0
    return y


@njit(cache=True)
def wrap_positions(x, box):
    """Wrap every coordinate of ``x`` (n, 3) into ``[0, box)`` in place."""
    for i in range(x.shape[0]):
        for a in range(3):
            x[i, a] = wrap(x[i, a], box[a])


@njit(cache=True)
def min_image(d, L):
    """Minimum image of a difference of two wrapped coordinates (``|d| < 1.5 L``)."""
    if d > 0.5 * L:
        return d - L
    if d < -0.5 * L:
        return d + L
    return d


@njit(cache=True)
def cell_index(p0, p1, p2, box, nc):
    """Flat index of the cell holding the point ``(p0, p1, p2)`` (clamped to the grid)."""
    c0 = min(max(int(p0 / box[0] * nc[0]), 0), nc[0] - 1)
    c1 = min(max(int(p1 / box[1] * nc[1]), 0), nc[1] - 1)
    c2 = min(max(int(p2 / box[2] * nc[2]), 0), nc[2] - 1)
    return (c0 * nc[1] + c1) * nc[2] + c2


@njit(cache=True)
def _axis_cells(c, n, out):
    """Cells to visit along one axis around cell ``c`` of ``n``; returns how many (<= 3)."""
    if n < 3:
        for k in range(n):
            out[k] = k
        return n
    out[0] = (c - 1) % n
    out[1] = c
    out[2] = (c + 1) % n
    return 3


@njit(cache=True)
def neighbour_cells(nc):
    """Table ``nbr`` (prod(nc), m) int64: row ``c`` lists the distinct cells around cell ``c``.

    ``m = prod(min(nc[a], 3))``; the order is the nested loop over the per-axis cells of
    :func:`_axis_cells` (x outermost), which fixes the order in which sums over neighbours are
    accumulated.
    """
    m = 1
    for a in range(3):
        m *= min(nc[a], 3)
    nbr = np.empty((nc[0] * nc[1] * nc[2], m), dtype=np.int64)
    ax = np.empty(3, np.int64)
    ay = np.empty(3, np.int64)
    az = np.empty(3, np.int64)
    for c0 in range(nc[0]):
        na = _axis_cells(c0, nc[0], ax)
        for c1 in range(nc[1]):
            nb = _axis_cells(c1, nc[1], ay)
            for c2 in range(nc[2]):
                nz = _axis_cells(c2, nc[2], az)
                c = (c0 * nc[1] + c1) * nc[2] + c2
                k = 0
                for a in range(na):
                    for b in range(nb):
                        for e in range(nz):
                            nbr[c, k] = (ax[a] * nc[1] + ay[b]) * nc[2] + az[e]
                            k += 1
    return nbr


@njit(cache=True)
def _push(i, c, head, nxt, cell):
    nxt[i] = head[c]
    head[c] = i
    cell[i] = c


@njit(cache=True)
def _move(i, c_new, head, nxt, cell):
    """Relink particle ``i`` from its cell to ``c_new`` (no-op if unchanged)."""
    c_old = cell[i]
    if c_new == c_old:
        return
    if head[c_old] == i:
        head[c_old] = nxt[i]
    else:
        k = head[c_old]
        while nxt[k] != i:
            k = nxt[k]
        nxt[k] = nxt[i]
    _push(i, c_new, head, nxt, cell)


@njit(cache=True)
def build_cells(x, box, nc, head, nxt, cell):
    """Fill the cell list of all particles of ``x`` (n, 3): writes ``head``, ``nxt``, ``cell``."""
    head[:] = -1
    for i in range(x.shape[0]):
        _push(i, cell_index(x[i, 0], x[i, 1], x[i, 2], box, nc), head, nxt, cell)


@njit(cache=True)
def overlaps_any(i, p0, p1, p2, x, rad, scale, inflate, box, nc, nbr, head, nxt):
    """True when particle ``i`` placed at ``p`` overlaps a listed particle ``j != i``.

    Overlap: ``r_ij < scale * (rad_i + rad_j) * inflate`` (module docstring), ``x[j]`` being the
    current position of every particle in the cell list.
    """
    c = cell_index(p0, p1, p2, box, nc)
    for m in range(nbr.shape[1]):
        j = head[nbr[c, m]]
        while j >= 0:
            if j != i:
                dx = min_image(p0 - x[j, 0], box[0])
                dy = min_image(p1 - x[j, 1], box[1])
                dz = min_image(p2 - x[j, 2], box[2])
                s = scale * (rad[i] + rad[j]) * inflate
                if dx * dx + dy * dy + dz * dz < s * s:
                    return True
            j = nxt[j]
    return False


# --------------------------------------------------------------------------------------------
# hard-sphere moves (both generators)
# --------------------------------------------------------------------------------------------


@njit(cache=True)
def hard_sphere_mc(x, box, rad, scale, inflate, nc, nbr, idx, disp, step):
    """Hard-sphere Metropolis moves: particle ``idx[m]`` tries ``x += step * disp[m]``.

    ``rad`` (n,) with ``scale``, ``inflate`` give the contact rule; ``idx`` (m,) int64 and
    ``disp`` (m, 3) (entries in [-1, 1], zero z in 2D) are drawn by the caller: a permutation for
    a sweep in random order, or random indices. A move is accepted iff it creates no overlap (the
    input must be overlap free, so it stays so). The cell list (grid ``nc``, table ``nbr``) is
    built from ``x`` at the start and kept current on every accepted move, so its cells only
    need to be as wide as the largest contact distance. ``x`` is updated in place and stays
    wrapped. Returns the number of accepted moves.
    """
    n = x.shape[0]
    head = np.empty(nc[0] * nc[1] * nc[2], dtype=np.int64)
    nxt = np.empty(n, dtype=np.int64)
    cell = np.empty(n, dtype=np.int64)
    build_cells(x, box, nc, head, nxt, cell)
    p = np.empty(3)
    accepted = 0
    for m in range(idx.shape[0]):
        i = idx[m]
        for a in range(3):
            p[a] = wrap(x[i, a] + step * disp[m, a], box[a])
        if overlaps_any(i, p[0], p[1], p[2], x, rad, scale, inflate, box, nc, nbr, head, nxt):
            continue
        accepted += 1
        _move(i, cell_index(p[0], p[1], p[2], box, nc), head, nxt, cell)
        for a in range(3):
            x[i, a] = p[a]
    return accepted


# --------------------------------------------------------------------------------------------
# Voronoi seeds: random sequential addition and collective overlap relaxation
# --------------------------------------------------------------------------------------------


@njit(cache=True)
def rsa_place(x, n_placed, order, rad, scale, inflate, box, nc, nbr, head, nxt, cell, candidates):
    """Random sequential addition: insert particles ``order[n_placed:]`` one by one.

    Each candidate position (rows of ``candidates`` (m, 3), consumed in order) is accepted when it
    overlaps no placed particle; a rejected candidate is discarded and the same particle tries the
    next one. ``x`` (n, 3) receives the accepted positions at the particle's own index; the cell
    list of the placed particles (``head``, ``nxt``, ``cell``; empty: ``head = -1``) is extended
    in place. Returns (new ``n_placed``, candidates used).
    """
    n = order.shape[0]
    used = 0
    m = candidates.shape[0]
    while n_placed < n and used < m:
        i = order[n_placed]
        p0, p1, p2 = candidates[used, 0], candidates[used, 1], candidates[used, 2]
        used += 1
        if not overlaps_any(i, p0, p1, p2, x, rad, scale, inflate, box, nc, nbr, head, nxt):
            x[i, 0] = p0
            x[i, 1] = p1
            x[i, 2] = p2
            _push(i, cell_index(p0, p1, p2, box, nc), head, nxt, cell)
            n_placed += 1
    return n_placed, used


@njit(cache=True)
def relax_overlaps(x, rad, scale, inflate, overshoot, box, nc, nbr, head, nxt, cell, max_iter):
    """Remove core overlaps by collective rearrangement; returns iterations used or -1.

    Each iteration rebuilds the cell list, then moves every particle by the sum over its
    overlapping neighbours of half the overlap ``d_ij * (1 + overshoot) - r_ij`` along the pair
    axis, ``d_ij = scale * (rad_i + rad_j) * inflate`` (a Jacobi step of steepest descent on the
    harmonic overlap energy). It stops when no pair overlaps at ``d_ij`` and returns the number
    of moving iterations (0 when the input had no overlap), or -1 after ``max_iter`` iterations.
    ``x`` (n, 3) is updated in place and wrapped into [0, box). Coinciding centres are pushed
    apart along x.
    """
    n = x.shape[0]
    disp = np.zeros((n, 3))
    for it in range(max_iter + 1):
        build_cells(x, box, nc, head, nxt, cell)
        disp[:, :] = 0.0
        n_over = 0
        for i in range(n):
            for m in range(nbr.shape[1]):
                j = head[nbr[cell[i], m]]
                while j >= 0:
                    if j != i:
                        dx = min_image(x[i, 0] - x[j, 0], box[0])
                        dy = min_image(x[i, 1] - x[j, 1], box[1])
                        dz = min_image(x[i, 2] - x[j, 2], box[2])
                        dij = scale * (rad[i] + rad[j]) * inflate
                        r2 = dx * dx + dy * dy + dz * dz
                        if r2 < dij * dij:
                            n_over += 1
                            r = np.sqrt(r2)
                            if r > 0.0:
                                # overshoot slightly so that rounding cannot leave a pair stuck
                                # exactly at contact
                                f = 0.5 * (dij * (1.0 + overshoot) - r) / r
                                disp[i, 0] += f * dx
                                disp[i, 1] += f * dy
                                disp[i, 2] += f * dz
                            else:
                                disp[i, 0] += 0.5 * dij if i < j else -0.5 * dij
                    j = nxt[j]
        if n_over == 0:
            return it
        if it == max_iter:
            break
        for i in range(n):
            for a in range(3):
                x[i, a] = wrap(x[i, a] + disp[i, a], box[a])
    return -1


# --------------------------------------------------------------------------------------------
# sphere packings: soft-sphere FIRE and voxelization
# --------------------------------------------------------------------------------------------


@njit(cache=True)
def soft_forces(x, box, rad, nc, nbr, check_scale, head, nxt, cell, out_f):
    """Harmonic overlap energy ``U = sum_{d < s} 0.5 (1 - d/s)**2`` with ``s = rad_i + rad_j``.

    Writes the forces ``-dU/dx`` into ``out_f`` (n, 3) and rebuilds the cell list in ``head``,
    ``nxt``, ``cell``. Returns ``(energy, n_close, fmax)`` where ``n_close`` counts the pairs with
    ``d < check_scale * s`` and ``fmax`` is the largest force component.
    """
    n = x.shape[0]
    build_cells(x, box, nc, head, nxt, cell)
    out_f[:, :] = 0.0
    energy = 0.0
    n_close = 0
    for i in range(n):
        for m in range(nbr.shape[1]):
            j = head[nbr[cell[i], m]]
            while j >= 0:
                if j > i:
                    dx = min_image(x[j, 0] - x[i, 0], box[0])
                    dy = min_image(x[j, 1] - x[i, 1], box[1])
                    dz = min_image(x[j, 2] - x[i, 2], box[2])
                    r2 = dx * dx + dy * dy + dz * dz
                    s = rad[i] + rad[j]
                    if r2 < s * s:
                        r = np.sqrt(r2)
                        ov = 1.0 - r / s
                        energy += 0.5 * ov * ov
                        if r < check_scale * s:
                            n_close += 1
                        if r > 0.0:
                            fm = ov / (s * r)
                            out_f[i, 0] -= fm * dx
                            out_f[i, 1] -= fm * dy
                            out_f[i, 2] -= fm * dz
                            out_f[j, 0] += fm * dx
                            out_f[j, 1] += fm * dy
                            out_f[j, 2] += fm * dz
                j = nxt[j]
    fmax = 0.0
    for i in range(n):
        for a in range(3):
            v = abs(out_f[i, a])
            if v > fmax:
                fmax = v
    return energy, n_close, fmax


@njit(cache=True)
def fire_relax(x, box, rad, nc, nbr, check_scale, max_steps, dt0, dt_max, ftol, out_stats):
    """FIRE minimisation of the harmonic overlap energy (Bitzek et al. 2006), unit masses.

    ``x`` (n, 3) is relaxed in place (kept wrapped into the box); ``rad`` (n,) are the soft radii.
    Stops as soon as no pair is closer than ``check_scale * (rad_i + rad_j)`` (status 0), when the
    largest force component drops below ``ftol`` with pairs still too close (jammed, status 2) or
    after ``max_steps`` steps (status 1). Writes ``[steps, energy, n_close, fmax]`` into
    ``out_stats`` (4,) and returns the status.
    """
    n = x.shape[0]
    head = np.empty(nc[0] * nc[1] * nc[2], dtype=np.int64)
    nxt = np.empty(n, dtype=np.int64)
    cell = np.empty(n, dtype=np.int64)
    f = np.zeros((n, 3))
    v = np.zeros((n, 3))
    alpha0 = 0.1
    alpha = alpha0
    dt = dt0
    npos = 0
    status = RELAX_MAX_STEPS
    energy = 0.0
    n_close = 0
    fmax = 0.0
    step = 0
    while step < max_steps:
        energy, n_close, fmax = soft_forces(x, box, rad, nc, nbr, check_scale, head, nxt, cell, f)
        if n_close == 0:
            status = RELAX_CONVERGED
            break
        if fmax < ftol:
            status = RELAX_JAMMED
            break
        power = 0.0
        vv = 0.0
        ff = 0.0
        for i in range(n):
            for a in range(3):
                power += f[i, a] * v[i, a]
                vv += v[i, a] * v[i, a]
                ff += f[i, a] * f[i, a]
        if power > 0.0:
            mix = alpha * np.sqrt(vv / ff)
            for i in range(n):
                for a in range(3):
                    v[i, a] = (1.0 - alpha) * v[i, a] + mix * f[i, a]
            if npos > 5:
                dt = min(dt * 1.1, dt_max)
                alpha *= 0.99
            npos += 1
        else:
            dt *= 0.5
            alpha = alpha0
            npos = 0
            v[:, :] = 0.0
        for i in range(n):
            for a in range(3):
                v[i, a] += dt * f[i, a]
                x[i, a] += dt * v[i, a]
        wrap_positions(x, box)
        step += 1
    out_stats[0] = step
    out_stats[1] = energy
    out_stats[2] = n_close
    out_stats[3] = fmax
    return status


@njit(cache=True)
def voxelize(centers, radii, labels, box, shape, dim, out):
    """Paint spheres into ``out`` (shape[0], shape[1], shape[2]) int32, periodically.

    Voxel ``(i, j, k)`` has its centre at ``((i + 0.5) h0, (j + 0.5) h1, (k + 0.5) h2)`` with
    ``h = box / shape`` and gets ``labels[s]`` when that centre lies in the closed ball ``s``. For
    ``dim == 2`` only the z-layer 0 exists and the z-distance is ignored. Later spheres overwrite
    earlier ones where they overlap. Writes into ``out`` in place.
    """
    h0 = box[0] / shape[0]
    h1 = box[1] / shape[1]
    h2 = box[2] / shape[2]
    for s in range(centers.shape[0]):
        R = radii[s]
        R2 = R * R
        c0 = centers[s, 0]
        c1 = centers[s, 1]
        c2 = centers[s, 2]
        lo0 = int(np.ceil((c0 - R) / h0 - 0.5))
        hi0 = int(np.floor((c0 + R) / h0 - 0.5))
        lo1 = int(np.ceil((c1 - R) / h1 - 0.5))
        hi1 = int(np.floor((c1 + R) / h1 - 0.5))
        if dim == 2:
            lo2 = 0
            hi2 = 0
        else:
            lo2 = int(np.ceil((c2 - R) / h2 - 0.5))
            hi2 = int(np.floor((c2 + R) / h2 - 0.5))
        for i in range(lo0, hi0 + 1):
            dx = (i + 0.5) * h0 - c0
            ii = i % shape[0]
            for j in range(lo1, hi1 + 1):
                dy = (j + 0.5) * h1 - c1
                jj = j % shape[1]
                rxy = dx * dx + dy * dy
                if rxy > R2:
                    continue
                for k in range(lo2, hi2 + 1):
                    if dim == 2:
                        dz = 0.0
                    else:
                        dz = (k + 0.5) * h2 - c2
                    if rxy + dz * dz <= R2:
                        out[ii, jj, k % shape[2]] = labels[s]
