"""Explicit solvers (dissertation Sec. 4.3): velocity Verlet dynamics and dynamic relaxation.

The periodic fluctuation ``u`` (n, d) of a model under a macroscopic strain ``E`` (Voigt) obeys

    M u'' = f(u, E) - C u',      f = -dU/du  (``lattice.Evaluator.forces``)

with a diagonal mass matrix ``M`` (``m_p`` per particle, the same for every component). Drivers
follow the init/step pattern (JAX-MD ``fire_descent``): a factory binds the immutable model and
returns ``(init, step)``; ``init(...)`` builds an :class:`ExplicitState` and ``step(state)``
returns the next one. Neither mutates its inputs (arrays are copied and the state's are
read-only).

``verlet``
    velocity Verlet (eq. 4.3.2) with optional mass-proportional damping ``C = c M``::

        v(t + dt/2) = v(t) + dt/2 a(t),   u(t + dt) = u(t) + dt v(t + dt/2),
        a(t + dt) = M^-1 f(t + dt) - c v(t + dt/2),   v(t + dt) = v(t + dt/2) + dt/2 a(t + dt)

    For the linear model each mode ``omega`` of ``M^-1 K`` evolves by the map with trace
    ``2 - omega^2 dt^2 - c dt`` and determinant ``1 - c dt``, which is stable iff
    ``omega^2 dt^2 + 2 c dt < 4``, i.e. ``dt < 4 / (c + sqrt(c^2 + 4 omega_max^2))``
    (``2 / omega_max`` undamped). :func:`stable_time_step` bounds it from below without
    assembling ``K``: the Gershgorin row sums of ``|K| <= |B|^T |H| |B|`` (``lattice.energy``:
    ``K = B^T H B``) give ``omega_max^2 <= max_p r_p / m_p``. Eq. 4.3.3's ``2 R / v_p`` with
    ``v_p = sqrt((K + 4 G / 3) / rho)`` (eq. 4.3.4) is the continuum estimate; the tests compare
    all three on small models. A ``dt`` above :func:`stable_time_step` is refused up front
    (``dt_limit`` admits a sharper, caller-supplied limit), and a state that becomes non-finite
    during a run raises ``ConvergenceError`` instead of propagating NaN.
``kinetic_damping``
    Cundall's kinetic damping (Sec. 4.3.2): undamped Verlet steps; when the kinetic energy has
    passed a peak (it fell in the last step) every velocity is set to zero.
``adaptive_relaxation``
    Underwood's adaptive dynamic relaxation (eqs. 4.3.5-4.3.10): ``dt = 1``, fictitious masses
    ``m_i = 1/4 dt^2 sum_j |K_ij|`` (per DOF, eq. 4.3.9; the matrix-free Gershgorin bound above),
    central differences with ``C = c M`` and ``c^n = 2 sqrt(u.K u / u.M u)`` (eq. 4.3.10, K the
    exact linear stiffness here), ``c = 0`` when the quotient is not positive.

:func:`relax` runs either relaxation until the free-DOF residual force meets the criterion of
``solvers.solve`` as ``solvers.homogenize`` calls it::

    ||f(u)|| <= rtol * max(||f(0)||, f_scale),    f_scale = ||g_aff|| (default)

with ``f(0)`` the force of the affine field and ``g_aff`` its bond forces (the physical force
scale of the applied strain, not the round-off force of an equilibrated start), and raises
``ConvergenceError`` after ``max_steps``.

Threads: the force kernels run on numba threads. On small models the thread start-up dominates,
and with busy cores two threads made runs 40-60 times slower, so every driver takes ``threads``
(``'auto'``: one thread up to ``SERIAL_MAX_DOF`` DOFs, numba's setting above; None: numba's
setting; an integer) and restores numba's setting after each call. Results do not depend on it:
the kernels gather per bond and per particle, so sums run in the same order on any thread count.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
from contextlib import contextmanager
from dataclasses import dataclass

import numba
import numpy as np

from lattice.energy import Evaluator, voigt_size
from lattice.model import ParticleModel
from lattice.state import BondState, MechanicalState
from lattice.structures import get_structure
from rve._validation import as_int, as_real, as_real_array, readonly_copy
from rve.errors import ConvergenceError

from .constraints import as_fixed
from .errors import SolverInputError

__all__ = ["ExplicitState", "RelaxInfo", "particle_masses", "stiffness_row_sums", "stable_time_step",
           "continuum_time_step", "verlet", "kinetic_damping", "adaptive_relaxation", "relax", "RELAX_METHODS",
           "SERIAL_MAX_DOF", "KINETIC_DT_FACTOR"]

RELAX_METHODS = ("adaptive", "kinetic")
#: :func:`relax` stops as unstable when the kinetic energy exceeds this multiple of the initial strain energy.
_BLOWUP = 1e6
#: ``threads='auto'`` runs the force kernels on one thread up to this many DOFs (``model.n_dof``), the
#: threshold of ``solvers.fracture`` (a choice, measured in docs/design/solvers.md).
SERIAL_MAX_DOF = 20_000
#: :func:`relax` with method='kinetic' steps at this fraction of :func:`stable_time_step` by default
#: (the fewest steps over the fractions measured in docs/design/solvers.md).
KINETIC_DT_FACTOR = 0.5


@dataclass(frozen=True, slots=True, eq=False)
class ExplicitState:
    """State of an explicit driver: the mechanical state, the current forces and accelerations,
    the kinetic energy of the last two steps and the damping coefficient in use.

    ``force`` and ``accel`` are (n, d) float64, stored as read-only copies.
    """

    mechanical: MechanicalState
    force: np.ndarray
    accel: np.ndarray
    kinetic: float
    kinetic_prev: float
    damping: float = 0.0
    resets: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.mechanical, MechanicalState):
            raise TypeError("`mechanical` must be a lattice.state.MechanicalState; got "
                            f"{type(self.mechanical).__name__}.")
        for name in ("force", "accel"):
            a = readonly_copy(getattr(self, name), np.float64)
            if a.shape != self.mechanical.u.shape:
                raise SolverInputError(f"`{name}` must have the shape of `u` {self.mechanical.u.shape}; got {a.shape}.")
            object.__setattr__(self, name, a)


@dataclass(frozen=True, slots=True)
class RelaxInfo:
    """Diagnostics of :func:`relax`: steps, final residual and its bound, kinetic-energy resets."""

    converged: bool
    steps: int
    residual_norm: float
    tolerance: float
    method: str
    resets: int


# -- input checks -----------------------------------------------------------------------------------

def _check_model(model) -> ParticleModel:
    if not isinstance(model, ParticleModel):
        raise TypeError("`model` must be a lattice.model.ParticleModel (from lattice.discretize); got "
                        f"{type(model).__name__}.")
    return model


def _check_bonds(model, bonds) -> BondState | None:
    if bonds is not None and not isinstance(bonds, BondState):
        raise TypeError(f"`bonds` must be None or a lattice.state.BondState; got {type(bonds).__name__}.")
    return None if bonds is None else bonds.check(model)


def _finite_array(value, name: str, shape: tuple, hint: str = "") -> np.ndarray:
    """A float64 copy of ``value`` of exactly ``shape`` with finite entries (bools, strings refused)."""
    a = as_real_array(value, name, finite=False)
    if a.shape != shape:
        raise SolverInputError(f"`{name}` must have shape {shape}{hint}; got {a.shape}.")
    bad = ~np.isfinite(a)
    if bad.any():
        first = tuple(int(i) for i in np.argwhere(bad)[0]) if a.ndim else ()
        raise SolverInputError(f"`{name}` must be finite; got {int(bad.sum())} NaN or infinite value(s), the first "
                               f"{a[first]!r} at index {first}.")
    return a


def _positive(value, name: str, unit: str) -> float:
    v = as_real(value, name, SolverInputError)
    if not v > 0:
        raise SolverInputError(f"`{name}` must be > 0 [{unit}]; got {v!r}.")
    return v


def _as_masses(model, masses) -> np.ndarray:
    m = _finite_array(masses, "masses", (model.n_particles,), " (one per particle)")
    if np.any(m <= 0):
        raise SolverInputError(f"`masses` must be > 0 [kg]; got {int(np.sum(m <= 0))} entries <= 0 "
                               "(see solvers.explicit.particle_masses).")
    return m


def _as_damping(damping) -> float:
    c = as_real(damping, "damping", SolverInputError)
    if c < 0:
        raise SolverInputError(f"`damping` must be >= 0 [1/s]; got {c!r}.")
    return c


def _as_strain(model, strain) -> np.ndarray:
    nv = voigt_size(model.dim)
    if strain is None:
        return np.zeros(nv)
    return _finite_array(strain, "strain", (nv,), " (Voigt, engineering shear)")


def _as_threads(model, threads):
    """numba threads for a run: an int, or None for numba's setting ('auto' resolved by model size)."""
    if threads is None:
        return None
    if isinstance(threads, str):
        if threads == "auto":
            return 1 if model.n_dof <= SERIAL_MAX_DOF else None
        raise SolverInputError(f"`threads` must be None, 'auto' or an integer >= 1; got {threads!r}.")
    return as_int(threads, "threads", 1)


