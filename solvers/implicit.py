"""Implicit (static) solution of ``K u = f`` for a batch of load cases sharing one setup.

Three steps are kept apart: (a) the operator (matrix-free ``StiffnessOperator`` or assembled
``assemble_stiffness``), (b) constraints: the fluctuation of ``fixed`` particles is zero (one pinned
particle per connected component removes the rigid translations of a periodic model; all
boundary particles for uniform-displacement boundary conditions), (c) the solve: sparse direct
(``splu``) or preconditioned conjugate gradients.

Convergence criterion of CG, per load case, in the Euclidean norm of the free-DOF residual force::

    ||f - K u|| <= rtol * max(||f||, f_scale) + atol

where ``f_scale`` (given by the caller, e.g. the norm of the affine bond forces) keeps the test
meaningful when ``f`` vanishes by symmetry. If any load case misses it within ``maxiter``
iterations, ``ConvergenceError`` is raised with the residuals reached.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from lattice.energy import Evaluator
from lattice.model import ParticleModel
from lattice.state import BondState
from lattice.structures import get_structure
from rve.errors import ConvergenceError

from . import _kernels
from .constraints import as_fixed
from .errors import SolverInputError
from .krylov import pcg
from .operators import StiffnessOperator, assemble_stiffness
from .options import SolveOptions, _check_options
from .preconditioners import build_preconditioner

__all__ = ["SolveInfo", "solve", "DIRECT_MAX_DOF", "DIRECT_LIMIT_DOF", "check_direct_size"]

#: 'auto' uses the sparse direct solver up to this many free DOFs (per dimension), CG above
#: (docs/design/solvers.md, "Direct or CG").
DIRECT_MAX_DOF = {2: 6_000, 3: 1_000}


@dataclass(frozen=True, slots=True)
class SolveInfo:
    """Diagnostics of one batched solve.

    Attributes
    ----------
    converged : every load case met its tolerance
    n_iter : CG iterations (direct: 1 + refinement steps)
    residual_norm, tolerance : per load case, ``||f - K u||`` over the free DOFs and its bound
    method, preconditioner : what ran ('direct' / 'cg'; preconditioner name or 'none')
    setup_time, solve_time : seconds (setup: assembly / factorization / preconditioner)
    regularization : tether added to a singular direct factorization (0 if none)
    breakdown : ``(load case, p.K p, p.K p / (|p| |K p|))`` when CG met non-positive curvature, else None
    """

    converged: bool
    n_iter: int
    residual_norm: tuple
    method: str
    preconditioner: str
    setup_time: float
    solve_time: float
    tolerance: tuple = ()
    regularization: float = 0.0
    breakdown: tuple | None = None


def _progress(total, enabled, desc):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, leave=False, unit="it")


FFT_MAX_CONTRAST = 50.0

#: A CG breakdown with ``p.K p / (|p| |K p|)`` below this is a negative-energy direction (indefinite
#: stiffness), above it a zero-energy mode within round-off.
INDEFINITE_CURVATURE = -1e-8


def auto_preconditioner(model: ParticleModel) -> str:
    """'fft' for a void-free model on one global lattice with spring contrast <= 50, else 'grain-amg'.

    The FFT reference medium loses against AMG as the contrast grows and with voids
    (docs/design/solvers.md, "Preconditioner choice").
    """
    if not (model.on_lattice and model.reference is not None):
        return "grain-amg"
    full = model.site.size == int(np.prod(model.grid)) * get_structure(model.structure, model.shells).n_basis
    k = np.abs(model.k[model.k != 0])
    contrast = float(k.max() / k.min()) if k.size else 1.0
    return "fft" if full and contrast <= FFT_MAX_CONTRAST else "grain-amg"


#: Most free DOFs a sparse LU factorization is attempted on when ``method='direct'`` is asked for:
#: the factor of a periodic 3D lattice fills in fast (2.9 million nonzeros at 2,055 DOFs on bcc,
#: about 0.7 GB extrapolated to 12,000), so a larger model is refused before any work instead of
#: running out of memory; CG has no such limit.
DIRECT_LIMIT_DOF = {2: 100_000, 3: 12_000}


def check_direct_size(model: ParticleModel, option: str = "method") -> None:
    """Refuse a direct factorization of a model above ``DIRECT_LIMIT_DOF`` (before any work)."""
    n = model.n_particles * model.dim
    limit = DIRECT_LIMIT_DOF[model.dim]
    if n > limit:
        raise SolverInputError(f"`{option}='direct'` on a {model.dim}D model of {n:,} DOFs: a sparse factorization "
                               f"above {limit:,} DOFs could exhaust memory; use {option}='cg' (or 'auto').")


#: Relative size of the tether ``delta = TETHER * mean(diag K)`` added to a direct factorization
#: that is exactly singular (a mechanism: a particle held by too few bonds, e.g. at a pore).
TETHER = 1e-10
#: Residual a direct solve must reach, relative to ``max(||f||, f_scale)``, after refinement.
DIRECT_RTOL = 1e-9
_REFINE_STEPS = 8


def _refine(lu, Kff, rhs, tol):
    """Solve with the factor ``lu`` and refine against the exact ``Kff``; returns (x, r, ||r||, steps)."""
    with np.errstate(over="ignore", invalid="ignore"):
        x = lu.solve(rhs)
        r = rhs - Kff @ x
        res = np.linalg.norm(r, axis=0)
        steps = 0
        while np.all(np.isfinite(res)) and np.any(res > tol) and steps < _REFINE_STEPS:
            x = x + lu.solve(np.ascontiguousarray(r))
            r = rhs - Kff @ x
            res = np.linalg.norm(r, axis=0)
            steps += 1
    return x, r, res, steps


def _solve_direct(model, F, free_dofs, bonds, f_scale, t0):
    """Sparse LU of the free block; a singular factor (a mechanism) is tethered and refined."""
    nr = F.shape[0]
    n, d = model.n_particles, model.dim
    K = assemble_stiffness(model, bonds)
    Kff = sp.csc_array(K[free_dofs][:, free_dofs])
    rhs = np.ascontiguousarray(F.reshape(nr, -1)[:, free_dofs].T)
    delta = 0.0
    try:
        lu = spla.splu(Kff, permc_spec="MMD_AT_PLUS_A")
    except RuntimeError:  # "Factor is exactly singular": zero-energy modes (mechanisms) on the free DOFs
        delta = TETHER * float(np.abs(Kff.diagonal()).mean())
        lu = spla.splu(sp.csc_array(Kff + delta * sp.eye_array(Kff.shape[0], format="csc")), permc_spec="MMD_AT_PLUS_A")
    t1 = time.perf_counter()
    tol = DIRECT_RTOL * np.maximum(np.linalg.norm(rhs, axis=0), f_scale)
    x, r, res, steps = _refine(lu, Kff, rhs, tol)
    if np.any(~np.isfinite(res) | (res > tol)) and delta == 0.0:
        # SuperLU does not always report a numerically singular factor (zero-energy modes that round-off makes
        # tiny instead of zero, e.g. a damaged lattice left with two bond directions): tether and refine then too
        delta = TETHER * float(np.abs(Kff.diagonal()).mean())
        lu = spla.splu(sp.csc_array(Kff + delta * sp.eye_array(Kff.shape[0], format="csc")), permc_spec="MMD_AT_PLUS_A")
        x, r, res, steps = _refine(lu, Kff, rhs, tol)
    if np.any(~np.isfinite(res) | (res > tol)):
        raise ConvergenceError(
            f"the direct solve left a residual {np.max(res / np.maximum(tol, 1e-300)):.3g} times its tolerance "
            f"after {steps} refinement steps (stiffness singular on the free DOFs, tether {delta:.3g}): the load "
            "drives a mechanism. Check for particles held by too few bonds, or fix them."
        )
    U = np.zeros((nr, n * d))
    U[:, free_dofs] = x.T
    info = SolveInfo(True, 1 + steps, tuple(float(v) for v in res), "direct", "none", t1 - t0,
                     time.perf_counter() - t1, tuple(float(v) for v in tol), delta)
    return U.reshape(nr, n, d), info


_S = SolveOptions()  # the defaults of solve's keywords


def solve(model: ParticleModel, F: np.ndarray, *, fixed: np.ndarray | None = None, method: str = _S.method,
          preconditioner=_S.preconditioner, rtol: float = _S.rtol, atol: float = 0.0, f_scale: float = 0.0,
          maxiter: int | None = _S.maxiter, evaluator: Evaluator | None = None, check: bool = True,
          progress: bool = False, x0: np.ndarray | None = None,
          bonds: BondState | None = None) -> tuple[np.ndarray, SolveInfo]:
    """Solve ``K U = F`` for a batch ``F`` (nr, n, d) with ``U = 0`` on ``fixed`` particles.

    Parameters
    ----------
    fixed : (n,) bool, particles whose displacement is held at zero (default: ``model.pinned``).
    method : 'auto', 'direct' or 'cg'. 'auto' is the sparse direct solver up to
        ``DIRECT_MAX_DOF[dim]`` free DOFs (1,000 in 3D, 6,000 in 2D) and CG above, and CG whenever a
        CG-only option (``preconditioner`` other than 'auto', ``maxiter``) is given. A direct
        factorization that is exactly singular (a mechanism, e.g. a particle held by one bond at a
        pore) gets a tether ``TETHER * mean(diag K)`` on the free DOFs and iterative refinement
        against the exact matrix; it must reach ``DIRECT_RTOL`` or ``ConvergenceError`` is raised.
    preconditioner : for CG: 'auto' ('fft' on a global lattice, else 'grain-amg'), 'fft',
        'grain-amg' (AMG on a sparse auxiliary matrix, memory-lean), 'amg' (AMG on the assembled
        matrix), 'jacobi', 'none', or a callable ``M(R) -> Z`` on (nr, n, d) batches (with an optional
        ``name`` attribute) built by the caller.
    rtol, atol, f_scale, maxiter : CG stopping rule (module docstring), ``0 <= rtol < 1``;
        maxiter default 20 000.
    check : raise ``ConvergenceError`` when CG does not converge or breaks down (default True).
    progress : show a tqdm bar of CG iterations (with the residual over the tolerance).
    x0 : (nr, n, d) initial guess for CG (warm start); not modified.
    bonds : ``lattice.state.BondState``; broken bonds are left out of the stiffness. Particles
        without an intact bond must be in ``fixed``.

    Raises
    ------
    SolverInputError
        Bad options or shapes, CG-only options with method='direct', free particles without bonds.
    ConvergenceError
        CG missed the tolerance within ``maxiter``, met non-positive curvature ``p.K p <= 0``
        (reported at once: the stiffness is not positive definite on the free DOFs), or a
        direct solve could not reach its residual.
    """
    cg_only = _check_options(method, preconditioner, rtol, atol, f_scale, maxiter)
    F, bonds, fixed = _check_system(model, F, fixed, x0, evaluator, bonds)
    free_dofs = np.flatnonzero(np.repeat(~fixed, model.dim))
    if method == "auto":
        method = "cg" if cg_only or free_dofs.size > DIRECT_MAX_DOF[model.dim] else "direct"
    t0 = time.perf_counter()
    if method == "direct":
        check_direct_size(model)
        return _solve_direct(model, F, free_dofs, bonds, f_scale, t0)
    return _solve_cg(model, F, fixed, bonds, evaluator, preconditioner, rtol, atol, f_scale, maxiter, check,
                     progress, x0, free_dofs, t0)


def _solve_cg(model, F, fixed, bonds, evaluator, preconditioner, rtol, atol, f_scale, maxiter, check, progress, x0,
              free_dofs, t0):
    """The CG branch of :func:`solve`: preconditioner, batched PCG, diagnostics."""
    ev = evaluator or Evaluator(model, bonds)
    if callable(preconditioner):
        M, preconditioner = preconditioner, getattr(preconditioner, "name", type(preconditioner).__name__)
    else:
        if preconditioner == "auto":
            preconditioner = auto_preconditioner(model)
        M = build_preconditioner(preconditioner, model, fixed, bonds)
    t1 = time.perf_counter()
    nr = F.shape[0]
    B = F.reshape(nr, -1)
    tol = rtol * np.maximum(_row_norms(B, free_dofs), f_scale) + atol
    bar = _progress(None, progress, "CG")
    out = pcg(_BatchOperator(StiffnessOperator(model, ev), F.shape), _BatchPreconditioner(M, F.shape), B, tol,
              x0=None if x0 is None else np.asarray(x0, dtype=np.float64).reshape(nr, -1),
              maxiter=20_000 if maxiter is None else int(maxiter), fixed=np.repeat(fixed, model.dim).nonzero()[0],
              progress=bar)
    if bar is not None:
        bar.close()
    res = out.residuals[:, 0]
    info = SolveInfo(out.converged, out.iterations, tuple(float(v) for v in res), "cg", preconditioner, t1 - t0,
                     time.perf_counter() - t1, tuple(float(v) for v in tol), 0.0, out.breakdown)
    if check:
        _raise_unless_converged(info, preconditioner)
    return out.x.reshape(F.shape), info


def _check_system(model, F, fixed, x0, evaluator, bonds):
    """``(F, bonds, fixed)`` checked against ``model`` (shapes, the evaluator's bonds, loose particles)."""
    n, d = model.n_particles, model.dim
    F = np.ascontiguousarray(F, dtype=np.float64)
    if F.ndim != 3 or F.shape[1:] != (n, d):
        raise SolverInputError(f"`F` must have shape (nr, {n}, {d}); got {F.shape}.")
    if x0 is not None and np.shape(x0) != F.shape:
        raise SolverInputError(f"`x0` must have the shape of `F` {F.shape}; got {np.shape(x0)}.")
    if evaluator is not None and bonds is not None and evaluator.bonds is not bonds:
        raise SolverInputError("give `bonds` or an `evaluator` built with them, not both.")
    if evaluator is not None:
        bonds = evaluator.bonds
    if bonds is not None:
        bonds.check(model)
    fixed = as_fixed(model, fixed)
    if bonds is not None and bonds.n_broken:
        live = model.bonds[bonds.intact]
        deg = np.bincount(live.ravel(), minlength=n)
        loose = np.flatnonzero((deg == 0) & ~fixed)
        if loose.size:
            raise SolverInputError(
                f"{loose.size} free particle(s) have no intact bond (e.g. particle {int(loose[0])}); fix them "
                "(see lattice.state.connectivity(model, bonds).floating)."
            )
    return F, bonds, fixed


def _row_norms(B: np.ndarray, free_dofs: np.ndarray) -> np.ndarray:
    """Norms of the rows of ``B`` (nr, N) over the free DOFs."""
    out = np.empty(B.shape[0])
    Bf = np.ascontiguousarray(B[:, free_dofs]) if free_dofs.size != B.shape[1] else B
    _kernels.dot_rows(Bf, Bf, out)
    return np.sqrt(out)


class _BatchOperator:
    """A (nr, n, d) stiffness operator seen by ``krylov.pcg`` on flat (nr, N) rows."""

    def __init__(self, op: StiffnessOperator, shape):
        self.op, self.shape = op, shape

    def apply(self, X: np.ndarray) -> np.ndarray:
        return self.op.apply(X.reshape(self.shape)).reshape(self.shape[0], -1)


class _BatchPreconditioner:
    """A (nr, n, d) preconditioner seen by ``krylov.pcg`` on flat (nr, N) rows."""

    def __init__(self, M, shape):
        self.M, self.shape = M, shape

    def __call__(self, R: np.ndarray) -> np.ndarray:
        return np.asarray(self.M(R.reshape(self.shape)), dtype=np.float64).reshape(self.shape[0], -1)


def _raise_unless_converged(info: SolveInfo, preconditioner: str) -> None:
    """``ConvergenceError`` for a CG solve that broke down or missed its tolerance."""
    it, res, tol, breakdown = info.n_iter, np.asarray(info.residual_norm), np.asarray(info.tolerance), info.breakdown
    if breakdown is not None:
        head = (f"CG ({preconditioner} preconditioner) broke down at iteration {it} of load case {breakdown[0]}: "
                f"curvature p.K p = {breakdown[1]:.3g} ({breakdown[2]:.2g} of |p| |K p|)")
        if breakdown[2] < INDEFINITE_CURVATURE:
            raise ConvergenceError(
                f"{head}, so the stiffness is indefinite: some deformation lowers the energy and the model is "
                "unstable. A lattice calibrated for each phase alone is stable, so look at what joins phases: an "
                "interface rule on a phase with a strongly negative volumetric term (auxetic phases: "
                "interface='particle' keeps every particle's own parameters), or negative springs from a "
                "grain-boundary balance or a hand-made model."
            )
        raise ConvergenceError(
            f"{head}, so the stiffness is singular on the free DOFs: a zero-energy mode (a loose fragment or a "
            "mechanism). Fix the fragment's particles or check the bonds."
        )
    if not info.converged:
        raise ConvergenceError(
            f"CG ({preconditioner} preconditioner) did not converge in {it} iterations: residual "
            f"{np.max(res / tol):.3g} times the tolerance (||r|| = {res.max():.3e}, tol = {tol.min():.3e}). "
            "Raise `maxiter`, loosen `rtol`, or try preconditioner='amg'."
        )
