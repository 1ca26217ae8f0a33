"""Numba kernels of the VCPM energy (plain arrays in, outputs preallocated and written in place).

Shapes: ``nr`` right-hand sides (load cases), ``n`` particles, ``m`` bonds, ``d`` dimensions,
``G`` volumetric cells. Every parallel loop writes only to its own slot (bond or particle), so no
``prange`` loop scatters into shared memory: per-particle sums are gathers through the incidence
lists ``inc_ptr`` / ``inc_bond`` / ``inc_end`` (bond ``b`` seen from particle ``p`` at end 0 or 1).
"""

from numba import njit, prange

from ._config import FASTMATH, PARALLEL

# One particle's or bond's entry of the kernels below, inlined into them and into the fracture
# driver's updates of a few entries (``solvers.fracture._kernels``): one loop body and summation
# order, so a recomputed entry equals the full kernel's bit for bit.


@njit(inline="always")
def cell_sums_row(p, dl, tau, w, vcell, inc_ptr, inc_bond, inc_end, out_S, out_P):
    for r in range(dl.shape[0]):
        for c in range(out_S.shape[2]):
            out_S[r, p, c] = 0.0
            out_P[r, p, c] = 0.0
        for t in range(inc_ptr[p], inc_ptr[p + 1]):
            b = inc_bond[t]
            c = vcell[b]
            out_S[r, p, c] += w[b, inc_end[t]] * dl[r, b]
            out_P[r, p, c] += tau[b, inc_end[t]] * dl[r, b]


@njit(inline="always")
def bond_gradient_row(b, dl, k, tau, w, vcell, bonds, S, P, out_g):
    i = bonds[b, 0]
    j = bonds[b, 1]
    c = vcell[b]
    for r in range(dl.shape[0]):
        out_g[r, b] = (2.0 * k[b] * dl[r, b]
                       + 0.5 * (tau[b, 0] * S[r, i, c] + w[b, 0] * P[r, i, c])
                       + 0.5 * (tau[b, 1] * S[r, j, c] + w[b, 1] * P[r, j, c]))


@njit(inline="always")
def particle_forces_row(p, g, nvec, inc_ptr, inc_bond, inc_end, out_f):
    d = nvec.shape[1]
    for r in range(g.shape[0]):
        for a in range(d):
            out_f[r, p, a] = 0.0
        for t in range(inc_ptr[p], inc_ptr[p + 1]):
            b = inc_bond[t]
            sgn = 0.5 if inc_end[t] == 0 else -0.5
            for a in range(d):
                out_f[r, p, a] += sgn * g[r, b] * nvec[b, a]


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def bond_dl(u, bonds, nvec, dl_aff, out_dl):
    """Half elongations ``out_dl[r, b] = 1/2 n_b . (u[r, j] - u[r, i]) + dl_aff[r, b]``.

    u (nr, n, d); bonds (m, 2); nvec (m, d) unit vectors; dl_aff (nr, m) (zeros for none).
    """
    nr = u.shape[0]
    m = bonds.shape[0]
    d = u.shape[2]
    for b in prange(m):
        i = bonds[b, 0]
        j = bonds[b, 1]
        for r in range(nr):
            s = 0.0
            for a in range(d):
                s += nvec[b, a] * (u[r, j, a] - u[r, i, a])
            out_dl[r, b] = 0.5 * s + dl_aff[r, b]


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def cell_sums(dl, tau, w, vcell, inc_ptr, inc_bond, inc_end, out_S, out_P):
    """Per-particle volumetric sums ``S[r,p,c] = sum w_{b,end} dl_b``, ``P[r,p,c] = sum tau_{b,end} dl_b``.

    dl (nr, m); tau, w (m, 2); vcell (m,); out_S, out_P (nr, n, G) overwritten.
    """
    n = inc_ptr.shape[0] - 1
    for p in prange(n):
        cell_sums_row(p, dl, tau, w, vcell, inc_ptr, inc_bond, inc_end, out_S, out_P)


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def bond_gradient(dl, k, tau, w, vcell, bonds, S, P, out_g):
    """``out_g[r, b] = dU/d(dl_b) = 2 k_b dl_b + sum_ends 1/2 (tau_end S_end + w_end P_end)``."""
    m = bonds.shape[0]
    for b in prange(m):
        bond_gradient_row(b, dl, k, tau, w, vcell, bonds, S, P, out_g)


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def particle_forces(g, nvec, inc_ptr, inc_bond, inc_end, out_f):
    """Forces ``out_f[r, p] = -dU/du_p`` from bond gradients g (nr, m); out_f (nr, n, d) overwritten.

    ``d(dl_b)/du_j = +n_b/2`` and ``d(dl_b)/du_i = -n_b/2``.
    """
    n = inc_ptr.shape[0] - 1
    for p in prange(n):
        particle_forces_row(p, g, nvec, inc_ptr, inc_bond, inc_end, out_f)


