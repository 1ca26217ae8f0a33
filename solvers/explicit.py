"""Explicit solvers (dissertation Sec. 4.3): velocity Verlet dynamics and dynamic relaxation.

The periodic fluctuation ``u`` (n, d) of a model under a macroscopic strain ``E`` (Voigt) obeys

    M u'' = f(u, E) - C u',      f = -dU/du  (``lattice.Evaluator.forces``)

with a diagonal mass matrix ``M`` (``m_p`` per particle, the same for every component). Drivers
follow the init/step pattern (JAX-MD ``fire_descent``): a factory binds the model and returns
``(init, step)``; ``init(...)`` builds an :class:`ExplicitState` and ``step(state)`` returns the
next one, never mutating its input.

``verlet``
    velocity Verlet (eq. 4.3.2) with optional mass-proportional damping ``C = c M``::

        v(t + dt/2) = v(t) + dt/2 a(t),   u(t + dt) = u(t) + dt v(t + dt/2),
        a(t + dt) = M^-1 f(t + dt) - c v(t + dt/2),   v(t + dt) = v(t + dt/2) + dt/2 a(t + dt)

    For the linear model the scheme is stable iff ``dt < 2 / omega_max`` with ``omega_max^2``
    the largest eigenvalue of ``M^-1 K``. :func:`stable_time_step` bounds it from below without
    assembling ``K``: the Gershgorin row sums of ``|K| <= |B|^T |H| |B|`` (``lattice.energy``:
    ``K = B^T H B``) give ``omega_max^2 <= max_p r_p / m_p``, so ``2 / sqrt(max r/m)`` is safe.
    Eq. 4.3.3's ``2 R / v_p`` with ``v_p = sqrt((K + 4 G / 3) / rho)`` (eq. 4.3.4) is the
    continuum estimate; the tests compare all three on small models.
``kinetic_damping``
    Cundall's kinetic damping (Sec. 4.3.2): undamped Verlet steps; when the kinetic energy has
    passed a peak (it fell in the last step) every velocity is set to zero.
``adaptive_relaxation``
    Underwood's adaptive dynamic relaxation (eqs. 4.3.5-4.3.10): ``dt = 1``, fictitious masses
    ``m_i = 1/4 dt^2 sum_j |K_ij|`` (per DOF, eq. 4.3.9; the matrix-free Gershgorin bound above),
    central differences with ``C = c M`` and ``c^n = 2 sqrt(u.K u / u.M u)`` (eq. 4.3.10, K the
    exact linear stiffness here), ``c = 0`` when the quotient is not positive.

:func:`relax` runs either relaxation until the free-DOF residual force meets
``||f|| <= rtol * max(||f_0||, f_scale)`` (the CG criterion of ``solvers.implicit``) and raises
``ConvergenceError`` after ``max_steps``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from lattice.energy import Evaluator
from lattice.model import ParticleModel
from lattice.state import BondState, MechanicalState
from lattice.structures import get_structure

from .errors import ConvergenceError, SolverInputError

__all__ = ["ExplicitState", "RelaxInfo", "particle_masses", "stiffness_row_sums", "stable_time_step",
           "continuum_time_step", "verlet", "kinetic_damping", "adaptive_relaxation", "relax", "RELAX_METHODS"]

RELAX_METHODS = ("adaptive", "kinetic")
#: A step whose total energy exceeds this multiple of the largest energy seen so far is unstable.
_BLOWUP = 1e6


@dataclass(frozen=True, slots=True, eq=False)
class ExplicitState:
    """State of an explicit driver: the mechanical state, the current forces and accelerations,
    the kinetic energy of the last two steps and the damping coefficient in use."""

    mechanical: MechanicalState
    force: np.ndarray
    accel: np.ndarray
    kinetic: float
    kinetic_prev: float
    damping: float = 0.0
    resets: int = 0


@dataclass(frozen=True, slots=True)
class RelaxInfo:
    """Diagnostics of :func:`relax`: steps, final residual and its bound, kinetic-energy resets."""

    converged: bool
    steps: int
    residual_norm: float
    tolerance: float
    method: str
    resets: int


def particle_masses(model: ParticleModel, density) -> np.ndarray:
    """(n,) particle masses [kg]: density of the particle's phase times the lattice's volume per
    particle (``structure.particle_volume a^d``, times the thickness in 2D).

    ``density`` is one value or one per phase [kg/m^3] (index = ``model.phase``).
    """
    rho = np.atleast_1d(np.asarray(density, dtype=float))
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
    ev = Evaluator(model, bonds)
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


def stable_time_step(model: ParticleModel, masses, bonds: BondState | None = None) -> float:
    """A time step below Verlet's stability limit: ``2 / sqrt(max_p r_p / m_p)`` (module docstring)."""
    m = _as_masses(model, masses)
    r = stiffness_row_sums(model, bonds)
    return float(2.0 / np.sqrt(np.max(r / m[:, None])))


