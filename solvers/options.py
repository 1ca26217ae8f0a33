"""Option objects of the elastic solvers, with the defaults defined once.

``SolveOptions`` are the linear solver's (``solvers.solve``), ``HomogenizeOptions`` the energy
method's (``solvers.homogenize``: load cases, boundary conditions, the solver). Both are frozen and
checked on construction; ``rve._options.from_mapping`` builds them from a file's table, and
``homogenize(model, **options.kwargs())`` runs them. The defaults of ``homogenize``'s keywords are
read from ``HomogenizeOptions``, so a default exists once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rve._options import to_mapping

from ._validation import as_flag
from .constraints import BOUNDARY_CONDITIONS
from .errors import SolverInputError

__all__ = ["SolveOptions", "HomogenizeOptions", "METHODS", "PRECONDITIONERS"]

METHODS = ("auto", "direct", "cg")
PRECONDITIONERS = ("auto", "fft", "grain-amg", "amg", "jacobi", "none")


def _check_options(method, preconditioner, rtol, atol, f_scale, maxiter):
    if method not in METHODS:
        raise SolverInputError(f"`method` must be one of {', '.join(map(repr, METHODS))}; got {method!r}.")
    if not callable(preconditioner) and preconditioner not in PRECONDITIONERS:
        raise SolverInputError(
            f"`preconditioner` must be one of {', '.join(map(repr, PRECONDITIONERS))} or a callable; "
            f"got {preconditioner!r}."
        )
    for name, v in (("rtol", rtol), ("atol", atol), ("f_scale", f_scale)):
        if (isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating))
                or not np.isfinite(v) or v < 0):
            raise SolverInputError(f"`{name}` must be a finite number >= 0; got {v!r}.")
    if rtol >= 1:
        raise SolverInputError(f"`rtol` must be < 1 (a relative residual reduction); got {rtol!r}. Typical: 1e-6 to "
                               "1e-10.")
    if not (rtol > 0 or atol > 0):
        raise SolverInputError(f"`rtol` or `atol` must be > 0; got rtol={rtol}, atol={atol}.")
    if maxiter is not None and (isinstance(maxiter, bool) or not isinstance(maxiter, (int, np.integer)) or maxiter < 1):
        raise SolverInputError(f"`maxiter` must be None or an integer >= 1; got {maxiter!r}.")
    cg_only = [name for name, given in (("preconditioner", callable(preconditioner) or preconditioner != "auto"),
                                        ("maxiter", maxiter is not None)) if given]
    if method == "direct" and cg_only:
        raise SolverInputError(f"{' and '.join(f'`{c}`' for c in cg_only)} apply only to method='cg'; "
                               "drop them or use method='cg' (or 'auto', which then picks CG).")
    return cg_only


@dataclass(frozen=True, slots=True)
class SolveOptions:
    """Linear solver options (``solvers.solve``): method, preconditioner, CG stopping rule."""

    method: str = "auto"
    preconditioner: str = "auto"
    rtol: float = 1e-8
    maxiter: int | None = None

    def __post_init__(self) -> None:
        _check_options(self.method, self.preconditioner, self.rtol, 0.0, 0.0, self.maxiter)

    def kwargs(self) -> dict:
        return to_mapping(self)


@dataclass(frozen=True, slots=True)
class HomogenizeOptions:
    """``solvers.homogenize`` options: boundary condition, load cases, strain amplitude, boundary
    correction and the linear solver's options (see ``homogenize`` for each)."""

    bc: str = "periodic"
    only: str | None = None
    method: str = "auto"
    preconditioner: str = "auto"
    rtol: float = 1e-6
    maxiter: int | None = None
    strain: float = 1e-3
    boundary_correction: bool = True

    def __post_init__(self) -> None:
        if self.bc not in BOUNDARY_CONDITIONS:
            raise SolverInputError(f"`bc` must be one of {', '.join(map(repr, BOUNDARY_CONDITIONS))}; got {self.bc!r}.")
        if self.only not in (None, "KG"):
            raise SolverInputError(f"`only` must be None (full C) or 'KG'; got {self.only!r}.")
        SolveOptions(self.method, self.preconditioner, self.rtol, self.maxiter)
        s = self.strain
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not (s == s and 0 < s < float("inf")):
            raise SolverInputError(f"`strain` must be a positive number (the amplitude eps0); got {s!r}.")
        as_flag(self.boundary_correction, "boundary_correction")

    def kwargs(self) -> dict:
        return to_mapping(self)
