"""One batched preconditioned conjugate gradient over operator and preconditioner objects.

Every iterative solve of vcpm goes through :func:`pcg`: the periodic stiffness systems of
``solvers.solve`` (``nr`` load cases at once, each column with its own step lengths) and the
bordered path system of the fracture solver (one right-hand side over the fluctuation and the
free macroscopic strains, ``solvers.fracture.system``). An operator is anything with
``apply(X) -> A X`` on flat ``(nr, N)`` float64 arrays, a preconditioner anything with the same
call signature (``M(R) -> Z``); special systems are new operators, not new loops.

Stopping rule, per column ``r`` and per block ``k`` of the unknowns (one block unless ``blocks``
splits them, e.g. forces and stress constraints): ``||b_rk - (A x)_rk|| <= tol[r, k]``; a column
stops iterating once every one of its blocks meets its tolerance. A direction with curvature
``p.A p <= 0`` stops the whole solve at once and is reported (``PCGResult.breakdown``): the
operator is not positive definite on the free unknowns, and CG has no meaningful next step.

Vector updates and dot products run in numba kernels over whole rows (one thread per column), so
the result does not depend on the thread count; a single right-hand side runs them on one thread
(the same bits without a parallel region per call).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _kernels

__all__ = ["PCGResult", "pcg"]


@dataclass(frozen=True, slots=True, eq=False)
class PCGResult:
    """Outcome of :func:`pcg`.

    Attributes
    ----------
    x : (nr, N) solution (the last iterate when it did not converge)
    iterations : iterations run
    residuals, tolerances : (nr, k) final residual norm of each block and its bound
    breakdown : ``(column, p.A p, p.A p / (|p| |A p|))`` of the first direction of non-positive
        curvature, or None
    """

    x: np.ndarray
    iterations: int
    residuals: np.ndarray
    tolerances: np.ndarray
    breakdown: tuple | None = None

    @property
    def converged(self) -> bool:
        return self.breakdown is None and bool(np.all(self.residuals <= self.tolerances))


#: (dot_rows, cg_step, direction_update) of a batch (one thread per row) and of one row (no threads)
_PARALLEL = (_kernels.dot_rows, _kernels.cg_step, _kernels.direction_update)
_SERIAL = (_kernels.dot_rows_serial, _kernels.cg_step_serial, _kernels.direction_update_serial)


def _norms(R: np.ndarray, blocks, out_res2: np.ndarray | None = None) -> np.ndarray:
    """(nr, k) norms of the blocks of the rows of ``R`` (``out_res2``: the kernel's whole-row squares)."""
    if blocks is None:
        if out_res2 is None:
            out_res2 = np.empty(R.shape[0])
            (_SERIAL if R.shape[0] == 1 else _PARALLEL)[0](R, R, out_res2)
        return np.sqrt(out_res2)[:, None]
    return np.stack([np.linalg.norm(R[:, s], axis=1) for s in blocks], axis=1)


def pcg(A, M, B: np.ndarray, tol: np.ndarray, *, x0: np.ndarray | None = None, maxiter: int = 20_000,
        fixed: np.ndarray | None = None, blocks=None, progress=None) -> PCGResult:
    """Solve ``A X = B`` row by row by preconditioned CG (module docstring).

    Parameters
    ----------
    A : operator with ``apply(X)`` on (nr, N) arrays (symmetric positive definite on the free
        unknowns).
    M : preconditioner, ``M(R) -> Z`` on (nr, N) arrays (symmetric positive definite).
    B : (nr, N) right-hand sides (entries at ``fixed`` are ignored).
    tol : (nr, k) residual bounds of the ``k`` blocks of each row (k = 1 without ``blocks``).
    x0 : (nr, N) initial guess (copied, never written; its ``fixed`` entries are taken as zero).
    maxiter : iteration limit.
    fixed : flat indices held at zero (rows and columns of ``A`` left out).
    blocks : None, or a sequence of ``k`` slices of the unknowns with their own tolerances.
    progress : None, or an object with ``update(1)`` and ``set_postfix(...)`` (a tqdm bar).

    Returns
    -------
    PCGResult
    """
    nr = B.shape[0]
    dot_rows, cg_step, direction_update = _SERIAL if nr == 1 else _PARALLEL
    tol = np.asarray(tol, dtype=np.float64).reshape(nr, -1)
    fixed = np.zeros(0, dtype=np.int64) if fixed is None else np.asarray(fixed, dtype=np.int64)

    def zero_fixed(X):
        if fixed.size:
            X[:, fixed] = 0.0
        return X

    X, R = _start(A, B, x0, zero_fixed)
    res = _norms(R, blocks)
    active = np.any(res > tol, axis=1)
    it = 0
    if not np.any(active):
        return PCGResult(X, it, res, tol)
    Z = zero_fixed(np.ascontiguousarray(M(R)))
    P = Z.copy()
    rz, rz_new, res2, pAp = (np.empty(nr) for _ in range(4))
    dot_rows(R, Z, rz)
    while np.any(active) and it < maxiter:
        it += 1
        AP = zero_fixed(np.ascontiguousarray(A.apply(P)))
        dot_rows(P, AP, pAp)
        bad = active & ~(pAp > 0)
        if np.any(bad):
            return PCGResult(X, it, res, tol, _breakdown(int(np.flatnonzero(bad)[0]), P, AP, pAp))
        alpha = np.where(active, rz / np.where(pAp > 0, pAp, 1.0), 0.0)
        cg_step(X, R, P, AP, alpha, res2)
        res = _norms(R, blocks, res2)
        active = np.any(res > tol, axis=1)
        if progress is not None:
            progress.update(1)
            progress.set_postfix(res=f"{float(np.max(res / np.maximum(tol, 1e-300))):.3g}")
        if not np.any(active):
            break
        Z = zero_fixed(np.ascontiguousarray(M(R)))
        dot_rows(R, Z, rz_new)
        beta = np.where(active, rz_new / np.where(rz != 0, rz, 1.0), 0.0)
        direction_update(P, Z, beta)
        rz, rz_new = rz_new, rz
    return PCGResult(X, it, res, tol)


def _start(A, B, x0, zero_fixed):
    """(X, R): the initial iterate (a copy of ``x0`` or zero) and its residual, held entries zero."""
    if x0 is None:
        return np.zeros_like(B), zero_fixed(np.array(B, dtype=np.float64, copy=True))
    X = zero_fixed(np.array(x0, dtype=np.float64, copy=True))
    return X, zero_fixed(B - np.ascontiguousarray(A.apply(X)))


def _breakdown(r: int, P: np.ndarray, AP: np.ndarray, pAp: np.ndarray) -> tuple:
    """``(column, p.A p, p.A p / (|p| |A p|))`` of a direction of non-positive curvature: about -1e-3..-1
    for a direction of negative energy (indefinite operator), round-off for a zero-energy mode (a
    mechanism, a loose fragment)."""
    scale = float(np.linalg.norm(P[r]) * np.linalg.norm(AP[r]))
    return (r, float(pAp[r]), float(pAp[r]) / scale if scale > 0 else 0.0)
