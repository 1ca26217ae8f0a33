"""Hydrostatic balance of grain-boundary springs (the patch test of a cubic polycrystal).

Why. In a polycrystal of a cubic crystal (or of a square-symmetric 2D crystal) a uniform
hydrostatic strain ``eps0 I`` produces the same stress ``3 K eps0 I`` in every grain, whatever the
orientation, so the uniform strain is the exact solution of the periodic cell problem and the
effective bulk modulus is exactly the crystal's ``K = (C11 + 2 C12) / 3``. A lattice built by
overlap deletion (``lattice.grains``) fails this patch test twice: the irregular boundary
particles miss bonds (the affine energy is too low) and their bond stars are not balanced (the
affine state is not an equilibrium, the boundary relaxes and softens further).

What. ``hydrostatic_balance`` changes only the springs of the bonds ``M`` that touch an
irregular particle, positively and as little as possible in the Kullback-Leibler sense, so that

* the residual forces ``F = B^T g(k)`` of the affine hydrostatic state (``g = H A e_h``, the bond
  gradient of the hydrostatic Voigt strain ``e_h``, ``lattice.energy``) are driven towards zero;
* its energy is exactly the crystal's: ``U(e_h) = 1/2 e_h . C e_h V``.

The relaxed hydrostatic response then differs from the affine one only by the relaxation of the
remaining residual, which is of *second* order in it. The problem is

    min_k  sum_{b in M} l_b^2 (k_b log(k_b / k0_b) - k_b + k0_b) + |F(k)|^2 / (2 eps)
    s.t.   U(k) = U*

(``l_b`` the half bond length, ``eps = _REG x median(k0)``). Its dual solution is
``k_b = k0_b exp(-mu - 2 (B lam)_b / l_b)``: the springs are scaled by the exponential of the
bond strain of a virtual displacement field ``lam`` plus one common log-factor ``mu``, so they
stay *positive*, and the residual left is ``F = eps lam``. The dual is strongly concave (the
``eps`` term); Newton's method with a backtracking line search solves it, each step two
Jacobi-preconditioned CG solves with ``B_M^T diag(4 k) B_M + eps I`` (the spring network of the
boundary zone, bordered by the energy constraint). The ``eps`` term keeps the matrix well
conditioned and lets the balance give way where no positive balance exists (a particle whose
bonds all lie in a half-space, on the face of a gap wider than the cutoff: its equations are
left out and it is counted as ``one_sided_particles``). ``eps`` trades the residual (and so the
``K`` error) against the cost (``_REG``; measured in ``docs/design/grain_boundaries.md``).

``affine_balance`` puts the residual forces of all strain modes (hydrostatic first, then a
deviatoric basis orthonormal in the strain-tensor inner product, scaled by ``_DEV_WEIGHT``) into
the least-squares term, for (nearly) isotropic crystals, where every uniform strain is the exact
solution. The orthonormal basis makes the term rotation invariant (``isotropic_modes``): a
polycrystal and the same polycrystal with its axes permuted give the permuted ``C``. Each mode ``m``
has bond strains ``s_mb = n_b . e_m . n_b`` (1 for the hydrostatic one), the springs become
``k0 exp(-mu - 2 sum_m s_mb (B lam_m)_b / l_b)``, and the Newton matrix couples the mode fields
through one bond product.

A converged state with ``|mu| > _MAX_LOG_FACTOR`` (all springs scaled by a huge common factor,
seen for nearly incompressible grains) is degenerate and raises, as does a failed line search;
both messages give the share of the hydrostatic energy the springs carry.

The volumetric weights ``tau`` are not changed (in the measured shear relaxation the volumetric
term plays no part, see ``lattice.grains``). A failed line search or Newton iteration raises
:class:`BalanceError`.

The balance can leave residual forces it cannot remove (particles on the face of a gap, e.g. the
periodic seam of a grain that meets its own image). ``hydrostatic_relaxation`` bounds from below
the share of the hydrostatic energy their relaxation releases, which after the balance *is* the
relative K deficit; ``lattice.grains`` records it and warns (:class:`BoundaryBalanceWarning`)
above ``RELAXATION_WARN``.

Steps of ``_balance``: ``_check_crystal``; ``_zone`` (the bonds that may change, their bond
strains, the fixed part of the residual and the energies); ``_star_basis`` (the directions each
particle's boundary bonds can push, and the one-sided particles); ``_dual`` (the reduced
operators); ``_newton`` (``_dual_state``, ``_newton_direction``, ``_line_search``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from rve.errors import ConvergenceError

from . import _kernels_graph
from .energy import Evaluator, affine_matrix, elongation_matrix
from .model import ParticleModel

__all__ = ["BalanceError", "BoundaryBalanceWarning", "RELAXATION_WARN", "affine_balance", "hydrostatic_balance",
           "hydrostatic_relaxation", "hydrostatic_voigt", "is_hydrostatically_isotropic", "isotropic_modes",
           "strain_metric"]

_MAX_CG = 500
#: Relative tolerance of the inexact Newton solves (the line search guards the steps).
_CG_RTOL = 1e-2
#: Dual regularization relative to the median boundary spring: residual forces ~ _REG x bond force.
_REG = 0.03
#: A particle whose residual exceeds this fraction of the largest bond force counts as unbalanced.
_UNBALANCED = 1e-2


#: A converged balance whose common log-factor ``mu`` exceeds this is degenerate (raises).
_MAX_LOG_FACTOR = 10.0

#: Scale of the orthonormal deviatoric modes in the affine balance (their least-squares weight is
#: its square; the hydrostatic mode ``(1, 1, 1)`` has tensor norm sqrt 3). Measured on W (8 grains,
#: seed 1, hard core 0.3, 16 cells; K and G = isotropic part of the full C against the exact
#: values; the hydrostatic balance alone: -0.040 % / -3.79 %)::
#:
#:     weight   0.1      0.2      0.3      0.4      0.6
#:     K err   -0.043   -0.055   -0.080   -0.118   -0.235  %
#:     G err   -3.20    -2.60    -2.26    -2.06    -1.81   %
#:
#: 0.3 is better in both than the former, rotation-dependent basis (-0.093 % / -2.42 %); a larger
#: weight trades K for G.
_DEV_WEIGHT = 0.3

#: Stars whose bonds lie within ``_OPEN_STAR`` of a half-space (min_v max_b n_b . v) are not balanced.
_OPEN_STAR = 0.1


def _sphere_directions(d: int, n: int = 400) -> np.ndarray:
    """Quasi-uniform unit vectors (Fibonacci sphere in 3D, equal angles in 2D)."""
    if d == 2:
        t = np.linspace(0.0, 2.0 * np.pi, 90, endpoint=False)
        return np.stack([np.cos(t), np.sin(t)], axis=1)
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = np.pi * (3.0 - np.sqrt(5.0)) * i
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


class BalanceError(ConvergenceError, ValueError):
    """The boundary springs could not be balanced (see the message for the residual and the fix)."""


class BoundaryBalanceWarning(UserWarning):
    """A balanced polycrystal still relaxes under the hydrostatic patch test: its K (and C) is
    too soft by the share :func:`hydrostatic_relaxation` reports (too few lattice spacings, or the
    periodic seam of a grain that meets its own image)."""


#: Conjugate-gradient steps of :func:`hydrostatic_relaxation`. The residual forces sit on the
#: boundaries and relax locally: measured, 30 steps give 21.50 / 27.15 / 3.16 % of the solved
#: K deficits 21.53 / 27.48 / 3.16 % (Cu, 1 grain at 8 and 12 cells, 2 grains at 8 cells).
_CHECK_CG = 30

#: ``lattice.discretize`` warns (:class:`BoundaryBalanceWarning`) when the balanced boundaries
#: relax more than this share of the hydrostatic energy (= the K deficit, at least).
RELAXATION_WARN = 0.01


def hydrostatic_relaxation(model: ParticleModel, steps: int = _CHECK_CG) -> float:
    """Share of the affine hydrostatic energy that relaxing the residual forces releases (a lower bound).

    The energy is quadratic, ``U(u) = U_a - F . u + 1/2 u . H u`` (``U_a`` and ``F`` the energy and
    forces of the affine hydrostatic state, ``H`` the periodic stiffness), so the relaxed energy
    is ``U_a - max_u (F . u - 1/2 u . H u)`` and any trial ``u`` gives a lower bound of the
    release; ``steps`` conjugate-gradient steps on ``H u = F`` (from ``u = 0``) give the trial.
    After a balance ``U_a`` is the crystal's ``1/2 e_h . C e_h V``, so the homogenized bulk
    modulus is ``K = K_crystal (1 - release)``: the result is a lower bound of the relative K
    deficit (``lattice.grains`` warns above ``RELAXATION_WARN``).
    """
    d = model.dim
    ev = Evaluator(model)
    dl = (affine_matrix(model) @ hydrostatic_voigt(d))[None]
    U = float(ev.energy_of(dl)[0])
    g = ev.bond_gradient(dl)
    F = ev.forces_from_gradient(g)[0]
    F -= F.mean(axis=0)  # the net force is round-off; keep F off the rigid translations (H's null space)
    if float(np.abs(F).max(initial=0.0)) <= 1e-10 * float(np.abs(g).max(initial=0.0)):
        return 0.0  # balanced to round-off (a perfect lattice)
    u = np.zeros_like(F)
    r = F.copy()
    p = r.copy()
    rr = float(np.sum(r * r))
    scale = float(np.sum(F * F))
    for _ in range(int(steps)):
        if rr <= 1e-30 * scale:
            break
        Hp = ev.hessian_apply(p[None])[0]
        curv = float(np.sum(p * Hp))
        if curv <= 0.0:  # a floppy direction (no particle should have one after remove_floating)
            break
        alpha = rr / curv
        u += alpha * p
        r -= alpha * Hp
        rr_new = float(np.sum(r * r))
        p = r + (rr_new / rr) * p
        rr = rr_new
    gain = float(np.sum(F * u)) - 0.5 * float(np.sum(u * ev.hessian_apply(u[None])[0]))
    return max(gain, 0.0) / U


def hydrostatic_voigt(dim: int) -> np.ndarray:
    """Voigt vector of a unit hydrostatic strain (engineering shear): (1, 1, 1, 0, 0, 0) or (1, 1, 0)."""
    return np.r_[np.ones(dim), np.zeros(3 if dim == 3 else 1)]


def is_hydrostatically_isotropic(C: np.ndarray, rtol: float = 1e-8) -> bool:
    """True when ``C e_h`` is hydrostatic (cubic, isotropic, square-symmetric 2D crystals)."""
    C = np.asarray(C, float)
    d = 3 if C.shape == (6, 6) else 2
    s = C @ hydrostatic_voigt(d)
    scale = float(np.abs(C).max())
    return bool(np.ptp(s[:d]) <= rtol * scale and np.all(np.abs(s[d:]) <= rtol * scale))


def _spring_share_hint(model, E0: float) -> str:
    """Share of the affine hydrostatic energy the springs carry (small: nearly incompressible)."""
    l = 0.5 * np.linalg.norm(model.vectors, axis=1)
    share = float(np.sum(model.k * l**2)) / E0
    return (f"the springs carry {100 * share:.0f} % of the hydrostatic energy (the rest is the volumetric "
            "term; a small share, as for a Poisson's ratio near 0.5, leaves positive springs too weak to "
            "balance the boundary's volumetric forces).")


def _rows(M, X):
    """``(M @ X.T).T`` for a stack of row vectors X (nm, k) (a plain matvec for one row)."""
    if len(X) == 1:
        return (M @ X[0])[None]
    return np.ascontiguousarray((M @ np.ascontiguousarray(X.T)).T)


class _Solver:
    """Jacobi-preconditioned CG with the regularized Newton matrix
    ``J = sum_b w_b (s_b s_b^T) (x) (BQ_b^T BQ_b) + eps I`` over the stacked mode fields
    (``s`` the (nm, m) bond strains of the modes; one mode: ``BQ^T diag(w) BQ + eps I``), applied
    matrix-free (two sparse block products per iteration, cheaper than assembling it)."""

    def __init__(self, BQ, eps: float, s):
        self.BQ = sp.csr_array(BQ)
        self.BQT = sp.csr_array(self.BQ.T)
        self.BQ2T = sp.csr_array(self.BQ.power(2).T)
        self.eps = eps
        self.s = np.asarray(s, float)
        self.iterations = 0

    def solve(self, w, rhs, rtol, x0=None):
        """Solve ``J x = r`` for each (nm, nq) right-hand side in ``rhs``."""
        BQ, BQT, eps, s = self.BQ, self.BQT, self.eps, self.s
        nm, nq = s.shape[0], BQ.shape[1]
        n = nm * nq
        dinv = (1.0 / (_rows(self.BQ2T, w * s * s) + eps)).ravel()

        ws = w * s

        def matvec(v):
            V = v.reshape(nm, nq)
            t = np.einsum("mb,mb->b", s, _rows(BQ, V))
            return (_rows(BQT, ws * t) + eps * V).ravel()

        J = spla.LinearOperator((n, n), matvec=matvec, dtype=np.float64)
        M = spla.LinearOperator((n, n), matvec=lambda v: dinv * v, dtype=np.float64)
        out = []
        for r, guess in zip(rhs, x0 or [None] * len(rhs)):
            count = [0]

            def cb(_, count=count):
                count[0] += 1

            x, _ = spla.cg(J, r.ravel(), x0=None if guess is None else guess.ravel(), M=M, rtol=rtol,
                           maxiter=_MAX_CG, callback=cb)
            self.iterations += count[0]
            out.append(x.reshape(nm, nq))
        return out


def hydrostatic_balance(model: ParticleModel, stiffness, active, *, tol: float = 1e-4,
                        max_iter: int = 40, full_lattice: bool = False) -> tuple[np.ndarray, dict]:
    """Springs of the bonds touching ``active`` particles balanced for the hydrostatic patch test.

    Parameters
    ----------
    model : ParticleModel
        The model to balance (only its ``k`` changes).
    stiffness : array (6, 6) or (3, 3)
        The crystal stiffness the lattice reproduces (Voigt, Pa); ``C e_h`` must be hydrostatic.
    active : (n,) bool
        Particles whose bonds may change (the irregular particles of ``lattice.grains``).
    tol : float
        Stop when the gradient of the regularized dual (the residual force minus ``eps lam``) is
        below ``tol`` times the largest bond gradient and the energy is exact to ``tol``.
    max_iter : int
        Newton steps before giving up.
    full_lattice : bool
        The model is a full periodic lattice (the global-lattice polycrystal): bonds with ``k <= 0``
        (its fitted springs may be slightly negative, Cu) are left as they are, in the fixed part
        of the balance, instead of refused, and the search for one-sided particles is skipped
        (every particle has the whole lattice star).

    Returns
    -------
    k : (m,) new springs
    info : dict with ``iterations``, ``cg_iterations``, ``force_residual`` (largest residual
        force left, over the largest bond gradient), ``unbalanced_particles`` (residual above
        ``_UNBALANCED``), ``one_sided_particles``, ``null_residual``, ``energy_residual``,
        ``k_ratio_min``, ``k_ratio_max``, ``bonds_changed``, ``unknowns``, ``log_factor``.

    Raises
    ------
    BalanceError
        When ``C e_h`` is not hydrostatic, a boundary spring is not positive to start from, or
        Newton (or its line search) fails.
    """
    return _balance(model, stiffness, active, hydrostatic_voigt(model.dim)[None], tol, max_iter, "hydrostatic",
                    full_lattice)


def strain_metric(dim: int) -> np.ndarray:
    """Diagonal of the strain-tensor (Frobenius) inner product in Voigt engineering-shear form:
    ``eps : eps' = e . diag(W) e'`` with ``W = (1, 1, 1, 1/2, 1/2, 1/2)`` (2D: ``(1, 1, 1/2)``),
    since a shear entry ``gamma = 2 eps_ij`` appears twice in the tensor."""
    return np.r_[np.ones(dim), np.full(3 if dim == 3 else 1, 0.5)]


def isotropic_modes(dim: int) -> np.ndarray:
    """Hydrostatic strain ``e_h`` first (unnormalized), then a deviatoric basis orthonormal in the
    strain-tensor inner product (Voigt, engineering shear; :func:`strain_metric`).

    ``(1, -1, 0)/sqrt 2``, ``(1, 1, -2)/sqrt 6`` and the shears ``gamma = sqrt 2`` (tensor entries
    ``eps_ij = eps_ji = 1/sqrt 2``) in 3D, ``(1, -1)/sqrt 2`` and ``gamma = sqrt 2`` in 2D. So
    ``sum_m e_m e_m^T diag(W)`` over the deviatoric rows is the deviatoric projector, which every
    rotation of the sample commutes with: a least-squares term ``sum_m |r(e_m)|^2`` of a linear
    residual ``r`` is the same for every orthonormal deviatoric basis, hence rotation invariant
    (the unnormalized basis of unit Voigt entries weighted the axial modes 4 to 12 times the
    shears, and ``z`` differently from ``x`` and ``y``).
    """
    r2, r6 = np.sqrt(2.0), np.sqrt(6.0)
    if dim == 3:
        return np.array([[1, 1, 1, 0, 0, 0], [1 / r2, -1 / r2, 0, 0, 0, 0], [1 / r6, 1 / r6, -2 / r6, 0, 0, 0],
                         [0, 0, 0, r2, 0, 0], [0, 0, 0, 0, r2, 0], [0, 0, 0, 0, 0, r2]], float)
    return np.array([[1, 1, 0], [1 / r2, -1 / r2, 0], [0, 0, r2]], float)


def affine_balance(model: ParticleModel, stiffness, active, *, tol: float = 1e-4,
                   max_iter: int = 40) -> tuple[np.ndarray, dict]:
    """Springs balanced for *every* uniform strain (the patch test of an isotropic polycrystal).

    The same regularized problem as :func:`hydrostatic_balance`, with the residual forces of all
    ``isotropic_modes`` (hydrostatic and the deviatoric basis) in the least-squares term and the
    hydrostatic energy exact. The dual solution is
    ``k_b = k0_b exp(-mu - 2 sum_m s_mb (B lam_m)_b / l_b)`` with ``s_mb = n_b . e_m . n_b``; the
    Newton matrix ``sum_b 4 k_b (s_b s_b^T) (x) (B_b^T B_b) + eps I`` couples the modes through
    one bond product, so a CG step costs two block products.

    A uniform strain is the exact solution of a polycrystal only when the grains are isotropic:
    use it for (nearly) isotropic crystals, where the anisotropic part of the traction jumps it
    neglects is below the discretization error (``lattice.grains`` chooses it under
    ``gb_compensation='auto'`` when the Voigt and Reuss shear moduli agree to ``AFFINE_GAP``).
    Arguments, returns and errors as :func:`hydrostatic_balance`.
    """
    modes = isotropic_modes(model.dim)
    modes[1:] *= _DEV_WEIGHT
    return _balance(model, stiffness, active, modes, tol, max_iter, "affine")


@dataclass(frozen=True)
class _Zone:
    """The boundary zone of a balance: the bonds ``M`` touching active particles, the DOFs of their
    particles, and the fixed part (bonds outside ``M``) of the residual forces and the energy."""

    Mi: np.ndarray        # (|M|,) indices of the bonds that may change
    lM: np.ndarray        # (|M|,) half bond lengths
    kM0: np.ndarray       # (|M|,) starting springs
    sM: np.ndarray        # (nm, |M|) bond strains n.e.n of the modes
    touched: np.ndarray   # (n,) bool: particles of the zone
    dofs: np.ndarray      # DOFs of the touched particles
    BM: sp.csr_array      # elongation matrix of M on those DOFs
    r_fix: np.ndarray     # (nm, |dofs|) residual forces of the fixed bonds on the zone DOFs
    E_fix: float          # hydrostatic energy of everything but the springs of M
    E_star: float         # the crystal's hydrostatic energy
    E0: float             # the model's affine hydrostatic energy before the balance
    scale: float          # largest bond gradient (residuals are reported relative to it)


def _check_crystal(C, d, name):
    if not is_hydrostatically_isotropic(C):
        raise BalanceError(
            f"the {name} balance needs a crystal whose stress under a hydrostatic strain is hydrostatic "
            "(cubic in 3D, square-symmetric or isotropic in 2D); this crystal's C e_h = "
            f"{np.round(C @ hydrostatic_voigt(d) / 1e9, 3).tolist()} GPa is not. Use gb_compensation='none'."
        )


def _zone(model, C, modes, Mi, ev, name) -> _Zone:
    """Bond strains, fixed residual and energies of the zone ``Mi`` (raises when the mask misses
    unbalanced particles or a boundary spring is not positive)."""
    d = model.dim
    k0 = np.asarray(model.k, float)
    eh = modes[0]
    dl = modes @ affine_matrix(model).T  # (nm, m)
    g0 = ev.bond_gradient(dl)
    E0 = float(ev.energy_of(dl[:1])[0])
    Estar = 0.5 * float(eh @ C @ eh) * model.volume
    l = 0.5 * np.linalg.norm(model.vectors, axis=1)
    lM, kM0 = l[Mi], k0[Mi]
    sM = dl[:, Mi] / lM  # (nm, |M|) bond strains n.e.n of the modes (1 for the hydrostatic one)
    if np.any(kM0 <= 0.0):
        raise BalanceError(f"the {name} balance keeps springs positive and needs positive springs to start "
                           f"from; {int((kM0 <= 0).sum())} boundary bond(s) have k <= 0. Use gb_compensation='none'.")
    touched = np.zeros(model.n_particles, dtype=bool)
    touched[model.bonds[Mi].ravel()] = True
    dofs = (np.flatnonzero(touched)[:, None] * d + np.arange(d)).ravel()
    B = elongation_matrix(model)
    BM = sp.csr_array(B[Mi][:, dofs])
    g_fix = g0.copy()
    g_fix[:, Mi] -= 2.0 * lM * kM0 * sM
    E_fix = E0 - float(np.sum(kM0 * lM**2))
    scale = float(np.abs(g0).max())
    outside = np.ones(model.n_dof, dtype=bool)
    outside[dofs] = False
    r_all = _rows(B.T, g_fix)  # (nm, n d): outside the zone equal to the full residual
    r_out = float(np.abs(r_all[:, outside]).max(initial=0.0)) / scale
    if r_out > 1e-8:
        raise BalanceError(f"particles outside the boundary zone are not balanced (residual {r_out:.2e}); "
                           "the irregular-particle mask misses some particles.")
    return _Zone(Mi=Mi, lM=lM, kM0=kM0, sM=sM, touched=touched, dofs=dofs, BM=BM, r_fix=r_all[:, dofs],
                 E_fix=E_fix, E_star=Estar, E0=E0, scale=scale)


def _star_basis(model, ev, z: _Zone, full_lattice: bool = False):
    """Per-particle bases of the directions the zone's bonds can push, as the columns of ``Q``
    (dofs x nq), and the mask of one-sided particles (left out).

    Directions a particle's boundary bonds cannot push (a border particle with one or two
    boundary bonds) are exact zero modes of the Newton matrix: each particle keeps the range of
    its boundary-bond star ``sum_b n_b n_b^T``, and the residual must already vanish outside it.
    Particles on the face of a gap (all bonds in a half-space, e.g. where a rotated grain meets
    its own periodic image with a gap wider than the cutoff) cannot be balanced with positive
    springs: their equations are left out, they relax, and they are counted in the info.
    """
    d = model.dim
    nt = z.dofs.size // d
    star = np.zeros((nt, d, d))
    loc = -np.ones(model.n_particles, dtype=np.int64)
    loc[z.touched] = np.arange(nt)
    nv = model.vectors[z.Mi] / (2.0 * z.lM[:, None])
    nn = nv[:, :, None] * nv[:, None, :]
    for e in (0, 1):
        np.add.at(star, loc[model.bonds[z.Mi, e]], nn)
    ev_s, ec_s = np.linalg.eigh(star)
    keep = ev_s > 1e-9 * ev_s[:, -1:]
    if full_lattice:
        one_sided = np.zeros(nt, dtype=bool)
    else:
        openness = np.empty(nt)
        _kernels_graph.star_openness(np.flatnonzero(z.touched), ev.inc_ptr, ev.inc_bond, ev.inc_end, ev.nvec,
                                     _sphere_directions(d), openness)
        one_sided = openness < _OPEN_STAR
    keep[one_sided] = False
    rows = (np.arange(nt)[:, None, None] * d + np.arange(d)[None, :, None]).repeat(d, axis=2)
    colid = -np.ones((nt, d), dtype=np.int64)
    colid[keep] = np.arange(int(keep.sum()))
    cols = np.broadcast_to(colid[:, None, :], (nt, d, d))
    sel = np.broadcast_to(keep[:, None, :], (nt, d, d))
    Q = sp.csr_array(sp.coo_array((ec_s[sel], (rows[sel], cols[sel])), shape=(z.dofs.size, int(keep.sum()))))
    return Q, one_sided


@dataclass(frozen=True)
class _Dual:
    """The regularized dual in the reduced unknowns ``alpha`` (nm, nq) and ``mu``."""

    z: _Zone
    BQ: sp.csr_array      # BM Q
    BMT: sp.csr_array     # BM^T
    QT: sp.csr_array      # Q^T
    Qr_fix: np.ndarray    # Q^T r_fix (nm, nq)
    eps: float            # the regularization


def _dual(z: _Zone, Q) -> _Dual:
    QT = sp.csr_array(Q.T)
    return _Dual(z=z, BQ=sp.csr_array(z.BM @ Q), BMT=sp.csr_array(z.BM.T), QT=QT, Qr_fix=_rows(QT, z.r_fix),
                 eps=_REG * float(np.median(z.kM0)))


def _dual_state(du: _Dual, alpha, mu):
    """Springs, residual forces, energy residual, dual value and dual gradient at ``(alpha, mu)``
    (None where the springs would overflow: an infeasible trial point)."""
    z = du.z
    zz = -mu - 2.0 * np.einsum("mb,mb->b", z.sM, _rows(du.BQ, alpha)) / z.lM
    if zz.max() > 30.0:  # exp overflow guard
        return None
    kM = z.kM0 * np.exp(zz)
    F1 = z.r_fix + _rows(du.BMT, 2.0 * z.lM * kM * z.sM)
    F2 = z.E_fix + float(np.sum(kM * z.lM**2)) - z.E_star
    q = (float(np.sum(z.lM**2 * (z.kM0 - kM))) + float(np.sum(alpha * du.Qr_fix)) + mu * (z.E_fix - z.E_star)
         - 0.5 * du.eps * float(np.sum(alpha * alpha)))
    return kM, F1, F2, q, _rows(du.QT, F1) - du.eps * alpha


def _newton_direction(du: _Dual, solver, st, x2_prev):
    """Newton step ``(dalpha, dmu)`` of the bordered system, the ascent slope along it, and the
    energy-column solution (the warm start of the next step)."""
    z = du.z
    kM, _, F2, _, grad = st
    c = 2.0 * _rows(solver.BQT, kM * z.lM * z.sM)  # (nm, nq)
    aa = float(np.sum(kM * z.lM**2))
    x1, x2 = solver.solve(4.0 * kM, [grad, c], rtol=_CG_RTOL, x0=[None, x2_prev])
    dmu = (F2 - float(np.sum(c * x1))) / (aa - float(np.sum(c * x2)))
    dalpha = x1 - x2 * dmu
    slope = float(np.sum(grad * dalpha)) + F2 * dmu  # derivative of the dual along the (ascent) step
    return dalpha, dmu, slope, x2


def _line_search(du: _Dual, alpha, mu, dalpha, dmu, q, slope):
    """Backtracking (Armijo) on the dual; None when 40 halvings find no ascent."""
    t = 1.0
    for _ in range(40):
        trial = _dual_state(du, alpha + t * dalpha, mu + t * dmu)
        if trial is not None and trial[3] >= q + 1e-4 * t * slope:
            return t, trial
        t *= 0.5
    return None


def _newton(du: _Dual, nm, tol, max_iter, name, hint):
    """Newton's method with a line search on the dual; returns the final state, ``mu``, the step
    count, the energy residual and the CG iteration count."""
    z = du.z
    alpha = np.zeros((nm, du.BQ.shape[1]))
    mu = 0.0
    st = _dual_state(du, alpha, mu)
    solver = _Solver(du.BQ, du.eps, z.sM)
    x2_prev = None  # warm start: the energy-constraint column changes slowly between steps
    it = 0
    for it in range(max_iter + 1):
        res_g = float(np.abs(st[4]).max(initial=0.0)) / z.scale
        res_e = abs(st[2]) / z.E_star
        if res_g < tol and res_e < tol:
            break
        if it == max_iter:
            raise BalanceError(
                f"the {name} balance of the boundary springs did not converge in {max_iter} Newton steps "
                f"(dual gradient {res_g:.2e}, energy residual {res_e:.2e}). Lower `gb_threshold` or use "
                "gb_compensation='none'."
            )
        dalpha, dmu, slope, x2_prev = _newton_direction(du, solver, st, x2_prev)
        found = _line_search(du, alpha, mu, dalpha, dmu, st[3], slope)
        if found is None:
            raise BalanceError(f"the {name} balance line search failed (no ascent of the dual); "
                               f"{hint()} Lower `gb_threshold` or use gb_compensation='none'.")
        t, st = found
        alpha, mu = alpha + t * dalpha, mu + t * dmu
    return st, mu, it, res_e, solver.iterations


def _balance(model, C, active, modes, tol, max_iter, name, full_lattice=False):
    """Regularized KL balance of the springs on bonds touching ``active`` for the strain ``modes``
    (``modes[0]`` hydrostatic, its energy exact); see the module docstring."""
    C = np.asarray(C, float)
    d = model.dim
    _check_crystal(C, d, name)
    nm = modes.shape[0]
    active = np.asarray(active, dtype=bool)
    k0 = np.asarray(model.k, float)
    info = {"iterations": 0, "force_residual": 0.0, "unbalanced_particles": 0, "null_residual": 0.0,
            "energy_residual": 0.0, "k_ratio_min": 1.0, "modes": nm,
            "k_ratio_max": 1.0, "bonds_changed": 0, "unknowns": 0, "cg_iterations": 0}
    ev = Evaluator(model)
    Mi = np.flatnonzero(active[model.bonds[:, 0]] | active[model.bonds[:, 1]])
    if full_lattice:
        Mi = Mi[k0[Mi] > 0.0]
    if Mi.size == 0:
        return k0.copy(), info
    z = _zone(model, C, modes, Mi, ev, name)
    Q, one_sided = _star_basis(model, ev, z, full_lattice)
    du = _dual(z, Q)
    r_null = float(np.abs(z.r_fix - _rows(Q, du.Qr_fix)).max(initial=0.0)) / z.scale
    st, mu, it, res_e, cg_iterations = _newton(du, nm, tol, max_iter, name, lambda: _spring_share_hint(model, z.E0))
    if abs(mu) > _MAX_LOG_FACTOR:
        raise BalanceError(
            f"the {name} balance ended with every boundary spring scaled by exp({-mu:.1f}), a degenerate "
            f"solution; {_spring_share_hint(model, z.E0)} Use gb_compensation='none' (and expect K low) or a "
            "crystal further from incompressibility."
        )
    kM, F1 = st[0], st[1]
    fp = np.linalg.norm(F1.reshape(nm, -1, d), axis=2).max(axis=0) / z.scale
    k = k0.copy()
    k[Mi] = kM
    ratio = kM / z.kM0
    info.update(iterations=it, force_residual=float(fp.max(initial=0.0)), one_sided_particles=int(one_sided.sum()),
                unbalanced_particles=int((fp > _UNBALANCED).sum()), null_residual=r_null, energy_residual=res_e,
                k_ratio_min=float(ratio.min()), k_ratio_max=float(ratio.max()), bonds_changed=int(Mi.size),
                unknowns=int(z.dofs.size), cg_iterations=cg_iterations, log_factor=float(mu))
    return k, info
