"""Event-driven (sequentially linear) quasi-static fracture of a periodic RVE.

Between two breaks the model is linear. For the current bond state the ``nr`` unit responses
(the ``nv`` unit Voigt strains, or the one path strain of a pure strain path) are solved once,
``K w_a = f_a`` (periodic fluctuation, warm-started from the previous event's responses), and give
the half elongations ``dl_a = A e_a + B w_a``, the bond gradients ``g_a = H dl_a`` and the secant
stiffness ``C_ab = dl_a . g_b / V``. The load path (:mod:`solvers.loading`) gives the strain
direction ``e_hat`` of the damaged RVE, so that at load ``lambda``

    e = lambda e_hat,   dl = lambda sum_a e_hat_a dl_a,   sigma = lambda C e_hat,
    U = 1/2 lambda^2 V e_hat . C e_hat.

One right-hand side per solve (``FractureSettings.rhs = 'path'``, the default with CG): a path
with stress constraints does not need ``C``, only the path state. Writing its strains
``e = lambda (e_G + Q^T beta)`` (``LoadPath.strain_basis``: ``G e = lambda g`` for every ``beta``),
the state at ``lambda = 1`` minimizes ``Pi(u, beta) = 1/2 dl . H dl - V q . beta`` with
``dl = B u + A e`` over the fluctuation and the free strain components; stationarity in ``beta`` is
``Q sigma = q``. ``Pi`` is a quadratic form whose Schur complement on ``beta`` is ``V Q C Q^T``
(positive definite while the RVE carries the path), solved by PCG on the bordered system
(``_PathSystem``: the grain-AMG / FFT preconditioner on ``u``, ``(Q D Q^T)^-1`` with the affine
stiffness ``D = A^T H A`` on ``beta``), warm-started from the previous state. By linearity the
state at any ``lambda`` is ``lambda`` times it, so the critical load below stays exact. Stopping
rule of that CG: ``||r_u|| <= rtol max(||f_u||, f_scale)`` on the force rows (as for the unit
responses) and ``||r_beta|| <= rtol max(||f_beta||, ||Q D_0 Q^T||)`` on the stress-constraint rows
(``D_0`` of the intact RVE). It replaces the ``nv`` unit solves (6 right-hand sides in 3D) by one.
The unit responses are still solved at the start (the carry check and ``initial_stiffness``) and
whenever a round's path stress falls to ``stop_ratio`` times the peak or the path solve fails
(breakdown, or more than ``PATH_MAXITER_FACTOR * rebuild_factor`` times the base iterations): they
decide 'cut' against 'failed' exactly as without path solves. Not detected by path solves: a
singular ``[G; Q C]`` while the path stress is still carried (a crack parallel to a uniaxial load
cutting the box, which leaves the lateral strains undetermined but every bond ratio defined); the
run then goes on where the unit route stops with 'cut'.

With the bond measure per unit load ``mu_b`` (bond strain ``2 dl_b / L_b`` or force ``g_b / 2``,
:mod:`lattice.failure`) and the threshold ``t_b``, the ratio ``r_b = mu_b / t_b`` of every intact
bond in tension (``mu_b > 0``) fixes the next critical load exactly:

    lambda_c = 1 / max_b r_b.

Bonds whose measure is below ``ZERO_TENSION`` (1e-9) times the largest one count as unloaded
(round-off of an exact zero). One *event* is: scale the load to ``lambda_c`` (the critical state,
a peak of the saw-tooth),
break every bond with ``r_b >= (1 - tie_tol) max r`` (bonds that tie with the most critical one,
e.g. a whole direction group of a homogeneous lattice, break together, in bond order), re-solve at
the same macroscopic state (``lambda`` fixed, so the strain-controlled part of the path stays and
the stress-controlled part keeps its value) and break every bond whose ratio at ``lambda_c`` now
reaches ``1 - tie_tol``; repeat (an *avalanche*, one solve per round) until none does (the relaxed
state). Each round costs one batched solve. The energy released in an event is

    D = U_critical - U_relaxed + V lambda_c q . beta      (external work of the stress constraints,
                                                           zero for every path with q = 0)

and along the ray between events no energy is dissipated (the secant path of a linear body), so
the dissipated energy is the sum of the events' ``D`` and ``W_ext = U + D`` (tested).

Clusters cut loose by a crack (``lattice.state.connectivity(...).floating``) carry no load at any
macroscopic strain: their exact equilibrium is a rigid motion with zero energy. They are taken out
of the mechanics (their particles fixed, their bonds dropped from the energy, not counted as broken
and never breaking) and counted in ``n_floating``.

Stopping: complete failure ('failed') when the relaxed path stress falls to ``stop_ratio`` times
the peak (a crack that cuts the box normal to a uniaxial stress opens at zero stress under the
axial-strain control of ``uniaxial_stress``); 'cut' when the path system ``[G; Q C]`` becomes
singular (only a purely stress-controlled ``mixed`` path can lose it). Singular means that the
smallest singular value of its stress block ``P C P^T`` is below ``1 / SINGULAR_COND`` (1e-12) times
the larger of its largest one and the affine stiffness of the intact RVE on that block
(``LoadPath.direction``): a dimensionless test, so that a material in Pa, GPa or any other unit,
stiff or nearly incompressible, gives the same run. 'no-tension' when no intact bond is in tension
(the path breaks nothing more, e.g. pure compression); 'limit' at ``max_events`` / ``max_load`` /
``max_seconds``.

Checkpoints (:func:`run` with ``checkpoint``, :func:`save_checkpoint`) hold the bond state, the
responses, the preconditioner's build mask, the counters and the event records, with the problem's
fingerprint and the settings that change the result (``FractureProblem.checkpoint_settings``); a
resume refuses a checkpoint of another problem or other settings and a damaged file, naming what
differs. A run stopped at a limit resumes under the current limits and then runs exactly as a run
that was never stopped (the same curve and broken bonds, tested).

Linear solver per round (measured in BENCHMARKS.md and benchmarks/results/strength_perf.md):
sparse direct (``splu``, a new factorization per round, the unit responses) for 2D models up to
``solvers.implicit.DIRECT_MAX_DOF`` DOFs, else PCG (path solves, above) warm-started from the
previous state with the grain-AMG preconditioner (built on the current damage and rebuilt when a
solve needs more than ``rebuild_factor`` times the iterations of the first solve after the last
build; 'fft', the reference medium, never needs a rebuild but needs five times more iterations).
The CG stopping rule of the unit responses is ``||f - K w|| <= rtol max(||f||, f_scale)`` with
``f_scale`` the undamaged affine force norm, i.e. an absolute accuracy fixed for the whole run
(default rtol 1e-10). The break sequence is tested to be the same with PCG at ``rtol`` 1e-8 and
1e-10, with one or ``nv`` right-hand sides and with the direct solver.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import time
from dataclasses import dataclass, field, replace

import numpy as np

from lattice.energy import Evaluator, voigt_size
from lattice.failure import MEASURES, FailureCriteria, bond_measure, bond_thresholds, check_fracture_lattice
from lattice.model import BOND_KINDS, ParticleModel
from lattice.state import BondState, connectivity
from rve._validation import as_real_array
from rve.errors import ConvergenceError, InputError

from . import _kernels
from ._validation import as_choice, as_count, as_flag, as_real_in
from .implicit import DIRECT_MAX_DOF, METHODS, PRECONDITIONERS, solve
from .preconditioners import build_preconditioner
from .loading import LoadPath, _complement
from .grain_preconditioner import GrainAMGPreconditioner
from .preconditioners import FFTPreconditioner

__all__ = ["FractureSettings", "FractureProblem", "FractureState", "Solution", "FractureResult", "init", "step", "run",
           "strength", "save_checkpoint", "load_checkpoint", "CheckpointError", "STATUSES"]

#: Coarsest-level size (block rows) of the grain-AMG hierarchy built by the driver.
AMG_MAX_COARSE = 64
#: Seed of numpy's global generator while pyamg builds the hierarchy (reproducible preconditioner).
AMG_SEED = 20151
#: Smoother of the grain-AMG V-cycle in the driver. Measured on the 30-sphere composite (bcc,
#: warm-started path solves, one thread, load 4-5, benchmarks/results/strength_perf.md): 16 cells
#: 19.1 iterations and 0.66 s per solve with 'chebyshev' (degree 2, matrix-vector products only)
#: against 24.9 and 1.21 s with 'gauss_seidel_fb' (the solvers' default) and 19.1 and 1.41 s with
#: the symmetric 'gauss_seidel'; 24 cells 20.6 against 28.2 iterations. A hierarchy with a zero
#: diagonal entry on some level (heavy damage) has no Chebyshev smoother: it gets 'gauss_seidel_fb'.
AMG_SMOOTHER = "chebyshev"

#: Below this many DOFs ``threads='auto'`` runs the kernels on one thread.
SERIAL_MAX_DOF = 20_000

#: A bond whose tension per unit load is below this fraction of the largest bond measure counts as unloaded
#: (round-off of an exactly zero elongation, e.g. bonds normal to a uniaxial strain in a perfect lattice).
ZERO_TENSION = 1e-9

#: ``FractureSettings.rhs`` choices.
RHS_MODES = ("auto", "path", "unit")
#: A one-right-hand-side (path) solve that needs more than this many times the rebuild threshold of
#: iterations (at least ``PATH_MIN_MAXITER``) is abandoned for the unit responses, which decide
#: whether the RVE can still carry the path (a singular path system makes the path solve diverge).
PATH_MAXITER_FACTOR = 4
PATH_MIN_MAXITER = 100

STATUSES = ("loading", "failed", "cut", "no-tension", "limit")
_STATUS_TEXT = {
    "loading": "still loading",
    "failed": "complete failure: the path stress fell below stop_ratio times the peak",
    "cut": "complete failure: the RVE can no longer carry the path (the crack cuts the box)",
    "no-tension": "no intact bond is in tension along this path: nothing (more) breaks",
    "limit": "stopped at the user limit (max_events, max_load or max_seconds)",
}


@dataclass(frozen=True, slots=True)
class FractureSettings:
    """Options of the event-driven solver (module docstring).

    Attributes
    ----------
    method : 'auto', 'direct' or 'cg'. 'auto' is the sparse direct solver for 2D models up to
        ``DIRECT_MAX_DOF`` DOFs and PCG otherwise (measured per solve, 1 thread, load 7: 2D 1,344 /
        3,680 DOF direct 0.10 / 0.32 s, PCG 0.09 / 0.31 s; 3D 384 / 1,296 DOF direct 0.09 / 0.42 s,
        PCG 0.04 / 0.06 s: a VCPM row has ~270 nonzeros in 3D, so SuperLU fills in fast).
    preconditioner : for CG: 'auto' (= 'grain-amg') or a name of ``solvers.PRECONDITIONERS``
        (checked: a misspelt name is refused with the closest valid one; it is refused with
        ``method='direct'``, and at :func:`init` when 'auto' picks the direct solver).
        Measured on the 30-sphere composite, bcc, 10 cells, 83 warm-started solves: grain-AMG 20.9
        iterations per solve at rtol 1e-10 (15.5 at 1e-8), FFT 102 (70); grain-AMG is about twice as
        fast per solve despite its dearer cycle, and damage does not erode it (no rebuild needed).
    rtol : CG tolerance relative to ``max(||f||, f_scale)`` (absolute for the run, see above). The
        default 1e-10 keeps the error of the bond ratios (measured: 3e-4 at rtol 1e-6, 2e-6 at 1e-8,
        ~2e-8 at 1e-10 after 10 events) well below ``tie_tol``, so that the break sequence does not
        depend on the solver.
    tie_tol : bonds within this relative distance of the critical ratio break together.
    stop_ratio : complete failure when the relaxed stress falls below ``stop_ratio`` times the peak.
    max_events, max_load : user limits (None: no limit).
    rebuild_factor : rebuild a damage-dependent preconditioner when a solve needs more than this
        times the iterations of the first solve after the last build.
    maxiter : CG iteration limit per solve (None: solvers.solve's default; CG only, as ``preconditioner``).
    rhs : right-hand sides per solve for a path with stress constraints: 'path' (one: the bordered
        system of the fluctuation and the free macroscopic strains, module docstring), 'unit' (the
        ``nv`` unit-strain responses and the secant ``C``) or 'auto' ('path' with CG, 'unit' with the
        direct solver, whose factorization serves all right-hand sides). A pure strain path always
        has one. 'path' needs CG.
    threads : numba threads (and FFT workers) during the run; None leaves numba's setting, 'auto' uses
        one thread below ``SERIAL_MAX_DOF`` DOFs (thread start-up dominates the small kernels: a 2D
        composite of 864 DOFs ran 3-5 times faster on one thread than on two on the 2-core machine)
        and numba's setting above. Results do not depend on it (tested).
    """

    method: str = "auto"
    preconditioner: str = "auto"
    rtol: float = 1e-10
    tie_tol: float = 1e-6
    stop_ratio: float = 0.01
    max_events: int | None = None
    max_load: float | None = None
    rebuild_factor: float = 3.0
    maxiter: int | None = None
    threads: int | str | None = "auto"
    rhs: str = "auto"

    def __post_init__(self) -> None:
        as_choice(self.method, "method", METHODS)
        as_choice(self.preconditioner, "preconditioner", PRECONDITIONERS)
        as_choice(self.rhs, "rhs", RHS_MODES)
        for name, hi in (("rtol", 1e-2), ("tie_tol", 0.5), ("stop_ratio", 1.0)):
            as_real_in(getattr(self, name), name, 0.0, hi)
        as_real_in(self.rebuild_factor, "rebuild_factor", 1.0, lo_closed=True)
        if self.max_events is not None:
            as_count(self.max_events, "max_events")
        if self.max_load is not None:
            as_real_in(self.max_load, "max_load", 0.0)
        if self.maxiter is not None:
            as_count(self.maxiter, "maxiter")
        if self.threads is not None and not (isinstance(self.threads, str) and self.threads == "auto"):
            if isinstance(self.threads, str):
                raise InputError(f"`threads` must be None, 'auto' or an integer >= 1; got {self.threads!r}.")
            as_count(self.threads, "threads")
        if self.method == "direct" and self.cg_options:
            raise InputError(f"{' and '.join(self.cg_options)} apply only to method='cg'; got method='direct'. Drop "
                             "them or use method='cg' (or 'auto').")

    @property
    def cg_options(self) -> list:
        """The CG-only options set (never silently dropped by the direct solver)."""
        return [f"`{n}`" for n, given in (("preconditioner", self.preconditioner != "auto"),
                                          ("maxiter", self.maxiter is not None)) if given]


class FractureProblem:
    """Everything that stays fixed during a run: model, thresholds, path, settings and solver caches.

    Not part of the state: the evaluator's incidence lists and the preconditioner are caches (the
    preconditioner is rebuilt from the state it was built on when a run resumes).
    """

    def __init__(self, model: ParticleModel, thresholds: np.ndarray, measure: str, path: LoadPath,
                 settings: FractureSettings):
        _check_model(model)
        _check_path(path, model)
        _check_settings(settings)
        t = _check_thresholds(thresholds, model)
        as_choice(measure, "measure", MEASURES)
        check_fracture_lattice(model.k, f"the {model.structure} model")
        self.model = model
        self.thresholds = t
        self.measure = measure
        self.path = path
        self.settings = settings
        self.length = np.linalg.norm(model.vectors, axis=1)
        self.evaluator = Evaluator(model)
        nv = voigt_size(model.dim)
        self.nv = nv
        e0 = path.direction(None) if path.strain_controlled else None
        self.cases = e0[None, :] if path.strain_controlled else np.eye(nv)
        zero = np.zeros((len(self.cases), model.n_particles, model.dim))
        g_aff = self.evaluator.bond_gradient(self.evaluator.half_elongations(zero, self.cases))
        self.f_scale = float(np.sqrt(np.mean(np.einsum("rb,rb->r", g_aff, g_aff))))
        free = model.n_particles * model.dim
        auto_direct = model.dim == 2 and free <= DIRECT_MAX_DOF[2]
        self.method = settings.method if settings.method != "auto" else ("direct" if auto_direct else "cg")
        self.preconditioner_name = None
        if self.method == "cg":
            p = settings.preconditioner
            self.preconditioner_name = "grain-amg" if p == "auto" else p
        if self.method == "direct" and settings.cg_options:
            raise InputError(f"{' and '.join(settings.cg_options)} apply only to CG, but method='auto' picks the direct "
                             f"solver for this {model.dim}D model of {free:,} DOFs; set method='cg' or drop them.")
        if settings.rhs == "path" and self.method != "cg":
            raise InputError("`rhs='path'` (one right-hand side per solve) needs method='cg'; use rhs='unit' or 'auto' "
                             "with the direct solver.")
        #: one right-hand side per solve: the bordered system in (u, beta) (module docstring)
        self.path_rhs = (self.method == "cg" and not path.strain_controlled and settings.rhs != "unit")
        self.e_G, self.Q = path.strain_basis()
        #: (nv, m) affine half elongations of the unit Voigt strains, ``A^T``
        self.affine_dl = np.ascontiguousarray(self.evaluator.A.T)
        self.QQt = self.Q @ self.Q.T
        D0 = g_aff @ self.evaluator.A if len(self.cases) == nv else None
        #: scale of the stress-constraint residual (J): the affine stiffness of the intact RVE on the free strains
        self.beta_scale = (float(np.linalg.norm(self.Q @ (0.5 * (D0 + D0.T)) @ self.Q.T, 2))
                           if D0 is not None and self.Q.shape[0] else 0.0)
        #: stiffness scale [Pa] of the singularity test of the path system (``LoadPath.direction``): the
        #: affine stiffness of the intact RVE on the stress-controlled strains (unit-free, damage-free)
        P = _complement(path.G, nv)
        self.stiffness_scale = (float(np.linalg.norm(P @ (0.5 * (D0 + D0.T)) @ P.T, 2)) / model.volume
                                if D0 is not None and P.shape[0] else None)
        self._pc = None
        self._pc_key = None
        self.fingerprint = _fingerprint(model, t, path)

    @property
    def damage_dependent_preconditioner(self) -> bool:
        return self.preconditioner_name not in (None, "fft", "none")

    def preconditioner(self, built_on: np.ndarray, fixed: np.ndarray | None = None, bonds: BondState | None = None):
        """The preconditioner built on the intact mask ``built_on`` and its fixed particles (cached).

        It depends on ``built_on`` only, so a resumed run rebuilds exactly the one it had; particles
        fixed since then are zeroed by CG, so a preconditioner with more free DOFs still applies.
        ``fixed`` / ``bonds`` (the mechanics of ``built_on``) are computed here when not given and a
        build is due (not per solve).
        """
        if self.method != "cg":
            return None
        key = None if not self.damage_dependent_preconditioner else built_on.tobytes()
        if self._pc is None or key != self._pc_key:
            if fixed is None or bonds is None:
                bonds = BondState(built_on)
                fixed = _mechanics(self, bonds)[1]
            free_dofs = np.flatnonzero(np.repeat(~fixed, self.model.dim))
            if self.preconditioner_name == "fft":
                import numba

                self._pc = FFTPreconditioner(self.model, workers=numba.get_num_threads())
            elif self.preconditioner_name == "grain-amg":
                # a small coarsest level: pyamg counts (d x d) block rows, so with its default (500) a
                # model below ~500 particles gets no coarsening and a dense pseudo-inverse of the whole
                # matrix (a 1,300-DOF SVD took 40 s on the loaded 2-core machine)
                # pyamg estimates spectral radii from random start vectors of numpy's global generator;
                # a fixed seed (the caller's generator state restored) makes runs reproducible across processes
                saved = np.random.get_state()
                try:
                    self._pc = None
                    for smoother in dict.fromkeys((AMG_SMOOTHER, "gauss_seidel_fb")):
                        np.random.seed(AMG_SEED)
                        try:
                            with np.errstate(divide="ignore", invalid="ignore"):
                                pc = GrainAMGPreconditioner(self.model, fixed, bonds=bonds,
                                                            max_coarse=AMG_MAX_COARSE, smoother=smoother)
                        except ValueError:  # Chebyshev setup on a level with a zero diagonal: Gauss-Seidel
                            if smoother == "gauss_seidel_fb":
                                raise
                            continue
                        if smoother != "chebyshev" or all(np.all(np.isfinite(dv)) for dv in pc._dinv):
                            self._pc = pc
                            break
                finally:
                    np.random.set_state(saved)
            elif self.preconditioner_name in ("amg", "jacobi", "none"):
                self._pc = build_preconditioner(self.preconditioner_name, self.model, fixed, bonds)
            else:  # FractureSettings checks the name; a new entry of PRECONDITIONERS needs a branch here
                raise InputError(f"`preconditioner` {self.preconditioner_name!r} is not supported by the fracture "
                                 "driver; use 'grain-amg', 'fft', 'amg', 'jacobi' or 'none'.")
            self._pc_key = key
        return self._pc

    def checkpoint_settings(self) -> dict:
        """The options a checkpoint must share with the run that resumes it: they change the break
        sequence (stop_ratio, tie_tol, measure), the solutions at the tolerance level (rtol, the solver,
        the right-hand sides, the preconditioner and its rebuild rule) or the meaning of the solver state
        the checkpoint holds. The limits (max_events, max_load, max_seconds), maxiter and threads may change."""
        st = self.settings
        return {"stop_ratio": st.stop_ratio, "tie_tol": st.tie_tol, "rtol": st.rtol, "rebuild_factor": st.rebuild_factor,
                "method": self.method, "rhs": "path" if self.path_rhs else "unit",
                "preconditioner": self.preconditioner_name, "measure": self.measure}


def _check_model(model) -> None:
    if not isinstance(model, ParticleModel):
        hint = (" Discretize the scene first: `lattice.discretize(scene, 'bcc', cells=...)`, and pass the scene as "
                "`materials`." if hasattr(model, "phases") else "")
        raise TypeError(f"`model` must be a ParticleModel (lattice.discretize); got {type(model).__name__}.{hint}")


def _check_path(path, model) -> None:
    if not isinstance(path, LoadPath):
        raise TypeError(f"`path` must be a LoadPath (solvers.loading, e.g. loading.uniaxial_stress([1, 0, 0])); got "
                        f"{type(path).__name__}.")
    if path.dim != model.dim:
        raise InputError(f"`path` must be a {model.dim}D path for the {model.dim}D model; got a {path.dim}D path.")


def _check_settings(settings) -> None:
    if not isinstance(settings, FractureSettings):
        hint = " Build it with `FractureSettings(**settings)`." if isinstance(settings, dict) else ""
        raise TypeError(f"`settings` must be None or a FractureSettings; got {type(settings).__name__}.{hint}")


def _check_thresholds(thresholds, model) -> np.ndarray:
    t = as_real_array(thresholds, "thresholds", finite=False)
    if t.shape != (model.n_bonds,):
        raise InputError(f"`thresholds` must have shape ({model.n_bonds},) (one per bond, lattice.bond_thresholds); "
                         f"got shape {t.shape}.")
    if not np.all(np.isfinite(t) & (t > 0)):
        bad = ~(np.isfinite(t) & (t > 0))
        raise InputError(f"`thresholds` must be positive and finite; got {int(np.count_nonzero(bad))} other value(s), "
                         f"e.g. {t[bad][:3].tolist()} at bonds {np.flatnonzero(bad)[:3].tolist()}.")
    return t


def _fingerprint(model, thresholds, path) -> str:
    import hashlib

    h = hashlib.sha256()
    for a in (model.bonds, model.k, model.tau, model.positions, thresholds, path.G, path.g, path.Q, path.q):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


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
    pc_base_iters : iterations of the first solve after the last preconditioner build
    """

    problem: FractureProblem
    bonds: BondState
    broken_at: np.ndarray
    solution: "Solution"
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


