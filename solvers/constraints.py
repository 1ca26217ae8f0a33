"""Boundary conditions of the fluctuation field: which particles are held, which DOFs are free.

The fluctuation ``w`` of a periodic RVE is defined up to a rigid translation per connected
cluster; every cluster that wraps around the box (and so carries load) gets one pinned particle.
A cluster cut loose by broken bonds (``lattice.state.connectivity(...).floating``) carries no load
at any macroscopic strain: its exact equilibrium is a rigid motion with zero energy, so its
particles are held and its bonds drop out of the mechanics. Uniform displacement on the
boundary (``kubc``) holds every particle with a bond across the box boundary at ``w = 0``.

One module builds these masks for every driver (``solvers.homogenize``, ``solvers.fracture``,
``solvers.explicit``, the preconditioners), as DOLFINx keeps boundary conditions apart from
assembly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lattice.model import ParticleModel
from lattice.state import BondState, connectivity

from .errors import SolverInputError

__all__ = ["Constraints", "as_fixed", "periodic", "kubc", "boundary_particles", "BOUNDARY_CONDITIONS"]

BOUNDARY_CONDITIONS = ("periodic", "kubc")


@dataclass(frozen=True, slots=True, eq=False)
class Constraints:
    """Held particles and the bonds that carry load, for one bond state.

    Attributes
    ----------
    fixed : (n,) bool, particles held at ``w = 0``
    floating : (n,) bool, particles in clusters cut loose (a subset of ``fixed``)
    active : ``BondState`` of the bonds that carry load (intact, not in a floating cluster), or
        None when every bond does
    """

    fixed: np.ndarray
    floating: np.ndarray
    active: BondState | None = None

    def __post_init__(self) -> None:
        for name in ("fixed", "floating"):
            getattr(self, name).setflags(write=False)

    def free_mask(self, dim: int) -> np.ndarray:
        """(n, d) bool: the free DOFs."""
        return np.repeat(~self.fixed[:, None], dim, axis=1)

    def free_dofs(self, dim: int) -> np.ndarray:
        """Flat indices of the free DOFs (particle-major)."""
        return np.flatnonzero(np.repeat(~self.fixed, dim))

    def fixed_dofs(self, dim: int) -> np.ndarray:
        """Flat indices of the held DOFs (particle-major)."""
        return np.flatnonzero(np.repeat(self.fixed, dim))


def as_fixed(model: ParticleModel, fixed=None) -> np.ndarray:
    """The (n,) bool mask of held particles: ``fixed`` checked, or one pin per cluster of the model."""
    n = model.n_particles
    if fixed is None:
        out = np.zeros(n, dtype=bool)
        out[model.pinned] = True
        return out
    a = np.asarray(fixed)
    if a.dtype != bool:
        raise TypeError(f"`fixed` must be None or a boolean mask of shape ({n},) (True: held); got dtype {a.dtype}.")
    if a.shape != (n,):
        raise SolverInputError(f"`fixed` must be a boolean mask of shape ({n},) (one entry per particle); got shape "
                               f"{a.shape}.")
    return a.copy()


def periodic(model: ParticleModel, bonds: BondState | None = None) -> Constraints:
    """Periodic fluctuation: one pinned particle per load-carrying cluster, floating clusters held."""
    return _periodic(model, bonds)[0]


def _periodic(model: ParticleModel, bonds):
    """(Constraints, component, pinned) of the periodic conditions of ``bonds``."""
    if bonds is None or bonds.n_broken == 0:
        intact = Constraints(as_fixed(model), np.zeros(model.n_particles, dtype=bool), bonds)
        return intact, model.component, model.pinned
    conn = connectivity(model, bonds)
    floating = np.asarray(conn.floating, dtype=bool).copy()
    active = bonds.intact & ~floating[model.bonds[:, 0]] & ~floating[model.bonds[:, 1]]
    fixed = floating.copy()
    fixed[np.asarray(conn.pinned)[np.asarray(conn.wraps)]] = True
    return Constraints(fixed, floating, BondState(active)), np.asarray(conn.component), np.asarray(conn.pinned)


def boundary_particles(model: ParticleModel) -> np.ndarray:
    """(n,) bool: particles with at least one bond across the periodic box boundary."""
    mask = np.zeros(model.n_particles, dtype=bool)
    cross = np.any(model.shifts != 0, axis=1)
    mask[model.bonds[cross, 0]] = True
    mask[model.bonds[cross, 1]] = True
    return mask


def kubc(model: ParticleModel, bonds: BondState | None = None) -> Constraints:
    """Uniform displacement on the boundary: every particle with a bond across the box boundary is
    held; a cluster that never touches the boundary gets one pin (floating clusters are held)."""
    base, component, pinned = _periodic(model, bonds)
    fixed = boundary_particles(model) | base.floating
    held = np.bincount(component[fixed], minlength=int(component.max()) + 1)
    for c in np.flatnonzero(held == 0):
        fixed[pinned[c]] = True
    return Constraints(fixed, base.floating, base.active)
