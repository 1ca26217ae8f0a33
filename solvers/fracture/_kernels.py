"""Numba kernels of the fracture driver's incremental updates (``solvers.fracture.caches``).

The ``*_at`` kernels recompute the entries of ``lattice._kernels.cell_sums`` / ``bond_gradient`` /
``particle_forces`` for a list of particles or bonds only, through the same inlined loop body
(``lattice._kernels.*_row``), so an entry they write equals the one the full kernel writes, bit for
bit (tested).
"""

from numba import njit

from lattice._kernels import bond_gradient_row, cell_sums_row, particle_forces_row


@njit(cache=True)
def cell_sums_at(particles, dl, tau, w, vcell, inc_ptr, inc_bond, inc_end, out_S, out_P):
    """``lattice._kernels.cell_sums`` on the rows ``particles`` of ``out_S`` / ``out_P`` only."""
    for i in range(particles.shape[0]):
        cell_sums_row(particles[i], dl, tau, w, vcell, inc_ptr, inc_bond, inc_end, out_S, out_P)


@njit(cache=True)
def bond_gradient_at(blist, dl, k, tau, w, vcell, bonds, S, P, out_g):
    """``lattice._kernels.bond_gradient`` on the bonds ``blist`` only."""
    for i in range(blist.shape[0]):
        bond_gradient_row(blist[i], dl, k, tau, w, vcell, bonds, S, P, out_g)


@njit(cache=True)
def particle_forces_at(particles, g, nvec, inc_ptr, inc_bond, inc_end, out_f):
    """``lattice._kernels.particle_forces`` on the rows ``particles`` of ``out_f`` only."""
    for i in range(particles.shape[0]):
        particle_forces_row(particles[i], g, nvec, inc_ptr, inc_bond, inc_end, out_f)


@njit(cache=True)
def incident_bonds(particles, inc_ptr, inc_bond, mark):
    """Mark (``mark[b] = True``) every bond at one of ``particles``."""
    for i in range(particles.shape[0]):
        p = particles[i]
        for t in range(inc_ptr[p], inc_ptr[p + 1]):
            mark[inc_bond[t]] = True


@njit(cache=True)
def bypassed(removed, bonds, shifts, intact, inc_ptr, inc_bond, inc_end):
    """True when every bond of ``removed`` has a two-bond detour of intact bonds with the same shift.

    Bond ``b = (i, j, s)`` is bypassed by ``k`` when intact bonds join ``i`` to ``k`` and ``j`` to
    ``k`` with ``s_ik = s + s_jk`` (periodic image offsets: ``offset_j = offset_i + s``). If every
    removed bond is bypassed in the final graph, every path of the old graph has a detour in the new
    one with the same total shift, so the clusters, which of them wrap and which particles have a
    bond are unchanged (``lattice.state.connectivity``).
    """
    d = shifts.shape[1]
    for n in range(removed.shape[0]):
        b = removed[n]
        i = bonds[b, 0]
        j = bonds[b, 1]
        found = False
        for t1 in range(inc_ptr[i], inc_ptr[i + 1]):
            b1 = inc_bond[t1]
            if not intact[b1]:
                continue
            k1 = bonds[b1, 1] if inc_end[t1] == 0 else bonds[b1, 0]
            sg1 = 1 if inc_end[t1] == 0 else -1
            for t2 in range(inc_ptr[j], inc_ptr[j + 1]):
                b2 = inc_bond[t2]
                if not intact[b2]:
                    continue
                k2 = bonds[b2, 1] if inc_end[t2] == 0 else bonds[b2, 0]
                if k2 != k1:
                    continue
                sg2 = 1 if inc_end[t2] == 0 else -1
                same = True
                for a in range(d):
                    if sg1 * shifts[b1, a] != shifts[b, a] + sg2 * shifts[b2, a]:
                        same = False
                if same:
                    found = True
                    break
            if found:
                break
        if not found:
            return False
    return True