@contextmanager
def _numba_threads(threads):
    """Run the block with ``threads`` numba threads (None: unchanged); numba's setting is restored."""
    if threads is None:
        yield
        return
    old = numba.get_num_threads()
    new = min(threads, numba.config.NUMBA_NUM_THREADS)
    if new == old:
        yield
        return
    numba.set_num_threads(new)
    try:
        yield
    finally:
        numba.set_num_threads(old)


def _threaded(fn, threads):
    """``fn`` run under :func:`_numba_threads`."""
    if threads is None:
        return fn

    @functools.wraps(fn)
    def wrapped(*args, **kwargs):
        with _numba_threads(threads):
            return fn(*args, **kwargs)

    return wrapped


# -- masses and time steps --------------------------------------------------------------------------

def particle_masses(model: ParticleModel, density) -> np.ndarray:
    """(n,) particle masses [kg]: density of the particle's phase times the lattice's volume per
    particle (``structure.particle_volume a^d``, times the thickness in 2D).

    ``density`` is one value or one per phase [kg/m^3] (index = ``model.phase``), finite and > 0.
    """
    _check_model(model)
    rho = np.atleast_1d(as_real_array(density, "density", finite=False))
    n_ph = int(model.phase.max()) + 1 if model.n_particles else 1
    if rho.ndim != 1 or rho.size not in (1, n_ph):
        raise SolverInputError(f"`density` must be one value or one per phase ({n_ph}); got shape {rho.shape}.")
    if not np.all(np.isfinite(rho)) or np.any(rho <= 0):
        raise SolverInputError(f"`density` must be finite and > 0 [kg/m^3]; got {rho.tolist()}.")
    st = get_structure(model.structure, model.shells)
    vp = st.particle_volume * model.spacing**model.dim * (model.thickness if model.dim == 2 else 1.0)
    return (rho[model.phase] if rho.size > 1 else np.full(model.n_particles, rho[0])) * vp


