"""The state of a fracture run and its events: :func:`init` and :func:`step` (``solvers.fracture``)."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from lattice.model import ParticleModel
from lattice.state import BondState
from rve.errors import InputError

from ..loading import LoadPath
from .problem import FractureProblem, make_problem
from .settings import ZERO_TENSION, FractureSettings
from .system import Solution, solve_state

__all__ = ["FractureState", "init", "start", "step", "ROW_KEYS"]

#: Keys of an event record (``FractureState.rows``), as ``step`` writes them.
ROW_KEYS = ("event", "load", "stress_critical", "stress_relaxed", "strain_critical", "stress_voigt_critical",
            "strain_relaxed", "stress_voigt_relaxed", "broken", "broken_total", "rounds", "energy_critical",
            "energy_relaxed", "dissipated", "dissipated_total", "solves", "iterations", "n_floating", "first_bond",
            "n_first")


@dataclass(frozen=True, slots=True, eq=False)
class FractureState:
    """State of an event-driven run; ``step`` returns a new one.

    Attributes
    ----------
    problem : the FractureProblem (shared, not copied)
    bonds : BondState of intact bonds
    broken_at : (m,) int64 event at which each bond broke (-1: intact)
    responses : (nr, n, d) unit fluctuation responses of the current bond state (warm start)
    dl, g : (nr, m) unit half elongations and bond gradients of the current state
    C : (nv, nv) secant stiffness (None for a pure strain path)
    e_hat : (nv,) path strain direction, or None when the RVE cannot carry the path
    floating : (n,) bool particles in clusters cut loose
    load : current load multiplier (after the last event)
    event : events done
    status : one of STATUSES
    peak : largest critical path stress so far
    rows : tuple of per-event records (dicts)
    solves, iterations : counters
    pc_built_on : (m,) bool intact mask the current preconditioner was built on
    pc_base_iters : fewest iterations (> 0) of a solve with the current preconditioner (its rebuild rule)
    """

    problem: FractureProblem
    bonds: BondState
    broken_at: np.ndarray
    solution: Solution
    load: float = 0.0
    event: int = 0
    status: str = "loading"
    peak: float = 0.0
    rows: tuple = ()
    solves: int = 0
    iterations: int = 0
    pc_built_on: np.ndarray | None = None
    pc_base_iters: int = 0
    pc_builds: int = 0
    wall_time: float = 0.0
    initial_stiffness: float = 0.0

    @property
    def done(self) -> bool:
        return self.status != "loading"

    @property
    def responses(self) -> np.ndarray:
        return self.solution.responses

    @property
    def C(self) -> np.ndarray | None:
        return self.solution.C

    @property
    def e_hat(self) -> np.ndarray | None:
        return self.solution.e_hat

    @property
    def floating(self) -> np.ndarray:
        return self.solution.floating

    @property
    def n_broken(self) -> int:
        return self.bonds.n_broken

    # -- derived quantities of the current bond state -------------------------------------------------
    def path_response(self):
        """Per unit load along the path: ``(mu, dl, g, sigma, s)`` (None when the path cannot be carried)."""
        return self.solution.path_response(self.problem)


def init(model: ParticleModel, criteria, path: LoadPath, *, materials=None, settings: FractureSettings | None = None,
         thresholds: np.ndarray | None = None) -> FractureState:
    """The unloaded state of ``model`` with every bond intact (one solve of the unit responses).

    Parameters
    ----------
    model : ParticleModel.
    criteria : ``lattice.failure.FailureCriteria`` (or None with explicit ``thresholds`` and
        ``criteria`` a measure name 'stretch' / 'force').
    path : ``solvers.loading.LoadPath`` of the model's dimension.
    materials : the scene, or one Material per phase (needed by TensileStrength criteria).
    settings : FractureSettings (defaults if None).
    thresholds : (m,) positive finite thresholds overriding the criteria's (``criteria`` then names
        the measure, and ``materials`` must be None).

    Raises
    ------
    TypeError
        An argument of the wrong type (a scene instead of a model, a dict instead of
        FractureSettings, ...), named in the message.
    InputError
        Negative springs, a path of the wrong dimension, bad criteria or thresholds, CG options
        with the direct solver, a path the intact RVE cannot carry. All but the last before any solve.
    """
    return start(make_problem(model, criteria, path, materials, settings, thresholds))


def start(problem: FractureProblem) -> FractureState:
    """The unloaded state of ``problem`` (one solve of the unit responses)."""
    model, path = problem.model, problem.path
    t0 = time.perf_counter()
    bonds = BondState.intact_all(model)
    solved, built, base, rebuilt = solve_state(problem, bonds, None, None, 0, unit=True)
    if solved.e_hat is None:
        raise InputError(f"the intact RVE cannot carry the path {path.describe()} (singular path system).")
    broken_at = -np.ones(model.n_bonds, dtype=np.int64)
    freeze(broken_at, built)
    state = FractureState(problem, bonds, broken_at, solved, solves=1, iterations=solved.iterations, pc_built_on=built,
                          pc_base_iters=base, pc_builds=int(rebuilt), wall_time=time.perf_counter() - t0)
    return replace(state, initial_stiffness=float(state.path_response()[4]))


def freeze(*arrays):
    for a in arrays:
        if a is not None:
            a.setflags(write=False)


@dataclass(frozen=True, slots=True)
class _Critical:
    """The critical state of one event: load, strain, stress, path stress, energy, first bonds."""

    load: float
    strain: np.ndarray
    stress: np.ndarray
    s: float
    energy: float
    first: np.ndarray


def _critical(state: FractureState):
    """The next critical state of ``state``, or the status that ends the run ('cut', 'no-tension', 'limit')."""
    pb, model = state.problem, state.problem.model
    resp = state.path_response()
    if resp is None:
        return "cut"
    mu, dl, g, sig_hat, s_hat = resp
    active = state.bonds.intact & ~state.floating[model.bonds[:, 0]] & ~state.floating[model.bonds[:, 1]]
    tension = mu > ZERO_TENSION * (np.abs(mu[active]).max() if np.any(active) else 0.0)
    r = np.where(active & tension, mu / pb.thresholds, 0.0)
    rmax = float(r.max()) if r.size else 0.0
    if not rmax > 0:
        return "no-tension"
    lam = 1.0 / rmax
    if pb.settings.max_load is not None and lam > pb.settings.max_load:
        return "limit"
    first = np.flatnonzero(r >= (1.0 - pb.settings.tie_tol) * rmax)
    return _Critical(lam, lam * state.e_hat, lam * sig_hat, lam * s_hat, 0.5 * lam * lam * float(dl @ g), first)


@dataclass
class _Avalanche:
    """Running totals of one event's avalanche."""

    bonds: BondState
    broken_at: np.ndarray
    solved: Solution
    built: np.ndarray | None
    base: int
    builds: int
    solves: int
    iterations: int
    rounds: int = 0
    n_new: int = 0

    def resolve(self, pb: FractureProblem, prev, unit: bool = False):
        self.solved, self.built, self.base, rebuilt = solve_state(pb, self.bonds, prev, self.built, self.base,
                                                                  unit=unit)
        self.builds += int(rebuilt)
        self.solves += 1
        self.iterations += self.solved.iterations
        return self.solved.path_response(pb)

    def break_(self, bonds: np.ndarray, event: int) -> None:
        self.bonds = self.bonds.with_broken(bonds)
        self.broken_at[bonds] = event
        self.n_new += int(bonds.size)


