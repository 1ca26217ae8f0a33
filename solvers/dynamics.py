"""Explicit dynamics with bond breaking on finite specimens (or any model): velocity Verlet.

The displacement ``u`` (n, d) of the particles obeys

    M u'' = f(u) + f_ext(t) - c M u',      f = -dU/du  (the energy of ``lattice.model``, linear in u)

with prescribed velocities, displacements or forces on particle sets (:class:`Load`, per
component, constant or a function of time) and bonds breaking during the step loop by the
criteria of ``lattice.failure`` (``bond_thresholds``): a bond breaks when its measure *in tension*
reaches its threshold (compressed bonds never break), and carries nothing from then on (its pair
and volumetric terms drop out, as for ``lattice.state.BondState``).

One step is velocity Verlet (``solvers.explicit`` module docstring, with the same stability
limit: a ``dt`` above ``solvers.explicit.stable_time_step`` is refused)::

    v(t + dt/2) = v(t) + dt/2 a(t),   u(t + dt) = u(t) + dt v(t + dt/2),
    a(t + dt) = M^-1 (f(u(t + dt)) + f_ext(t + dt)) - c v(t + dt/2),   v(t + dt) = v(t + dt/2) + dt/2 a(t + dt)

A velocity DOF takes ``V(t + dt/2)`` for the drift and ``V(t + dt)`` at the step's end; a
displacement DOF drifts at ``(U(t + dt) - u(t)) / dt``; a force load adds ``F(t) / k`` to each of
the ``k`` particles of its set. The whole step (drift, elongations with the stretch check,
volumetric sums, gradients with the force check, forces and the second kick) is one compiled call
over plain arrays (``solvers._kernels_dynamics``), and ``step(state, n)`` runs ``n`` steps in one
call: no Python per particle, nor per step.

On a periodic model a macroscopic strain history ``e(t)`` (``strain=``, Voigt, engineering
shear) adds the affine half elongations ``A_b . e(t)`` (``lattice.energy``) to every bond, so that
``u`` is the periodic fluctuation, and the states carry the virial stress ``A^T g / V``: the
rate-dependent strength of an RVE (``solvers.rate_strength``).

For a linear force ``f = -K u`` (no loads, no damping, no breaking) velocity Verlet conserves
exactly the modified energy

    H = 1/2 v.M v + 1/2 u.K u - dt^2/8 f.M^-1 f

(for one mode, ``1/2 v^2 + 1/2 w^2 x^2 (1 - w^2 dt^2 / 4)``), while the energy itself oscillates
by ``O((w dt)^2)``: ``DynamicsState.invariant`` is ``H``; the tests check its drift.

:func:`run` records a time series every ``every`` steps: kinetic and strain energy, broken bonds,
the reaction of each kinematic load (``-sum f`` over its set along its component: the force the
support exerts, exact for a set moving at constant velocity), the crack-tip position (the largest
coordinate along ``crack_direction`` of the midpoints of the bonds broken so far) and its speed
(finite difference between records), and optional VTK frames (``lattice.io.save_vtk``).

Limits: the kinematics are those of the lattice model, linearized about the reference state
(``dl_b = 1/2 n_b . (u_j - u_i)`` with the reference direction ``n_b``). A bond measures only the
relative displacement along ``n_b``, so after a crack has opened, a chain of two or more bonds
whose relative displacement turned perpendicular to them can span the opening without stretching
(nor breaking): pieces that have separated in the displacement field may stay connected in the
graph of intact bonds. They carry no load across (the energy of such a chain is zero); the tests
check separation by the pieces' motion, energy and reactions. ``stretch='finite'`` measures a
stretch criterion on the current bond length ``|d + u_j - u_i|`` instead (the same to first
order), which breaks such chains, so the pieces part in the graph too. Rigid rotations are not
free of strain either, so runs are meant for small rotations (fragments flying apart without
spinning).
There is no contact: crack faces may interpenetrate, and a rigid impactor is a prescribed
velocity on a particle set.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lattice.energy import affine_matrix, incidence, voigt_size
from lattice.failure import FailureCriteria, bond_thresholds
from lattice.model import ParticleModel
from lattice.specimen import REGIONS, Specimen, select
from lattice.state import BondState
from lattice.tables import distinct_rows
from rve._validation import as_int, as_real, readonly_copy
from rve.errors import ConvergenceError

from . import _kernels_dynamics as _kd
from .errors import SolverInputError
from .explicit import (
    _as_damping,
    _as_masses,
    _as_threads,
    _check_model,
    _finite_array,
    _numba_threads,
    particle_masses,
    stable_time_step,
)

__all__ = ["Load", "LOAD_KINDS", "STRETCH_MEASURES", "DynamicsState", "DynamicsResult", "specimen_masses", "dynamics",
           "run"]

LOAD_KINDS = ("velocity", "displacement", "force")
_VOIGT = {2: ("11", "22", "12"), 3: ("11", "22", "33", "23", "13", "12")}
#: How a stretch criterion measures a bond: 'linear' (the lattice model's ``2 dl / L``, as
#: ``lattice.failure``) or 'finite' (``|d + u_j - u_i| / |d| - 1``, the same to first order).
STRETCH_MEASURES = ("linear", "finite")
_KIND_CODE = {"velocity": _kd.VELOCITY, "displacement": _kd.DISPLACEMENT, "force": _kd.FORCE}


@dataclass(frozen=True, slots=True, eq=False)
class Load:
    """A prescribed velocity [m/s], displacement [m] or total force [N] on a particle set, one component.

    Parameters
    ----------
    name : label of the load in the time series (``reaction_<name>_N``).
    particles : particle indices, or a region (``lattice.specimen.Box`` / ``Ball``) resolved on the model.
    kind : 'velocity', 'displacement' or 'force' (the force is shared equally by the set's particles).
    component : axis 0..d-1.
    value : a number, or a function of time ``t`` [s] returning a number.
    """

    name: str
    particles: object
    kind: str
    component: int
    value: object = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise SolverInputError(f"`name` must be an identifier-like string (a column label); got {self.name!r}.")
        if not isinstance(self.kind, str) or self.kind not in LOAD_KINDS:
            raise SolverInputError(f"`kind` must be one of {', '.join(map(repr, LOAD_KINDS))}; got {self.kind!r}.")
        object.__setattr__(self, "component", as_int(self.component, "component", 0))
        if not callable(self.value):
            object.__setattr__(self, "value", as_real(self.value, "value", SolverInputError))

    def indices(self, model: ParticleModel) -> np.ndarray:
        """The particle indices of the set on ``model`` (checked: in range, not empty, no repeats)."""
        if isinstance(self.particles, REGIONS):
            idx = select(model, self.particles)
        else:
            idx = np.asarray(self.particles)
            if idx.ndim != 1 or (idx.size and idx.dtype.kind not in "iu"):
                raise SolverInputError(f"load {self.name!r}: `particles` must be a region or a 1-D array of "
                                       f"particle indices; got dtype {idx.dtype}, shape {idx.shape}.")
            idx = idx.astype(np.int64)
        if idx.size == 0:
            raise SolverInputError(f"load {self.name!r} selects no particle; check its region against the specimen.")
        if idx.min() < 0 or idx.max() >= model.n_particles or np.unique(idx).size != idx.size:
            raise SolverInputError(f"load {self.name!r}: `particles` must be distinct indices in "
                                   f"0..{model.n_particles - 1}.")
        if self.component >= model.dim:
            raise SolverInputError(f"load {self.name!r}: `component` must be < {model.dim}; got {self.component}.")
        return idx

    def values(self, times: np.ndarray) -> np.ndarray:
        """The prescribed value at ``times`` [s] (finite, else SolverInputError)."""
        if not callable(self.value):
            return np.full(times.shape, self.value)
        out = np.array([self.value(float(t)) for t in times], dtype=np.float64)
        bad = ~np.isfinite(out)
        if bad.any():
            raise SolverInputError(f"load {self.name!r}: `value` must return finite numbers; got {out[bad][0]} at "
                                   f"t = {times[bad][0]:.6g} s.")
        return out


@dataclass(frozen=True, slots=True, eq=False)
class DynamicsState:
    """State of :func:`dynamics`: displacement, velocity, acceleration, internal force, breaking record.

    ``u``, ``v``, ``accel``, ``force`` are (n, d) float64 (``force`` the internal force ``-dU/du``);
    ``broken_at`` (m,) int64 is the step at which each bond broke (-1: intact). All read-only copies.
    ``kinetic`` and ``strain`` are the energies [J] at ``time``; ``invariant`` the modified energy
    (module docstring). With a macroscopic strain history (:func:`dynamics` ``strain=``),
    ``macro_strain`` (nv,) is the applied Voigt strain and ``macro_stress`` (nv,) the virial stress
    ``A^T g / V`` [Pa] at ``time`` (``lattice.energy``); None otherwise.
    """

    u: np.ndarray
    v: np.ndarray
    accel: np.ndarray
    force: np.ndarray
    broken_at: np.ndarray
    step: int
    time: float
    kinetic: float
    strain: float
    invariant: float
    macro_strain: np.ndarray | None = None
    macro_stress: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name in ("u", "v", "accel", "force", "macro_strain", "macro_stress"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, readonly_copy(getattr(self, name), np.float64))
        object.__setattr__(self, "broken_at", readonly_copy(self.broken_at, np.int64))

    @property
    def bonds(self) -> BondState:
        return BondState(self.broken_at < 0)

    @property
    def n_broken(self) -> int:
        return int(np.count_nonzero(self.broken_at >= 0))


@dataclass(frozen=True, slots=True, eq=False)
class DynamicsResult:
    """What :func:`run` returns: the time series (a pandas DataFrame, one row per record), the
    final state, the VTK frames written, the wall time [s] and the particle-steps per second."""

    history: object
    state: DynamicsState
    frames: tuple
    wall_time_s: float
    particle_steps_per_s: float


def specimen_masses(spec: Specimen) -> np.ndarray:
    """(n,) particle masses [kg] of a specimen from its materials' densities (``solvers.explicit.particle_masses``)."""
    if not isinstance(spec, Specimen):
        raise TypeError(f"`spec` must be a lattice.specimen.Specimen; got {type(spec).__name__}.")
    rho = spec.densities()[: int(spec.model.phase.max()) + 1]  # phases past the last present have no particle
    return particle_masses(spec.model, rho if rho.size > 1 else rho[0])


def _thresholds(model, criteria, materials, stretch: str) -> tuple[np.ndarray, int]:
    """(crit, measure code): per-bond thresholds in kernel units (``solvers._kernels_dynamics``)."""
    if not isinstance(stretch, str) or stretch not in STRETCH_MEASURES:
        raise SolverInputError(f"`stretch` must be one of {', '.join(map(repr, STRETCH_MEASURES))}; got {stretch!r}.")
    if criteria is None:
        return np.full(model.n_bonds, np.inf), -1
    if not isinstance(criteria, FailureCriteria):
        raise TypeError(f"`criteria` must be None or a lattice.FailureCriteria; got {type(criteria).__name__}.")
    if stretch == "finite" and criteria.measure != "stretch":
        raise SolverInputError("`stretch='finite'` applies to stretch criteria (CriticalStretch, TensileStrength with "
                               "measure='stretch'); these criteria use bond forces. Drop `stretch`.")
    t = np.asarray(bond_thresholds(model, criteria, materials), dtype=np.float64)
    L = np.linalg.norm(model.vectors, axis=1)
    if criteria.measure == "stretch" and stretch == "finite":  # |d + du| >= (1 + alpha) L
        return np.ascontiguousarray(((1.0 + t) ** 2 - 1.0) * L * L), 2
    if criteria.measure == "stretch":  # 2 dl / L >= alpha  <=>  dl >= alpha L / 2
        return np.ascontiguousarray(0.5 * t * L), 0
    return np.ascontiguousarray(2.0 * t), 1  # f = g / 2 >= F_c


def _load_table(model, loads) -> tuple[list, np.ndarray, np.ndarray]:
    """(loads with their index sets, dof_bc (n, d), kind codes); two loads on one DOF are refused."""
    if isinstance(loads, Load):
        loads = (loads,)
    if not isinstance(loads, (list, tuple)) or not all(isinstance(ld, Load) for ld in loads):
        raise TypeError("`loads` must be a sequence of solvers.dynamics.Load.")
    names = [ld.name for ld in loads]
    if len(set(names)) != len(names):
        raise SolverInputError(f"`loads` must have distinct names; got {names}.")
    dof = -np.ones((model.n_particles, model.dim), dtype=np.int64)
    sets = []
    for c, ld in enumerate(loads):
        idx = ld.indices(model)
        taken = dof[idx, ld.component] >= 0
        if taken.any():
            other = loads[int(dof[idx[taken][0], ld.component])].name
            raise SolverInputError(f"loads {other!r} and {ld.name!r} both act on component {ld.component} of particle "
                                   f"{int(idx[taken][0])}; give each DOF one condition.")
        dof[idx, ld.component] = c
        sets.append((ld, idx))
    kind = np.array([_KIND_CODE[ld.kind] for ld in loads], dtype=np.int64)
    return sets, dof, kind


def _topology(model, crit: np.ndarray) -> tuple:
    """The ``topo`` tuple of ``solvers._kernels_dynamics``: type tables, incidence sorted by particle and cell."""
    inc_ptr, inc_bond, inc_end = incidence(model)
    n, G = model.n_particles, max(int(model.n_vcells), 1)
    owner = np.repeat(np.arange(n), np.diff(inc_ptr))
    key = owner * G + model.vcell[inc_bond]
    order = np.argsort(key, kind="stable")
    inc_bond, inc_end, key = inc_bond[order], inc_end[order], key[order]
    cell_ptr = np.zeros(n * G + 1, dtype=np.int64)
    np.cumsum(np.bincount(key, minlength=n * G), out=cell_ptr[1:])
    nvec = np.zeros((model.n_bonds, 3))
    nvec[:, : model.dim] = model.unit_vectors
    blen = np.linalg.norm(model.vectors, axis=1)
    btype, btab = distinct_rows(np.column_stack([nvec, 2.0 * model.k, model.tau[:, 0], model.w[:, 0], model.tau[:, 1],
                                                 model.w[:, 1], crit, blen]))
    sgn = np.where(inc_end == 0, 0.5, -0.5)
    etype, etab = distinct_rows(np.column_stack([sgn[:, None] * nvec[inc_bond], model.w[inc_bond, inc_end],
                                                 model.tau[inc_bond, inc_end]]))
    index = np.uint32 if max(n, model.n_bonds) < 2**32 else np.uint64  # unsigned: the kernels skip wraparound tests
    return (model.bonds.astype(index), btype, btab, model.vcell.astype(np.uint8 if G < 256 else index), inc_ptr,
            cell_ptr, inc_bond.astype(index), etype, etab)


class _Engine:
    """The model's arrays in kernel form, the load tables and the work buffers of one driver."""

    def __init__(self, model, m, dt, damping, sets, dof, kind, crit, measure, macro):
        self.topo = _topology(model, crit)
        self.macro, self.volume = macro, model.volume
        self.A = np.ascontiguousarray(affine_matrix(model)) if macro is not None else np.zeros((model.n_bonds, 0))
        self.params = (model.k, self.A, np.ascontiguousarray(1.0 / m))
        self.m, self.dt, self.damping, self.measure = m, dt, damping, measure
        self.sets, self.dof, self.kind = sets, dof, kind
        G = max(int(model.n_vcells), 1)
        n, nb = model.n_particles, model.n_bonds
        self.buf = (np.zeros(nb), np.zeros((n, G, 2)), np.zeros(nb))
        self.shape = (n, model.dim)

    def strains(self, times: np.ndarray) -> np.ndarray:
        """(len(times), nv) macroscopic strains (nv = 0 without a strain history)."""
        if self.macro is None:
            return np.zeros((times.size, 0))
        return np.array([self.macro(float(t)) for t in times], dtype=np.float64).reshape(times.size, -1)

    def stress(self) -> np.ndarray | None:
        """Virial stress [Pa] of the buffers' last evaluation (None without a strain history)."""
        return None if self.macro is None else self.buf[2] @ self.A / self.volume

    def tables(self, step0: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(val_mid, val_end) (n, loads) of steps ``step0 + 1 .. step0 + n`` (kernel docstring)."""
        mid, end = np.zeros((n, len(self.sets))), np.zeros((n, len(self.sets)))
        t_end = (step0 + 1 + np.arange(n)) * self.dt
        for c, (ld, idx) in enumerate(self.sets):
            if ld.kind == "velocity":
                mid[:, c], end[:, c] = ld.values(t_end - 0.5 * self.dt), ld.values(t_end)
            elif ld.kind == "displacement":
                mid[:, c] = ld.values(t_end)
            else:
                end[:, c] = ld.values(t_end) / idx.size
        return mid, end

    def forces(self, u, broken_at, e) -> np.ndarray:
        f = np.empty(self.shape)
        _kd.forces(self.topo, self.params, u, e, broken_at, f, self.buf)
        return f

    def external(self, t: float) -> np.ndarray:
        f = np.zeros(self.shape)
        for ld, idx in self.sets:
            if ld.kind == "force":
                f[idx, ld.component] = ld.values(np.array([t]))[0] / idx.size
        return f

    def energies(self, v, f) -> tuple[float, float, float]:
        """(kinetic, strain, invariant) [J]; the strain energy of the buffers' last evaluation."""
        ke = 0.5 * float(np.sum(self.m[:, None] * v * v))
        dl, SP, _ = self.buf
        U = float(_kd.strain_energy(self.params[0], dl, SP))
        return ke, U, ke + U - self.dt**2 / 8.0 * float(np.sum(f * f / self.m[:, None]))


def _as_macro(model, strain, stretch: str):
    """None, or a function of time returning the (nv,) macroscopic Voigt strain (checked at t = 0)."""
    if strain is None:
        return None
    if not np.any(model.shifts != 0):
        raise SolverInputError("a macroscopic `strain` needs a periodic model (bonds that wrap around the cell, e.g. "
                               "lattice.discretize or a specimen with periodic axes); this model has none.")
    if stretch != "linear":
        raise SolverInputError("`stretch='finite'` does not take a macroscopic `strain`; use stretch='linear'.")
    nv = voigt_size(model.dim)
    if not callable(strain):
        e = _finite_array(strain, "strain", (nv,), " (Voigt, engineering shear)")
        return lambda t: e
    e0 = np.asarray(strain(0.0), dtype=np.float64)
    if e0.shape != (nv,) or not np.all(np.isfinite(e0)):
        raise SolverInputError(f"`strain` must return a finite Voigt strain of shape ({nv},); got {e0!r} at t = 0.")
    return strain


def _engine(model, masses, dt, loads, criteria, materials, damping, stretch, strain) -> _Engine:
    """Validated engine of :func:`dynamics`; refuses a ``dt`` above the stable time step."""
    _check_model(model)
    m = _as_masses(model, masses)
    dt = as_real(dt, "dt", SolverInputError)
    if not dt > 0:
        raise SolverInputError(f"`dt` must be > 0 [s]; got {dt!r}.")
    c = _as_damping(damping)
    sets, dof, kind = _load_table(model, loads)
    crit, measure = _thresholds(model, criteria, materials, stretch)
    macro = _as_macro(model, strain, stretch)
    dt_stable = stable_time_step(model, m, damping=c)
    if dt > dt_stable:
        raise SolverInputError(f"`dt` = {dt:.6g} s is above the stable time step {dt_stable:.6g} s "
                               f"(solvers.explicit.stable_time_step{f', damping={c:g}' if c else ''}); lower `dt`.")
    return _Engine(model, m, dt, c, sets, dof, kind, crit, measure, macro)


def _initial(eng: _Engine, u, v) -> DynamicsState:
    n, d = eng.shape
    u = np.zeros((n, d)) if u is None else _finite_array(u, "u", (n, d)).copy()
    v = np.zeros((n, d)) if v is None else _finite_array(v, "v", (n, d)).copy()
    for ld, idx in eng.sets:
        if ld.kind == "velocity":
            v[idx, ld.component] = ld.values(np.zeros(1))[0]
        elif ld.kind == "displacement":
            u[idx, ld.component] = ld.values(np.zeros(1))[0]
            v[idx, ld.component] = (ld.values(np.array([eng.dt]))[0] - u[idx, ld.component]) / eng.dt
    broken_at = -np.ones(eng.buf[0].size, dtype=np.int64)
    e0 = eng.strains(np.zeros(1))[0]
    f = eng.forces(u, broken_at, e0)
    a = (f + eng.external(0.0)) / eng.m[:, None] - eng.damping * v
    return DynamicsState(u, v, a, f, broken_at, 0, 0.0, *eng.energies(v, f),
                         *((e0, eng.stress()) if eng.macro is not None else ()))


def _advance(eng: _Engine, state: DynamicsState, n: int) -> DynamicsState:
    if not isinstance(state, DynamicsState):
        raise TypeError(f"`state` must be a DynamicsState (from init); got {type(state).__name__}.")
    if state.u.shape != eng.shape or state.broken_at.size != eng.buf[0].size:
        raise SolverInputError(f"`state` must belong to this model: u has shape {state.u.shape}, the model "
                               f"{eng.shape}.")
    n = as_int(n, "n", 0)
    u, v, a, f, br = (np.array(x) for x in (state.u, state.v, state.accel, state.force, state.broken_at))
    mid, end = eng.tables(state.step, n)
    e = eng.strains((state.step + 1 + np.arange(n)) * eng.dt)
    e_last = e[-1] if n else (state.macro_strain if eng.macro is not None else np.zeros(0))
    with np.errstate(over="ignore", invalid="ignore"):
        new = _kd.verlet_steps(eng.topo, eng.params, (u, v, a, f, br), (eng.dof, eng.kind, mid, end, e), eng.buf,
                               eng.measure, eng.dt, eng.damping, state.step, n)
        if (eng.measure == 1 and new) or n == 0:  # refresh the buffers (force breaks kept their elongation in S, P)
            eng.forces(u, br, e_last)
        energies = eng.energies(v, f)
    if not math.isfinite(energies[0] + energies[1]):
        raise ConvergenceError(f"dynamics blew up between steps {state.step} and {state.step + n}: the state is no "
                               f"longer finite. Lower `dt` (now {eng.dt:.6g} s) or check the loads.")
    step = state.step + n
    return DynamicsState(u, v, a, f, br, step, step * eng.dt, *energies,
                         *((e_last, eng.stress()) if eng.macro is not None else ()))


def dynamics(model: ParticleModel, masses, dt: float, *, loads=(), criteria: FailureCriteria | None = None,
             materials=None, damping: float = 0.0, stretch: str = "linear", strain=None, threads="auto"):
    """Velocity Verlet with loads and bond breaking (module docstring). Returns ``(init, step)``.

    ``init(u=None, v=None) -> DynamicsState`` (the loads' values at t = 0 applied);
    ``step(state, n=1) -> DynamicsState`` advances ``n`` steps in one compiled call. Neither
    mutates its input.

    Parameters
    ----------
    model : any ``ParticleModel`` (a ``lattice.specimen`` specimen's, or a periodic one: ``u`` is
        then the displacement at zero macroscopic strain).
    masses : (n,) particle masses [kg] (:func:`specimen_masses`, ``solvers.explicit.particle_masses``).
    dt : time step [s], at most ``solvers.explicit.stable_time_step(model, masses, damping=damping)``.
    loads : :class:`Load` objects, at most one per DOF.
    criteria, materials : ``lattice.FailureCriteria`` and what ``bond_thresholds`` calibrates a
        ``TensileStrength`` on (the specimen's ``scene``); None: no breaking.
    damping : mass-proportional damping ``c`` [1/s], >= 0.
    stretch : a stretch criterion's measure, 'linear' (``2 dl / L``, as ``lattice.failure``) or
        'finite' (``|d + u_j - u_i| / |d| - 1``, equal to first order; it also sees the relative
        motion across a bond, so chains of bonds cannot span a wide opening unstretched: module
        docstring). The forces are the linear model's either way.
    strain : a macroscopic Voigt strain (engineering shear) on a periodic model: a constant (nv,)
        array or a function of time ``t`` [s] returning one; ``u`` is then the fluctuation, every
        bond elongates by ``A_b . e(t)`` too (``lattice.energy``), and states carry the applied
        strain and the virial stress. None: no macroscopic strain.
    threads : numba threads during each call, as ``solvers.explicit.verlet`` ('auto', None or an integer).

    Raises
    ------
    TypeError, SolverInputError
        Bad arguments (named), checked before any step; ``dt`` above the stable time step.
    ConvergenceError
        From ``step``: the state became non-finite.
    """
    eng = _engine(model, masses, dt, loads, criteria, materials, damping, stretch, strain)
    nthreads = _as_threads(model, threads)

    def init(u=None, v=None) -> DynamicsState:
        with _numba_threads(nthreads):
            return _initial(eng, u, v)

    def step(state: DynamicsState, n: int = 1) -> DynamicsState:
        with _numba_threads(nthreads):
            return _advance(eng, state, n)

    step.engine = eng
    return init, step


def _connected_to(pts: np.ndarray, origin: np.ndarray, link: float) -> np.ndarray:
    """(k,) bool: the points joined to ``origin`` by chains of steps no longer than ``link``
    (broken-bond midpoints: the crack grown from the pre-crack tip, not damage that nucleated apart)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    tree = cKDTree(pts)
    pairs = tree.query_pairs(link, output_type="ndarray")
    n = len(pts)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    seeds = tree.query_ball_point(origin, link)
    return np.isin(label, label[seeds]) if seeds else np.zeros(n, dtype=bool)


class _Recorder:
    """Rows of the time series of :func:`run` (module docstring) and the VTK frames."""

    def __init__(self, model, eng, crack, vtk_dir, vtk_every):
        crack_direction, crack_region, crack_origin = crack
        self.model, self.eng = model, eng
        self.mid = model.positions[model.bonds[:, 0]] + 0.5 * model.vectors
        self.origin = None if crack_origin is None else _finite_array(crack_origin, "crack_origin", (model.dim,))
        self.link = 1.01 * float(np.linalg.norm(model.vectors, axis=1).max()) if model.n_bonds else 0.0
        self.dir = None
        if crack_direction is not None:
            d = _finite_array(crack_direction, "crack_direction", (model.dim,))
            if not np.linalg.norm(d) > 0:
                raise SolverInputError(f"`crack_direction` must be a nonzero vector; got {d.tolist()}.")
            self.dir = d / np.linalg.norm(d)
        self.in_region = np.ones(model.n_bonds, dtype=bool)
        if crack_region is not None:
            if not isinstance(crack_region, REGIONS) or crack_region.dim != model.dim:
                raise SolverInputError(f"`crack_region` must be a {model.dim}D lattice.specimen.Box or Ball; got "
                                       f"{crack_region!r}.")
            self.in_region = crack_region.contains(self.mid)
        self.vtk_dir = None if vtk_dir is None else Path(vtk_dir)
        if self.vtk_dir is not None and not self.vtk_dir.is_dir():
            raise SolverInputError(f"`vtk_dir` must be an existing directory; got {str(vtk_dir)!r}.")
        self.vtk_every = as_int(1 if vtk_every is None else vtk_every, "vtk_every", 1)
        self.rows, self.frames = [], []

    def _tip(self, state) -> float:
        broken = np.flatnonzero(state.broken_at >= 0)
        if self.origin is not None and broken.size:
            broken = broken[_connected_to(self.mid[broken], self.origin, self.link)]
        hit = broken[self.in_region[broken]]
        return float((self.mid[hit] @ self.dir).max()) if hit.size else math.nan

    def record(self, state: DynamicsState) -> None:
        row = {"step": state.step, "time_s": state.time, "kinetic_J": state.kinetic, "strain_J": state.strain,
               "energy_J": state.kinetic + state.strain, "invariant_J": state.invariant,
               "broken_bonds": state.n_broken}
        for ld, idx in self.eng.sets:
            if ld.kind != "force":
                row[f"reaction_{ld.name}_N"] = -float(state.force[idx, ld.component].sum())
        if state.macro_strain is not None:
            labels = _VOIGT[self.model.dim]
            row.update({f"strain_{k}": float(x) for k, x in zip(labels, state.macro_strain)})
            row.update({f"stress_{k}_Pa": float(x) for k, x in zip(labels, state.macro_stress)})
        if self.dir is not None:
            tip = self._tip(state)
            prev = self.rows[-1] if self.rows else None
            row["crack_tip_m"] = tip
            row["crack_speed_m_s"] = ((tip - prev["crack_tip_m"]) / (state.time - prev["time_s"])
                                      if prev is not None and state.time > prev["time_s"] else math.nan)
        if self.vtk_dir is not None and len(self.rows) % self.vtk_every == 0:
            self.frames.append(self._frame(state, len(self.frames)))
        self.rows.append(row)

    def _frame(self, state: DynamicsState, k: int) -> Path:
        from lattice.io import save_vtk

        ends = self.model.bonds[state.broken_at >= 0].ravel()
        n = self.model.n_particles
        damage = np.bincount(ends, minlength=n) / np.maximum(np.bincount(self.model.bonds.ravel(), minlength=n), 1)
        return save_vtk(self.model, self.vtk_dir / f"frame_{k:05d}.vtp",
                        point_data={"u": state.u, "v": state.v, "damage": damage})


def _run_args(model, masses, materials, steps, every):
    """(model, masses, materials) with a Specimen's defaults; steps and every checked."""
    if isinstance(model, Specimen):
        masses = specimen_masses(model) if masses is None else masses
        materials = model.scene if materials is None else materials
        model = model.model
    elif masses is None:
        raise SolverInputError("`masses` must be given for a ParticleModel (solvers.explicit.particle_masses); "
                               "only a Specimen brings its own densities.")
    as_int(steps, "steps", 1)
    as_int(every, "every", 1)
    return model, masses, materials


def run(model, dt: float, steps: int, *, masses=None, every: int = 100, loads=(), criteria=None, materials=None,
        damping: float = 0.0, stretch: str = "linear", strain=None, u0=None, v0=None,
        start: DynamicsState | None = None,
        crack_direction=None, crack_region=None, crack_origin=None, vtk_dir=None, vtk_every: int | None = None,
        threads="auto", progress: bool = False) -> DynamicsResult:
    """Run ``steps`` steps of :func:`dynamics`, recording every ``every`` steps (module docstring).

    Parameters
    ----------
    model : a ``lattice.specimen.Specimen`` (its densities give ``masses`` and its scene
        ``materials``) or a ``ParticleModel`` (then ``masses`` is required).
    dt, loads, criteria, materials, damping, stretch, strain, threads : as :func:`dynamics`.
    u0, v0 : initial displacement and velocity (n, d), default zero.
    start : a ``DynamicsState`` to continue from (the ``state`` of an earlier result with the same
        arguments, e.g. kept as a checkpoint) instead of ``u0``, ``v0``; ``steps`` counts from its step.
    crack_direction : (d,) the direction along which the crack tip is tracked (None: no tip columns);
        crack_region : a Box / Ball: only bonds whose midpoints lie inside count for the tip.
        crack_origin : (d,) a point at the pre-crack's tip [m]: only broken bonds joined to it by
        chains of broken bonds (midpoints a bond length apart) count, not damage ahead of the crack.
    vtk_dir : an existing directory for VTK frames ``frame_00000.vtp``, ... (point data u, v,
        damage) at every ``vtk_every``-th record (default every record).
    progress : show a tqdm bar.

    Returns a :class:`DynamicsResult`; its ``history`` has the columns ``step``, ``time_s``,
    ``kinetic_J``, ``strain_J``, ``energy_J``, ``invariant_J``, ``broken_bonds``,
    ``reaction_<name>_N`` per kinematic load, ``crack_tip_m``, ``crack_speed_m_s`` and, with a
    macroscopic ``strain``, ``strain_<ij>`` and ``stress_<ij>_Pa`` (Voigt: 11, 22, 33, 23, 13, 12; 2D 11, 22, 12).
    """
    import time

    import pandas as pd

    model, masses, materials = _run_args(model, masses, materials, steps, every)
    init, step = dynamics(model, masses, dt, loads=loads, criteria=criteria, materials=materials, damping=damping,
                          stretch=stretch, strain=strain, threads=threads)
    rec = _Recorder(model, step.engine, (crack_direction, crack_region, crack_origin), vtk_dir, vtk_every)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=int(steps), desc="dynamics", leave=False)
    t0 = time.perf_counter()
    if start is not None and (u0 is not None or v0 is not None):
        raise SolverInputError("give either `start` (a state to continue from) or `u0` / `v0`, not both.")
    state = init(u0, v0) if start is None else start
    first, last = state.step, state.step + int(steps)
    rec.record(state)
    try:
        while state.step < last:
            n = min(int(every), last - state.step)
            state = step(state, n)
            rec.record(state)
            if bar is not None:
                bar.update(n)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    rate = model.n_particles * (last - first) / wall if wall > 0 else math.inf
    return DynamicsResult(pd.DataFrame(rec.rows), state, tuple(rec.frames), wall, rate)