@dataclass(frozen=True, slots=True, eq=False)
class Solution:
    """Unit responses of one bond state (one batched solve).

    Attributes
    ----------
    responses : (nr, n, d) unit fluctuation responses (the next solve's warm start)
    dl, g : (nr, m) unit half elongations and bond gradients (zero on bonds that carry nothing)
    C : (nv, nv) secant stiffness (None for a pure strain path)
    e_hat : (nv,) path strain direction, or None when the RVE cannot carry the path
    floating : (n,) bool particles in clusters cut loose
    iterations : CG iterations of the solve (1 for a direct solve)
    beta : (nv - k,) free strain components of a path solve (``e_hat = e_G + Q^T beta``), else None
    along_path : True when ``responses`` / ``dl`` / ``g`` are the one path response (a path solve
        or a pure strain path), False for the ``nv`` unit-strain responses
    """

    responses: np.ndarray
    dl: np.ndarray
    g: np.ndarray
    C: np.ndarray | None
    e_hat: np.ndarray | None
    floating: np.ndarray
    iterations: int
    beta: np.ndarray | None = None
    along_path: bool = False

    def path_response(self, problem: "FractureProblem"):
        """``(mu, dl, g, sigma, s)`` per unit load along the path, or None."""
        if self.e_hat is None:
            return None
        coef = np.ones(1) if self.along_path else self.e_hat
        dl = coef @ self.dl
        g = coef @ self.g
        mu = bond_measure(problem.measure, dl, g, problem.length)
        sigma = (g @ problem.evaluator.A) / problem.model.volume
        return mu, dl, g, sigma, float(self.e_hat @ sigma)

    def freeze(self) -> "Solution":
        for a in (self.responses, self.dl, self.g, self.C, self.e_hat, self.floating, self.beta):
            if a is not None:
                a.setflags(write=False)
        return self


