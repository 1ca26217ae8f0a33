"""A memory-lean AMG preconditioner for models that are not on one global lattice (polycrystals).

The assembled VCPM stiffness ``K = B^T H B`` couples neighbours of neighbours through the
volumetric term (``H`` has a dense block per particle and cell), about 270 nonzeros per row on
bcc with two shells. The auxiliary matrix keeps only the pair part and *lumps* the volumetric
term onto the bond diagonal:

    A = B^T diag(h) B,     h_b = max(2 k_b + tau_{b,i} + tau_{b,j},  eps * median(2 k)),

i.e. ``H`` replaced by its diagonal (``H_bb = 2 k_b + tau_{b,i} + tau_{b,j}``, the exact
diagonal of the bond Hessian, see ``solvers.operators.bond_hessian``), clipped to stay positive
so that ``A`` is SPD on the free DOFs. ``A`` has the sparsity of the bond graph (``1 +`` the
coordination number blocks of ``d x d`` per block row: 15 x 3 = 45 nonzeros per row on bcc, a
sixth of ``K``), is spectrally equivalent to ``K`` for smooth fields up to the Poisson-ratio
dependence of the lumping, and costs one smoothed-aggregation hierarchy (pyamg, rigid
translations as near-null space). One V-cycle of ``A`` preconditions CG on the exact matrix-free
``K``. ``A`` is assembled block by block from the bond incidence lists (numba), without the
sparse triple product, and pyamg's near-null-space improvement is skipped (the translations are
exact); both are measured in BENCHMARKS.md.

Block V-cycle: the load cases of a batch share the hierarchy *and* the cycle. The residuals of
the ``nr`` load cases are gathered into one ``(N, nr)`` block and cycled together with the
hierarchy's matrices (``A_l``, ``P_l``, ``R_l``): sparse-times-block products read each matrix
once per level for all load cases, and the coarsest level applies a precomputed pseudo-inverse
with one dense product. The default smoother (``smoother="gauss_seidel_fb"``) is one forward
Gauss-Seidel sweep before and one backward sweep after the coarse correction (a symmetric
cycle, half the smoothing work of pyamg's default; 23 instead of 19 CG iterations and 10-15 %
faster on the 100-grain benchmark, BENCHMARKS.md); ``"gauss_seidel"`` has the sweeps of pyamg's default cycle
(one symmetric sweep before and after). Both run in a numba kernel that relaxes all columns of
the block in one pass over the matrix rows (each column exactly as pyamg's single-vector sweep,
tested). ``"chebyshev"`` is a blocked Chebyshev polynomial of degree 2 on the
Jacobi-scaled matrix. The Gauss-Seidel cycles equal, column by column, the same V-cycle
written with pyamg's single-vector pointwise sweeps on the hierarchy (tested to 1e-10; pyamg's
own ``aspreconditioner`` would relax the block levels with block Gauss-Seidel instead, which
measured 20 iterations instead of 19 and slower sweeps at 48 cells). The hierarchy is built
from the block (BSR) form of ``A``. The finest level's products are matrix-free from the bonds
(``_kernels.pair_matvec``: the same ``B^T diag(h) B``, one pass over the bond incidences, 1.5
times faster than the assembled product on bcc with 3 shells).

Use it with ``solvers.solve(..., method="cg", preconditioner=GrainAMGPreconditioner(model,
fixed))`` or ``homogenize(model, method="cg", preconditioner=GrainAMGPreconditioner(model))``.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from lattice.energy import incidence
from lattice.model import ParticleModel
from lattice.state import BondState, effective_parameters
from lattice.tables import distinct_rows

from . import _kernels
from .constraints import as_fixed

__all__ = ["GrainAMGPreconditioner", "auxiliary_matrix", "SMOOTHERS"]

#: A coarsest level above this many rows is solved by a Cholesky factor instead of a pseudo-inverse
#: (pyamg stops coarsening at ``max_coarse`` *block* rows, so a small model's whole 3D matrix can be
#: the coarsest level: a 1,293-row pseudo-inverse took 4.6 s, the factor 0.05 s).
COARSE_PINV_MAX = 600


def _coarse_solver(Ac: np.ndarray):
    """``B -> Ac^+ B`` for the coarsest level: the pseudo-inverse of a small level (exact on a singular
    one), a Cholesky factor of a larger one (a pseudo-inverse when it is not positive definite)."""
    if Ac.shape[0] > COARSE_PINV_MAX:
        import scipy.linalg as sla

        try:
            factor = sla.cho_factor(Ac)
            return lambda B: sla.cho_solve(factor, B)
        except np.linalg.LinAlgError:
            Ac_inv = np.linalg.pinv(Ac, hermitian=True)
            return lambda B: Ac_inv @ B
    Ac_inv = np.linalg.pinv(Ac) if Ac.size else Ac
    return lambda B: Ac_inv @ B

SMOOTHERS = ("gauss_seidel_fb", "gauss_seidel", "chebyshev")
#: The Chebyshev smoother damps the eigenvalues of ``D^-1 A`` in ``[hi / CHEBYSHEV_RATIO, hi]``,
#: ``hi = 1.1 rho``. pyamg's chebyshev relaxation takes 30; 10 leaves slightly smoother errors to the
#: coarse level and needs fewer CG iterations at the same cost per V-cycle: 17 -> 15 per path solve on
#: the 16-cell strength example (bcc, 3 shells), 19 -> 17 at 8 cells, 22 both on the 2-shell benchmark
#: composite at 12 cells (8 and 12 gave the same, 5 and 20 one more, BENCHMARKS.md, issue 20).
CHEBYSHEV_RATIO = 10.0


def lumped_bond_diagonal(model: ParticleModel, eps: float = 0.05, bonds: BondState | None = None) -> np.ndarray:
    """``h_b = max(2 k_b + tau_{b,i} + tau_{b,j}, eps * median(2 k))`` (module docstring); 0 for broken bonds."""
    k, tau, _ = effective_parameters(model, bonds)
    h = 2.0 * k + tau[:, 0] + tau[:, 1]
    floor = eps * float(np.median(np.abs(2.0 * model.k))) if model.n_bonds else 0.0
    h = np.maximum(h, floor)
    if bonds is not None:
        h = np.where(bonds.intact, h, 0.0)
    return h


def auxiliary_matrix(model: ParticleModel, *, eps: float = 0.05, fixed=None, fmt: str = "csr",
                     bonds: BondState | None = None):
    """Pair-spring matrix with the lumped volumetric diagonal (module docstring), (n d, n d).

    Assembled block by block from the bond incidence lists (numba, exactly symmetric); the rows
    and columns of ``fixed`` particles are left out, so the result is (N, N) over the free DOFs.
    ``fmt="bsr"`` returns the (d x d)-block matrix as assembled (what the AMG setup takes).
    """
    if fmt not in ("csr", "bsr"):
        raise ValueError(f"`fmt` must be 'csr' or 'bsr'; got {fmt!r}.")
    n, d = model.n_particles, model.dim
    fixed = np.zeros(n, dtype=bool) if fixed is None else np.asarray(fixed, dtype=bool)
    if fixed.shape != (n,):
        raise ValueError(f"`fixed` must be a boolean mask of shape ({n},); got shape {fixed.shape}.")
    keep = np.flatnonzero(~fixed).astype(np.int64)
    keep_id = -np.ones(n, dtype=np.int64)
    keep_id[keep] = np.arange(keep.size)
    inc_ptr, inc_bond, inc_end = incidence(model)
    max_deg = int(np.diff(inc_ptr).max(initial=0))
    counts = np.empty(keep.size, dtype=np.int64)
    _kernels.pair_block_counts(inc_ptr, inc_bond, inc_end, model.bonds, keep, keep_id, max_deg, counts)
    indptr = np.zeros(keep.size + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    indices = np.empty(int(indptr[-1]), dtype=np.int64)
    data = np.empty((indices.size, d, d))
    _kernels.pair_block_fill(inc_ptr, inc_bond, inc_end, model.bonds, np.ascontiguousarray(model.unit_vectors),
                             lumped_bond_diagonal(model, eps, bonds), keep, keep_id, max_deg, indptr, indices, data)
    A = sp.bsr_array((data, indices, indptr), shape=(keep.size * d, keep.size * d))
    if fmt == "bsr":
        return A
    A = A.tocsr()
    A.sort_indices()
    return A


def _pair_data(model: ParticleModel, fixed: np.ndarray, h: np.ndarray) -> tuple:
    """The arguments of ``_kernels.pair_matvec`` after ``X``: the finest level of the hierarchy
    (``auxiliary_matrix`` on the particles not ``fixed``, lumped bond diagonal ``h``) per incidence,
    ``(h, n)`` by type (``lattice.tables``: bcc with 3 shells has a few dozen types, so the pass
    streams 6 bytes per incidence instead of 48; half the time at 16 cells, the same bits)."""
    inc_ptr, inc_bond, inc_end = incidence(model)
    keep = np.flatnonzero(~fixed).astype(np.uint32)
    keep_id = np.full(model.n_particles, _kernels.HELD, dtype=np.uint32)
    keep_id[keep] = np.arange(keep.size, dtype=np.uint32)
    q_inc = np.ascontiguousarray(keep_id[model.bonds[inc_bond, 1 - inc_end]])
    ty, tab = distinct_rows(np.column_stack([h[inc_bond], model.unit_vectors[inc_bond]]))
    return tab, ty, q_inc, inc_ptr, keep


class GrainAMGPreconditioner:
    """One smoothed-aggregation V-cycle on the auxiliary matrix ``A`` (module docstring).

    Parameters
    ----------
    model : ParticleModel
        Any model (on or off a global lattice).
    fixed : (n,) bool ndarray, optional
        Particles whose displacement is held at zero (default: ``model.pinned``). Their DOFs are
        removed from ``A`` (and the preconditioner returns zero there).
    eps : float
        Positivity floor of the lumped bond diagonal relative to the median ``2 k``.
    max_coarse : int
        pyamg coarsest-level size.

    Attributes
    ----------
    name : str
        ``"grain-amg"`` (reported in ``SolveInfo.preconditioner``).
    setup_time : float
        Seconds to assemble ``A`` and build the hierarchy.
    nnz : int
        Nonzeros of ``A`` (free DOFs).
    memory_bytes : int
        Bytes of all hierarchy matrices (values and indices).
    """

    name = "grain-amg"

    def __init__(self, model: ParticleModel, fixed=None, *, eps: float = 0.05, max_coarse: int = 500,
                 smoother: str = "gauss_seidel_fb", bonds: BondState | None = None):
        import pyamg

        if smoother not in SMOOTHERS:
            raise ValueError(f"`smoother` must be one of {', '.join(map(repr, SMOOTHERS))}; got {smoother!r}.")
        self.smoother = smoother

        t0 = time.perf_counter()
        d = model.dim
        fixed = as_fixed(model, fixed)
        self.free = np.flatnonzero(np.repeat(~fixed, d))
        A = auxiliary_matrix(model, eps=eps, fixed=fixed, fmt="bsr", bonds=bonds)
        self.nnz = int(A.nnz)
        Bn = np.zeros((self.free.size, d))
        comp = self.free % d
        for k in range(d):
            Bn[comp == k, k] = 1.0
        # The rigid translations are the exact null space of A before pinning, so pyamg's candidate
        # improvement (4 Gauss-Seidel sweeps on them) is skipped: same iterations, 35 % less setup
        # at 48 cells (BENCHMARKS.md).
        self.ml = pyamg.smoothed_aggregation_solver(sp.bsr_matrix(A), B=Bn, strength="symmetric",
                                                    max_coarse=max_coarse, improve_candidates=None)
        self._levels = [(lv.A.tocsr(), getattr(lv, "P", None), getattr(lv, "R", None)) for lv in self.ml.levels]
        Ac = self.ml.levels[-1].A.toarray()
        self._coarse_inv = _coarse_solver(Ac)
        if smoother == "chebyshev":
            from pyamg.util.linalg import approximate_spectral_radius

            self._dinv, self._rho = [], []
            for A_l, _, _ in self._levels[:-1]:
                dinv = 1.0 / A_l.diagonal()
                self._dinv.append(dinv)
                self._rho.append(float(approximate_spectral_radius(sp.csr_matrix(sp.diags(dinv) @ A_l))))
        self._pair = _pair_data(model, fixed, lumped_bond_diagonal(model, eps, bonds))
        self.memory_bytes = int(sum(lv.A.data.nbytes + lv.A.indices.nbytes + lv.A.indptr.nbytes
                                    for lv in self.ml.levels))
        self.setup_time = time.perf_counter() - t0

    def _product(self, lvl: int, X: np.ndarray) -> np.ndarray:
        """``A_l X``; on the finest level matrix-free from the bonds (``_kernels.pair_matvec``, equal
        to the assembled product to round-off and 1.5 times faster on bcc with 3 shells, issue 20)."""
        if lvl:
            return self._levels[lvl][0] @ X
        out = np.empty(X.shape)
        _kernels.pair_matvec(np.ascontiguousarray(X), *self._pair, out)
        return out

    def _smooth(self, lvl: int, X: np.ndarray, B: np.ndarray, forward: bool) -> None:
        """One smoothing step on level ``lvl`` for the C-ordered (N_l, nr) block, in place (the
        ``forward`` step is the pre-smoothing, from ``X = 0``)."""
        A_l = self._levels[lvl][0]
        n = X.shape[0]
        if self.smoother == "gauss_seidel":  # symmetric sweep: forward, then backward
            _kernels.gauss_seidel_block(A_l.indptr, A_l.indices, A_l.data, X, B, 0, n, 1)
            _kernels.gauss_seidel_block(A_l.indptr, A_l.indices, A_l.data, X, B, n - 1, -1, -1)
            return
        if self.smoother == "gauss_seidel_fb":  # forward before, backward after the coarse correction
            if forward:
                _kernels.gauss_seidel_block(A_l.indptr, A_l.indices, A_l.data, X, B, 0, n, 1)
            else:
                _kernels.gauss_seidel_block(A_l.indptr, A_l.indices, A_l.data, X, B, n - 1, -1, -1)
            return
        # Chebyshev polynomial of degree 2 on [1.1 rho / CHEBYSHEV_RATIO, 1.1 rho] of D^-1 A, written as a
        # three-term recurrence on the block
        dinv = self._dinv[lvl][:, None]
        hi = 1.1 * self._rho[lvl]
        lo = hi / CHEBYSHEV_RATIO
        theta, delta = 0.5 * (hi + lo), 0.5 * (hi - lo)
        sigma = theta / delta
        rho_k = 1.0 / sigma
        Rk = dinv * B if forward else dinv * (B - self._product(lvl, X))  # the pre-smoothing starts from X = 0
        D = Rk / theta
        X += D
        for _ in range(1):
            rho_new = 1.0 / (2.0 * sigma - rho_k)
            Rk = Rk - dinv * self._product(lvl, D)
            D = rho_new * rho_k * D + 2.0 * rho_new / delta * Rk
            rho_k = rho_new
            X += D

    def _vcycle(self, lvl: int, B: np.ndarray) -> np.ndarray:
        if lvl == len(self._levels) - 1:
            return np.ascontiguousarray(self._coarse_inv(B))
        _, P_l, R_l = self._levels[lvl]
        X = np.zeros_like(B, order="C")
        self._smooth(lvl, X, B, True)
        Bc = np.ascontiguousarray(R_l @ (B - self._product(lvl, X)))
        X += P_l @ self._vcycle(lvl + 1, Bc)
        self._smooth(lvl, X, B, False)
        return X

    def apply_block(self, B: np.ndarray) -> np.ndarray:
        """One block V-cycle on the free-DOF block ``B`` (N, nr); returns ``Z`` (N, nr)."""
        B = np.ascontiguousarray(B, dtype=np.float64)
        if len(self._levels) == 1:
            return np.ascontiguousarray(self._coarse_inv(B))
        return self._vcycle(0, B)

    def __call__(self, R: np.ndarray) -> np.ndarray:
        nr = R.shape[0]
        flat = R.reshape(nr, -1)
        out = np.zeros_like(flat)
        Z = self.apply_block(flat[:, self.free].T)
        out[:, self.free] = Z.T
        return out.reshape(R.shape)
