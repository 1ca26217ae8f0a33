"""Graph kernels: connected components of the bond graph and whether each wraps around the box."""

import numpy as np
from numba import njit, prange

from ._config import PARALLEL


@njit(cache=True)
def _components(n, bi, bj, bs, comp, wraps_out, offset, ptr, nbr, sft):
    """Breadth-first search over the bond graph with unwrapped offsets.

    A component *wraps* when some bond closes a loop whose periodic shifts do not cancel, i.e. the
    cluster is connected to its own periodic image and can carry a macroscopic strain.
    ``comp`` (n,), ``offset`` (n, d) and ``wraps_out`` (n,) are written in place; returns the
    number of components.
    """
    d = bs.shape[1]
    for p in range(n):
        comp[p] = -1
    queue = np.empty(n, dtype=np.int64)
    nc = 0
    for root in range(n):
        if comp[root] >= 0:
            continue
        comp[root] = nc
        for a in range(d):
            offset[root, a] = 0
        wraps_out[nc] = False
        head = 0
        tail = 0
        queue[tail] = root
        tail += 1
        while head < tail:
            p = queue[head]
            head += 1
            for t in range(ptr[p], ptr[p + 1]):
                q = nbr[t]
                if comp[q] < 0:
                    comp[q] = nc
                    for a in range(d):
                        offset[q, a] = offset[p, a] + sft[t, a]
                    queue[tail] = q
                    tail += 1
                else:
                    for a in range(d):
                        if offset[q, a] != offset[p, a] + sft[t, a]:
                            wraps_out[nc] = True
        nc += 1
    return nc


def components(n, bi, bj, bs):
    """Component id of each of ``n`` nodes and a per-node-indexable ``wraps`` flag per component."""
    bi = np.ascontiguousarray(bi, dtype=np.int64)
    bj = np.ascontiguousarray(bj, dtype=np.int64)
    bs = np.ascontiguousarray(bs, dtype=np.int64)
    d = bs.shape[1]
    src = np.concatenate([bi, bj])
    dst = np.concatenate([bj, bi])
    sft = np.concatenate([bs, -bs])
    order = np.argsort(src, kind="stable")
    nbr = np.ascontiguousarray(dst[order])
    sft = np.ascontiguousarray(sft[order])
    ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(src, minlength=n), out=ptr[1:])
    comp = np.empty(n, dtype=np.int64)
    offset = np.zeros((n, d), dtype=np.int64)
    wraps = np.zeros(n, dtype=np.bool_)
    nc = _components(n, bi, bj, bs, comp, wraps, offset, ptr, nbr, sft)
    return comp, wraps[:nc]


@njit(cache=True, parallel=PARALLEL)
def star_openness(particles, inc_ptr, inc_bond, inc_end, nvec, dirs, out):
    """``out[i] = min over dirs v of max over bonds b at p of (n_b . v)``, ``p = particles[i]``
    (``n_b`` pointing away from ``p``).

    Negative or zero: every bond of ``p`` lies in a closed half-space (``p`` sits on the face of a
    gap); small: the star barely surrounds ``p``. ``dirs`` samples the unit sphere (or circle).
    """
    d = nvec.shape[1]
    for i in prange(particles.shape[0]):
        p = particles[i]
        best = np.inf
        for s in range(dirs.shape[0]):
            mx = -np.inf
            for t in range(inc_ptr[p], inc_ptr[p + 1]):
                b = inc_bond[t]
                sg = 1.0 if inc_end[t] == 0 else -1.0
                dot = 0.0
                for a in range(d):
                    dot += sg * nvec[b, a] * dirs[s, a]
                if dot > mx:
                    mx = dot
            if mx < best:
                best = mx
        out[i] = best

