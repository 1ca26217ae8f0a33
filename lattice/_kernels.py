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


# The Hessian product's two particle passes over per-incidence copies of the bond data (``x_inc[t] =
# x[inc_bond[t], inc_end[t]]``, read in order instead of gathered through ``inc_bond``): the same
# arithmetic in the same order as ``cell_sums`` and ``particle_forces`` (the same bits), 1.6-2.6
# times faster on bcc with 3 shells (``lattice.energy.Evaluator.hessian_apply``).


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def cell_sums_incident(dl, w_inc, tau_inc, cell_inc, inc_ptr, inc_bond, out_S, out_P):
    """:func:`cell_sums` from per-incidence ``w_inc``, ``tau_inc``, ``cell_inc`` (2 m,); out_S, out_P
    (nr, n, G) overwritten."""
    n = inc_ptr.shape[0] - 1
    for p in prange(n):
        for r in range(dl.shape[0]):
            for c in range(out_S.shape[2]):
                out_S[r, p, c] = 0.0
                out_P[r, p, c] = 0.0
            for t in range(inc_ptr[p], inc_ptr[p + 1]):
                x = dl[r, inc_bond[t]]
                c = cell_inc[t]
                out_S[r, p, c] += w_inc[t] * x
                out_P[r, p, c] += tau_inc[t] * x


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def particle_forces_incident(g, nvec_inc, inc_ptr, inc_bond, inc_end, out_f):
    """:func:`particle_forces` from per-incidence unit vectors ``nvec_inc`` (2 m, d); out_f (nr, n, d)
    overwritten."""
    n = inc_ptr.shape[0] - 1
    d = nvec_inc.shape[1]
    for p in prange(n):
        for r in range(g.shape[0]):
            for a in range(d):
                out_f[r, p, a] = 0.0
            for t in range(inc_ptr[p], inc_ptr[p + 1]):
                sg = (0.5 if inc_end[t] == 0 else -0.5) * g[r, inc_bond[t]]
                for a in range(d):
                    out_f[r, p, a] += sg * nvec_inc[t, a]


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
