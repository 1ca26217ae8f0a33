"""Energy, forces and Hessian action of a ``ParticleModel`` (wrappers over ``_kernels``).

With ``dl = B u + A e`` (``B``: fluctuation -> half elongations, ``A``: Voigt strain -> affine half
elongations, ``A_b = l_b (n1^2, n2^2, n3^2, n2 n3, n1 n3, n1 n2)``, ``l_b = |d_b| / 2``), the energy is
``U = 1/2 dl^T H dl`` and

* bond gradient ``g = dU/d(dl) = H dl`` (``bond_gradient``),
* forces ``f = -dU/du = -B^T g`` (``particle_forces``),
* Hessian action ``K v = B^T H B v = -f(v)`` at zero strain,
* virial stress ``sigma = 1/V dU/de = 1/V A^T g`` (Voigt; equal to ``1/V sum_b g_b/2 n_b (x) d_b``).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from . import _kernels
from .calibration import bond_strain_rows
from .model import ParticleModel
from .state import BondState, effective_parameters
from .tables import distinct_rows, index_dtype

__all__ = ["Evaluator", "affine_matrix", "boundary_line_form", "elongation_matrix", "incidence", "voigt_size"]


def voigt_size(dim: int) -> int:
    return 6 if dim == 3 else 3


def affine_matrix(model: ParticleModel) -> np.ndarray:
    """(m, nv) matrix ``A`` with affine half elongations ``dl_aff = A @ e_voigt``: ``A_b = l_b c_b``
    (``l_b`` half the bond length, ``c_b`` of ``lattice.calibration.bond_strain_rows``)."""
    d = model.vectors
    L = np.linalg.norm(d, axis=1)
    return bond_strain_rows(d / L[:, None]) * (0.5 * L)[:, None]


def elongation_matrix(model: ParticleModel) -> sp.csr_array:
    """Sparse ``B`` (m, n d): ``dl = B u`` for the fluctuation ``u`` (flattened)."""
    m, n, d = model.n_bonds, model.n_particles, model.dim
    nv = model.unit_vectors
    rows = np.repeat(np.arange(m), 2 * d)
    i, j = model.bonds[:, 0], model.bonds[:, 1]
    cols = np.concatenate([(i[:, None] * d + np.arange(d)), (j[:, None] * d + np.arange(d))], axis=1).ravel()
    vals = np.concatenate([-0.5 * nv, 0.5 * nv], axis=1).ravel()
    return sp.csr_array(sp.coo_array((vals, (rows, cols)), shape=(m, n * d)))


def incidence(model: ParticleModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bond incidence lists ``(inc_ptr, inc_bond, inc_end)``: particle ``p`` sees bonds
    ``inc_bond[inc_ptr[p]:inc_ptr[p + 1]]``, at their end 0 or 1 (``inc_end``), in bond order."""
    n, m = model.n_particles, model.n_bonds
    ends = np.concatenate([model.bonds[:, 0], model.bonds[:, 1]])
    order = np.argsort(ends, kind="stable")
    inc_bond = np.ascontiguousarray(np.concatenate([np.arange(m), np.arange(m)])[order])
    inc_end = np.ascontiguousarray(np.concatenate([np.zeros(m, np.int64), np.ones(m, np.int64)])[order])
    inc_ptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(ends, minlength=n), out=inc_ptr[1:])
    return inc_ptr, inc_bond, inc_end


def boundary_line_form(model: ParticleModel, dl: np.ndarray, bonds: BondState | None = None) -> np.ndarray | None:
    """Boundary-line energy correction as a bilinear form over load cases, or None without lines.

    ``dl`` (nr, m) half elongations. Returns ``Q`` (nr, nr) with ``Q[a, b] = sum_lines c (X_a Y_b +
    X_b Y_a) + q Y_a Y_b`` (``X = dl[:, b]``, ``Y = dl[:, plus] - dl[:, minus]``), so that the
    correction of the energy of case ``a`` is ``Q[a, a]`` [J] and the stiffness correction is
    ``2 Q / (V eps0**2)`` (``lattice.model.BoundaryLines``). Lines with a broken bond in ``bonds``
    are left out (the strains they read are gone).
    """
    lines = model.boundary_lines
    if lines is None:
        return None
    b, c, q = lines.bonds, lines.c, lines.q
    if bonds is not None and bonds.n_broken:
        keep = bonds.intact[b].all(axis=1)
        b, c, q = b[keep], c[keep], q[keep]
    X = dl[:, b[:, 0]]
    Y = dl[:, b[:, 2]] - dl[:, b[:, 1]]
    XcY = (X * c) @ Y.T
    return XcY + XcY.T + (Y * q) @ Y.T


