"""Numba kernels of the solvers (plain arrays; outputs written in place)."""

import numpy as np
from numba import njit, prange

from lattice._config import FASTMATH, PARALLEL


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def block_apply(Kinv, F, out):
    """``out[r, q, :] = Kinv[q] @ F[r, q, :]`` for complex blocks Kinv (nq, c, c), F (nr, nq, c)."""
    nr, nq, c = F.shape
    for q in prange(nq):
        for r in range(nr):
            for i in range(c):
                s = 0j
                for j in range(c):
                    s += Kinv[q, i, j] * F[r, q, j]
                out[r, q, i] = s


# Row bodies of the CG vector kernels, inlined into a parallel kernel (one thread per row, for
# batches) and a serial one (one row: a parallel region per call costs more than the row itself,
# 12-16 ms each on the loaded 2-core machine against 0.03 ms for the row); same bits either way.


@njit(inline="always")
def _dot_row(A, B, r):
    s = 0.0
    for i in range(A.shape[1]):
        s += A[r, i] * B[r, i]
    return s


@njit(inline="always")
def _cg_step_row(U, R, P, AP, a, r):
    s = 0.0
    for i in range(U.shape[1]):
        U[r, i] += a * P[r, i]
        v = R[r, i] - a * AP[r, i]
        R[r, i] = v
        s += v * v
    return s


@njit(inline="always")
def _direction_row(P, Z, b, r):
    for i in range(P.shape[1]):
        P[r, i] = Z[r, i] + b * P[r, i]


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def dot_rows(A, B, out):
    """``out[r] = sum_i A[r, i] B[r, i]`` for (nr, N) arrays; one thread per row (deterministic)."""
    for r in prange(A.shape[0]):
        out[r] = _dot_row(A, B, r)


@njit(cache=True, fastmath=FASTMATH)
def dot_rows_serial(A, B, out):
    """:func:`dot_rows` on one thread (the same bits)."""
    for r in range(A.shape[0]):
        out[r] = _dot_row(A, B, r)


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def cg_step(U, R, P, AP, alpha, out_res2):
    """``U += alpha P``, ``R -= alpha AP`` and ``out_res2[r] = |R[r]|^2``, row-wise in place."""
    for r in prange(U.shape[0]):
        out_res2[r] = _cg_step_row(U, R, P, AP, alpha[r], r)


@njit(cache=True, fastmath=FASTMATH)
def cg_step_serial(U, R, P, AP, alpha, out_res2):
    """:func:`cg_step` on one thread (the same bits)."""
    for r in range(U.shape[0]):
        out_res2[r] = _cg_step_row(U, R, P, AP, alpha[r], r)


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def direction_update(P, Z, beta):
    """``P = Z + beta P`` row-wise in place."""
    for r in prange(P.shape[0]):
        _direction_row(P, Z, beta[r], r)


@njit(cache=True, fastmath=FASTMATH)
def direction_update_serial(P, Z, beta):
    """:func:`direction_update` on one thread (the same bits)."""
    for r in range(P.shape[0]):
        _direction_row(P, Z, beta[r], r)


@njit(cache=True, fastmath=FASTMATH)
def gauss_seidel_block(indptr, indices, data, X, B, start, stop, step):
    """One Gauss-Seidel sweep over rows ``range(start, stop, step)`` of the CSR matrix, in place.

    ``X``, ``B`` are C-ordered (N, nr) blocks: every column is relaxed exactly as a single-vector
    sweep would relax it (``x_i = (b_i - sum_{j != i} a_ij x_j) / a_ii``), but the matrix row is read
    once for all ``nr`` columns. Sequential by construction (Gauss-Seidel order).
    """
    nr = X.shape[1]
    acc = np.empty(nr)
    for i in range(start, stop, step):
        diag = 0.0
        for r in range(nr):
            acc[r] = B[i, r]
        for t in range(indptr[i], indptr[i + 1]):
            j = indices[t]
            a = data[t]
            if j == i:
                diag += a
            else:
                for r in range(nr):
                    acc[r] -= a * X[j, r]
        if diag != 0.0:
            for r in range(nr):
                X[i, r] = acc[r] / diag


@njit(cache=True)
def _row_neighbours(p, inc_ptr, inc_bond, inc_end, bonds, keep_id, buf):
    """Sorted unique kept block columns of block row ``p`` (itself and its bond partners) in ``buf``."""
    c = 0
    buf[c] = keep_id[p]
    c += 1
    for t in range(inc_ptr[p], inc_ptr[p + 1]):
        q = bonds[inc_bond[t], 1 - inc_end[t]]
        if keep_id[q] >= 0:
            buf[c] = keep_id[q]
            c += 1
    s = np.sort(buf[:c])
    u = 0
    for a in range(c):
        if a == 0 or s[a] != s[a - 1]:
            buf[u] = s[a]
            u += 1
    return u


