"""Stiffness operators: matrix-free (numba kernels) and assembled (scipy.sparse), same DOF numbering.

DOF ``p * d + a`` is component ``a`` of particle ``p``. The assembled matrix is built by a route
independent of the kernels, ``K = B^T H B`` with sparse ``B`` (fluctuation -> half elongations) and
``H = 2 diag(k) + 1/2 (M_tau^T M + M^T M_tau)``, where ``M`` sums half elongations per particle and
volumetric cell weighted by ``w`` and ``M_tau`` sums them weighted by ``tau`` (see ``lattice.model``).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import LinearOperator

from lattice.energy import Evaluator, elongation_matrix
from lattice.model import ParticleModel
from lattice.state import BondState, effective_parameters

__all__ = ["StiffnessOperator", "assemble_stiffness", "bond_hessian"]


class StiffnessOperator(LinearOperator):
    """Matrix-free Hessian ``K`` of a model's energy with respect to the particle displacements."""

    def __init__(self, model: ParticleModel, evaluator: Evaluator | None = None, bonds: BondState | None = None):
        n = model.n_dof
        super().__init__(dtype=np.float64, shape=(n, n))
        self.model = model
        if evaluator is not None and bonds is not None and evaluator.bonds is not bonds:
            raise ValueError("give `bonds` or an `evaluator` built with them, not both.")
        self.evaluator = evaluator or Evaluator(model, bonds)

    def apply(self, V: np.ndarray) -> np.ndarray:
        """Batched action on (nr, n, d) arrays."""
        return self.evaluator.hessian_apply(V)

    def _matvec(self, v):
        m = self.model
        return self.apply(np.asarray(v, float).reshape(1, m.n_particles, m.dim)).ravel()

    def _matmat(self, X):
        m = self.model
        X = np.asarray(X, float)
        V = np.ascontiguousarray(X.T.reshape(X.shape[1], m.n_particles, m.dim))
        return self.apply(V).reshape(X.shape[1], -1).T

    def _adjoint(self):
        return self


def bond_hessian(model: ParticleModel, bonds: BondState | None = None) -> sp.csr_array:
    """Sparse ``H`` (m, m) with ``U = 1/2 dl^T H dl`` (broken bonds of ``bonds`` left out)."""
    k, tau, w = effective_parameters(model, bonds)
    m, n = model.n_bonds, model.n_particles
    G = max(int(model.n_vcells), 1)
    b = np.arange(m)
    rows = np.concatenate([model.bonds[:, 0] * G + model.vcell, model.bonds[:, 1] * G + model.vcell])
    cols = np.concatenate([b, b])
    M = sp.csr_array(sp.coo_array((np.concatenate([w[:, 0], w[:, 1]]), (rows, cols)), shape=(n * G, m)))
    Mt = sp.csr_array(sp.coo_array((np.concatenate([tau[:, 0], tau[:, 1]]), (rows, cols)), shape=(n * G, m)))
    Hv = 0.5 * (Mt.T @ M + M.T @ Mt)
    return sp.csr_array(sp.diags_array(2.0 * k) + Hv)


def assemble_stiffness(model: ParticleModel, bonds: BondState | None = None) -> sp.csr_array:
    """Assembled stiffness ``K = B^T H B`` (n d, n d), symmetric; for small models and tests."""
    B = elongation_matrix(model)
    K = B.T @ bond_hessian(model, bonds) @ B
    K = sp.csr_array(0.5 * (K + K.T))
    K.sum_duplicates()
    return K