def _static_tables(model: ParticleModel, inc_ptr: np.ndarray, inc_bond: np.ndarray, inc_end: np.ndarray) -> dict:
    """The intact model's type tables of :meth:`Evaluator._tables`: unit vectors, parameters per bond
    ``(k, tau_0, tau_1, w_0, w_1 | cell)``, and per incidence ``(w_end, tau_end)`` with the incidences
    sorted by particle and cell (stable) for the volumetric sums (``cell_ptr``)."""
    n, G = model.n_particles, max(int(model.n_vcells), 1)
    index = index_dtype(max(n, model.n_bonds, 2**16))
    ntype, ntab = distinct_rows(model.unit_vectors)
    ptype, prow = distinct_rows(np.column_stack([model.k, model.tau[:, 0], model.tau[:, 1], model.w[:, 0],
                                                 model.w[:, 1], model.vcell.astype(np.float64)]))
    key = np.repeat(np.arange(n), np.diff(inc_ptr)) * G + model.vcell[inc_bond]
    order = np.argsort(key, kind="stable")
    cell_ptr = np.zeros(n * G + 1, dtype=np.int64)
    np.cumsum(np.bincount(key, minlength=n * G), out=cell_ptr[1:])
    cb, ce = inc_bond[order], inc_end[order]
    ctype, ctab = distinct_rows(np.column_stack([model.w[cb, ce], model.tau[cb, ce]]))
    return {"ntype": ntype, "ntab": ntab, "ftype": np.ascontiguousarray(ntype[inc_bond]),
            "ptype": ptype, "ptab": prow[:, :5].copy(), "pcell": prow[:, 5].astype(np.int64),
            "ctype": ctype, "ctab": ctab, "cell_ptr": cell_ptr, "cell_bond": cb.astype(index),
            "bonds": model.bonds.astype(index), "inc_bond": inc_bond.astype(index),
            "inc_end": inc_end.astype(np.uint8)}


def _state_types(types: np.ndarray, tab: np.ndarray, intact: np.ndarray | None) -> tuple:
    """``(types, table)`` of a bond state: broken entries (``~intact``) read the second half of the
    table, ``tab * 0.0`` (the effective parameters of a broken bond bit for bit)."""
    if intact is None:
        return types, tab
    T = tab.shape[0]
    t = np.where(intact, types, types.astype(np.int64) + T).astype(index_dtype(2 * T))
    return t, np.concatenate([tab, tab * 0.0])