def _mechanics(problem: FractureProblem, bonds: BondState):
    """Bonds that carry load (intact and not in a floating cluster), fixed particles, floating mask."""
    model = problem.model
    conn = connectivity(model, bonds)
    floating = np.asarray(conn.floating)
    active = bonds.intact & ~floating[model.bonds[:, 0]] & ~floating[model.bonds[:, 1]]
    fixed = floating.copy()
    fixed[np.asarray(conn.pinned)[np.asarray(conn.wraps)]] = True
    return BondState(active), fixed, floating


def _solve_state(problem: FractureProblem, bonds: BondState, prev, pc_built_on, pc_base_iters, unit: bool = False):
    """Solution of ``bonds`` (one solve); returns (Solution, pc_built_on, pc_base_iters, rebuilt).

    A path solve (``problem.path_rhs``, one right-hand side) unless ``unit``; a path solve that
    breaks down or does not converge falls back to the unit responses. ``prev`` (a Solution or None)
    gives the warm start.
    """
    active, fixed, floating = _mechanics(problem, bonds)
    ev = problem.evaluator.with_bonds(active)
    if problem.path_rhs and not unit:
        try:
            return _solve_path(problem, ev, active, fixed, floating, prev, pc_built_on, pc_base_iters)
        except ConvergenceError:
            prev = None  # the unit responses decide whether the RVE can still carry the path
    return _solve_unit(problem, ev, active, fixed, floating, prev, pc_built_on, pc_base_iters)