def stiffness_row_sums(model: ParticleModel, bonds: BondState | None = None) -> np.ndarray:
    """(n, d) upper bounds of the Gershgorin row sums ``sum_j |K_ij|`` without assembling ``K``.

    With ``K = B^T H B`` (``lattice.energy``) entrywise ``|K| <= |B|^T |H| |B|``, and ``|H|`` is
    bounded by the bond Hessian built from ``|k|``, ``|tau|``, ``|w|``, so ``|B|^T |H| |B| 1`` is
    computed with the volumetric sums of those absolute values.
    """
    _check_model(model)
    return _row_sums(Evaluator(model, _check_bonds(model, bonds)))


def _row_sums(ev: Evaluator) -> np.ndarray:
    model = ev.model
    k, tau, w = np.abs(ev.k), np.abs(ev.tau), np.abs(ev.w)
    an = np.abs(ev.nvec)
    n, G = model.n_particles, ev.G
    s = an.sum(axis=1)  # (|B| 1)_b = 1/2 sum_a |n_ba| at each of the two ends
    i, j, c = model.bonds[:, 0], model.bonds[:, 1], model.vcell
    S = np.zeros((n, G))
    P = np.zeros((n, G))
    for end, p in ((0, i), (1, j)):
        np.add.at(S, (p, c), w[:, end] * s)
        np.add.at(P, (p, c), tau[:, end] * s)
    g = 2.0 * k * s + 0.5 * (tau[:, 0] * S[i, c] + w[:, 0] * P[i, c] + tau[:, 1] * S[j, c] + w[:, 1] * P[j, c])
    r = np.zeros((n, model.dim))
    np.add.at(r, i, 0.5 * an * g[:, None])
    np.add.at(r, j, 0.5 * an * g[:, None])
    return r