def continuum_time_step(model: ParticleModel, K: float, G: float, density: float) -> float:
    """Eq. 4.3.3: ``2 R / v_p`` with ``R`` half the first-neighbour distance and ``v_p`` of eq. 4.3.4."""
    st = get_structure(model.structure, model.shells)
    R = 0.5 * st.nn_distance * model.spacing
    return float(2.0 * R / np.sqrt((K + 4.0 * G / 3.0) / density))


def _as_masses(model, masses) -> np.ndarray:
    m = np.asarray(masses, dtype=float)
    if m.shape != (model.n_particles,):
        raise SolverInputError(f"`masses` must have shape ({model.n_particles},); got {m.shape}.")
    if not np.all(np.isfinite(m)) or np.any(m <= 0):
        raise SolverInputError("`masses` must be finite and > 0 [kg] (see solvers.explicit.particle_masses).")
    return m


def _as_time_step(dt) -> float:
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating)) or not np.isfinite(dt) or dt <= 0:
        raise SolverInputError(f"`dt` must be a positive time step [s]; got {dt!r}. See solvers.stable_time_step.")
    return float(dt)


def _fixed_mask(model, fixed):
    if fixed is None:
        out = np.zeros(model.n_particles, dtype=bool)
        out[model.pinned] = True
        return out
    out = np.asarray(fixed, dtype=bool)
    if out.shape != (model.n_particles,):
        raise SolverInputError(f"`fixed` must be a boolean mask of shape ({model.n_particles},); got {out.shape}.")
    return out


class _Forces:
    """Forces of the fluctuation at a macroscopic strain, zero on fixed particles."""

    def __init__(self, model, bonds, fixed):
        self.ev = Evaluator(model, bonds)
        self.fixed = fixed
        self.model = model

    def __call__(self, u, strain):
        f = self.ev.forces(u[None], np.asarray(strain, float)[None])[0]
        f[self.fixed] = 0.0
        return f

    def energy(self, u, strain):
        return float(self.ev.energy(u[None], np.asarray(strain, float)[None])[0])


def _initial(model, bonds, strain, u, v):
    nv = 6 if model.dim == 3 else 3
    e = np.zeros(nv) if strain is None else np.asarray(strain, float)
    if e.shape != (nv,):
        raise SolverInputError(f"`strain` must have shape ({nv},) (Voigt, engineering shear); got {e.shape}.")
    z = np.zeros((model.n_particles, model.dim))
    b = BondState.intact_all(model) if bonds is None else bonds.check(model)
    return MechanicalState(u=z if u is None else u, v=z if v is None else v, strain=e, bonds=b)


def verlet(model: ParticleModel, masses, dt: float, *, bonds: BondState | None = None, fixed=None,
           damping: float = 0.0):
    """Velocity Verlet (module docstring). Returns ``(init, step)``.

    ``init(strain=None, u=None, v=None) -> ExplicitState``; ``step(state, strain=None)`` advances
    one time step, at a new macroscopic strain if given (a prescribed strain history).
    """
    m = _as_masses(model, masses)[:, None]
    dt = _as_time_step(dt)
    if not (np.isfinite(damping) and damping >= 0):
        raise SolverInputError(f"`damping` must be >= 0 [1/s]; got {damping!r}.")
    fixed = _fixed_mask(model, fixed)
    forces = _Forces(model, bonds, fixed)

    def init(strain=None, u=None, v=None) -> ExplicitState:
        mech = _initial(model, bonds, strain, u, v)
        f = forces(mech.u, mech.strain)
        ke = 0.5 * float(np.sum(m * mech.v**2))
        return ExplicitState(mech, f, f / m, ke, ke, damping)

    def step(state: ExplicitState, strain=None) -> ExplicitState:
        mech = state.mechanical
        e = mech.strain if strain is None else np.asarray(strain, float)
        v_half = mech.v + 0.5 * dt * state.accel
        v_half[fixed] = 0.0
        u = mech.u + dt * v_half
        f = forces(u, e)
        a = f / m - damping * v_half
        v = v_half + 0.5 * dt * a
        v[fixed] = 0.0
        ke = 0.5 * float(np.sum(m * v**2))
        new = dataclasses.replace(mech, u=u, v=v, strain=e, step=mech.step + 1, time=mech.time + dt)
        return ExplicitState(new, f, a, ke, state.kinetic, damping, state.resets)

    step.forces = forces
    return init, step


def kinetic_damping(model: ParticleModel, masses, dt: float, *, bonds: BondState | None = None, fixed=None):
    """Undamped Verlet with Cundall's kinetic damping (module docstring). Returns ``(init, step)``."""
    init, vstep = verlet(model, masses, dt, bonds=bonds, fixed=fixed)

    def step(state: ExplicitState, strain=None) -> ExplicitState:
        new = vstep(state, strain)
        if new.kinetic < state.kinetic:  # the kinetic energy peaked during the last step: stop every particle
            mech = dataclasses.replace(new.mechanical, v=np.zeros_like(new.mechanical.v))
            return dataclasses.replace(new, mechanical=mech, accel=new.force / vstep_masses, kinetic=0.0,
                                       kinetic_prev=0.0, resets=new.resets + 1)
        return new

    vstep_masses = _as_masses(model, masses)[:, None]
    step.forces = vstep.forces
    return init, step


