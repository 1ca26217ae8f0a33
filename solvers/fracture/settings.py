"""Options of the event-driven fracture solver and its fixed constants (``solvers.fracture``)."""

from __future__ import annotations

from dataclasses import dataclass

from rve.errors import InputError

from .._validation import as_choice, as_count, as_real_in
from ..options import METHODS, PRECONDITIONERS

__all__ = ["FractureSettings", "STATUSES", "RHS_MODES", "DIRECT_MAX_DOF"]

#: Coarsest-level size (block rows) of the grain-AMG hierarchy built by the driver.
AMG_MAX_COARSE = 64
#: Smoother of the grain-AMG V-cycle in the driver (the fastest per solve, docs/design/solvers.md); a
#: hierarchy with a zero diagonal on some level (heavy damage) gets 'gauss_seidel_fb'.
AMG_SMOOTHER = "chebyshev"

#: Largest 2D model (DOFs) that ``method='auto'`` solves with the sparse direct solver: a run refactors
#: at every solve, and above about 1,000 DOFs warm-started PCG is faster (docs/design/solvers.md).
DIRECT_MAX_DOF = 1_200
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
STATUS_TEXT = {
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
        ``DIRECT_MAX_DOF`` (1,200) DOFs and warm-started PCG otherwise (docs/design/solvers.md).
    preconditioner : for CG: 'auto' (= 'grain-amg') or a name of ``solvers.options.PRECONDITIONERS``
        (checked: a misspelt name is refused with the closest valid one; it is refused with
        ``method='direct'``, and at :func:`init` when 'auto' picks the direct solver). Grain AMG is
        about twice as fast per solve as FFT and damage does not erode it (docs/design/solvers.md).
    rtol : CG tolerance relative to ``max(||f||, f_scale)`` (absolute for the run, see above). The
        default 1e-10 keeps the error of the bond ratios (about 2e-8, docs/design/solvers.md) well
        below ``tie_tol``, so that the break sequence does not depend on the solver.
    tie_tol : bonds within this relative distance of the critical ratio break together.
    stop_ratio : complete failure when the relaxed stress falls below ``stop_ratio`` times the peak.
    max_events, max_load : user limits (None: no limit).
    rebuild_factor : rebuild a damage-dependent preconditioner when a solve needs more than this
        times the fewest iterations a solve with it needed (``solvers.preconditioners.PreconditionerCache``).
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