def _stable_step(r: np.ndarray, m: np.ndarray, damping: float) -> float:
    """``4 / (c + sqrt(c^2 + 4 w2))`` with ``w2 = max r / m`` (module docstring); inf without stiffness."""
    w2 = float(np.max(r / m[:, None])) if r.size else 0.0
    if w2 <= 0:
        return math.inf if damping == 0 else 2.0 / damping
    return 4.0 / (damping + math.sqrt(damping * damping + 4.0 * w2))


def stable_time_step(model: ParticleModel, masses, bonds: BondState | None = None, *, damping: float = 0.0) -> float:
    """A time step [s] below velocity Verlet's stability limit (module docstring).

    ``4 / (c + sqrt(c^2 + 4 max_p r_p / m_p))`` with the Gershgorin row sums ``r`` of
    :func:`stiffness_row_sums` and the mass-proportional ``damping`` ``c`` [1/s];
    ``2 / sqrt(max r / m)`` undamped. A guaranteed bound, typically 0.3-1 times the exact
    ``2 / omega_max``.

    Raises
    ------
    TypeError, SolverInputError
        ``masses`` not (n,) finite positive numbers, ``damping`` not a finite number >= 0.
    """
    _check_model(model)
    m = _as_masses(model, masses)
    c = _as_damping(damping)
    return _stable_step(stiffness_row_sums(model, bonds), m, c)


def continuum_time_step(model: ParticleModel, K: float, G: float, density: float) -> float:
    """Eq. 4.3.3: ``2 R / v_p`` with ``R`` half the first-neighbour distance and ``v_p`` of eq. 4.3.4.

    ``K``, ``G`` [Pa] and ``density`` [kg/m^3] must be finite and > 0.
    """
    _check_model(model)
    K, G = _positive(K, "K", "Pa"), _positive(G, "G", "Pa")
    density = _positive(density, "density", "kg/m^3")
    st = get_structure(model.structure, model.shells)
    R = 0.5 * st.nn_distance * model.spacing
    return float(2.0 * R / np.sqrt((K + 4.0 * G / 3.0) / density))


# -- drivers ------------------------------------------------------------------------------------------

class _Forces:
    """Forces of the fluctuation at a macroscopic strain, zero on fixed particles."""

    def __init__(self, model, bonds, fixed, threads):
        self.ev = Evaluator(model, bonds)
        self.fixed = fixed
        self.model = model
        self.threads = threads

    def __call__(self, u, strain):
        f = self.ev.forces(u[None], strain[None])[0]
        f[self.fixed] = 0.0
        return f

    def energy(self, u, strain) -> float:
        """Strain energy [J] of the fluctuation ``u`` at ``strain`` (a diagnostic)."""
        u = _finite_array(u, "u", (self.model.n_particles, self.model.dim))
        with _numba_threads(self.threads):
            return float(self.ev.energy(u[None], _as_strain(self.model, strain)[None])[0])

    def scale(self, strain) -> tuple[float, float]:
        """``(||f(0)||, ||g_aff||)``: the free-DOF affine force and the affine bond forces' norm."""
        zero = np.zeros((1, self.model.n_particles, self.model.dim))
        g = self.ev.bond_gradient(self.ev.half_elongations(zero, strain[None]))
        f = self.ev.forces_from_gradient(g)[0]
        f[self.fixed] = 0.0
        return float(np.linalg.norm(f)), float(np.linalg.norm(g))