def _pc_for(problem, active, fixed, pc_built_on):
    """(preconditioner, pc_built_on, rebuilt) for a CG solve of the bond state ``active``."""
    if pc_built_on is None:
        pc_built_on = active.intact.copy()
        _freeze(pc_built_on)
        return problem.preconditioner(pc_built_on, fixed, active), pc_built_on, True
    return problem.preconditioner(pc_built_on), pc_built_on, False


def _solve_unit(problem, ev, active, fixed, floating, prev, pc_built_on, pc_base_iters):
    """The ``nr`` unit responses (one batched solve), the secant ``C`` and ``e_hat``."""
    model = problem.model
    nr = len(problem.cases)
    zero = np.zeros((nr, model.n_particles, model.dim))
    F = ev.forces_from_gradient(ev.bond_gradient(ev.half_elongations(zero, problem.cases)))
    F[:, fixed] = 0.0
    rebuilt = False
    st = problem.settings
    x0 = prev.responses if prev is not None and prev.responses.shape == F.shape and not (
        prev.along_path and not problem.path.strain_controlled) else None
    if problem.method == "direct":
        U, info = solve(model, F, fixed=fixed, method="direct", evaluator=ev, f_scale=problem.f_scale)
    else:
        M, pc_built_on, rebuilt = _pc_for(problem, active, fixed, pc_built_on)
        x = None if x0 is None else np.where(fixed[None, :, None], 0.0, x0)
        try:
            U, info = solve(model, F, fixed=fixed, method="cg", preconditioner=M, rtol=st.rtol, f_scale=problem.f_scale,
                            maxiter=st.maxiter, evaluator=ev, x0=x)
        except ConvergenceError:
            if not problem.damage_dependent_preconditioner or rebuilt:
                raise
            info = None
        too_many = (info is None or (pc_base_iters and info.n_iter > st.rebuild_factor * max(pc_base_iters, 5)))
        if problem.damage_dependent_preconditioner and too_many:
            pc_built_on = active.intact.copy()
            _freeze(pc_built_on)
            rebuilt = True
            M = problem.preconditioner(pc_built_on, fixed, active)  # = the mechanics of pc_built_on
            U, info = solve(model, F, fixed=fixed, method="cg", preconditioner=M, rtol=st.rtol,
                            f_scale=problem.f_scale, maxiter=st.maxiter, evaluator=ev, x0=x)
        if rebuilt:
            pc_base_iters = int(info.n_iter)
    dl = ev.half_elongations(U, problem.cases)
    g = ev.bond_gradient(dl)
    dead = ~active.intact
    dl[:, dead] = 0.0
    g[:, dead] = 0.0
    V = model.volume
    if problem.path.strain_controlled:
        C = None
        e_hat = problem.cases[0].copy()
        if not float(dl[0] @ g[0]) > 0:
            e_hat = None
    else:
        X = dl @ g.T / V
        C = 0.5 * (X + X.T)
        e_hat = problem.path.direction(C, scale=problem.stiffness_scale)
    sol = Solution(U, dl, g, C, e_hat, floating, int(info.n_iter), along_path=problem.path.strain_controlled)
    return sol.freeze(), pc_built_on, pc_base_iters, rebuilt


class _PathSystem:
    """The bordered system of one bond state at unit load (module docstring, "one right-hand side").

    Unknowns ``x = (u, beta)``: the fluctuation on the free DOFs and the free strain components,
    ``e = e_G + Q^T beta``. With ``F_a = -B^T H A e_a`` (the unit affine forces) and
    ``D = A^T H A`` (the affine stiffness, ``V`` times the Voigt bound) the energy
    ``Pi = 1/2 (B u + A e)^T H (B u + A e) - V q . beta`` has the symmetric Hessian and right-hand side

        [ K         -F Q^T  ] [u   ]   [ F e_G              ]
        [ -Q F^T   Q D Q^T  ] [beta] = [ V q - Q D e_G      ]

    (``F Q^T beta = sum_a (Q^T beta)_a F_a``). Its Schur complement on ``beta`` is ``V Q C Q^T``, so it
    is positive definite while the RVE carries the path, and its solution is the path state ``e_hat``
    of ``[G; Q C] e_hat = [g; q]`` with the fluctuation ``u = sum_a e_hat_a w_a``.
    """

    def __init__(self, problem: FractureProblem, ev: Evaluator, fixed: np.ndarray):
        model = problem.model
        n, d = model.n_particles, model.dim
        g = ev.bond_gradient(problem.affine_dl)  # H A e_a (the affine half elongations do not depend on the damage)
        F = ev.forces_from_gradient(g)
        F[:, fixed] = 0.0
        D = g @ ev.A
        D = 0.5 * (D + D.T)
        Q, e_G = problem.Q, problem.e_G
        self.shape = (1, n, d)
        self.fixed = np.flatnonzero(np.repeat(fixed, d))
        self.FQ = np.ascontiguousarray(np.tensordot(Q, F, axes=1).reshape(Q.shape[0], n * d))
        self.S = Q @ D @ Q.T
        self.S_inv = np.linalg.pinv(self.S, hermitian=True) if self.S.size else self.S
        self.b_u = np.ascontiguousarray(np.tensordot(e_G, F, axes=1).reshape(1, n * d))
        self.b_b = model.volume * np.asarray(problem.path.q, float) - Q @ D @ e_G
        self.ev = ev

    def apply(self, u: np.ndarray, b: np.ndarray):
        Ku = self.ev.hessian_apply(u.reshape(self.shape)).reshape(1, -1)
        Au = Ku - b @ self.FQ
        Au[:, self.fixed] = 0.0
        Ab = self.S @ b - self.FQ @ u[0]
        return np.ascontiguousarray(Au), Ab

    def precondition(self, M, r_u: np.ndarray, r_b: np.ndarray):
        z_u = np.ascontiguousarray(np.asarray(M(r_u.reshape(self.shape)), dtype=np.float64).reshape(1, -1))
        z_u[:, self.fixed] = 0.0
        return z_u, self.S_inv @ r_b

    def pcg(self, M, x0, rtol: float, u_scale: float, b_scale: float, maxiter: int):
        """PCG on the bordered system; returns ``(u, beta, iterations)`` or raises ConvergenceError.

        Stops when ``||r_u|| <= rtol max(||f_u||, u_scale)`` (the force rows, as ``solvers.solve``)
        and ``||r_beta|| <= rtol max(||f_beta||, b_scale)`` (the stress-constraint rows, J).
        """
        nb = self.S.shape[0]
        if x0 is None:
            u, b = np.zeros_like(self.b_u), np.zeros(nb)
        else:
            u = np.array(x0[0], dtype=np.float64).reshape(1, -1)
            u[:, self.fixed] = 0.0
            b = np.array(x0[1], dtype=np.float64)
        Au, Ab = self.apply(u, b)
        r_u = self.b_u - Au
        r_u[:, self.fixed] = 0.0
        r_b = self.b_b - Ab
        t = np.empty(1)
        _kernels.dot_rows(self.b_u, self.b_u, t)
        tol_u = rtol * max(float(np.sqrt(t[0])), u_scale)
        tol_b = rtol * max(float(np.linalg.norm(self.b_b)), b_scale)
        _kernels.dot_rows(r_u, r_u, t)
        res_u, res_b = float(np.sqrt(t[0])), float(np.linalg.norm(r_b))
        it = 0
        if res_u <= tol_u and res_b <= tol_b:
            return u.reshape(self.shape)[0], b, it
        z_u, z_b = self.precondition(M, r_u, r_b)
        p_u, p_b = z_u.copy(), z_b.copy()
        _kernels.dot_rows(r_u, z_u, t)
        rz = float(t[0]) + float(r_b @ z_b)
        alpha, res2 = np.empty(1), np.empty(1)
        while it < maxiter:
            it += 1
            q_u, q_b = self.apply(p_u, p_b)
            _kernels.dot_rows(p_u, q_u, t)
            pAp = float(t[0]) + float(p_b @ q_b)
            if not pAp > 0:
                raise ConvergenceError(f"the path solve met non-positive curvature {pAp:.3g} at iteration {it}.")
            alpha[0] = rz / pAp
            _kernels.cg_step(u, r_u, p_u, q_u, alpha, res2)
            b += alpha[0] * p_b
            r_b -= alpha[0] * q_b
            res_u, res_b = float(np.sqrt(res2[0])), float(np.linalg.norm(r_b))
            if res_u <= tol_u and res_b <= tol_b:
                return u.reshape(self.shape)[0], b, it
            z_u, z_b = self.precondition(M, r_u, r_b)
            _kernels.dot_rows(r_u, z_u, t)
            rz_new = float(t[0]) + float(r_b @ z_b)
            beta = np.array([rz_new / rz if rz != 0 else 0.0])
            _kernels.direction_update(p_u, z_u, beta)
            p_b = z_b + beta[0] * p_b
            rz = rz_new
        raise ConvergenceError(f"the path solve did not converge in {maxiter} iterations (residuals "
                               f"{res_u / tol_u:.3g} / {res_b / max(tol_b, 1e-300):.3g} times the tolerances).")


