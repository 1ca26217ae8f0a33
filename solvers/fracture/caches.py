"""What a fracture run would otherwise recompute from scratch at every solve (``solvers.fracture``).

Each cache holds the quantities of one bond state, keyed by its intact mask, and gives those of the
next state exactly: either by a local update when the new state only breaks bonds, or by the full
computation. Measured (benchmarks/results/strength_perf.md, 16-cell composites): the connectivity
search, the unit affine forces of the bordered system and the repeated bond ratios took 15-20 % of
the CPU time of an event outside the PCG core.

* :class:`Mechanics`: the held particles, floating clusters and load-carrying bonds
  (``solvers.constraints.periodic``). A broken bond whose ends stay joined by two intact bonds with
  the same periodic shift cannot change the clusters (``_kernels.bypassed``), so when every newly
  broken bond is bypassed the previous clusters are kept and no graph search is run.
* :class:`AffineForces`: the bond gradients ``g_a = H A e_a`` and forces ``F_a = -B^T g_a`` of the
  unit affine strains (``system.PathOperator``). Breaking bonds changes the volumetric sums of their
  end particles only, hence the gradients of the bonds at those particles and the forces of those
  bonds' ends; these entries are recomputed by the kernels' own loop bodies (``_kernels.*_at``), so
  every entry equals the full computation's bit for bit (tested).
"""

from __future__ import annotations

import numpy as np

from lattice.state import BondState

from .. import constraints
from . import _kernels

__all__ = ["Mechanics", "AffineForces"]

#: a local update is used while fewer than this fraction of the bonds changed (else recompute all)
LOCAL_MAX_FRACTION = 0.05


def _newly_broken(old: np.ndarray | None, new: np.ndarray):
    """Bonds intact in ``old`` and broken in ``new``, or None when ``new`` is not ``old`` minus bonds."""
    if old is None or old.shape != new.shape or np.any(new & ~old):
        return None
    return np.flatnonzero(old & ~new)


class Mechanics:
    """``(active, fixed, floating)`` of a bond state: load-carrying bonds, held particles, floating mask."""

    def __init__(self, model):
        self.model = model
        self.inc = None
        self._key = None
        self._value = None
        self.searches = 0  # graph searches run (the rest were kept)

    def __call__(self, bonds: BondState):
        intact = bonds.intact
        removed = _newly_broken(self._key, intact)
        if removed is not None and removed.size == 0:
            return self._value
        if removed is not None and self._bypassed(removed, intact):
            active_prev, fixed, floating = self._value
            value = (BondState(active_prev.intact & intact), fixed, floating)
        else:
            value = self._search(bonds)
        # the all-intact state's constraints come from the model's own pins, not from a search:
        # only a searched damaged state is extended by bypass tests
        self._key = intact if bonds.n_broken else None
        self._value = value
        return value

    def _bypassed(self, removed: np.ndarray, intact: np.ndarray) -> bool:
        m = self.model
        if self.inc is None:
            from lattice.energy import incidence

            self.inc = incidence(m)
        return bool(_kernels.bypassed(removed, m.bonds, m.shifts, intact, *self.inc))

    def _search(self, bonds: BondState):
        self.searches += 1
        c = constraints.periodic(self.model, bonds)
        active = c.active if c.active is not None else bonds
        fixed, floating = np.array(c.fixed), np.array(c.floating)
        fixed.setflags(write=False)
        floating.setflags(write=False)
        return active, fixed, floating


class AffineForces:
    """``(g, F)``: the (nv, m) bond gradients and (nv, n, d) forces of the unit affine strains of an
    evaluator's bond state (read-only; the forces of held particles are not zeroed)."""

    def __init__(self, affine_dl: np.ndarray):
        self.affine_dl = affine_dl
        self._key = None
        self._S = self._P = self._g = self._F = None
        self.full = 0  # full computations (the rest were local updates)

    def __call__(self, ev):
        intact = ev.bonds.intact if ev.bonds is not None else np.ones(ev.model.n_bonds, bool)
        removed = _newly_broken(self._key, intact)
        if removed is None or removed.size > LOCAL_MAX_FRACTION * intact.size:
            self._full(ev)
        elif removed.size:
            self._local(ev, removed)
        self._key = intact.copy()
        return self._g, self._F

    def _full(self, ev) -> None:
        self.full += 1
        S, P = ev.sums(self.affine_dl)
        g = np.empty_like(self.affine_dl)
        m = ev.model
        from lattice import _kernels as lk

        lk.bond_gradient(self.affine_dl, ev.k, ev.tau, ev.w, m.vcell, m.bonds, S, P, g)
        self._S, self._P, self._g = S, P, g
        self._F = ev.forces_from_gradient(g)
        for a in (self._g, self._F):
            a.setflags(write=False)

    def _local(self, ev, removed: np.ndarray) -> None:
        m = ev.model
        S, P, g, F = self._S, self._P, self._g.copy(), self._F.copy()  # g, F were handed out read-only
        ends = np.unique(m.bonds[removed].ravel())
        _kernels.cell_sums_at(ends, self.affine_dl, ev.tau, ev.w, m.vcell, ev.inc_ptr, ev.inc_bond, ev.inc_end, S, P)
        mark = np.zeros(m.n_bonds, dtype=bool)
        _kernels.incident_bonds(ends, ev.inc_ptr, ev.inc_bond, mark)
        blist = np.flatnonzero(mark)
        _kernels.bond_gradient_at(blist, self.affine_dl, ev.k, ev.tau, ev.w, m.vcell, m.bonds, S, P, g)
        touched = np.unique(m.bonds[blist].ravel())
        _kernels.particle_forces_at(touched, g, ev.nvec, ev.inc_ptr, ev.inc_bond, ev.inc_end, F)
        for a in (g, F):
            a.setflags(write=False)
        self._g, self._F = g, F
