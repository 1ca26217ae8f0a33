"""Numba kernels of explicit dynamics with bond breaking (``solvers.dynamics``): plain arrays, written in place.

:func:`verlet_steps` advances ``nsteps`` velocity Verlet steps in one call. Each step is five
parallel passes; each pass writes only its own slot (bond or particle) and per-particle sums are
gathers through the incidence lists, as in ``lattice._kernels``, so results do not depend on the
thread count:

1. particles: half kick and drift ``v += dt/2 a``, ``u += dt v`` (a kinematic DOF takes its
   prescribed velocity, or the velocity that reaches its prescribed displacement);
2. bonds: half elongations ``dl_b = 1/2 n_b . (u_j - u_i)``; a bond at or past its stretch
   threshold (``crit`` in units of ``dl``, > 0, so only bonds in tension) breaks here
   (``broken_at[b]`` = the step) and carries nothing from this step on;
3. particles: volumetric sums ``S[p, c] = sum w dl``, ``P[p, c] = sum tau dl``;
4. bonds: gradients ``g_b = 2 k dl + 1/2 sum_ends (tau S + w P)``; a bond at or past its force
   threshold (``crit`` in units of ``g`` = twice the bond force) breaks here: its force is dropped
   from this step on (its elongation stayed in this step's volumetric sums);
5. particles: forces ``f = -dU/du``, acceleration ``a = (f + f_ext) / m - c v``, second half
   kick; a velocity DOF takes its prescribed end-of-step velocity.

Packed arguments (one tuple per concept):

* ``topo = (bonds (m, 2), nvec (m, d), inc_ptr (n+1,), inc_bond, inc_end (2m,), vcell (m,))``
* ``params = (k (m,), tau (m, 2), w (m, 2), crit (m,), minv (n,))``; ``measure`` -1 none, 0 stretch, 1 force
* ``state = (u, v, acc, fint (n, d), broken_at (m,) int64, -1 intact)``, all updated
* ``bc = (dof_bc (n, d) int64 index of the DOF's condition or -1, kind (nb,) int64, val_mid, val_end
  (nsteps, nb))``: kind 0 velocity (``val_mid`` at the mid-step, ``val_end`` at its end), 1
  displacement (``val_mid`` the displacement at the step's end), 2 force per particle (``val_end``)
* ``buf = (dl (m,), S, P (n, G), g (m,))``, overwritten
"""

from numba import njit, prange

from lattice._config import FASTMATH, PARALLEL

VELOCITY, DISPLACEMENT, FORCE = 0, 1, 2


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def _drift(u, v, acc, dof_bc, kind, val_mid, s, dt):
    n, d = u.shape
    for p in prange(n):
        for a in range(d):
            c = dof_bc[p, a]
            if c >= 0 and kind[c] == VELOCITY:
                vh = val_mid[s, c]
            elif c >= 0 and kind[c] == DISPLACEMENT:
                vh = (val_mid[s, c] - u[p, a]) / dt
            else:
                vh = v[p, a] + 0.5 * dt * acc[p, a]
            v[p, a] = vh
            u[p, a] += dt * vh


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def _elongations(u, bonds, nvec, crit, broken_at, dl, check, stamp):
    m = bonds.shape[0]
    d = u.shape[1]
    nb = 0
    for b in prange(m):
        if broken_at[b] >= 0:
            dl[b] = 0.0
            continue
        i = bonds[b, 0]
        j = bonds[b, 1]
        x = 0.0
        for a in range(d):
            x += nvec[b, a] * (u[j, a] - u[i, a])
        x *= 0.5
        if check and x >= crit[b]:
            broken_at[b] = stamp
            dl[b] = 0.0
            nb += 1
        else:
            dl[b] = x
    return nb


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def _cell_sums(dl, tau, w, vcell, inc_ptr, inc_bond, inc_end, S, P):
    n = inc_ptr.shape[0] - 1
    G = S.shape[1]
    for p in prange(n):
        for c in range(G):
            S[p, c] = 0.0
            P[p, c] = 0.0
        for t in range(inc_ptr[p], inc_ptr[p + 1]):
            b = inc_bond[t]
            c = vcell[b]
            S[p, c] += w[b, inc_end[t]] * dl[b]
            P[p, c] += tau[b, inc_end[t]] * dl[b]


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def _gradients(dl, k, tau, w, vcell, bonds, S, P, crit, broken_at, g, check, stamp):
    m = bonds.shape[0]
    nb = 0
    for b in prange(m):
        if broken_at[b] >= 0 and broken_at[b] != stamp:
            g[b] = 0.0
            continue
        i = bonds[b, 0]
        j = bonds[b, 1]
        c = vcell[b]
        x = (2.0 * k[b] * dl[b] + 0.5 * (tau[b, 0] * S[i, c] + w[b, 0] * P[i, c])
             + 0.5 * (tau[b, 1] * S[j, c] + w[b, 1] * P[j, c]))
        if broken_at[b] == stamp:  # broken by stretch in this step's elongation pass
            g[b] = 0.0
        elif check and x >= crit[b]:
            broken_at[b] = stamp
            g[b] = 0.0
            nb += 1
        else:
            g[b] = x
    return nb


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def _kick(g, nvec, inc_ptr, inc_bond, inc_end, minv, v, acc, fint, dof_bc, kind, val_end, s, dt, damping):
    n, d = v.shape
    for p in prange(n):
        for a in range(d):
            fint[p, a] = 0.0
        for t in range(inc_ptr[p], inc_ptr[p + 1]):
            b = inc_bond[t]
            sgn = 0.5 if inc_end[t] == 0 else -0.5
            for a in range(d):
                fint[p, a] += sgn * g[b] * nvec[b, a]
        for a in range(d):
            c = dof_bc[p, a]
            f = fint[p, a]
            if c >= 0 and kind[c] == FORCE:
                f += val_end[s, c]
            acc[p, a] = f * minv[p] - damping * v[p, a]
            if c >= 0 and kind[c] == VELOCITY:
                v[p, a] = val_end[s, c]
            elif c < 0 or kind[c] == FORCE:
                v[p, a] += 0.5 * dt * acc[p, a]


