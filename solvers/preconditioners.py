"""Preconditioners for the periodic stiffness system.

``FFTPreconditioner``
    For models whose particles sit on one global lattice. A defect-free lattice with uniform
    (reference) parameters is translation invariant on the grid of conventional cells, so the
    Fourier transform block-diagonalizes its stiffness: one (nb d) x (nb d) Hermitian block per
    wave vector. The blocks are obtained by probing the reference stiffness on a small periodic
    grid with unit displacements (``nb d`` matrix-vector products), embedding the stencil in the
    full grid and transforming it. Applying the preconditioner costs two FFTs per component plus
    a batched block product. The reference parameters are the particle-weighted mean of the
    phases' parameters, so the preconditioned operator's spectrum is bounded by the parameter
    contrast and the iteration count does not grow with resolution.
``AMGPreconditioner``
    Smoothed-aggregation algebraic multigrid (pyamg) on the assembled matrix, for any model
    small enough to assemble; the general fallback.
``JacobiPreconditioner``
    The inverse diagonal of the assembled matrix (cheap, weak; for tests and comparison).

All act on batches (nr, n, d) and return arrays of the same shape; fixed DOFs are handled by the
caller (the CG driver zeroes them).

:func:`build_preconditioner` is the one factory every driver uses (``solvers.solve``, the fracture
solver): it builds the named preconditioner for a model, its held particles and its intact bonds,
seeds numpy's global generator while pyamg builds a hierarchy (pyamg estimates spectral radii from
random start vectors, so without a seed two processes would precondition differently) and falls
back from the Chebyshev smoother of the grain AMG to Gauss-Seidel on a level without a usable
diagonal (heavy damage).
"""

from __future__ import annotations

import os

import numpy as np
import scipy.fft as sfft

from lattice.energy import Evaluator
from lattice.model import ParticleModel
from lattice.one_lattice import perfect_lattice
from lattice.state import BondState
from lattice.structures import get_structure
from rve.errors import ConvergenceError

from . import _kernels
from .constraints import periodic
from .grain_preconditioner import GrainAMGPreconditioner
from .operators import assemble_stiffness

__all__ = ["FFTPreconditioner", "AMGPreconditioner", "JacobiPreconditioner", "build_preconditioner",
           "PreconditionerCache", "AMG_SEED"]

#: Seed of numpy's global generator while pyamg builds a hierarchy (reproducible preconditioners;
#: the caller's generator state is restored afterwards).
AMG_SEED = 20151