def _avalanche(state: FractureState, crit: _Critical, event: int) -> _Avalanche:
    """Break the first bonds, then re-solve at the same load and break every bond that reaches its
    threshold, until none does or the RVE no longer carries the path (one solve per round)."""
    pb, model, st = state.problem, state.problem.model, state.problem.settings
    av = _Avalanche(state.bonds, state.broken_at.copy(), state.solution, state.pc_built_on, state.pc_base_iters,
                    state.pc_builds, state.solves, state.iterations)
    av.break_(crit.first, event)
    peak_now = max(state.peak, crit.s)
    lam = crit.load
    while True:
        av.rounds += 1
        resp = av.resolve(pb, av.solved)
        if av.solved.beta is not None and lam * resp[4] <= st.stop_ratio * peak_now:
            # the run may end here: the unit responses decide, as without path solves, whether the RVE can
            # still carry the path ('cut') or fails ('failed')
            resp = av.resolve(pb, None, unit=True)
        if av.solved.e_hat is None:
            return av
        fl = av.solved.floating
        act = av.bonds.intact & ~fl[model.bonds[:, 0]] & ~fl[model.bonds[:, 1]]
        over = np.flatnonzero(act & (resp[0] > 0) & (lam * resp[0] >= (1.0 - st.tie_tol) * pb.thresholds))
        if over.size == 0:
            return av
        av.break_(over, event)