def _path_warm_start(problem: FractureProblem, prev):
    """``(u, beta)`` to start a path solve from the previous Solution (None: from zero)."""
    if prev is None:
        return None
    if prev.along_path and prev.beta is not None:
        return prev.responses[0], prev.beta
    if prev.e_hat is None or prev.along_path:
        return None
    nr = prev.responses.shape[0]
    u = (prev.e_hat @ prev.responses.reshape(nr, -1)).reshape(prev.responses.shape[1:])
    Q = problem.Q
    beta = np.linalg.solve(problem.QQt, Q @ (prev.e_hat - problem.e_G)) if Q.shape[0] else np.zeros(0)
    return u, beta


def _solve_path(problem, ev, active, fixed, floating, prev, pc_built_on, pc_base_iters):
    """One path solve (one right-hand side, PCG on the bordered system)."""
    st = problem.settings
    system = _PathSystem(problem, ev, fixed)
    x0 = _path_warm_start(problem, prev)
    M, pc_built_on, rebuilt = _pc_for(problem, active, fixed, pc_built_on)
    limit = 20_000 if st.maxiter is None else int(st.maxiter)
    cap = min(limit, max(PATH_MIN_MAXITER, int(PATH_MAXITER_FACTOR * st.rebuild_factor * max(pc_base_iters, 5))))
    args = (st.rtol, problem.f_scale, problem.beta_scale, cap)
    try:
        u, beta, it = system.pcg(M, x0, *args)
    except ConvergenceError:
        if not problem.damage_dependent_preconditioner or rebuilt:
            raise
        it = None
    too_many = it is None or (pc_base_iters and it > st.rebuild_factor * max(pc_base_iters, 5))
    if problem.damage_dependent_preconditioner and too_many:
        pc_built_on = active.intact.copy()
        _freeze(pc_built_on)
        rebuilt = True
        M = problem.preconditioner(pc_built_on, fixed, active)
        u, beta, it = system.pcg(M, x0, *args)
    if rebuilt:
        pc_base_iters = int(it)
    e_hat = problem.e_G + problem.Q.T @ beta
    dl = ev.half_elongations(u[None], e_hat[None])
    g = ev.bond_gradient(dl)
    dead = ~active.intact
    dl[:, dead] = 0.0
    g[:, dead] = 0.0
    sol = Solution(u[None], dl, g, None, e_hat, floating, int(it), beta=beta, along_path=True)
    return sol.freeze(), pc_built_on, pc_base_iters, rebuilt


def _freeze(*arrays):
    for a in arrays:
        if a is not None:
            a.setflags(write=False)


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
    return _start(_problem(model, criteria, path, materials, settings, thresholds))


def _problem(model, criteria, path, materials, settings, thresholds) -> FractureProblem:
    """The :class:`FractureProblem` of the arguments of :func:`init` / :func:`run`, all checked first."""
    _check_model(model)
    _check_path(path, model)
    settings = FractureSettings() if settings is None else settings
    _check_settings(settings)
    if thresholds is None:
        if not isinstance(criteria, FailureCriteria):
            hint = " (a measure name needs explicit `thresholds`)" if isinstance(criteria, str) else ""
            raise TypeError(f"`criteria` must be a FailureCriteria{hint}; got {type(criteria).__name__} {criteria!r}.")
        t, measure = bond_thresholds(model, criteria, materials), criteria.measure
    else:
        if not isinstance(criteria, str) or criteria not in MEASURES:
            raise InputError(f"with explicit `thresholds`, `criteria` must name the measure 'stretch' or 'force'; got "
                             f"{criteria!r}.")
        if materials is not None:
            raise InputError("`materials` calibrates TensileStrength criteria and does not apply to explicit "
                             "`thresholds`; drop it.")
        t, measure = _check_thresholds(thresholds, model), criteria
    return FractureProblem(model, t, measure, path, settings)


def _start(problem: FractureProblem) -> FractureState:
    """The unloaded state of ``problem`` (one solve of the unit responses)."""
    model, path = problem.model, problem.path
    t0 = time.perf_counter()
    bonds = BondState.intact_all(model)
    solved, built, base, rebuilt = _solve_state(problem, bonds, None, None, 0, unit=True)
    if solved.e_hat is None:
        raise InputError(f"the intact RVE cannot carry the path {path.describe()} (singular path system).")
    broken_at = -np.ones(model.n_bonds, dtype=np.int64)
    _freeze(broken_at, built)
    state = FractureState(problem, bonds, broken_at, solved, solves=1, iterations=solved.iterations, pc_built_on=built,
                          pc_base_iters=base, pc_builds=int(rebuilt), wall_time=time.perf_counter() - t0)
    return replace(state, initial_stiffness=float(state.path_response()[4]))


def step(state: FractureState) -> FractureState:
    """One event: scale to the next critical load, break, avalanche at fixed load (module docstring)."""
    if not isinstance(state, FractureState):
        raise TypeError(f"`state` must be a FractureState (fracture.init); got {type(state).__name__}.")
    if state.done:
        return state
    t0 = time.perf_counter()
    pb = state.problem
    st = pb.settings
    model = pb.model
    V = model.volume
    resp = state.path_response()
    if resp is None:
        return replace(state, status="cut")
    mu, dl, g, sig_hat, s_hat = resp
    active = state.bonds.intact & ~state.floating[model.bonds[:, 0]] & ~state.floating[model.bonds[:, 1]]
    tension = mu > ZERO_TENSION * (np.abs(mu[active]).max() if np.any(active) else 0.0)
    r = np.where(active & tension, mu / pb.thresholds, 0.0)
    rmax = float(r.max()) if r.size else 0.0
    if not rmax > 0:
        return replace(state, status="no-tension")
    lam = 1.0 / rmax
    if st.max_load is not None and lam > st.max_load:
        return replace(state, status="limit")
    e_c = lam * state.e_hat
    sig_c = lam * sig_hat
    s_c = lam * s_hat
    U_c = 0.5 * lam * lam * float(dl @ g)
    event = state.event + 1
    broken_at = state.broken_at.copy()
    first = np.flatnonzero(r >= (1.0 - st.tie_tol) * rmax)
    breaks = [first]
    bonds = state.bonds.with_broken(first)
    broken_at[first] = event
    prev = state.solution
    solves, iters = state.solves, state.iterations
    built, base, builds = state.pc_built_on, state.pc_base_iters, state.pc_builds
    peak_now = max(state.peak, s_c)
    rounds = 0
    while True:
        solved, built, base, rebuilt = _solve_state(pb, bonds, prev, built, base)
        builds += int(rebuilt)
        rounds += 1
        solves += 1
        iters += solved.iterations
        resp_new = solved.path_response(pb)
        if solved.beta is not None and lam * resp_new[4] <= st.stop_ratio * peak_now:
            # the run may end here: the unit responses decide, as without path solves, whether the RVE can
            # still carry the path ('cut') or fails ('failed')
            solved, built, base, rebuilt = _solve_state(pb, bonds, None, built, base, unit=True)
            builds += int(rebuilt)
            solves += 1
            iters += solved.iterations
            resp_new = solved.path_response(pb)
        prev = solved
        if solved.e_hat is None:
            break
        mu_new = resp_new[0]
        act = bonds.intact & ~solved.floating[model.bonds[:, 0]] & ~solved.floating[model.bonds[:, 1]]
        over = np.flatnonzero(act & (mu_new > 0) & (lam * mu_new >= (1.0 - st.tie_tol) * pb.thresholds))
        if over.size == 0:
            break
        breaks.append(over)
        bonds = bonds.with_broken(over)
        broken_at[over] = event
    if solved.e_hat is None:
        e_r = e_c.copy()
        sig_r = np.zeros_like(sig_c)
        s_r = 0.0
        U_r = 0.0
        status = "cut"
    else:
        _, dl_r, g_r, sig_hat_r, s_hat_r = solved.path_response(pb)
        e_r = lam * solved.e_hat
        sig_r = lam * sig_hat_r
        s_r = lam * s_hat_r
        U_r = 0.5 * lam * lam * float(dl_r @ g_r)
        status = "loading"
    D = U_c - U_r + V * pb.path.relax_work(lam, e_r - e_c)
    peak = max(state.peak, s_c)
    n_new = int(sum(b.size for b in breaks))
    prev_D = state.rows[-1]["dissipated_total"] if state.rows else 0.0
    row = {
        "event": event, "load": lam, "stress_critical": s_c, "stress_relaxed": s_r,
        "strain_critical": [float(x) for x in e_c], "stress_voigt_critical": [float(x) for x in sig_c],
        "strain_relaxed": [float(x) for x in e_r], "stress_voigt_relaxed": [float(x) for x in sig_r],
        "broken": n_new, "broken_total": int(bonds.n_broken), "rounds": rounds, "energy_critical": U_c,
        "energy_relaxed": U_r, "dissipated": D, "dissipated_total": prev_D + D, "solves": solves - state.solves,
        "iterations": iters - state.iterations, "n_floating": int(np.count_nonzero(solved.floating)),
        "first_bond": int(first[0]), "n_first": int(first.size),
    }
    if status == "loading" and s_r <= st.stop_ratio * peak:
        status = "failed"
    if status == "loading" and st.max_events is not None and event >= st.max_events:
        status = "limit"
    _freeze(broken_at)
    return replace(state, bonds=bonds, broken_at=broken_at, solution=solved, load=lam, event=event, status=status, peak=peak,
                   rows=state.rows + (row,), solves=solves, iterations=iters, pc_built_on=built, pc_base_iters=base,
                   pc_builds=builds, wall_time=state.wall_time + time.perf_counter() - t0)