class FFTPreconditioner:
    """Inverse of the reference-lattice stiffness applied through the FFT (see module docstring)."""

    name = "fft"

    def __init__(self, model: ParticleModel, workers: int | None = None):
        if not model.on_lattice or model.reference is None:
            raise ValueError(
                "the FFT preconditioner needs a model whose particles sit on one global lattice "
                "(homogeneous, laminate or voxel scenes); use preconditioner='amg'."
            )
        st = get_structure(model.structure, model.shells)
        self.model = model
        self.workers = workers if workers is not None else (os.cpu_count() or 1)
        d, nb = st.dim, st.n_basis
        grid = np.asarray(model.grid, dtype=np.int64)
        self.grid = grid
        self.nb, self.d = nb, d
        edge = np.diag(st.cell)
        reach = int(np.ceil(2 * st.max_bond_length / edge.min())) + 1
        small = np.minimum(grid, 2 * reach + 1)
        ref = perfect_lattice(model.reference, small, model.lattice_rotation)
        ev = Evaluator(ref)
        nsmall = ref.n_particles
        probes = np.zeros((nb * d, nsmall, d))
        for b in range(nb):
            for a in range(d):
                probes[b * d + a, b, a] = 1.0  # cell 0 holds sites 0..nb-1
        resp = ev.hessian_apply(probes)  # (nb d, nsmall, d)
        resp = resp.reshape(nb, d, *small, nb, d)  # (b, a, cell..., b', a')
        # stencil in the big grid: K(c)[b'a', ba] placed at c mod grid
        big = np.zeros((*grid, nb * d, nb * d))
        cells = np.stack(np.meshgrid(*[np.arange(s) for s in small], indexing="ij"), axis=-1).reshape(-1, d)
        signed = np.where(cells > small // 2, cells - small, cells)
        exact = small == grid
        target = np.where(exact, cells, signed % grid)
        for c_small, c_big in zip(cells, target):
            block = resp[(slice(None), slice(None), *c_small)]  # (b, a, b', a')
            big[tuple(c_big)] += block.reshape(nb * d, nb * d).T
        axes = tuple(range(d))
        Khat = sfft.rfftn(big, axes=axes, workers=workers)  # (..., nbd, nbd)
        Khat = 0.5 * (Khat + np.conj(np.swapaxes(Khat, -1, -2)))
        w, V = np.linalg.eigh(Khat)
        wmax = np.abs(w).max()
        with np.errstate(divide="ignore"):
            winv = np.where(w > 1e-10 * wmax, 1.0 / w, 0.0)
        self.Kinv = np.einsum("...ij,...j,...kj->...ik", V, winv, np.conj(V))
        self._Kinv_flat = np.ascontiguousarray(self.Kinv.reshape(-1, nb * d, nb * d))
        self.min_ratio = float(w.min() / wmax)
        self._full_shape = (*grid, nb, d)
        self._all_sites = model.site.size == int(np.prod(grid)) * nb

    def __call__(self, R: np.ndarray) -> np.ndarray:
        nr = R.shape[0]
        d, nb = self.d, self.nb
        ntot = int(np.prod(self.grid)) * nb
        if self._all_sites:
            full = R
        else:
            full = np.zeros((nr, ntot, d))
            full[:, self.model.site] = R
        axes = tuple(range(1, d + 1))
        F = sfft.rfftn(full.reshape(nr, *self.grid, nb * d), axes=axes, workers=self.workers)
        shape = F.shape
        Fq = F.reshape(nr, -1, nb * d)
        out = np.empty_like(Fq)
        _kernels.block_apply(self._Kinv_flat, Fq, out)
        F = out.reshape(shape)
        full = sfft.irfftn(F, s=tuple(self.grid), axes=axes, workers=self.workers)
        full = full.reshape(nr, ntot, d)
        return full if self._all_sites else np.ascontiguousarray(full[:, self.model.site])


class AMGPreconditioner:
    """One smoothed-aggregation V-cycle (pyamg) on the assembled stiffness with fixed DOFs removed."""

    name = "amg"

    def __init__(self, K_free, free_dofs: np.ndarray, shape: tuple[int, int], dim: int):
        import pyamg

        self.free = free_dofs
        self.shape = shape
        nfree = K_free.shape[0]
        # near-null space: rigid translations
        B = np.zeros((nfree, dim))
        comp = self.free % dim
        for a in range(dim):
            B[comp == a, a] = 1.0
        self.ml = pyamg.smoothed_aggregation_solver(K_free.tocsr(), B=B, strength="symmetric", max_coarse=500)

    def __call__(self, R: np.ndarray) -> np.ndarray:
        out = np.zeros_like(R)
        flat = R.reshape(R.shape[0], -1)
        of = out.reshape(R.shape[0], -1)
        for r in range(R.shape[0]):
            of[r, self.free] = self.ml.aspreconditioner(cycle="V") @ flat[r, self.free]
        return out


class JacobiPreconditioner:
    """Inverse diagonal of the assembled stiffness."""

    name = "jacobi"

    def __init__(self, diag: np.ndarray, shape):
        with np.errstate(divide="ignore"):
            self.inv = np.where(diag > 0, 1.0 / diag, 0.0).reshape(shape)

    def __call__(self, R: np.ndarray) -> np.ndarray:
        return R * self.inv[None]


class _Identity:
    """No preconditioner."""

    name = "none"

    def __call__(self, R: np.ndarray) -> np.ndarray:
        return R


class _seeded:
    """Context: numpy's global generator seeded with ``AMG_SEED``, its state restored afterwards."""

    # pyamg draws its random candidate vectors from numpy's global generator: seeding that one is
    # the point here, so the legacy calls are deliberate.
    def __enter__(self):
        self._saved = np.random.get_state()  # noqa: NPY002
        np.random.seed(AMG_SEED)  # noqa: NPY002

    def __exit__(self, *exc):
        np.random.set_state(self._saved)  # noqa: NPY002
        return False


def _grain_amg(model, fixed, bonds, max_coarse: int, smoother: str):
    """The grain AMG; a Chebyshev smoother falls back to forward/backward Gauss-Seidel when a level
    has no usable diagonal (a zero or non-finite inverse diagonal)."""
    for sm in dict.fromkeys((smoother, "gauss_seidel_fb")):
        with _seeded():
            try:
                with np.errstate(divide="ignore", invalid="ignore"):
                    pc = GrainAMGPreconditioner(model, fixed, bonds=bonds, max_coarse=max_coarse, smoother=sm)
            except ValueError:  # Chebyshev setup on a level with a zero diagonal
                if sm == "gauss_seidel_fb":
                    raise
                continue
        if sm != "chebyshev" or all(np.all(np.isfinite(dv)) for dv in pc._dinv):
            return pc
    raise AssertionError("unreachable: the Gauss-Seidel grain AMG always builds")  # pragma: no cover


def build_preconditioner(name: str, model: ParticleModel, fixed: np.ndarray, bonds=None, *, max_coarse: int = 500,
                         smoother: str = "gauss_seidel_fb", workers: int | None = None):
    """The preconditioner ``name`` ('fft', 'grain-amg', 'amg', 'jacobi', 'none') of ``model`` with the
    held particles ``fixed`` ((n,) bool) and the intact ``bonds`` (module docstring).

    ``max_coarse`` and ``smoother`` are the grain AMG's (``GrainAMGPreconditioner``), ``workers`` the
    FFT's.
    """
    if name == "fft":
        return FFTPreconditioner(model, workers=workers)
    if name == "grain-amg":
        return _grain_amg(model, fixed, bonds, max_coarse, smoother)
    if name in ("amg", "jacobi"):
        K = assemble_stiffness(model, bonds)
        if name == "jacobi":
            return JacobiPreconditioner(K.diagonal(), (model.n_particles, model.dim))
        free_dofs = np.flatnonzero(np.repeat(~np.asarray(fixed, bool), model.dim))
        with _seeded():
            return AMGPreconditioner(K[free_dofs][:, free_dofs], free_dofs, (model.n_particles, model.dim), model.dim)
    if name == "none":
        return _Identity()
    raise ValueError(f"unknown preconditioner {name!r}")  # pragma: no cover - names are checked by the callers


#: A converged solve with a preconditioner of older damage that needed more than this fraction of
#: ``rebuild_factor`` times the base iterations schedules a build on the damage of the next solve
#: (``PreconditionerCache``; 1.5 times the base at the default factor 3). Measured on the 8-cell
#: benchmark to failure (``benchmarks/bench_strength.py``, the same sequence at every value):
#: iterations 10,365 (never) / 9,838 (2/3) / 9,388 (1/2) / 9,027 (0.4) with 2 / 3 / 5 / 11 builds.
REBUILD_SCHEDULE = 0.5


class PreconditionerCache:
    """One preconditioner of a model kept across solves, and the rule that rebuilds it.

    The preconditioner is built (:func:`build_preconditioner`: seeding, smoother fallback) on an
    intact-bond mask ``built_on`` and depends on nothing else, so a resumed run rebuilds exactly the
    one it had; particles held since then are zeroed by CG, so a preconditioner with more free DOFs
    still applies. A damage-independent one ('fft', 'none') is built once.

    Rebuild rule (:meth:`solve`): a solve with a preconditioner of older damage that fails, or needs
    more than ``rebuild_factor`` times the base (at least 5), is repeated with a preconditioner built
    on the current damage. A solve that converges in more than ``REBUILD_SCHEDULE * rebuild_factor``
    times the base is kept, and the next solve gets a preconditioner built on its damage (``built_on``
    None): after the peak of the 16-cell README composite a preconditioner built 1,500 broken bonds
    earlier needed 40-43 iterations per solve (base 25), one built on the damage 28 (the same
    sequence), which the repeat rule at 3 times the base never reached (BENCHMARKS.md, issue 20).

    The base is the fewest iterations any solve with the current preconditioner needed (solves that
    needed none do not count): the first solve after a build is often a cold start, and an intact
    homogeneous block needs no iterations at all, so a base taken from it would disable the rule
    (measured: a bcc Weibull block ran 520 events on the intact block's preconditioner with 36
    iterations per solve; 29 with this base, the same sequence).
    """

    def __init__(self, name: str, model: ParticleModel, *, rebuild_factor: float = 3.0, **options):
        self.name, self.model, self.rebuild_factor, self.options = name, model, float(rebuild_factor), options
        self._pc = None
        self._key = None

    @property
    def damage_dependent(self) -> bool:
        return self.name not in ("fft", "none")

    def get(self, built_on: np.ndarray, fixed: np.ndarray | None = None, bonds=None):
        """The preconditioner built on ``built_on`` with its held particles ``fixed`` and bonds ``bonds``
        (computed from ``built_on`` when not given and a build is due)."""
        key = built_on.tobytes() if self.damage_dependent else None
        if self._pc is None or key != self._key:
            if fixed is None:
                fixed, bonds = self._mechanics(built_on)
            self._pc = build_preconditioner(self.name, self.model, fixed, bonds, **self.options)
            self._key = key
        return self._pc

    def too_many(self, iterations: int | None, base_iters: int, fraction: float = 1.0) -> bool:
        """The rebuild rule: a failed solve (None) or more than ``fraction * rebuild_factor`` times the base."""
        return iterations is None or bool(base_iters and iterations > fraction * self.rebuild_factor
                                          * max(base_iters, 5))

    def solve(self, attempt, built_on, base_iters: int, current: np.ndarray, fixed: np.ndarray, bonds):
        """Run ``attempt(M) -> (result, iterations)`` under the rebuild rule.

        ``built_on`` is the mask of the current preconditioner (None: build on ``current``, the intact
        mask of the state solved, whose held particles and bonds are ``fixed`` and ``bonds``). Returns
        ``(result, built_on, base_iters, rebuilt)`` (``built_on`` None: a build is scheduled for the next
        solve); an attempt raising ``ConvergenceError`` with a fresh (or damage-independent)
        preconditioner propagates.
        """
        rebuilt = built_on is None
        if rebuilt:
            built_on = _frozen(current)
        M = self.get(built_on, fixed, bonds) if rebuilt else self.get(built_on)
        try:
            out, it = attempt(M)
        except ConvergenceError:
            if not self.damage_dependent or rebuilt:
                raise
            out, it = None, None
        if self.damage_dependent and self.too_many(it, base_iters):
            built_on, rebuilt = _frozen(current), True
            out, it = attempt(self.get(built_on, fixed, bonds))
        elif self.damage_dependent and not rebuilt and self.too_many(it, base_iters, REBUILD_SCHEDULE):
            return out, None, 0, False  # kept; the next solve builds on its own damage
        base = 0 if rebuilt else base_iters
        if it and (not base or it < base):
            base = int(it)
        return out, built_on, base, rebuilt

    def _mechanics(self, built_on):
        """(fixed, bonds) of the intact mask ``built_on``: its held particles (periodic constraints)."""
        bonds = BondState(built_on)
        return np.array(periodic(self.model, bonds).fixed), bonds


def _frozen(mask: np.ndarray) -> np.ndarray:
    out = np.array(mask, dtype=bool, copy=True)
    out.setflags(write=False)
    return out