def _initial(model, bonds, strain, u, v) -> MechanicalState:
    n, d = model.n_particles, model.dim
    e = _as_strain(model, strain)
    z = np.zeros((n, d))
    u = z if u is None else _finite_array(u, "u", (n, d))
    v = z if v is None else _finite_array(v, "v", (n, d))
    b = BondState.intact_all(model) if bonds is None else bonds
    return MechanicalState(u=u, v=v, strain=e, bonds=b)


def _check_state(model, state) -> MechanicalState:
    if not isinstance(state, ExplicitState):
        raise TypeError(f"`state` must be an ExplicitState (from init); got {type(state).__name__}.")
    mech = state.mechanical
    if mech.u.shape != (model.n_particles, model.dim):
        raise SolverInputError(f"`state` must belong to this model: u has shape {mech.u.shape}, the model "
                               f"({model.n_particles}, {model.dim}).")
    return mech


def _nonfinite(state, driver: str, step: int, hint: str) -> Exception:
    """The error for a step that produced a non-finite state: bad input, or a blow-up."""
    mech = state.mechanical
    for name, a in (("u", mech.u), ("v", mech.v), ("force", state.force), ("accel", state.accel)):
        if not np.all(np.isfinite(a)):
            return SolverInputError(f"`state` must be finite; its `{name}` holds NaN or infinite entries.")
    return ConvergenceError(f"{driver} blew up at step {step}: the state is no longer finite. {hint}")


def _verlet_parts(model, masses, dt, bonds, fixed, damping, dt_limit, threads):
    """Validated raw ``(init, step, forces, m)`` of velocity Verlet (no thread handling)."""
    _check_model(model)
    m = _as_masses(model, masses)
    dt = _positive(dt, "dt", "s")
    damping = _as_damping(damping)
    bonds = _check_bonds(model, bonds)
    fixed = as_fixed(model, fixed)
    threads = _as_threads(model, threads)
    limit = None if dt_limit is None else _positive(dt_limit, "dt_limit", "s")
    forces = _Forces(model, bonds, fixed, threads)
    dt_stable = _stable_step(_row_sums(forces.ev), m, damping)
    if dt > (dt_stable if limit is None else limit):
        where = (f"the stable time step {dt_stable:.6g} s (solvers.explicit.stable_time_step"
                 f"{f', damping={damping:g}' if damping else ''})") if limit is None else f"`dt_limit` = {limit:.6g} s"
        raise SolverInputError(f"`dt` must be <= {where}; got {dt:.6g} s. Lower `dt`"
                               f"{', e.g. to 0.9 x that' if limit is None else ''}.")
    m = m[:, None]
    hint = (f"The time step dt = {dt:.6g} s is probably above the stable one: stable_time_step(...) = "
            f"{dt_stable:.6g} s{f' (damping {damping:g})' if damping else ''}; lower `dt`.")

    def init(strain=None, u=None, v=None) -> ExplicitState:
        mech = _initial(model, bonds, strain, u, v)
        f = forces(mech.u, mech.strain)
        ke = 0.5 * float(np.sum(m * mech.v**2))
        return ExplicitState(mech, f, f / m, ke, ke, damping)

    def step(state: ExplicitState, strain=None) -> ExplicitState:
        mech = _check_state(model, state)
        e = mech.strain if strain is None else _as_strain(model, strain)
        with np.errstate(over="ignore", invalid="ignore"):  # a blow-up is reported below
            v_half = mech.v + 0.5 * dt * state.accel
            v_half[fixed] = 0.0
            u = mech.u + dt * v_half
            f = forces(u, e)
            a = f / m - damping * v_half
            v = v_half + 0.5 * dt * a
            v[fixed] = 0.0
            ke = 0.5 * float(np.sum(m * v**2))
        if not math.isfinite(ke):
            raise _nonfinite(state, "velocity Verlet", mech.step + 1, hint)
        new = dataclasses.replace(mech, u=u, v=v, strain=e, step=mech.step + 1, time=mech.time + dt)
        return ExplicitState(new, f, a, ke, state.kinetic, damping, state.resets)

    return init, step, forces, m


