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

Pass 1 of the next step runs inside pass 5 (a particle's drift reads only its own state), so a
call of ``n`` steps makes ``4 n + 1`` passes. Measured on the bcc block of 500,094 particles, 2
shells, one thread (``benchmarks/bench_dynamics.py``, BENCHMARKS.md): the passes cost 3-4.5 ns
per incidence entry each; a particle-centric variant (each particle computing its entries'
elongations and gradients from the displacements, two passes per step, particles along a Morton
curve) did more arithmetic per bond and was slower (1.3x), as was folding pass 2 into pass 3.

Packed arguments (one tuple per concept):

* ``topo = (bonds (m, 2), btype (m,), btab (Tb, 10), vcell (m,), inc_ptr (n+1,), cell_ptr (n G + 1,),
  inc_bond, inc_type (2m,), etab (Te, 5))``: the bonds' constants by type, one row per distinct
  set (a lattice has a few: one per bond direction and shell), ``btab[r] = (n (3, 0 in 2D), 2k,
  tau_0, w_0, tau_1, w_1, crit, L)`` with ``crit`` the threshold in kernel units and ``L`` the
  bond length; the incidence lists sorted by particle, then by volumetric cell (particle ``p``,
  cell ``c``: entries ``cell_ptr[p G + c] .. cell_ptr[p G + c + 1]``), each entry's constants by
  type, ``etab[r] = (+-n / 2 (3), w, tau of the entry's end)``. Indices are unsigned (numba then
  skips its negative-index tests) and the type tables small, so that a step streams a few bytes
  per bond besides the gathers; the values are the model's, bit for bit.
* ``params = (k (m,), A (m, nv) affine rows of a macroscopic strain (nv = 0 without one), minv (n,))``;
  ``measure`` -1 none, 0 stretch (linear, ``crit`` in units of ``dl``), 1 force (``crit`` in
  units of ``g``), 2 finite stretch (``crit = ((1 + alpha)^2 - 1) L^2``, pass 2)
* ``state = (u, v, acc, fint (n, d), broken_at (m,) int64, -1 intact)``, all updated
* ``bc = (dof_bc (n, d) int64 index of the DOF's condition or -1, kind (nb,) int64, val_mid, val_end
  (nsteps, nb), e_end (nsteps, nv) the macroscopic strain at each step's end)``: kind 0 velocity
  (``val_mid`` at the mid-step, ``val_end`` at its end), 1 displacement (``val_mid`` the
  displacement at the step's end), 2 force per particle (``val_end``)
* ``buf = (dl (m,), SP (n, G, 2), g (m,))``, overwritten; ``SP[..., 0] = S``, ``SP[..., 1] = P``
  side by side (one cache line per gather in the gradient pass)
"""

import numpy as np
from numba import njit, prange

from lattice._config import FASTMATH, PARALLEL

VELOCITY, DISPLACEMENT, FORCE = 0, 1, 2
#: Columns of ``btab`` after the direction (0..2): 2k, tau_0, w_0, tau_1, w_1, threshold, length.
_B_K2, _B_T0, _B_W0, _B_T1, _B_W1, _B_CRIT, _B_L = range(3, 10)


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
def _elongations(u, bonds, btype, btab, A, e, broken_at, dl, check, stamp):
    """Half elongations ``1/2 n.(u_j - u_i) + A_b . e`` (``A`` (m, nv): affine rows of a macroscopic
    strain ``e`` (nv,); nv = 0 without one); ``check`` 1 breaks at ``dl >= crit``, 2 at the finite
    stretch ``|d + du| / |d| - 1 >= alpha``, i.e. ``4 dl L + |du|^2 >= crit = ((1 + alpha)^2 - 1) L^2``."""
    m = bonds.shape[0]
    d = u.shape[1]
    nv = e.shape[0]
    nb = 0
    for bs in prange(m):
        b = np.uint64(bs)  # unsigned indices: no wraparound test
        if broken_at[b] >= 0:
            dl[b] = 0.0
            continue
        i = bonds[b, 0]
        j = bonds[b, 1]
        r = btype[b]
        du = u[j, 0] - u[i, 0]
        x = 0.0
        x += btab[r, 0] * du
        q = du * du
        du = u[j, 1] - u[i, 1]
        x += btab[r, 1] * du
        q += du * du
        if d == 3:
            du = u[j, 2] - u[i, 2]
            x += btab[r, 2] * du
            q += du * du
        x *= 0.5
        for k in range(nv):
            x += A[b, k] * e[k]
        crit = btab[r, _B_CRIT]
        if (check == 1 and x >= crit) or (check == 2 and 4.0 * x * btab[r, _B_L] + q >= crit):
            broken_at[b] = stamp
            dl[b] = 0.0
            nb += 1
        else:
            dl[b] = x
    return nb


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def _cell_sums(dl, cell_ptr, inc_bond, inc_type, etab, SP):
    n, G = SP.shape[0], SP.shape[1]
    for p in prange(n):
        for c in range(G):
            s0 = 0.0
            s1 = 0.0
            for t in range(np.uint64(cell_ptr[p * G + c]), np.uint64(cell_ptr[p * G + c + 1])):
                x = dl[inc_bond[t]]
                r = inc_type[t]
                s0 += etab[r, 3] * x
                s1 += etab[r, 4] * x
            SP[p, c, 0] = s0
            SP[p, c, 1] = s1


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def _gradients(dl, btype, btab, vcell, bonds, SP, broken_at, g, check, stamp):
    m = bonds.shape[0]
    nb = 0
    for bs in prange(m):
        b = np.uint64(bs)
        if broken_at[b] >= 0 and broken_at[b] != stamp:
            g[b] = 0.0
            continue
        i = bonds[b, 0]
        j = bonds[b, 1]
        c = vcell[b]
        r = btype[b]
        x = (btab[r, _B_K2] * dl[b] + 0.5 * (btab[r, _B_T0] * SP[i, c, 0] + btab[r, _B_W0] * SP[i, c, 1])
             + 0.5 * (btab[r, _B_T1] * SP[j, c, 0] + btab[r, _B_W1] * SP[j, c, 1]))
        if broken_at[b] == stamp:  # broken by stretch in this step's elongation pass
            g[b] = 0.0
        elif check and x >= btab[r, _B_CRIT]:
            broken_at[b] = stamp
            g[b] = 0.0
            nb += 1
        else:
            g[b] = x
    return nb


@njit(cache=True, fastmath=FASTMATH)
def _gather_force(g, inc_ptr, inc_bond, inc_type, etab, fint, p):
    """``fint[p] = sum_t g[inc_bond[t]] inc_n[t]`` over the incidence of ``p`` (accumulated in registers)."""
    f0 = 0.0
    f1 = 0.0
    f2 = 0.0
    if fint.shape[1] == 3:
        for t in range(inc_ptr[p], inc_ptr[p + 1]):
            x = g[inc_bond[t]]
            f0 += x * etab[inc_type[t], 0]
            f1 += x * etab[inc_type[t], 1]
            f2 += x * etab[inc_type[t], 2]
        fint[p, 2] = f2
    else:
        for t in range(inc_ptr[p], inc_ptr[p + 1]):
            x = g[inc_bond[t]]
            f0 += x * etab[inc_type[t], 0]
            f1 += x * etab[inc_type[t], 1]
    fint[p, 0] = f0
    fint[p, 1] = f1


@njit(cache=True, fastmath=FASTMATH)
def _kick_dof(f, fext, minv, v, c, kc, dt, damping):
    """(velocity at the step's end, acceleration) of one DOF under condition ``c`` (-1 none) of
    kind ``kc``; ``fext`` the condition's end value (a force, or a velocity)."""
    if c >= 0 and kc == FORCE:
        f += fext
    a = f * minv - damping * v
    if c >= 0 and kc == VELOCITY:
        v = fext
    elif c < 0 or kc == FORCE:
        v += 0.5 * dt * a
    return v, a


@njit(cache=True, fastmath=FASTMATH)
def _drift_velocity(v, a, u, c, kc, vmid, dt):
    """The drift velocity of one DOF (as ``_drift``)."""
    if c >= 0 and kc == VELOCITY:
        return vmid
    if c >= 0 and kc == DISPLACEMENT:
        return (vmid - u) / dt
    return v + 0.5 * dt * a


@njit(cache=True, fastmath=FASTMATH, parallel=PARALLEL)
def _kick_drift(g, inc_ptr, inc_bond, inc_type, etab, minv, st, bc, s, dt, damping, drift):
    """Pass 5 (forces ``fint`` gathered in registers, second half kick) fused with the next step's
    pass 1 (half kick and drift) when ``drift``: a particle's drift reads only its own state."""
    u, v, acc, fint = st
    dof_bc, kind, val_mid, val_end = bc
    n, d = v.shape
    for p in prange(n):
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        for t in range(np.uint64(inc_ptr[p]), np.uint64(inc_ptr[p + 1])):  # unsigned: no wraparound test
            x = g[inc_bond[t]]
            r = inc_type[t]
            f0 += x * etab[r, 0]
            f1 += x * etab[r, 1]
            if d == 3:
                f2 += x * etab[r, 2]
        fint[p, 0] = f0
        fint[p, 1] = f1
        if d == 3:
            fint[p, 2] = f2
        for a in range(d):
            c = dof_bc[p, a]
            kc = kind[c] if c >= 0 else -1
            fa = f0 if a == 0 else (f1 if a == 1 else f2)
            vv, aa = _kick_dof(fa, val_end[s, c] if c >= 0 else 0.0, minv[p], v[p, a], c, kc, dt, damping)
            acc[p, a] = aa
            if drift:
                vv = _drift_velocity(vv, aa, u[p, a], c, kc, val_mid[s + 1, c] if c >= 0 else 0.0, dt)
                u[p, a] += dt * vv
            v[p, a] = vv


@njit(cache=True, fastmath=FASTMATH)
def verlet_steps(topo, params, state, bc, buf, measure, dt, damping, step0, nsteps):
    """Advance ``nsteps`` steps from step ``step0`` (module docstring); returns the bonds broken."""
    bonds, btype, btab, vcell, inc_ptr, cell_ptr, inc_bond, inc_type, etab = topo
    k, A, minv = params
    u, v, acc, fint, broken_at = state
    dof_bc, kind, val_mid, val_end, e_end = bc
    dl, SP, g = buf
    check = 1 if measure == 0 else (2 if measure == 2 else 0)
    total = 0
    if nsteps > 0:
        _drift(u, v, acc, dof_bc, kind, val_mid, 0, dt)
    for s in range(nsteps):
        stamp = step0 + s + 1
        total += _elongations(u, bonds, btype, btab, A, e_end[s], broken_at, dl, check, stamp)
        _cell_sums(dl, cell_ptr, inc_bond, inc_type, etab, SP)
        total += _gradients(dl, btype, btab, vcell, bonds, SP, broken_at, g, measure == 1, stamp)
        _kick_drift(g, inc_ptr, inc_bond, inc_type, etab, minv, (u, v, acc, fint), (dof_bc, kind, val_mid, val_end), s, dt,
                    damping, s < nsteps - 1)
    return total


@njit(cache=True, fastmath=FASTMATH)
def forces(topo, params, u, e, broken_at, fint, buf):
    """Internal forces ``fint`` (n, d) at ``u`` and strain ``e`` without breaking; ``buf`` holds dl, SP, g after it."""
    bonds, btype, btab, vcell, inc_ptr, cell_ptr, inc_bond, inc_type, etab = topo
    k, A, minv = params
    dl, SP, g = buf
    _elongations(u, bonds, btype, btab, A, e, broken_at, dl, 0, -2)
    _cell_sums(dl, cell_ptr, inc_bond, inc_type, etab, SP)
    _gradients(dl, btype, btab, vcell, bonds, SP, broken_at, g, False, -2)
    for p in range(u.shape[0]):
        _gather_force(g, inc_ptr, inc_bond, inc_type, etab, fint, p)


@njit(cache=True, fastmath=FASTMATH)
def strain_energy(k, dl, SP):
    """``U = sum_b k_b dl_b^2 + 1/2 sum_pc P S`` [J] of the buffers of the last evaluation."""
    e = 0.0
    for b in range(dl.shape[0]):
        e += k[b] * dl[b] * dl[b]
    for p in range(SP.shape[0]):
        for c in range(SP.shape[1]):
            e += 0.5 * SP[p, c, 0] * SP[p, c, 1]
    return e
