"""The particle model: topology and parameters of a discretized scene (immutable).

Energy (small-strain, linearized bond elongation; SI units)::

    U = sum_b k_b dl_b**2 + sum_p sum_c 1/2 P_pc S_pc
    dl_b = 1/2 n_b . (u_j - u_i + E . d_b)          (half elongation of bond b = (i, j))
    S_pc = sum_{b at p, b in cell c} w_{b,end(p)} dl_b,   P_pc = sum_{b at p, b in cell c} tau_{b,end(p)} dl_b

``k_b`` is the per-end spring parameter (each of the two particles of a bond counts
``1/2 k_b dl_b**2``), ``tau`` and ``w`` have one column per bond end (``w = 1`` in a perfect
lattice; at an interface, ``w`` is the softening of the bond's spring and ``tau = T w``, so that the
volumetric term ``1/2 T (sum w dl)^2`` of an isotropic phase stays positive semi-definite),
``d_b = x_j + shift_b @ cell - x_i`` is the reference bond vector, ``E`` the macroscopic strain and
``u`` the periodic fluctuation. A particle whose neighbour shell is incomplete (at a void, a free
surface or a grain boundary) sums its volumetric term over the bonds it has; nothing is
renormalized.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from rve._validation import as_int, as_real

from .structures import STRUCTURES, get_structure

__all__ = ["ParticleModel", "LatticeEmbedding", "BoundaryLines", "BOND_KINDS", "BOND_BULK", "BOND_INTERFACE",
           "BOND_GRAIN_BOUNDARY"]

#: Bond kinds (``ParticleModel.kind``): inside one phase, between two phases (or through a third
#: one), across a grain boundary of a polycrystal.
BOND_BULK, BOND_INTERFACE, BOND_GRAIN_BOUNDARY = 0, 1, 2
BOND_KINDS = ("bulk", "interface", "grain boundary")


def _freeze(obj, name, dtype, shape=None):
    """Store field ``name`` as a contiguous read-only ``dtype`` array of ``shape`` (None: any length).

    Integer fields take integer arrays only and float fields real numbers only (no bools, strings
    or objects: a float bond index or a text spring is a corrupted model, never converted); float
    values must be finite. An empty array of any numeric dtype is accepted.
    """
    raw = getattr(obj, name)
    try:
        a = np.asarray(raw)
    except (TypeError, ValueError):  # ragged nesting
        raise TypeError(f"`{name}` must be a regular array of numbers; got {type(raw).__name__}.") from None
    integer = np.dtype(dtype).kind in "iu"
    kinds = "iu" if integer else "iuf"
    if a.dtype.kind not in kinds and not (a.size == 0 and a.dtype.kind in "biuf"):
        want = "integers" if integer else "real numbers"
        raise TypeError(f"`{name}` must be an array of {want}; got dtype {a.dtype}.")
    if shape is not None:
        if a.ndim != len(shape) or any(s is not None and a.shape[ax] != s for ax, s in enumerate(shape)):
            raise ValueError(f"`{name}` must have shape {shape}; got {a.shape}.")
    if integer and a.size:
        info = np.iinfo(dtype)
        if a.min() < info.min or a.max() > info.max:
            raise ValueError(f"`{name}` must hold {np.dtype(dtype)} values; got values in [{a.min()}, {a.max()}].")
    a = np.ascontiguousarray(a, dtype=dtype)
    if not integer and not np.all(np.isfinite(a)):
        bad = np.argwhere(~np.isfinite(a))[0]
        raise ValueError(f"`{name}` must be finite; got {a[tuple(bad)]} at index {tuple(int(i) for i in bad)}.")
    a.setflags(write=False)
    object.__setattr__(obj, name, a)
    return a


def _check_range(a: np.ndarray, name: str, lo: int, hi: int | None = None, what: str = "") -> None:
    """Every entry of the integer array ``a`` in ``[lo, hi)`` (``hi`` None: unbounded)."""
    if a.size and (a.min() < lo or (hi is not None and a.max() >= hi)):
        span = f"{lo}..{hi - 1}" if hi is not None else f">= {lo}"
        raise ValueError(f"`{name}` must lie in {span}{what}; got values in [{a.min()}, {a.max()}].")


def _scalar_int(obj, name: str, minimum: int) -> int:
    v = as_int(getattr(obj, name), name, minimum)
    object.__setattr__(obj, name, v)
    return v


def _scalar_positive(obj, name: str) -> float:
    v = as_real(getattr(obj, name), name)
    if v <= 0.0:
        raise ValueError(f"`{name}` must be > 0; got {v}.")
    object.__setattr__(obj, name, v)
    return v


@dataclass(frozen=True, slots=True, eq=False)
class LatticeEmbedding:
    """How the particles of a model sit on one global lattice (what the FFT preconditioner needs).

    Attributes
    ----------
    grid : (d,) int64 conventional cells per axis
    site : (n,) int64 lattice-site index (cell-major, basis minor) of each particle
    rotation : (d, d) float64 lattice frame -> sample frame
    reference : BondParameters of the FFT reference medium (lattice frame), or None
    n_sites : number of sites of the full lattice (``prod(grid) * n_basis``)
    """

    grid: np.ndarray
    site: np.ndarray
    rotation: np.ndarray
    reference: object = None
    n_sites: int = 0

    def __post_init__(self) -> None:
        g = _freeze(self, "grid", np.int64, (None,))
        d = g.size
        if d not in (2, 3):
            raise ValueError(f"`grid` must have 2 or 3 entries (cells per axis); got {g.tolist()}.")
        _check_range(g, "grid", 1)
        n_sites = _scalar_int(self, "n_sites", 0)
        _check_range(_freeze(self, "site", np.int64, (None,)), "site", 0, n_sites, f" (n_sites = {n_sites})")
        R = _freeze(self, "rotation", np.float64, (d, d))
        if np.abs(R @ R.T - np.eye(d)).max() > 1e-9 or np.linalg.det(R) < 0:
            raise ValueError(f"`rotation` must be a proper rotation matrix (R R^T = I, det R = +1); got {R.tolist()}.")
        if self.reference is not None and not hasattr(self.reference, "structure"):
            raise TypeError("`reference` must be None or lattice.calibration.BondParameters; got "
                            f"{type(self.reference).__name__}.")

    @property
    def complete(self) -> bool:
        """Every site of the lattice holds a particle (no voids)."""
        return int(self.site.size) == int(self.n_sites)


@dataclass(frozen=True, slots=True, eq=False)
class BoundaryLines:
    """Grain-boundary bonds with the strain of each of their grains read off collinear bonds.

    A bond ``b`` from particle ``i`` (grain A) to ``j`` (grain B) that lies a fraction ``w`` in A
    carries the lattice energy ``k_b dl_b**2`` of one spring under the *mean* of the two grains'
    strains; the continuum of its two crystals would store ``w k_A dl_A**2 + (1 - w) k_B dl_B**2``,
    where ``dl_A`` and ``dl_B`` are its half elongations under the strain of grain A and of grain B.
    With ``dl_b = w dl_A + (1 - w) dl_B`` (the bond follows both grains) the difference is

        dU_b = 2 c dl_b D + q D**2,   D = dl_B - dl_A,
        c = w (1 - w) (k_B - k_A),   q = w (1 - w) ((1 - w) k_A + w k_B).

    ``D`` is read off the bonds of the same vector that continue the line of ``b`` in each grain:
    ``minus`` = (i - d_b, i) in grain A and ``plus`` = (j, j + d_b) in grain B, so ``D = dl_plus -
    dl_minus``. ``dU`` vanishes under every uniform strain (``K`` and the hydrostatic balance are
    untouched) and makes the energy of a field that is affine in each grain that of the continuum;
    ``solvers.homogenize`` adds it to the relaxed energies (a first-order correction, see there).

    Attributes
    ----------
    bonds : (nc, 3) int64 ``(b, minus, plus)`` bond indices
    c, q : (nc,) float64 coefficients [N/m]
    """

    bonds: np.ndarray
    c: np.ndarray
    q: np.ndarray

    def __post_init__(self) -> None:
        b = _freeze(self, "bonds", np.int64, (None, 3))
        _check_range(b, "boundary_lines.bonds", 0)
        _freeze(self, "c", np.float64, (b.shape[0],))
        _freeze(self, "q", np.float64, (b.shape[0],))

    @property
    def n_lines(self) -> int:
        return int(self.bonds.shape[0])


@dataclass(frozen=True, slots=True, eq=False)
class ParticleModel:
    """Lattice particle model in the reference configuration: topology and parameters.

    Attributes
    ----------
    positions : (n, d) float64 [m]
    cell : (d, d) float64, rows are the periodic cell vectors [m]
    bonds : (m, 2) int64 particle indices
    shifts : (m, d) int64 periodic image of ``j`` seen from ``i``
    vectors : (m, d) float64 reference bond vectors ``d_b`` [m]
    k : (m,) float64 per-end spring parameter [N/m]
    tau : (m, 2) float64 volumetric weight of the bond at its end 0 (i) and end 1 (j) [N/m]
    vcell : (m,) int64 volumetric cell of the bond (same at both ends)
    group : (m,) int64 direction group of the bond (global lattice frame; per-grain models: the
        group seen from end 0)
    phase : (n,) int64 phase index of each particle (the grain for polycrystals)
    n_vcells : number of volumetric cells per particle
    pinned : (c,) int64 one particle per connected component (fixes the rigid translations)
    component : (n,) int64 component index of each particle
    structure, shells, spacing : lattice, neighbour shells, conventional cell edge a [m]
    plane, thickness : 2D assumptions (thickness multiplies the volume)
    w : (m, 2) float64 weight of the bond's half elongation in the volumetric sum S of each end
        (default 1)
    kind : (m,) int8 ``BOND_BULK`` (0), ``BOND_INTERFACE`` (1) or ``BOND_GRAIN_BOUNDARY`` (2)
    end_groups : (m, 2) int64 direction group of the bond in the material (crystal) frame of the
        phase at each end (for per-direction parameters such as failure thresholds)
    embedding : ``LatticeEmbedding`` when the particles sit on one global lattice, else None
    boundary_lines : ``BoundaryLines`` of a global-lattice polycrystal (the first-order boundary
        energy correction of ``solvers.homogenize``), else None
    report : ``lattice.report.BuildReport`` of the build (``info`` is its flat mapping)
    bounds : ``lattice.references.ModelBounds`` of the microstructure the model represents (the
        Voigt/Reuss/Hashin-Shtrikman bounds of the scene, which
        ``solvers.homogenize`` checks its result against), or None for a model built by hand

    The state that drivers change (intact bonds, displacements, strain) is not here: see
    ``lattice.state``.
    """

    positions: np.ndarray
    cell: np.ndarray
    bonds: np.ndarray
    shifts: np.ndarray
    vectors: np.ndarray
    k: np.ndarray
    tau: np.ndarray
    vcell: np.ndarray
    group: np.ndarray
    phase: np.ndarray
    n_vcells: int
    pinned: np.ndarray
    component: np.ndarray
    structure: str
    shells: int
    spacing: float
    plane: str = "strain"
    thickness: float = 1.0
    w: np.ndarray | None = None
    kind: np.ndarray | None = None
    end_groups: np.ndarray | None = None
    embedding: LatticeEmbedding | None = None
    boundary_lines: BoundaryLines | None = None
    report: object = None
    bounds: object = None

    def __post_init__(self) -> None:
        """Validate every field (shapes, dtypes, finite values, index ranges, scalars), then freeze.

        Refused is what no build produces: non-finite numbers, integers stored as floats, indices
        out of range, a singular cell, bond vectors that disagree with the positions, unknown
        structures or planes. Negative ``k`` and ``tau`` are accepted: stable lattices calibrated
        to some crystals have negative springs (fcc for cubic crystals with C11 > C12 + C44, the
        direction fits of ``calibrate_directions``) and ``tau < 0`` for Poisson ratios under 1/4;
        bond breaking refuses negative springs itself (``lattice.failure.check_fracture_lattice``).
        """
        x = _freeze(self, "positions", np.float64, (None, None))
        if x.shape[1] not in (2, 3):
            raise ValueError(f"`positions` must have shape (n, 2) or (n, 3); got {x.shape}.")
        n, d = x.shape
        self._check_lattice(d)
        cell = _freeze(self, "cell", np.float64, (d, d))
        vol = abs(float(np.linalg.det(cell)))
        if not (np.isfinite(vol) and vol > 0.0):
            raise ValueError(f"`cell` must span a positive {d}D volume (non-singular rows); got det = {vol:.3g}.")
        b = _freeze(self, "bonds", np.int64, (None, 2))
        m = b.shape[0]
        _check_range(b, "bonds", 0, n, f" (particle indices, n = {n})")
        s = _freeze(self, "shifts", np.int64, (m, d))
        v = _freeze(self, "vectors", np.float64, (m, d))
        self._check_bond_geometry(x, cell, b, s, v)
        _freeze(self, "k", np.float64, (m,))
        _freeze(self, "tau", np.float64, (m, 2))
        if self.w is None:
            object.__setattr__(self, "w", np.ones((m, 2)))
        _freeze(self, "w", np.float64, (m, 2))
        if self.kind is None:
            object.__setattr__(self, "kind", np.zeros(m, dtype=np.int8))
        _check_range(_freeze(self, "kind", np.int8, (m,)), "kind", 0, len(BOND_KINDS), " (bond kinds)")
        n_vcells = _scalar_int(self, "n_vcells", 1)
        _check_range(_freeze(self, "vcell", np.int64, (m,)), "vcell", 0, n_vcells, f" (n_vcells = {n_vcells})")
        n_groups = get_structure(self.structure, self.shells).n_groups
        _check_range(_freeze(self, "group", np.int64, (m,)), "group", 0, n_groups, f" ({n_groups} direction groups)")
        if self.end_groups is None:
            object.__setattr__(self, "end_groups", np.stack([self.group, self.group], axis=1))
        _check_range(_freeze(self, "end_groups", np.int64, (m, 2)), "end_groups", 0, n_groups,
                     f" ({n_groups} direction groups)")
        _check_range(_freeze(self, "phase", np.int64, (n,)), "phase", 0)
        pinned = _freeze(self, "pinned", np.int64, (None,))
        _check_range(pinned, "pinned", 0, n, f" (particle indices, n = {n})")
        comp = _freeze(self, "component", np.int64, (n,))
        _check_range(comp, "component", 0, pinned.size, f" (one pinned particle per component: {pinned.size})")
        if pinned.size and not np.array_equal(comp[pinned], np.arange(pinned.size)):
            raise ValueError("`pinned` must hold one particle of each component c at position c "
                             "(component[pinned] == 0, 1, ...).")
        self._check_attachments(n, d, m)

    def _check_attachments(self, n: int, d: int, m: int) -> None:
        """The optional ``embedding`` and ``boundary_lines`` fit a model of n particles, d axes, m bonds."""
        if self.embedding is not None:
            if not isinstance(self.embedding, LatticeEmbedding):
                raise TypeError(f"`embedding` must be a LatticeEmbedding or None; got {type(self.embedding).__name__}.")
            if self.embedding.site.size != n:
                raise ValueError(f"`embedding.site` must have one entry per particle ({n}); got "
                                 f"{self.embedding.site.size}.")
            if self.embedding.grid.size != d:
                raise ValueError(f"`embedding.grid` must have {d} entries; got {self.embedding.grid.size}.")
        lines = self.boundary_lines
        if lines is not None:
            if not isinstance(lines, BoundaryLines):
                raise TypeError(f"`boundary_lines` must be BoundaryLines or None; got {type(lines).__name__}.")
            if lines.n_lines and lines.bonds.max() >= m:
                raise ValueError("`boundary_lines.bonds` must index bonds 0..m-1.")

    def _check_lattice(self, d: int) -> None:
        """The scalar fields: a known structure of dimension ``d``, its shells, lengths, plane."""
        if not isinstance(self.structure, str) or self.structure not in STRUCTURES:
            raise ValueError(f"`structure` must be one of {', '.join(map(repr, STRUCTURES))}; got {self.structure!r}.")
        st = get_structure(self.structure, self.shells)
        if st.dim != d:
            raise ValueError(f"`structure` {self.structure!r} is {st.dim}D but the positions are {d}D.")
        object.__setattr__(self, "shells", st.n_shells)
        _scalar_positive(self, "spacing")
        _scalar_positive(self, "thickness")
        if not isinstance(self.plane, str) or self.plane not in ("strain", "stress"):
            raise ValueError(f"`plane` must be 'strain' or 'stress'; got {self.plane!r}.")

    @staticmethod
    def _check_bond_geometry(x, cell, b, s, v) -> None:
        """``vectors`` must be ``x_j + shift @ cell - x_i`` (every build makes them so), and no
        bond may join a particle to itself in the same cell."""
        if not b.shape[0]:
            return
        self_bonds = (b[:, 0] == b[:, 1]) & ~np.any(s != 0, axis=1)
        if np.any(self_bonds):
            raise ValueError(f"`bonds` must not join a particle to itself without a periodic shift; bond "
                             f"{int(np.flatnonzero(self_bonds)[0])} does.")
        d = x[b[:, 1]] + s @ cell - x[b[:, 0]]
        tol = 1e-8 * max(float(np.abs(cell).max()), float(np.abs(v).max()))
        err = np.abs(d - v).max(axis=1)
        if err.max() > tol:
            i = int(np.argmax(err))
            raise ValueError(
                f"`vectors` must equal positions[j] + shifts @ cell - positions[i]; bond {i} differs by {err[i]:.3g} m "
                f"(tolerance {tol:.3g} m)."
            )

    @property
    def dim(self) -> int:
        return int(self.positions.shape[1])

    @property
    def n_particles(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_bonds(self) -> int:
        return int(self.bonds.shape[0])

    @property
    def n_dof(self) -> int:
        return self.n_particles * self.dim

    @property
    def volume(self) -> float:
        """Cell volume [m^3]; in 2D cell area times thickness."""
        v = abs(float(np.linalg.det(self.cell)))
        return v * self.thickness if self.dim == 2 else v

    @property
    def unit_vectors(self) -> np.ndarray:
        return self.vectors / np.linalg.norm(self.vectors, axis=1)[:, None]

    @property
    def on_lattice(self) -> bool:
        """True when every particle sits on a site of one global lattice (FFT preconditioning)."""
        return self.embedding is not None

    @property
    def info(self):
        """Read-only flat mapping of the build report (``lattice.report``); empty without one."""
        return self.report.as_dict() if self.report is not None else MappingProxyType({})

    # -- the lattice embedding, for callers of the earlier flat fields ---------------------------
    @property
    def grid(self) -> np.ndarray:
        return self.embedding.grid if self.embedding is not None else np.zeros(0, dtype=np.int64)

    @property
    def site(self) -> np.ndarray:
        return self.embedding.site if self.embedding is not None else np.zeros(0, dtype=np.int64)

    @property
    def lattice_rotation(self):
        return None if self.embedding is None else self.embedding.rotation

    @property
    def reference(self):
        return None if self.embedding is None else self.embedding.reference