def _public(init, step, forces):
    """The thread-guarded ``(init, step)`` pair handed to users (``step.forces`` for diagnostics)."""
    init_t, step_t = _threaded(init, forces.threads), _threaded(step, forces.threads)
    step_t.forces = forces
    return init_t, step_t


_DRIVER_ARGS = """    bonds : ``lattice.state.BondState``; broken bonds carry no force.
    fixed : (n,) bool mask of particles held at their initial fluctuation (default: ``model.pinned``).
    threads : numba threads of the force kernels during each ``init`` / ``step`` call, restored
        afterwards: 'auto' (one thread up to ``SERIAL_MAX_DOF`` DOFs, numba's setting above), None
        (numba's setting) or an integer >= 1. Results do not depend on it."""


def verlet(model: ParticleModel, masses, dt: float, *, bonds: BondState | None = None, fixed=None,
           damping: float = 0.0, dt_limit: float | None = None, threads="auto"):
    """Velocity Verlet (module docstring). Returns ``(init, step)``.

    ``init(strain=None, u=None, v=None) -> ExplicitState``; ``step(state, strain=None)`` advances
    one time step, at a new macroscopic strain if given (a prescribed strain history).

    Parameters
    ----------
    masses : (n,) float64 particle masses [kg] (:func:`particle_masses`).
    dt : time step [s], at most :func:`stable_time_step` (with ``damping``) or ``dt_limit``.
    damping : mass-proportional damping ``c`` [1/s], >= 0.
    dt_limit : the largest admissible ``dt`` [s] instead of :func:`stable_time_step`, e.g. the exact
        ``2 / omega_max`` from the eigenvalues of ``M^-1 K`` (the Gershgorin bound is conservative).
{args}

    Raises
    ------
    TypeError, SolverInputError
        Bad arguments (named), checked before any work; ``dt`` above the stable time step.
    ConvergenceError
        From ``step``: the state became non-finite (a blow-up: ``dt`` above the true stability limit).
    """
    init, step, forces, _ = _verlet_parts(model, masses, dt, bonds, fixed, damping, dt_limit, threads)
    return _public(init, step, forces)


def _kinetic_parts(model, masses, dt, bonds, fixed, dt_limit, threads):
    init, vstep, forces, m = _verlet_parts(model, masses, dt, bonds, fixed, 0.0, dt_limit, threads)

    def step(state: ExplicitState, strain=None) -> ExplicitState:
        new = vstep(state, strain)
        if new.kinetic < state.kinetic:  # the kinetic energy peaked during the last step: stop every particle
            mech = dataclasses.replace(new.mechanical, v=np.zeros_like(new.mechanical.v))
            return dataclasses.replace(new, mechanical=mech, accel=new.force / m, kinetic=0.0,
                                       kinetic_prev=0.0, resets=new.resets + 1)
        return new

    return init, step, forces


def kinetic_damping(model: ParticleModel, masses, dt: float, *, bonds: BondState | None = None, fixed=None,
                    dt_limit: float | None = None, threads="auto"):
    """Undamped Verlet with Cundall's kinetic damping (module docstring). Returns ``(init, step)``.

    Arguments and errors as :func:`verlet` (without ``damping``).
    """
    return _public(*_kinetic_parts(model, masses, dt, bonds, fixed, dt_limit, threads))