# The same four passes reading the constants through type tables (``lattice.tables``: ``tab[type[t]]``
# equals the per-bond value bit for bit) and unsigned indices (numba then skips its wraparound test):
# the Hessian product's kernels (``lattice.energy.Evaluator.hessian_apply``), the same arithmetic in the
# same order as the kernels above.


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def bond_dl_typed(u, bonds, ntype, ntab, out_dl):
    """:func:`bond_dl` without an affine part: ``out_dl[r, b] = 1/2 ntab[ntype[b]] . (u[r, j] - u[r, i])``."""
    d = u.shape[2]
    for b in prange(bonds.shape[0]):
        i = bonds[b, 0]
        j = bonds[b, 1]
        t = ntype[b]
        for r in range(u.shape[0]):
            s = 0.0
            for a in range(d):
                s += ntab[t, a] * (u[r, j, a] - u[r, i, a])
            out_dl[r, b] = 0.5 * s


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def cell_sums_typed(dl, ctype, ctab, cell_ptr, inc_bond, out_S, out_P):
    """:func:`cell_sums` with ``(w, tau) = ctab[ctype[t]]``, the incidences sorted by particle and
    cell (stable: each sum adds its terms in :func:`cell_sums`' order): cell ``c`` of particle ``p``
    is ``t`` in ``cell_ptr[p G + c] : cell_ptr[p G + c + 1]``, summed in registers."""
    n = out_S.shape[1]
    G = out_S.shape[2]
    for p in prange(n):
        for r in range(dl.shape[0]):
            for c in range(G):
                s = 0.0
                q = 0.0
                for t in range(cell_ptr[p * G + c], cell_ptr[p * G + c + 1]):
                    x = dl[r, inc_bond[t]]
                    k = ctype[t]
                    s += ctab[k, 0] * x
                    q += ctab[k, 1] * x
                out_S[r, p, c] = s
                out_P[r, p, c] = q


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def bond_gradient_typed(dl, ptype, ptab, pcell, bonds, S, P, out_g):
    """:func:`bond_gradient` with ``(k, tau_0, tau_1, w_0, w_1) = ptab[ptype[b]]``, cell ``pcell[ptype[b]]``."""
    for b in prange(bonds.shape[0]):
        i = bonds[b, 0]
        j = bonds[b, 1]
        t = ptype[b]
        c = pcell[t]
        for r in range(dl.shape[0]):
            out_g[r, b] = (2.0 * ptab[t, 0] * dl[r, b]
                           + 0.5 * (ptab[t, 1] * S[r, i, c] + ptab[t, 3] * P[r, i, c])
                           + 0.5 * (ptab[t, 2] * S[r, j, c] + ptab[t, 4] * P[r, j, c]))


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def particle_forces_typed(g, ftype, ntab, inc_ptr, inc_bond, inc_end, out_f):
    """:func:`particle_forces` with the unit vector ``ntab[ftype[t]]`` of incidence ``t``."""
    n = inc_ptr.shape[0] - 1
    d = ntab.shape[1]
    for p in prange(n):
        for r in range(g.shape[0]):
            for a in range(d):
                out_f[r, p, a] = 0.0
            for t in range(inc_ptr[p], inc_ptr[p + 1]):
                sg = (0.5 if inc_end[t] == 0 else -0.5) * g[r, inc_bond[t]]
                k = ftype[t]
                for a in range(d):
                    out_f[r, p, a] += sg * ntab[k, a]


@njit(cache=True, fastmath=FASTMATH)
def energies(dl, k, S, P, out_e):
    """Total energy of each load case: ``out_e[r] = sum_b k_b dl_b^2 + 1/2 sum_pc P S``."""
    nr = dl.shape[0]
    for r in range(nr):
        e = 0.0
        for b in range(dl.shape[1]):
            e += k[b] * dl[r, b] * dl[r, b]
        for p in range(S.shape[1]):
            for c in range(S.shape[2]):
                e += 0.5 * P[r, p, c] * S[r, p, c]
        out_e[r] = e