# -- results ---------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class FractureResult:
    """Outcome of a run.

    Attributes
    ----------
    curve : pandas DataFrame, one row for the unloaded state and two per event (stage 'critical':
        the load at which the event's first bond reaches its threshold; 'relaxed': after the
        avalanche at the same load). Columns: point, event, stage, strain (the path's lambda),
        stress (work-conjugate path stress [Pa]), e_* and s_* (Voigt strain and stress), broken
        (in the event), broken_total, stored_energy [J], dissipated_energy [J] (cumulative),
        solves, iterations.
    events : pandas DataFrame, one row per event (the raw records).
    broken : pandas DataFrame, one row per broken bond: bond, event, kind, i, j, phase_i, phase_j.
    strength : peak path stress [Pa]; strain_at_peak : the path strain there.
    initial_stiffness : slope ``e_hat . C e_hat`` of the intact RVE along the path [Pa].
    dissipated_energy : [J]; damage : (n,) fraction of each particle's bonds that broke.
    status : why the run stopped (``STATUSES``), with ``status_text``.
    info : counters (events, solves, iterations, preconditioner builds, wall time, ...).
    """

    curve: object
    events: object
    broken: object
    strength: float
    strain_at_peak: float
    initial_stiffness: float
    dissipated_energy: float
    damage: np.ndarray
    status: str
    info: dict = field(default_factory=dict)

    @property
    def status_text(self) -> str:
        return _STATUS_TEXT[self.status]

    def to_record(self) -> dict:
        """The one flat record of this run (SI units in the key names): ``strength_Pa`` (the peak),
        ``first_break_Pa`` (the path stress at the first break), ``strain_at_peak``,
        ``initial_stiffness_Pa``, ``dissipated_energy_J`` and per volume ``dissipated_energy_J_m3``,
        the broken bonds by kind, the stop (``status``), the solver's counters and the model's size.
        The curve stays in :attr:`curve`."""
        i = self.info
        kinds = self.broken["kind"].value_counts() if len(self.broken) else {}
        crit = self.curve[self.curve.stage == "critical"]
        volume = float(i.get("volume", 1.0))
        return {
            "strength_Pa": float(self.strength), "strain_at_peak": float(self.strain_at_peak),
            "first_break_Pa": float(crit.stress.iloc[0]) if len(crit) else float("nan"),
            "initial_stiffness_Pa": float(self.initial_stiffness), "dissipated_energy_J": float(self.dissipated_energy),
            "dissipated_energy_J_m3": float(self.dissipated_energy) / volume,
            "broken": int(len(self.broken)), **{f"broken_{k.replace(' ', '_')}": int(kinds.get(k, 0))
                                                 for k in BOND_KINDS},
            "n_floating": int(i.get("n_floating", 0)), "status": self.status, "path": i.get("path", ""),
            "measure": i.get("measure", ""), "events": int(i.get("events", 0)), "solves": int(i.get("solves", 0)),
            "solver_iterations": int(i.get("iterations", 0)), "solver_method": i.get("method", ""),
            "solver_preconditioner": i.get("preconditioner") or "", "particles": int(i.get("particles", 0)),
            "bonds": int(i.get("bonds", 0)), "wall_time_s": float(i.get("wall_time", 0.0)),
        }

    def summary(self) -> str:
        i = self.info
        kinds = self.broken["kind"].value_counts().to_dict() if len(self.broken) else {}
        ktxt = ", ".join(f"{v} {k}" for k, v in kinds.items()) or "none"
        return "\n".join([
            f"path: {i.get('path', '')}",
            f"strength (peak stress) = {self.strength / 1e6:.4f} MPa at strain {self.strain_at_peak:.6g}",
            f"initial stiffness along the path = {self.initial_stiffness / 1e9:.4f} GPa",
            f"dissipated energy = {self.dissipated_energy:.6g} J ({self.dissipated_energy / i.get('volume', 1.0):.6g} J/m^3)",
            f"broken bonds: {len(self.broken)} of {i.get('bonds', 0)} ({ktxt}); floating particles: {i.get('n_floating', 0)}",
            f"events: {i.get('events', 0)}, solves: {i.get('solves', 0)}, CG iterations: {i.get('iterations', 0)} "
            f"({i.get('method', '')}{'/' + i['preconditioner'] if i.get('preconditioner') else ''}), "
            f"wall time {i.get('wall_time', 0.0):.2f} s",
            f"stopped: {self.status_text}",
        ])


def result(state: FractureState) -> FractureResult:
    """The :class:`FractureResult` of a (finished or interrupted) state."""
    import pandas as pd

    pb = state.problem
    model = pb.model
    nv = pb.nv
    names = ["11", "22", "33", "23", "13", "12"] if nv == 6 else ["11", "22", "12"]
    pts = [dict(point=0, event=0, stage="start", strain=0.0, stress=0.0, **{f"e_{c}": 0.0 for c in names},
                **{f"s_{c}": 0.0 for c in names}, broken=0, broken_total=0, stored_energy=0.0, dissipated_energy=0.0,
                solves=0, iterations=0)]
    prev_D = 0.0
    for row in state.rows:
        for stage in ("critical", "relaxed"):
            e = row[f"strain_{stage}"]
            s = row[f"stress_voigt_{stage}"]
            D = prev_D if stage == "critical" else row["dissipated_total"]
            pts.append(dict(point=len(pts), event=row["event"], stage=stage, strain=row["load"],
                            stress=row[f"stress_{stage}"], **{f"e_{c}": e[k] for k, c in enumerate(names)},
                            **{f"s_{c}": s[k] for k, c in enumerate(names)},
                            broken=row["broken"] if stage == "relaxed" else 0,
                            broken_total=row["broken_total"] if stage == "relaxed" else row["broken_total"] - row["broken"],
                            stored_energy=row[f"energy_{stage}"], dissipated_energy=D,
                            solves=row["solves"] if stage == "relaxed" else 0,
                            iterations=row["iterations"] if stage == "relaxed" else 0))
        prev_D = row["dissipated_total"]
    curve = pd.DataFrame(pts)
    events = pd.DataFrame([{k: v for k, v in r.items() if not isinstance(v, list)} for r in state.rows])
    idx = np.flatnonzero(state.broken_at >= 0)
    order = np.lexsort((idx, state.broken_at[idx]))
    idx = idx[order]
    bi, bj = model.bonds[idx, 0], model.bonds[idx, 1]
    broken = pd.DataFrame({"bond": idx, "event": state.broken_at[idx], "kind": [BOND_KINDS[k] for k in model.kind[idx]],
                           "i": bi, "j": bj, "phase_i": model.phase[bi], "phase_j": model.phase[bj]})
    deg = np.bincount(model.bonds.ravel(), minlength=model.n_particles).astype(float)
    nb = np.bincount(np.concatenate([bi, bj]), minlength=model.n_particles).astype(float)
    damage = np.divide(nb, deg, out=np.zeros_like(nb), where=deg > 0)
    crit = curve[curve.stage == "critical"]
    if len(crit):
        k = int(crit.stress.values.argmax())
        peak, at = float(crit.stress.values[k]), float(crit.strain.values[k])
    else:
        peak, at = 0.0, 0.0
    info = {
        "path": pb.path.describe(), "measure": pb.measure, "events": state.event, "solves": state.solves,
        "iterations": state.iterations, "method": pb.method, "preconditioner": pb.preconditioner_name,
        "preconditioner_builds": state.pc_builds, "wall_time": state.wall_time, "bonds": model.n_bonds,
        "particles": model.n_particles, "n_floating": int(np.count_nonzero(state.floating)), "volume": model.volume,
        "rtol": pb.settings.rtol, "tie_tol": pb.settings.tie_tol, "stop_ratio": pb.settings.stop_ratio,
    }
    return FractureResult(curve, events, broken, peak, at, state.initial_stiffness,
                          float(state.rows[-1]["dissipated_total"]) if state.rows else 0.0, damage, state.status, info)