def _adaptive_parts(model, bonds, fixed, threads):
    _check_model(model)
    bonds = _check_bonds(model, bonds)
    fixed = as_fixed(model, fixed)
    forces = _Forces(model, bonds, fixed, _as_threads(model, threads))
    M = 0.25 * _row_sums(forces.ev)  # eq. 4.3.9 with dt = 1, per DOF
    M[fixed] = 1.0
    if np.any(M <= 0):
        raise SolverInputError("a free particle has no stiffness (no intact bond): fix it before relaxing.")
    hess = forces.ev.hessian_apply
    hint = ("The fictitious masses bound the stiffness, so the stiffness is probably not positive "
            "semi-definite (check the bond parameters, e.g. lattice.discretize(check_stability=True)).")

    def init(strain=None, u=None, v=None) -> ExplicitState:
        mech = _initial(model, bonds, strain, u, v)
        f = forces(mech.u, mech.strain)
        return ExplicitState(mech, f, f / M, 0.0, 0.0, 0.0)

    def step(state: ExplicitState, strain=None) -> ExplicitState:
        mech = _check_state(model, state)
        e = mech.strain if strain is None else _as_strain(model, strain)
        u = mech.u
        with np.errstate(over="ignore", invalid="ignore"):  # a blow-up is reported below
            uMu = float(np.sum(M * u * u))
            uKu = float(np.sum(u * hess(u[None])[0])) if uMu > 0 else 0.0
            c = 2.0 * np.sqrt(uKu / uMu) if uMu > 0 and uKu > 0 else 0.0
            v = (2.0 - c) / (2.0 + c) * mech.v + 2.0 / (2.0 + c) * (state.force / M)  # eq. 4.3.7, dt = 1
            v[fixed] = 0.0
            u = u + v  # eq. 4.3.8
            f = forces(u, e)
            ke = 0.5 * float(np.sum(M * v * v))
        if not (math.isfinite(ke) and np.all(np.isfinite(f))):
            raise _nonfinite(state, "adaptive dynamic relaxation", mech.step + 1, hint)
        new = dataclasses.replace(mech, u=u, v=v, strain=e, step=mech.step + 1, time=mech.time + 1.0)
        return ExplicitState(new, f, f / M, ke, state.kinetic, c, state.resets)

    return init, step, forces


def adaptive_relaxation(model: ParticleModel, *, bonds: BondState | None = None, fixed=None, threads="auto"):
    """Underwood's adaptive dynamic relaxation (module docstring). Returns ``(init, step)``;
    the fictitious time step is 1 and ``state.mechanical.v`` holds ``u'(n - 1/2)``.

    Parameters
    ----------
{args}

    Raises
    ------
    TypeError, SolverInputError
        Bad arguments (named), or a free particle without stiffness.
    ConvergenceError
        From ``step``: the state became non-finite (a stiffness that is not positive semi-definite).
    """
    return _public(*_adaptive_parts(model, bonds, fixed, threads))


for _driver in (verlet, adaptive_relaxation):  # the shared parameter text, written once
    if _driver.__doc__:  # None under python -OO
        _driver.__doc__ = _driver.__doc__.format(args=_DRIVER_ARGS)
del _driver


