"""State beside the immutable model: which bonds are intact, and the mechanical state.

A :class:`~lattice.model.ParticleModel` holds the topology and the parameters of a discretized
scene and never changes. Everything a driver changes lives in small frozen state objects that a
step function takes and returns anew (the JAX-MD pattern: ``init(model, ...) -> state``,
``step(state) -> state``):

``BondState``
    the (m,) boolean mask of intact bonds. Bond indices are stable: a broken bond keeps its index
    and its parameters in the model and simply drops out of every evaluation. With
    ``intact_b = 0`` the energy of ``lattice.model`` loses the pair term of ``b`` *and* ``b``'s
    contributions to both ends' volumetric sums::

        U = sum_b s_b k_b dl_b**2 + sum_p sum_c 1/2 P_pc S_pc,
        S_pc = sum_{b at p, c} s_b w_{b,p} dl_b,   P_pc = sum_{b at p, c} s_b tau_{b,p} dl_b

    (``s_b`` = 1 intact, 0 broken), i.e. exactly the model built without the broken bonds. The
    evaluator, the assembled stiffness and the preconditioners take the state and use the
    effective parameters ``(s k, s tau, s w)`` of :func:`effective_parameters`.
``MechanicalState``
    the displacement fluctuation ``u`` (n, d), the velocity ``v`` (n, d), the macroscopic strain
    (Voigt, engineering shear), the bond state, a step counter and a time.

:func:`connectivity` finds the clusters of intact bonds and which of them wrap around the
periodic box; a cluster that does not wrap (cut loose by a crack) carries no load at any
macroscopic strain, so its exact equilibrium has zero energy and drivers take it out of the solve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rve._validation import readonly_copy
from rve.errors import InputError

from . import _kernels_graph
from .model import ParticleModel

__all__ = ["BondState", "MechanicalState", "Connectivity", "effective_parameters", "connectivity"]


@dataclass(frozen=True, slots=True, eq=False)
class BondState:
    """Intact (True) / broken (False) flag of every bond of a model; immutable.

    Build it with :meth:`intact_all` and change it with :meth:`with_broken`, which returns a new
    state and never mutates its input.
    """

    intact: np.ndarray

    def __post_init__(self) -> None:
        a = np.asarray(self.intact)
        if a.dtype != np.bool_:
            raise TypeError(f"`intact` must be a boolean array; got dtype {a.dtype}.")
        if a.ndim != 1:
            raise InputError(f"`intact` must have shape (m,); got {a.shape}.")
        object.__setattr__(self, "intact", readonly_copy(a))

    @classmethod
    def intact_all(cls, model_or_count) -> BondState:
        """Every bond intact; takes a model or a bond count."""
        m = model_or_count.n_bonds if isinstance(model_or_count, ParticleModel) else int(model_or_count)
        return cls(np.ones(m, dtype=bool))

    @property
    def n_bonds(self) -> int:
        return int(self.intact.size)

    @property
    def n_broken(self) -> int:
        return int(self.intact.size - np.count_nonzero(self.intact))

    @property
    def broken(self) -> np.ndarray:
        """Indices of the broken bonds, ascending."""
        return np.flatnonzero(~self.intact)

    def with_broken(self, bonds) -> BondState:
        """A new state with ``bonds`` (indices or an (m,) mask) broken as well."""
        b = np.asarray(bonds)
        new = self.intact.copy()
        if b.dtype == np.bool_:
            if b.shape != new.shape:
                raise InputError(f"a bond mask must have shape {new.shape}; got {b.shape}.")
            new &= ~b
        else:
            idx = b.astype(np.int64, copy=False).ravel()
            if idx.size and (idx.min() < 0 or idx.max() >= new.size):
                raise InputError(f"bond indices must lie in 0..{new.size - 1}; got {idx.min()}..{idx.max()}.")
            new[idx] = False
        return BondState(new)

    def check(self, model: ParticleModel) -> BondState:
        """Return self after checking that it belongs to ``model`` (same bond count)."""
        if self.intact.size != model.n_bonds:
            raise InputError(f"the bond state has {self.intact.size} bonds but the model has {model.n_bonds}; "
                             "build it with BondState.intact_all(model).")
        return self


def effective_parameters(model: ParticleModel, bonds: BondState | None = None):
    """``(k, tau, w)`` of the model with the broken bonds' entries set to zero.

    Without a state (or with every bond intact) the model's own read-only arrays are returned.
    """
    if bonds is None:
        return model.k, model.tau, model.w
    bonds.check(model)
    if bonds.n_broken == 0:
        return model.k, model.tau, model.w
    s = bonds.intact.astype(np.float64)
    k = model.k * s
    tau = model.tau * s[:, None]
    w = model.w * s[:, None]
    for a in (k, tau, w):
        a.setflags(write=False)
    return k, tau, w


@dataclass(frozen=True, slots=True, eq=False)
class Connectivity:
    """Clusters of intact bonds.

    Attributes
    ----------
    component : (n,) int64 cluster index of each particle (0..n_components-1, numbered by first particle)
    wraps : (n_components,) bool, the cluster is connected to its own periodic image
    floating : (n,) bool, the particle is in a cluster that does not wrap, or has no intact bond
    pinned : (n_components,) int64 first particle of each cluster
    """

    component: np.ndarray
    wraps: np.ndarray
    floating: np.ndarray
    pinned: np.ndarray

    @property
    def n_components(self) -> int:
        return int(self.wraps.size)

    @property
    def n_floating(self) -> int:
        return int(np.count_nonzero(self.floating))


def connectivity(model: ParticleModel, bonds: BondState | None = None) -> Connectivity:
    """Clusters of the intact bond graph and which particles float (see the module docstring)."""
    n = model.n_particles
    live = np.ones(model.n_bonds, dtype=bool) if bonds is None else bonds.check(model).intact
    bi, bj, bs = model.bonds[live, 0], model.bonds[live, 1], model.shifts[live]
    comp, wraps_by_node = _kernels_graph.components(n, bi, bj, bs)
    uniq, first = np.unique(comp, return_index=True)
    comp = np.searchsorted(uniq, comp)
    wraps = np.asarray(wraps_by_node)[uniq]
    has_bond = np.zeros(n, dtype=bool)
    has_bond[bi] = True
    has_bond[bj] = True
    floating = ~(wraps[comp] & has_bond)
    return Connectivity(readonly_copy(comp), readonly_copy(wraps), readonly_copy(floating), readonly_copy(first))


@dataclass(frozen=True, slots=True, eq=False)
class MechanicalState:
    """Mechanical state of a model: fluctuation, velocity, macroscopic strain and bond state.

    Attributes
    ----------
    u : (n, d) float64 periodic displacement fluctuation [m] (the affine part is ``strain``)
    v : (n, d) float64 velocity [m/s]
    strain : (nv,) float64 macroscopic Voigt strain (engineering shear)
    bonds : BondState
    step : number of steps taken by the driver that produced the state
    time : simulated time [s] (dynamics) or load parameter (quasi-static drivers)
    """

    u: np.ndarray
    v: np.ndarray
    strain: np.ndarray
    bonds: BondState
    step: int = 0
    time: float = 0.0

    def __post_init__(self) -> None:
        u = np.asarray(self.u, dtype=np.float64)
        if u.ndim != 2 or u.shape[1] not in (2, 3):
            raise InputError(f"`u` must have shape (n, 2) or (n, 3); got {u.shape}.")
        v = np.asarray(self.v, dtype=np.float64)
        if v.shape != u.shape:
            raise InputError(f"`v` must have the shape of `u` {u.shape}; got {v.shape}.")
        e = np.asarray(self.strain, dtype=np.float64)
        nv = 6 if u.shape[1] == 3 else 3
        if e.shape != (nv,):
            raise InputError(f"`strain` must have shape ({nv},) (Voigt); got {e.shape}.")
        if not isinstance(self.bonds, BondState):
            raise TypeError(f"`bonds` must be a BondState; got {type(self.bonds).__name__}.")
        for name, a in (("u", u), ("v", v), ("strain", e)):
            object.__setattr__(self, name, readonly_copy(a))

    @classmethod
    def initial(cls, model: ParticleModel, bonds: BondState | None = None) -> MechanicalState:
        """The reference state: no displacement, no velocity, no strain, all (or ``bonds``) intact."""
        nv = 6 if model.dim == 3 else 3
        z = np.zeros((model.n_particles, model.dim))
        b = BondState.intact_all(model) if bonds is None else bonds.check(model)
        return cls(u=z, v=z, strain=np.zeros(nv), bonds=b)