class Evaluator:
    """Shared setup (incidence lists, unit vectors, buffers) for repeated evaluations of one model.

    All methods take batches: ``u`` has shape (nr, n, d) and strains ``e`` shape (nr, nv).
    ``bonds`` (a ``lattice.state.BondState``) leaves the broken bonds out of every quantity: the
    evaluator works with the effective parameters ``(s k, s tau, s w)`` (``s_b`` = 1 intact, 0
    broken), which is exactly the model without those bonds (``lattice.state``).
    """

    def __init__(self, model: ParticleModel, bonds: BondState | None = None):
        self.model = model
        self.bonds = bonds
        self.k, self.tau, self.w = effective_parameters(model, bonds)
        self.inc_ptr, self.inc_bond, self.inc_end = incidence(model)
        self.nvec = np.ascontiguousarray(model.unit_vectors)
        self.A = np.ascontiguousarray(affine_matrix(model))
        self.G = max(int(model.n_vcells), 1)
        self._buf = None
        self._inc = None
        self._inc_geometry = {}  # the intact model's type tables (``_tables``), shared with ``with_bonds``

    def with_bonds(self, bonds: BondState | None) -> Evaluator:
        """An evaluator of the same model with another bond state, sharing the incidence lists and ``A``.

        Equal to ``Evaluator(model, bonds)`` (tested) without redoing the setup: drivers that break
        bonds one event at a time call it once per event.
        """
        new = object.__new__(Evaluator)
        new.model = self.model
        new.bonds = bonds
        new.k, new.tau, new.w = effective_parameters(self.model, bonds)
        new.inc_ptr, new.inc_bond, new.inc_end = self.inc_ptr, self.inc_bond, self.inc_end
        new.nvec, new.A, new.G = self.nvec, self.A, self.G
        new._buf = None
        new._inc = None
        new._inc_geometry = self._inc_geometry
        return new

    def _tables(self) -> tuple:
        """The Hessian product's arguments besides the buffers (``lattice.tables``): unsigned copies of
        the bonds and incidence lists, the unit vectors by type (per bond and per incidence), and the
        parameters by type of this bond state: ``(ntype, ntab, ftype, ptype, ptab, pcell, ctype, ctab,
        cell_ptr, cell_bond, bonds, inc_bond, inc_end)`` (``ctype`` and ``cell_bond`` in the order of
        ``cell_ptr``: the incidences by particle and cell).

        The types of the intact model are built once per model (shared with ``with_bonds``); a broken
        bond takes the type ``T + t`` of a second table ``tab * 0.0``, exactly the effective
        parameters ``s x`` of ``lattice.state.effective_parameters``, signed zeros included.
        """
        if self._inc is None:
            geo = self._inc_geometry
            if not geo:
                geo.update(_static_tables(self.model, self.inc_ptr, self.inc_bond, self.inc_end))
            intact = None if self.bonds is None or self.bonds.n_broken == 0 else self.bonds.intact
            ptype, ptab = _state_types(geo["ptype"], geo["ptab"], intact)
            pcell = geo["pcell"] if intact is None else np.concatenate([geo["pcell"], geo["pcell"]])
            ctype, ctab = _state_types(geo["ctype"], geo["ctab"], None if intact is None else intact[geo["cell_bond"]])
            self._inc = (geo["ntype"], geo["ntab"], geo["ftype"], ptype, ptab, pcell, ctype, ctab,
                         geo["cell_ptr"], geo["cell_bond"], geo["bonds"], geo["inc_bond"], geo["inc_end"])
        return self._inc

    # -- building blocks -------------------------------------------------------------------
    def half_elongations(self, u: np.ndarray, e: np.ndarray | None = None) -> np.ndarray:
        u = np.ascontiguousarray(u, dtype=np.float64)
        nr = u.shape[0]
        aff = np.zeros((nr, self.model.n_bonds)) if e is None else np.ascontiguousarray(np.asarray(e, float) @ self.A.T)
        out = np.empty((nr, self.model.n_bonds))
        _kernels.bond_dl(u, self.model.bonds, self.nvec, aff, out)
        return out

    def sums(self, dl: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        nr = dl.shape[0]
        S = np.empty((nr, self.model.n_particles, self.G))
        P = np.empty_like(S)
        _kernels.cell_sums(dl, self.tau, self.w, self.model.vcell, self.inc_ptr, self.inc_bond, self.inc_end, S, P)
        return S, P

    def bond_gradient(self, dl: np.ndarray) -> np.ndarray:
        S, P = self.sums(dl)
        g = np.empty_like(dl)
        _kernels.bond_gradient(dl, self.k, self.tau, self.w, self.model.vcell, self.model.bonds, S, P, g)
        return g

    def forces_from_gradient(self, g: np.ndarray) -> np.ndarray:
        out = np.empty((g.shape[0], self.model.n_particles, self.model.dim))
        _kernels.particle_forces(g, self.nvec, self.inc_ptr, self.inc_bond, self.inc_end, out)
        return out

    # -- public quantities -------------------------------------------------------------------
    def energy(self, u: np.ndarray, e: np.ndarray | None = None) -> np.ndarray:
        """Total energy [J] of each case (nr,)."""
        dl = self.half_elongations(u, e)
        return self.energy_of(dl)

    def energy_of(self, dl: np.ndarray) -> np.ndarray:
        S, P = self.sums(dl)
        out = np.empty(dl.shape[0])
        _kernels.energies(dl, self.k, S, P, out)
        return out

    def forces(self, u: np.ndarray, e: np.ndarray | None = None) -> np.ndarray:
        """Forces -dU/du [N], shape (nr, n, d)."""
        return self.forces_from_gradient(self.bond_gradient(self.half_elongations(u, e)))

    def hessian_apply(self, v: np.ndarray) -> np.ndarray:
        """``K v`` for a batch v (nr, n, d) (the energy is quadratic, so K is constant).

        The four energy kernels (elongations per bond, volumetric sums per particle, bond gradients
        per bond, forces per particle) on buffers kept between calls: each elongation is computed
        once, half the time of a two-pass kernel that recomputes them (docs/design/solvers.md). They
        read the constants through type tables and unsigned indices (``_tables``, built at the first
        call): the same values as :meth:`hessian_apply_reference` (equal arrays; only the sign of a
        zero may differ), in less time (issue 20, BENCHMARKS.md).
        """
        v = np.ascontiguousarray(v, dtype=np.float64)
        nr, n, d = v.shape
        m = self.model
        if self._buf is None or self._buf[0].shape[0] != nr:
            self._buf = (np.empty((nr, m.n_bonds)), np.empty((nr, m.n_bonds)), np.empty((nr, n, self.G)),
                         np.empty((nr, n, self.G)))
        dl, g, S, P = self._buf
        ntype, ntab, ftype, ptype, ptab, pcell, ctype, ctab, cell_ptr, cell_bond, bonds, inc_bond, inc_end = \
            self._tables()
        out = np.empty((nr, n, d))
        _kernels.bond_dl_typed(v, bonds, ntype, ntab, dl)
        _kernels.cell_sums_typed(dl, ctype, ctab, cell_ptr, cell_bond, S, P)
        _kernels.bond_gradient_typed(dl, ptype, ptab, pcell, bonds, S, P, g)
        _kernels.particle_forces_typed(g, ftype, ntab, self.inc_ptr, inc_bond, inc_end, out)
        return np.negative(out, out=out)

    def hessian_apply_reference(self, v: np.ndarray) -> np.ndarray:
        """``K v`` composed from the energy kernels (reference for the fused kernel)."""
        return -self.forces(v)

    def virial_stress(self, dl: np.ndarray) -> np.ndarray:
        """Volume-averaged virial stress (nr, nv) [Pa] of states with half elongations ``dl``."""
        return self.bond_gradient(dl) @ self.A / self.model.volume