@njit(cache=True, fastmath=FASTMATH)
def verlet_steps(topo, params, state, bc, buf, measure, dt, damping, step0, nsteps):
    """Advance ``nsteps`` steps from step ``step0`` (module docstring); returns the bonds broken."""
    bonds, nvec, inc_ptr, inc_bond, inc_end, vcell = topo
    k, tau, w, crit, minv = params
    u, v, acc, fint, broken_at = state
    dof_bc, kind, val_mid, val_end = bc
    dl, S, P, g = buf
    total = 0
    for s in range(nsteps):
        stamp = step0 + s + 1
        _drift(u, v, acc, dof_bc, kind, val_mid, s, dt)
        total += _elongations(u, bonds, nvec, crit, broken_at, dl, measure == 0, stamp)
        _cell_sums(dl, tau, w, vcell, inc_ptr, inc_bond, inc_end, S, P)
        total += _gradients(dl, k, tau, w, vcell, bonds, S, P, crit, broken_at, g, measure == 1, stamp)
        _kick(g, nvec, inc_ptr, inc_bond, inc_end, minv, v, acc, fint, dof_bc, kind, val_end, s, dt, damping)
    return total


@njit(cache=True, fastmath=FASTMATH)
def forces(topo, params, u, broken_at, fint, buf):
    """Internal forces ``fint`` (n, d) at ``u`` without breaking; ``buf`` holds dl, S, P, g after it."""
    bonds, nvec, inc_ptr, inc_bond, inc_end, vcell = topo
    k, tau, w, crit, minv = params
    dl, S, P, g = buf
    _elongations(u, bonds, nvec, crit, broken_at, dl, False, -2)
    _cell_sums(dl, tau, w, vcell, inc_ptr, inc_bond, inc_end, S, P)
    _gradients(dl, k, tau, w, vcell, bonds, S, P, crit, broken_at, g, False, -2)
    n, d = u.shape
    for p in range(n):
        for a in range(d):
            fint[p, a] = 0.0
        for t in range(inc_ptr[p], inc_ptr[p + 1]):
            b = inc_bond[t]
            sgn = 0.5 if inc_end[t] == 0 else -0.5
            for a in range(d):
                fint[p, a] += sgn * g[b] * nvec[b, a]


@njit(cache=True, fastmath=FASTMATH)
def strain_energy(k, dl, S, P):
    """``U = sum_b k_b dl_b^2 + 1/2 sum_pc P S`` [J] of the buffers of the last evaluation."""
    e = 0.0
    for b in range(dl.shape[0]):
        e += k[b] * dl[b] * dl[b]
    for p in range(S.shape[0]):
        for c in range(S.shape[1]):
            e += 0.5 * P[p, c] * S[p, c]
    return e