# -- checkpoints -----------------------------------------------------------------------------------------

#: Format of a checkpoint's metadata (``meta['version']``). Version 1 (no version key) stored no
#: settings, so a resume cannot check them; version 2 stores ``FractureProblem.checkpoint_settings``.
CHECKPOINT_VERSION = 2
_CHECKPOINT_ARRAYS = ("intact", "broken_at", "responses", "beta", "path_solve", "pc_built_on", "meta")
_META_COUNTS = ("event", "solves", "iterations", "pc_base_iters", "pc_builds")
_META_NUMBERS = ("load", "peak", "wall_time", "initial_stiffness")
#: Keys of an event record (``FractureState.rows``), as ``step`` writes them.
_ROW_KEYS = ("event", "load", "stress_critical", "stress_relaxed", "strain_critical", "stress_voigt_critical",
             "strain_relaxed", "stress_voigt_relaxed", "broken", "broken_total", "rounds", "energy_critical",
             "energy_relaxed", "dissipated", "dissipated_total", "solves", "iterations", "n_floating", "first_bond",
             "n_first")


class CheckpointError(InputError):
    """A checkpoint path or file that cannot be used: a directory, a missing directory, not a
    checkpoint, damaged, or written for another problem or other settings (the message says which)."""


def _checkpoint_path(path) -> str:
    """``path`` as a string, refused when it is a directory or its directory does not exist."""
    if isinstance(path, bytes) or not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"`checkpoint` must be a file path (str or os.PathLike); got {type(path).__name__} {path!r}.")
    p = os.fspath(path)
    if not p:
        raise CheckpointError("`checkpoint` must be a file path; got ''.")
    if os.path.isdir(p):
        raise CheckpointError(f"`checkpoint` {p!r} is a directory; give a file in it, e.g. "
                              f"{os.path.join(p, 'fracture.ckpt.npz')!r}.")
    parent = os.path.dirname(os.path.abspath(p))
    if not os.path.isdir(parent):
        raise CheckpointError(f"`checkpoint` {p!r} is in a directory that does not exist ({parent!r}); create it "
                              "first.")
    return p


def save_checkpoint(state: FractureState, path) -> None:
    """Write ``state`` to ``path`` (.npz) atomically (a temporary file, then ``os.replace``).

    A failed write (a full disk, an interruption) leaves ``path`` as it was and no temporary file.
    """
    if not isinstance(state, FractureState):
        raise TypeError(f"`state` must be a FractureState; got {type(state).__name__}.")
    path = _checkpoint_path(path)
    tmp = f"{path}.tmp-{os.getpid()}"
    meta = {
        "version": CHECKPOINT_VERSION, "fingerprint": state.problem.fingerprint,
        "settings": state.problem.checkpoint_settings(), "load": state.load, "event": state.event,
        "status": state.status, "peak": state.peak, "solves": state.solves, "iterations": state.iterations,
        "pc_base_iters": state.pc_base_iters, "pc_builds": state.pc_builds, "wall_time": state.wall_time,
        "initial_stiffness": state.initial_stiffness, "rows": list(state.rows),
    }
    beta = state.solution.beta
    arrays = {"intact": state.bonds.intact, "broken_at": state.broken_at, "responses": state.responses,
              "beta": np.zeros(0) if beta is None else beta, "path_solve": np.array(beta is not None),
              "pc_built_on": state.pc_built_on if state.pc_built_on is not None else np.zeros(0, bool),
              "meta": np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)}
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.remove(tmp)
        raise


