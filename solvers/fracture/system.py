"""The mechanics of one bond state of a fracture run: one solve gives its :class:`Solution`.

Two kinds of solve (``solvers.fracture`` module docstring): the ``nr`` unit responses (batched,
``solvers.solve``: direct or PCG), and one path solve of the bordered system in the fluctuation and
the free macroscopic strains (:class:`PathOperator`, solved by the same ``krylov.pcg``). Both run
under the rebuild rule of the problem's ``PreconditionerCache``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lattice.energy import Evaluator
from lattice.failure import bond_measure
from lattice.state import BondState
from rve.errors import ConvergenceError

from ..implicit import solve
from ..krylov import pcg
from .problem import FractureProblem
from .settings import PATH_MAXITER_FACTOR, PATH_MIN_MAXITER

__all__ = ["Solution", "solve_state", "PathOperator"]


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

    def path_response(self, problem: FractureProblem):
        """``(mu, dl, g, sigma, s)`` per unit load along the path (read-only arrays), or None.

        The last one computed is kept in ``problem.response_memo``: an event reads the response of
        its relaxed state twice more (the relaxed stress and the next critical load).
        """
        if self.e_hat is None:
            return None
        memo = problem.response_memo
        if memo is not None and memo[0] is self:
            return memo[1]
        coef = np.ones(1) if self.along_path else self.e_hat
        dl = coef @ self.dl
        g = coef @ self.g
        mu = bond_measure(problem.measure, dl, g, problem.length)
        sigma = (g @ problem.evaluator.A) / problem.model.volume
        for a in (mu, dl, g, sigma):
            a.setflags(write=False)
        out = (mu, dl, g, sigma, float(self.e_hat @ sigma))
        problem.response_memo = (self, out)
        return out

    def freeze(self) -> Solution:
        for a in (self.responses, self.dl, self.g, self.C, self.e_hat, self.floating, self.beta):
            if a is not None:
                a.setflags(write=False)
        return self


def _mechanics(problem: FractureProblem, bonds: BondState):
    """Bonds that carry load (intact and not in a floating cluster), held particles, floating mask
    (``constraints.periodic``, kept from the last state when no newly broken bond can change the
    clusters: ``caches.Mechanics``)."""
    return problem.mechanics(bonds)


def solve_state(problem: FractureProblem, bonds: BondState, prev, pc_built_on, pc_base_iters, unit: bool = False):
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


def _zero_dead(active: BondState, *arrays) -> None:
    """Bonds that carry nothing (broken or floating) get zero elongation and gradient."""
    dead = ~active.intact
    for a in arrays:
        a[:, dead] = 0.0


def _solve_unit(problem, ev, active, fixed, floating, prev, pc_built_on, pc_base_iters):
    """The ``nr`` unit responses (one batched solve), the secant ``C`` and ``e_hat``."""
    model, st = problem.model, problem.settings
    nr = len(problem.cases)
    zero = np.zeros((nr, model.n_particles, model.dim))
    F = ev.forces_from_gradient(ev.bond_gradient(ev.half_elongations(zero, problem.cases)))
    F[:, fixed] = 0.0
    rebuilt = False
    if problem.method == "direct":
        U, info = solve(model, F, fixed=fixed, method="direct", evaluator=ev, f_scale=problem.f_scale)
    else:
        x0 = prev.responses if prev is not None and prev.responses.shape == F.shape and not (
            prev.along_path and not problem.path.strain_controlled) else None
        x = None if x0 is None else np.where(fixed[None, :, None], 0.0, x0)

        def attempt(M):
            out = solve(model, F, fixed=fixed, method="cg", preconditioner=M, rtol=st.rtol, f_scale=problem.f_scale,
                        maxiter=st.maxiter, evaluator=ev, x0=x)
            return out, out[1].n_iter

        (U, info), pc_built_on, pc_base_iters, rebuilt = problem.preconditioners.solve(
            attempt, pc_built_on, pc_base_iters, active.intact, fixed, active)
    dl = ev.half_elongations(U, problem.cases)
    g = ev.bond_gradient(dl)
    _zero_dead(active, dl, g)
    if problem.path.strain_controlled:
        C = None
        e_hat = problem.cases[0].copy() if float(dl[0] @ g[0]) > 0 else None
    else:
        X = dl @ g.T / model.volume
        C = 0.5 * (X + X.T)
        e_hat = problem.path.direction(C, scale=problem.stiffness_scale)
    sol = Solution(U, dl, g, C, e_hat, floating, int(info.n_iter), along_path=problem.path.strain_controlled)
    return sol.freeze(), pc_built_on, pc_base_iters, rebuilt


class PathOperator:
    """The bordered system of one bond state at unit load (module docstring, "one right-hand side").

    Unknowns ``x = (u, beta)`` in one row of length ``n d + k``: the fluctuation (held DOFs zero) and
    the ``k`` free strain components, ``e = e_G + Q^T beta``. With ``F_a = -B^T H A e_a`` (the unit
    affine forces) and ``D = A^T H A`` (the affine stiffness, ``V`` times the Voigt bound) the energy
    ``Pi = 1/2 (B u + A e)^T H (B u + A e) - V q . beta`` has the symmetric Hessian and right-hand side

        [ K         -F Q^T  ] [u   ]   [ F e_G              ]
        [ -Q F^T   Q D Q^T  ] [beta] = [ V q - Q D e_G      ]

    (``F Q^T beta = sum_a (Q^T beta)_a F_a``). Its Schur complement on ``beta`` is ``V Q C Q^T``, so it
    is positive definite while the RVE carries the path, and its solution is the path state ``e_hat``
    of ``[G; Q C] e_hat = [g; q]`` with the fluctuation ``u = sum_a e_hat_a w_a``. ``blocks`` are the
    two row blocks with their own tolerances (forces [N], stress constraints [J]).
    """

    def __init__(self, problem: FractureProblem, ev: Evaluator, fixed: np.ndarray):
        model = problem.model
        n, d = model.n_particles, model.dim
        # H A e_a and -B^T H A e_a, updated from the last state's (the affine half elongations do not
        # depend on the damage; caches.AffineForces, equal to the full computation bit for bit)
        g, F = problem.affine_forces(ev)
        F = F.copy()
        F[:, fixed] = 0.0
        D = g @ ev.A
        D = 0.5 * (D + D.T)
        Q, e_G = problem.Q, problem.e_G
        self.shape, self.nu = (1, n, d), n * d
        self.blocks = (slice(0, self.nu), slice(self.nu, None))
        self.fixed = np.flatnonzero(np.repeat(fixed, d))
        self.FQ = np.ascontiguousarray(np.tensordot(Q, F, axes=1).reshape(Q.shape[0], n * d))
        self.S = Q @ D @ Q.T
        self.S_inv = np.linalg.pinv(self.S, hermitian=True) if self.S.size else self.S
        b_u = np.tensordot(e_G, F, axes=1).reshape(1, n * d)
        b_b = model.volume * np.asarray(problem.path.q, float) - Q @ D @ e_G
        self.rhs = np.ascontiguousarray(np.concatenate([b_u, b_b[None]], axis=1))
        self.ev = ev

    def apply(self, X: np.ndarray) -> np.ndarray:
        u, b = X[:, :self.nu], X[0, self.nu:]
        Ku = self.ev.hessian_apply(np.ascontiguousarray(u).reshape(self.shape)).reshape(1, -1)
        out = np.empty_like(X)
        out[:, :self.nu] = Ku - b @ self.FQ
        out[0, self.nu:] = self.S @ b - self.FQ @ u[0]
        return out

    def preconditioner(self, M):
        """``M`` on the fluctuation rows, ``(Q D Q^T)^-1`` on the strain rows."""
        def apply(R: np.ndarray) -> np.ndarray:
            out = np.empty_like(R)
            ru = np.ascontiguousarray(R[:, :self.nu]).reshape(self.shape)
            out[:, :self.nu] = np.asarray(M(ru), dtype=np.float64).reshape(1, -1)
            out[0, self.nu:] = self.S_inv @ R[0, self.nu:]
            return out
        return apply

    def solve(self, M, x0, rtol: float, u_scale: float, b_scale: float, maxiter: int):
        """``(u, beta, iterations)`` by PCG, or ConvergenceError.

        Stops when ``||r_u|| <= rtol max(||f_u||, u_scale)`` (the force rows, as ``solvers.solve``)
        and ``||r_beta|| <= rtol max(||f_beta||, b_scale)`` (the stress-constraint rows, J).
        """
        b_u, b_b = self.rhs[0, :self.nu], self.rhs[0, self.nu:]
        tol = np.array([[rtol * max(float(np.linalg.norm(b_u)), u_scale),
                         rtol * max(float(np.linalg.norm(b_b)), b_scale)]])
        X0 = None if x0 is None else np.concatenate([np.ravel(x0[0]), np.asarray(x0[1], float)])[None]
        out = pcg(self, self.preconditioner(M), self.rhs, tol, x0=X0, maxiter=maxiter, fixed=self.fixed,
                  blocks=self.blocks)
        if out.breakdown is not None:
            raise ConvergenceError(f"the path solve met non-positive curvature {out.breakdown[1]:.3g} at iteration "
                                   f"{out.iterations}.")
        if not out.converged:
            ratio = out.residuals[0] / np.maximum(tol[0], 1e-300)
            raise ConvergenceError(f"the path solve did not converge in {maxiter} iterations (residuals "
                                   f"{ratio[0]:.3g} / {ratio[1]:.3g} times the tolerances).")
        return out.x[0, :self.nu].reshape(self.shape[1:]), out.x[0, self.nu:].copy(), out.iterations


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
    system = PathOperator(problem, ev, fixed)
    x0 = _path_warm_start(problem, prev)
    limit = 20_000 if st.maxiter is None else int(st.maxiter)
    cap = min(limit, max(PATH_MIN_MAXITER, int(PATH_MAXITER_FACTOR * st.rebuild_factor * max(pc_base_iters, 5))))

    def attempt(M):
        out = system.solve(M, x0, st.rtol, problem.f_scale, problem.beta_scale, cap)
        return out, out[2]

    (u, beta, it), pc_built_on, pc_base_iters, rebuilt = problem.preconditioners.solve(
        attempt, pc_built_on, pc_base_iters, active.intact, fixed, active)
    e_hat = problem.e_G + problem.Q.T @ beta
    dl = ev.half_elongations(u[None], e_hat[None])
    g = ev.bond_gradient(dl)
    _zero_dead(active, dl, g)
    sol = Solution(u[None], dl, g, None, e_hat, floating, int(it), beta=beta, along_path=True)
    return sol.freeze(), pc_built_on, pc_base_iters, rebuilt