def relax(model: ParticleModel, strain, *, method: str = "adaptive", masses=None, dt: float | None = None,
          bonds: BondState | None = None, fixed=None, rtol: float = 1e-8, f_scale: float | None = None,
          max_steps: int = 200_000, u0=None, progress: bool = False,
          threads="auto") -> tuple[MechanicalState, RelaxInfo]:
    """Static equilibrium of the fluctuation at macroscopic ``strain`` by dynamic relaxation.

    Parameters
    ----------
    strain : (nv,) macroscopic Voigt strain (engineering shear), finite.
    method : 'adaptive' (Underwood's aDR, no parameters) or 'kinetic' (Cundall's kinetic damping;
        needs ``masses`` and takes ``dt``, default ``KINETIC_DT_FACTOR`` (0.5) x ``stable_time_step``).
    rtol, f_scale : stop when ``||f(u)|| <= rtol * max(||f(0)||, f_scale)`` over the free DOFs
        (module docstring), ``0 < rtol < 1``. ``f_scale`` defaults to the norm of the affine
        bond forces of ``strain`` (as ``solvers.homogenize`` passes to ``solvers.solve``), so an
        equilibrated start (a homogeneous block, an implicit solution) stops at once. At zero
        strain (both scales zero) the initial force ``||f(u0)||`` is the scale.
    max_steps : raise ``ConvergenceError`` when the criterion is not met by then.
    u0 : initial fluctuation (n, d), e.g. a previous solution; not modified.
    progress : show a tqdm bar.
    bonds, fixed, threads : as :func:`verlet`.

    Returns the relaxed ``MechanicalState`` (velocity zero) and a :class:`RelaxInfo`.

    Raises
    ------
    TypeError, SolverInputError
        Bad arguments (named), checked before any step.
    ConvergenceError
        Not converged within ``max_steps``, or the run became unstable.
    """
    _check_model(model)
    if not isinstance(method, str) or method not in RELAX_METHODS:
        raise SolverInputError(f"`method` must be one of {', '.join(map(repr, RELAX_METHODS))}; got {method!r}.")
    e = _as_strain(model, strain)
    rtol = as_real(rtol, "rtol", SolverInputError)
    if not (0 < rtol < 1):
        raise SolverInputError(f"`rtol` must lie in (0, 1); got {rtol!r}.")
    if f_scale is not None:
        f_scale = as_real(f_scale, "f_scale", SolverInputError)
        if f_scale < 0:
            raise SolverInputError(f"`f_scale` must be None or a number >= 0 [N]; got {f_scale!r}.")
    if isinstance(max_steps, bool) or not isinstance(max_steps, numbers.Integral) or max_steps < 1:
        raise SolverInputError(f"`max_steps` must be an integer >= 1; got {max_steps!r}.")
    if not isinstance(progress, (bool, np.bool_)):
        raise TypeError(f"`progress` must be True or False; got {progress!r}.")
    u0 = None if u0 is None else _finite_array(u0, "u0", (model.n_particles, model.dim))
    if method == "kinetic":
        if masses is None:
            raise SolverInputError("method='kinetic' needs `masses` (solvers.explicit.particle_masses).")
        if dt is None:
            dt = KINETIC_DT_FACTOR * stable_time_step(model, masses, _check_bonds(model, bonds))
        init, step, forces = _kinetic_parts(model, masses, dt, bonds, fixed, None, threads)
    else:
        if masses is not None or dt is not None:
            raise SolverInputError("method='adaptive' chooses its own fictitious masses and time step; drop "
                                   "`masses` and `dt` (or use method='kinetic').")
        init, step, forces = _adaptive_parts(model, bonds, fixed, threads)
    with _numba_threads(forces.threads):
        return _relax_loop(init, step, forces, e, u0, method, rtol, f_scale, int(max_steps), progress)


def _relax_loop(init, step, forces, e, u0, method, rtol, f_scale, max_steps, progress):
    state = init(e, u=u0)
    f_aff, g_aff = forces.scale(e)
    scale = max(f_aff, g_aff if f_scale is None else f_scale)
    res = float(np.linalg.norm(state.force))
    tol = rtol * (scale if scale > 0 else res)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=max_steps, desc=f"relax ({method})", leave=False)
    energy0 = abs(float(forces.ev.energy(state.mechanical.u[None], e[None])[0])) + 1e-300
    try:
        while res > tol and state.mechanical.step < max_steps:
            state = step(state)
            res = float(np.linalg.norm(state.force))
            if bar is not None and state.mechanical.step % 100 == 0:
                bar.update(100)
                bar.set_postfix(res=f"{res / tol:.3g}")
            if state.kinetic > _BLOWUP * energy0:
                raise ConvergenceError(
                    f"dynamic relaxation ({method}) became unstable at step {state.mechanical.step}: the kinetic "
                    f"energy grew to {state.kinetic:.3g} J; lower `dt` below solvers.explicit.stable_time_step(...)."
                )
    finally:
        if bar is not None:
            bar.close()
    info = RelaxInfo(res <= tol, int(state.mechanical.step), res, tol, method, int(state.resets))
    if res > tol:
        raise ConvergenceError(
            f"dynamic relaxation ({method}) did not converge in {max_steps} steps: residual force "
            f"{res / tol:.3g} times the tolerance; raise `max_steps`, or use the implicit solver (solvers.solve)."
        )
    mech = dataclasses.replace(state.mechanical, v=np.zeros_like(state.mechanical.v))
    return mech, info