def _read_checkpoint(path: str) -> tuple[dict, dict]:
    """The arrays and the metadata of the checkpoint file ``path``, checked for form (not for a problem)."""
    def bad(what: str) -> CheckpointError:
        return CheckpointError(f"the checkpoint {path!r} {what}; delete it, or start again without `resume`.")

    if not os.path.isfile(path):
        raise bad("is not a file")
    try:
        z = np.load(path, allow_pickle=False)
    except Exception:  # not a zip / .npy (numpy then suggests allow_pickle), truncated, unreadable
        raise bad("is not a checkpoint (.npz) file written by solvers.fracture, or it is truncated") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise bad("holds one array (.npy), not a checkpoint (.npz)")
    arrays = {}
    with z:
        required = [k for k in _CHECKPOINT_ARRAYS if k not in ("beta", "path_solve")]  # version 1 may lack these
        missing = [k for k in required if k not in z.files]
        if missing:
            raise bad(f"lacks the array(s) {missing} (it has {sorted(z.files)})")
        for k in _CHECKPOINT_ARRAYS:
            if k not in z.files:
                continue
            try:
                arrays[k] = z[k]
            except ValueError as exc:
                if "allow_pickle" in str(exc):
                    raise bad(f"holds an object array {k!r} (pickled data, which is never loaded)") from None
                raise bad(f"has a damaged array {k!r} ({exc})") from None
            except Exception as exc:  # a bad CRC or a truncated member
                raise bad(f"has a damaged array {k!r} ({type(exc).__name__}: {exc})") from None
    raw = arrays["meta"]
    try:
        if raw.dtype != np.uint8 or raw.ndim != 1:
            raise ValueError
        meta = json.loads(raw.tobytes().decode("utf-8"))
    except ValueError:  # includes UnicodeDecodeError and JSONDecodeError
        raise bad("has unreadable metadata (`meta` must be JSON bytes)") from None
    if not isinstance(meta, dict):
        raise bad(f"has metadata of type {type(meta).__name__}, not a JSON object")
    version = meta.get("version", 1)
    if version not in (1, CHECKPOINT_VERSION):
        raise bad(f"has format version {version!r}; this vcpm reads versions 1 and {CHECKPOINT_VERSION}")
    keys = ("fingerprint", "status", "rows", *_META_COUNTS, *_META_NUMBERS) + (("settings",) if version > 1 else ())
    missing = [k for k in keys if k not in meta]
    if missing:
        raise bad(f"lacks the metadata {missing}")
    for k in _META_COUNTS:
        if isinstance(meta[k], bool) or not isinstance(meta[k], int) or meta[k] < 0:
            raise bad(f"has metadata `{k}` = {meta[k]!r}, not an integer >= 0")
    for k in _META_NUMBERS:
        v = meta[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or (k != "initial_stiffness"
                                                                                          and v < 0):
            raise bad(f"has metadata `{k}` = {v!r}, not a finite number" + (" >= 0" if k != "initial_stiffness" else ""))
    if not isinstance(meta["fingerprint"], str) or meta["status"] not in STATUSES:
        raise bad(f"has metadata fingerprint {meta['fingerprint']!r} / status {meta['status']!r} of the wrong kind")
    rows = meta["rows"]
    if (not isinstance(rows, list) or len(rows) != meta["event"]
            or not all(isinstance(r, dict) and all(k in r for k in _ROW_KEYS) for r in rows)):
        raise bad(f"has {meta['event']} event(s) but not as many complete event records")
    if version > 1 and not isinstance(meta["settings"], dict):
        raise bad("has metadata `settings` that is not a table")
    return arrays, meta


def _check_checkpoint(path: str, arrays: dict, meta: dict, problem: FractureProblem) -> bool:
    """Refuse a checkpoint of another problem or other settings, or with arrays that do not fit;
    returns whether it holds a path solve."""
    if meta["fingerprint"] != problem.fingerprint:
        raise CheckpointError(f"the checkpoint {path!r} belongs to another model, criteria or path; delete it or "
                              "start again without `resume`.")
    if "settings" in meta:
        now = problem.checkpoint_settings()
        changed = [f"{k} = {meta['settings'].get(k)!r} in the checkpoint but {v!r} now" for k, v in now.items()
                   if meta["settings"].get(k) != v]
        if changed:
            raise CheckpointError(f"the checkpoint {path!r} was written with other settings ({'; '.join(changed)}): "
                                  "resume with the settings it was written with, or start again without `resume` "
                                  "(limits such as max_events, max_load, max_seconds, maxiter and threads may change).")
    m, n, d = problem.model.n_bonds, problem.model.n_particles, problem.model.dim

    def bad(name: str, want: str) -> CheckpointError:
        a = arrays[name]
        return CheckpointError(f"the checkpoint {path!r} has `{name}` of dtype {a.dtype} and shape {a.shape}; this "
                               f"problem needs {want}. It is damaged or of another problem: delete it, or start "
                               "again without `resume`.")

    path_solve = arrays.get("path_solve", np.array(False))
    arrays["path_solve"] = path_solve
    if path_solve.dtype != bool or path_solve.shape != ():
        raise bad("path_solve", "a bool scalar")
    path_solve = bool(path_solve)
    intact, broken_at = arrays["intact"], arrays["broken_at"]
    if intact.dtype != bool or intact.shape != (m,):
        raise bad("intact", f"bool ({m},)")
    if broken_at.dtype.kind != "i" or broken_at.shape != (m,) or not (
            np.all((broken_at >= -1) & (broken_at <= meta["event"])) and np.array_equal(broken_at < 0, intact)):
        raise bad("broken_at", f"integers ({m},) in [-1, {meta['event']}], -1 exactly on the intact bonds")
    nr = 1 if path_solve or problem.path.strain_controlled else len(problem.cases)
    resp = arrays["responses"]
    if resp.dtype != np.float64 or resp.shape != (nr, n, d) or not np.all(np.isfinite(resp)):
        raise bad("responses", f"finite float64 ({nr}, {n}, {d})")
    if path_solve:
        if not problem.path_rhs:
            raise bad("path_solve", "False (this run solves the unit responses: rhs='unit' or the direct solver)")
        beta, nq = arrays.get("beta", np.zeros(0)), problem.Q.shape[0]
        arrays["beta"] = beta
        if beta.dtype != np.float64 or beta.shape != (nq,) or not np.all(np.isfinite(beta)):
            raise bad("beta", f"finite float64 ({nq},)")
    built = arrays["pc_built_on"]
    if built.dtype != bool or built.shape not in ((0,), (m,)):
        raise bad("pc_built_on", f"bool (0,) or ({m},)")
    return path_solve


def load_checkpoint(path, problem: FractureProblem) -> FractureState:
    """The state saved by :func:`save_checkpoint` for ``problem``.

    Raises
    ------
    CheckpointError
        ``path`` is not a checkpoint file (a directory, another format, truncated, pickled arrays,
        missing keys, arrays that do not fit the problem), or it was written for another problem
        or with other :meth:`FractureProblem.checkpoint_settings`. Nothing is solved before these checks.
    """
    if not isinstance(problem, FractureProblem):
        raise TypeError(f"`problem` must be a FractureProblem; got {type(problem).__name__}.")
    path = _checkpoint_path(path)
    arrays, meta = _read_checkpoint(path)
    path_solve = _check_checkpoint(path, arrays, meta, problem)
    intact, broken_at, responses, built = arrays["intact"], arrays["broken_at"], arrays["responses"], arrays["pc_built_on"]
    broken_at = broken_at.astype(np.int64)
    beta = arrays["beta"] if path_solve else None
    bonds = BondState(intact)
    built = built if built.size else None
    warm = Solution(responses, None, None, None, None, None, 0, beta=beta,
                    along_path=path_solve or problem.path.strain_controlled)
    # the same kind of solve as the one saved (a state after init or a final check holds unit responses)
    solved, built2, base, _ = _solve_state(problem, bonds, warm, built, meta["pc_base_iters"], unit=not path_solve)
    # the re-solve only recomputes derived arrays: its warm start is already converged
    _freeze(broken_at, built)
    solved = replace(solved, responses=responses, beta=beta).freeze()
    return FractureState(problem, bonds, broken_at, solved, load=float(meta["load"]), event=meta["event"],
                         status=meta["status"], peak=float(meta["peak"]), rows=tuple(meta["rows"]),
                         solves=meta["solves"], iterations=meta["iterations"], pc_built_on=built,
                         pc_base_iters=meta["pc_base_iters"], pc_builds=meta["pc_builds"],
                         wall_time=float(meta["wall_time"]), initial_stiffness=float(meta["initial_stiffness"]))


# -- drivers ---------------------------------------------------------------------------------------------

def run(model: ParticleModel, criteria, path: LoadPath, *, materials=None, settings: FractureSettings | None = None,
        thresholds: np.ndarray | None = None, checkpoint=None, checkpoint_every: int = 50,
        checkpoint_seconds: float = 60.0, resume: bool = False, progress: bool = False, callback=None,
        max_seconds: float | None = None) -> FractureResult:
    """Run events until complete failure or a limit; returns the :class:`FractureResult`.

    Parameters
    ----------
    model, criteria, path, materials, settings, thresholds : as :func:`init`.
    checkpoint : file (.npz) written atomically every ``checkpoint_every`` events or
        ``checkpoint_seconds`` seconds, whichever comes first, and at the end. A directory, or a
        file in a directory that does not exist, is refused before anything is solved.
    checkpoint_every : integer >= 1; checkpoint_seconds : number > 0 [s].
    resume : continue from ``checkpoint`` if it exists. It must belong to the same problem and
        have been written with the same :meth:`FractureProblem.checkpoint_settings` (stop_ratio,
        tie_tol, rtol, rebuild_factor, solver, right-hand sides, preconditioner, measure); the
        limits may change. A run stopped at a limit (status 'limit') continues under the current
        limits, so that resuming with a larger ``max_events`` / ``max_load`` / ``max_seconds`` goes on
        exactly as a run that was never stopped.
    progress : tqdm progress bar (events, broken bonds, stress).
    callback : optional ``callback(state)`` after every event.
    max_seconds : stop (status 'limit') once this call's wall time exceeds it (checked between
        events; a resumed run gets the budget afresh). None: no limit.

    Raises
    ------
    TypeError, InputError
        A bad argument (named in the message), before any solve.
    CheckpointError
        An unusable checkpoint path, or a checkpoint that cannot be resumed (:func:`load_checkpoint`).
    """
    _check_model(model)
    settings = FractureSettings() if settings is None else settings
    _check_settings(settings)
    if checkpoint is not None:
        checkpoint = _checkpoint_path(checkpoint)
    checkpoint_every = as_count(checkpoint_every, "checkpoint_every")
    checkpoint_seconds = as_real_in(checkpoint_seconds, "checkpoint_seconds", 0.0)
    resume, progress = as_flag(resume, "resume"), as_flag(progress, "progress")
    if resume and checkpoint is None:
        raise InputError("`resume` needs a `checkpoint` file.")
    if callback is not None and not callable(callback):
        raise TypeError(f"`callback` must be None or a callable callback(state); got {type(callback).__name__}.")
    if max_seconds is not None:
        max_seconds = as_real_in(max_seconds, "max_seconds", 0.0)
    threads = settings.threads
    if threads == "auto":
        threads = 1 if model.n_dof <= SERIAL_MAX_DOF else None
    args = (model, criteria, path, materials, settings, thresholds, checkpoint, checkpoint_every, checkpoint_seconds,
            resume, progress, callback, max_seconds)
    if threads is None:
        return _run(*args)
    import numba

    old = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        return _run(*args)
    finally:
        numba.set_num_threads(old)


def _run(model, criteria, path, materials, settings, thresholds, checkpoint, checkpoint_every, checkpoint_seconds,
         resume, progress, callback, max_seconds) -> FractureResult:
    problem = _problem(model, criteria, path, materials, settings, thresholds)
    if resume and os.path.exists(checkpoint):
        state = load_checkpoint(checkpoint, problem)
        if state.status == "limit":  # the limits are the current run's: checked below
            state = replace(state, status="loading")
    else:
        state = _start(problem)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(desc="fracture", unit="event", initial=state.event)
    last_save, last_event = time.monotonic(), state.event
    t_start = time.monotonic()
    while not state.done:
        if ((settings.max_events is not None and state.event >= settings.max_events)
                or (max_seconds is not None and time.monotonic() - t_start > max_seconds)):
            state = replace(state, status="limit")
            break
        state = step(state)
        if callback is not None:
            callback(state)
        if bar is not None:
            bar.update(1)
            if state.rows:
                bar.set_postfix(broken=state.n_broken, stress=f"{state.rows[-1]['stress_critical'] / 1e6:.4g} MPa",
                                refresh=False)
        if checkpoint is not None and (state.event - last_event >= checkpoint_every
                                       or time.monotonic() - last_save >= checkpoint_seconds):
            save_checkpoint(state, checkpoint)
            last_save, last_event = time.monotonic(), state.event
    if bar is not None:
        bar.close()
    if checkpoint is not None:
        save_checkpoint(state, checkpoint)
    return result(state)


def strength(model: ParticleModel, criteria, path: LoadPath, **kwargs) -> float:
    """Peak path stress [Pa] of :func:`run` (all keyword arguments passed on)."""
    return run(model, criteria, path, **kwargs).strength