def adaptive_relaxation(model: ParticleModel, *, bonds: BondState | None = None, fixed=None):
    """Underwood's adaptive dynamic relaxation (module docstring). Returns ``(init, step)``;
    the fictitious time step is 1 and ``state.mechanical.v`` holds ``u'(n - 1/2)``."""
    fixed = _fixed_mask(model, fixed)
    forces = _Forces(model, bonds, fixed)
    M = 0.25 * stiffness_row_sums(model, bonds)  # eq. 4.3.9 with dt = 1, per DOF
    M[fixed] = 1.0
    if np.any(M <= 0):
        raise SolverInputError("a free particle has no stiffness (no intact bond): fix it before relaxing.")
    hess = forces.ev.hessian_apply

    def init(strain=None, u=None, v=None) -> ExplicitState:
        mech = _initial(model, bonds, strain, u, v)
        f = forces(mech.u, mech.strain)
        return ExplicitState(mech, f, f / M, 0.0, 0.0, 0.0)

    def step(state: ExplicitState, strain=None) -> ExplicitState:
        mech = state.mechanical
        e = mech.strain if strain is None else np.asarray(strain, float)
        u = mech.u
        uMu = float(np.sum(M * u * u))
        uKu = float(np.sum(u * hess(u[None])[0])) if uMu > 0 else 0.0
        c = 2.0 * np.sqrt(uKu / uMu) if uMu > 0 and uKu > 0 else 0.0
        v = (2.0 - c) / (2.0 + c) * mech.v + 2.0 / (2.0 + c) * (state.force / M)  # eq. 4.3.7, dt = 1
        v[fixed] = 0.0
        u = u + v  # eq. 4.3.8
        f = forces(u, e)
        ke = 0.5 * float(np.sum(M * v * v))
        new = dataclasses.replace(mech, u=u, v=v, strain=e, step=mech.step + 1, time=mech.time + 1.0)
        return ExplicitState(new, f, f / M, ke, state.kinetic, c, state.resets)

    step.forces = forces
    return init, step


def relax(model: ParticleModel, strain, *, method: str = "adaptive", masses=None, dt: float | None = None,
          bonds: BondState | None = None, fixed=None, rtol: float = 1e-8, f_scale: float = 0.0,
          max_steps: int = 200_000, u0=None, progress: bool = False) -> tuple[MechanicalState, RelaxInfo]:
    """Static equilibrium of the fluctuation at macroscopic ``strain`` by dynamic relaxation.

    Parameters
    ----------
    method : 'adaptive' (Underwood's aDR, no parameters) or 'kinetic' (Cundall's kinetic damping;
        needs ``masses`` and takes ``dt``, default 0.9 x ``stable_time_step``).
    rtol, f_scale : stop when ``||f|| <= rtol * max(||f_0||, f_scale)`` over the free DOFs.
    max_steps : raise ``ConvergenceError`` when the criterion is not met by then.
    u0 : initial fluctuation (n, d), e.g. a previous solution.

    Returns the relaxed ``MechanicalState`` (velocity zero) and a :class:`RelaxInfo`.
    """
    if method not in RELAX_METHODS:
        raise SolverInputError(f"`method` must be one of {', '.join(map(repr, RELAX_METHODS))}; got {method!r}.")
    if not (0 < rtol < 1):
        raise SolverInputError(f"`rtol` must lie in (0, 1); got {rtol!r}.")
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise SolverInputError(f"`max_steps` must be an integer >= 1; got {max_steps!r}.")
    if method == "kinetic":
        if masses is None:
            raise SolverInputError("method='kinetic' needs `masses` (solvers.explicit.particle_masses).")
        dt = 0.9 * stable_time_step(model, masses, bonds) if dt is None else dt
        init, step = kinetic_damping(model, masses, dt, bonds=bonds, fixed=fixed)
    else:
        if masses is not None or dt is not None:
            raise SolverInputError("method='adaptive' chooses its own fictitious masses and time step; drop "
                                   "`masses` and `dt` (or use method='kinetic').")
        init, step = adaptive_relaxation(model, bonds=bonds, fixed=fixed)
    state = init(strain, u=None if u0 is None else np.asarray(u0, float))
    tol = rtol * max(float(np.linalg.norm(state.force)), f_scale)
    res = float(np.linalg.norm(state.force))
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=max_steps, desc=f"relax ({method})", leave=False)
    energy0 = abs(step.forces.energy(state.mechanical.u, state.mechanical.strain)) + 1e-300
    try:
        while res > tol and state.mechanical.step < max_steps:
            state = step(state)
            res = float(np.linalg.norm(state.force))
            if bar is not None and state.mechanical.step % 100 == 0:
                bar.update(100)
                bar.set_postfix(res=f"{res / tol:.3g}")
            if not np.isfinite(res) or state.kinetic > _BLOWUP * energy0:
                raise ConvergenceError(
                    f"dynamic relaxation ({method}) became unstable at step {state.mechanical.step}: the kinetic "
                    f"energy grew to {state.kinetic:.3g} J; lower `dt` below solvers.stable_time_step(...)."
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