def _relaxed(pb: FractureProblem, solved: Solution, crit: _Critical):
    """(strain, stress, path stress, energy, status) after the avalanche at the critical load."""
    if solved.e_hat is None:
        return crit.strain.copy(), np.zeros_like(crit.stress), 0.0, 0.0, "cut"
    lam = crit.load
    _, dl_r, g_r, sig_hat_r, s_hat_r = solved.path_response(pb)
    return lam * solved.e_hat, lam * sig_hat_r, lam * s_hat_r, 0.5 * lam * lam * float(dl_r @ g_r), "loading"


def step(state: FractureState) -> FractureState:
    """One event: scale to the next critical load, break, avalanche at fixed load (module docstring)."""
    if not isinstance(state, FractureState):
        raise TypeError(f"`state` must be a FractureState (fracture.init); got {type(state).__name__}.")
    if state.done:
        return state
    t0 = time.perf_counter()
    pb, st = state.problem, state.problem.settings
    crit = _critical(state)
    if isinstance(crit, str):
        return replace(state, status=crit)
    event = state.event + 1
    av = _avalanche(state, crit, event)
    e_r, sig_r, s_r, U_r, status = _relaxed(pb, av.solved, crit)
    D = crit.energy - U_r + pb.model.volume * pb.path.relax_work(crit.load, e_r - crit.strain)
    peak = max(state.peak, crit.s)
    prev_D = state.rows[-1]["dissipated_total"] if state.rows else 0.0
    row = {
        "event": event, "load": crit.load, "stress_critical": crit.s, "stress_relaxed": s_r,
        "strain_critical": [float(x) for x in crit.strain], "stress_voigt_critical": [float(x) for x in crit.stress],
        "strain_relaxed": [float(x) for x in e_r], "stress_voigt_relaxed": [float(x) for x in sig_r],
        "broken": av.n_new, "broken_total": int(av.bonds.n_broken), "rounds": av.rounds,
        "energy_critical": crit.energy, "energy_relaxed": U_r, "dissipated": D, "dissipated_total": prev_D + D,
        "solves": av.solves - state.solves, "iterations": av.iterations - state.iterations,
        "n_floating": int(np.count_nonzero(av.solved.floating)), "first_bond": int(crit.first[0]),
        "n_first": int(crit.first.size),
    }
    if status == "loading" and s_r <= st.stop_ratio * peak:
        status = "failed"
    if status == "loading" and st.max_events is not None and event >= st.max_events:
        status = "limit"
    freeze(av.broken_at)
    return replace(state, bonds=av.bonds, broken_at=av.broken_at, solution=av.solved, load=crit.load, event=event,
                   status=status, peak=peak, rows=state.rows + (row,), solves=av.solves, iterations=av.iterations,
                   pc_built_on=av.built, pc_base_iters=av.base, pc_builds=av.builds,
                   wall_time=state.wall_time + time.perf_counter() - t0)