@njit(cache=True, parallel=PARALLEL)
def pair_block_counts(inc_ptr, inc_bond, inc_end, bonds, keep, keep_id, max_deg, out_count):
    """Number of 3x3 (or 2x2) blocks in each kept block row of ``B^T diag(h) B``."""
    rows = keep.shape[0]
    for r in prange(rows):
        buf = np.empty(max_deg + 1, dtype=np.int64)
        out_count[r] = _row_neighbours(keep[r], inc_ptr, inc_bond, inc_end, bonds, keep_id, buf)


@njit(cache=True, parallel=PARALLEL)
def pair_block_fill(inc_ptr, inc_bond, inc_end, bonds, nvec, h, keep, keep_id, max_deg, indptr, indices, data):
    """Blocks of ``A = B^T diag(h) B`` (``B``: bond -> half elongation) for the kept particles.

    Bond ``b = (i, j)`` adds ``h_b / 4 n n^T`` to blocks (i, i) and (j, j) and ``-h_b / 4 n n^T`` to
    (i, j) and (j, i); fixed particles (``keep_id < 0``) are dropped. Each row sums its bonds in
    incidence order, which is the bond order, so the matrix is exactly symmetric.
    """
    rows = keep.shape[0]
    d = nvec.shape[1]
    for r in prange(rows):
        p = keep[r]
        buf = np.empty(max_deg + 1, dtype=np.int64)
        u = _row_neighbours(p, inc_ptr, inc_bond, inc_end, bonds, keep_id, buf)
        s = indptr[r]
        for a in range(u):
            indices[s + a] = buf[a]
            for x in range(d):
                for y in range(d):
                    data[s + a, x, y] = 0.0
        for t in range(inc_ptr[p], inc_ptr[p + 1]):
            b = inc_bond[t]
            q = bonds[b, 1 - inc_end[t]]
            c = 0.25 * h[b]
            # the diagonal block
            lo = 0
            while indices[s + lo] != r:
                lo += 1
            for x in range(d):
                for y in range(d):
                    data[s + lo, x, y] += c * (nvec[b, x] * nvec[b, y])
            if keep_id[q] >= 0:
                col = 0
                while indices[s + col] != keep_id[q]:
                    col += 1
                for x in range(d):
                    for y in range(d):
                        data[s + col, x, y] -= c * (nvec[b, x] * nvec[b, y])



#: ``pair_matvec``'s other end of an incidence whose particle is held (zero displacement).
HELD = 2**32 - 1


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def pair_matvec(X, tab, ty, q_inc, inc_ptr, keep, out):
    """``out = A X`` for the auxiliary matrix ``A = B^T diag(h) B`` on the kept particles' DOFs
    (``solvers.grain_preconditioner.auxiliary_matrix``), matrix-free, one pass over the incidences.

    X, out (N, nr) C-ordered, N = keep.size * d, d = 2 or 3 (out overwritten); per incidence ``t`` of
    particle ``keep[k]``: ``(h, n) = tab[ty[t]]`` the lumped bond diagonal and the bond's unit vector
    (``lattice.tables``), ``q_inc[t]`` (uint32) the kept index of the bond's other end, ``HELD`` for a
    held particle (zero displacement). Each bond adds ``-h/4 n (n . (x_other - x_p))`` to its ends,
    the block rows of ``A``.
    """
    d = tab.shape[1] - 1
    for k in prange(keep.shape[0]):
        p = keep[k]
        for r in range(X.shape[1]):
            x0 = X[d * k, r]
            x1 = X[d * k + 1, r]
            x2 = X[d * k + 2, r] if d == 3 else 0.0
            f0 = 0.0
            f1 = 0.0
            f2 = 0.0
            for t in range(inc_ptr[p], inc_ptr[p + 1]):
                q = q_inc[t]
                y0, y1, y2 = -x0, -x1, -x2
                if q != HELD:
                    y0 += X[d * q, r]
                    y1 += X[d * q + 1, r]
                    if d == 3:
                        y2 += X[d * q + 2, r]
                s = ty[t]
                n0 = tab[s, 1]
                n1 = tab[s, 2]
                n2 = tab[s, 3] if d == 3 else 0.0
                c = tab[s, 0] * (n0 * y0 + n1 * y1 + n2 * y2)
                f0 += c * n0
                f1 += c * n1
                f2 += c * n2
            out[d * k, r] = -0.25 * f0
            out[d * k + 1, r] = -0.25 * f1
            if d == 3:
                out[d * k + 2, r] = -0.25 * f2
