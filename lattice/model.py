"""The particle model: topology and parameters of a discretized scene (immutable).

Energy (small-strain, linearized bond elongation; SI units)::

    U = sum_b k_b dl_b**2 + sum_p sum_c 1/2 P_pc S_pc
    dl_b = 1/2 n_b . (u_j - u_i + E . d_b)          (half elongation of bond b = (i, j))
    S_pc = sum_{b at p, b in cell c} w_{b,end(p)} dl_b,   P_pc = sum_{b at p, b in cell c} tau_{b,end(p)} dl_b

``k_b`` is the per-end spring parameter (each of the two particles of a bond counts
``1/2 k_b dl_b**2``), ``tau`` and ``w`` have one column per bond end (``w = 1`` in a perfect
lattice; at an interface, ``w`` is the softening of the bond's spring and ``tau = T w``, so that
the volumetric term ``1/2 T (sum w dl)^2`` of an isotropic phase stays positive semi-definite), ``d_b = x_j + shift_b @ cell - x_i`` is
the reference bond vector, ``E`` the macroscopic strain and ``u`` the periodic fluctuation. A
particle whose neighbour shell is incomplete (at a void, a free surface or a grain boundary) sums
its volumetric term over the bonds it has; nothing is renormalized.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

__all__ = ["ParticleModel", "LatticeEmbedding", "BoundaryLines", "BOND_KINDS", "BOND_BULK", "BOND_INTERFACE", "BOND_GRAIN_BOUNDARY"]

#: Bond kinds (``ParticleModel.kind``): inside one phase, between two phases (or through a third
#: one), across a grain boundary of a polycrystal.
BOND_BULK, BOND_INTERFACE, BOND_GRAIN_BOUNDARY = 0, 1, 2
BOND_KINDS = ("bulk", "interface", "grain boundary")


def _freeze(obj, name, dtype, shape=None):
    a = np.ascontiguousarray(getattr(obj, name), dtype=dtype)
    if shape is not None:
        for ax, s in enumerate(shape):
            if s is not None and a.shape[ax] != s:
                raise ValueError(f"`{name}` must have shape {shape}; got {a.shape}.")
    a.setflags(write=False)
    object.__setattr__(obj, name, a)
    return a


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
        g = _freeze(self, "grid", np.int64)
        d = g.size
        _freeze(self, "site", np.int64)
        _freeze(self, "rotation", np.float64, (d, d))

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
        Voigt/Reuss/Hashin-Shtrikman bounds at the model's phase fractions, which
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
        x = _freeze(self, "positions", np.float64)
        if x.ndim != 2 or x.shape[1] not in (2, 3):
            raise ValueError(f"`positions` must have shape (n, 2) or (n, 3); got {x.shape}.")
        n, d = x.shape
        _freeze(self, "cell", np.float64, (d, d))
        b = _freeze(self, "bonds", np.int64, (None, 2))
        m = b.shape[0]
        _freeze(self, "shifts", np.int64, (m, d))
        _freeze(self, "vectors", np.float64, (m, d))
        _freeze(self, "k", np.float64, (m,))
        _freeze(self, "tau", np.float64, (m, 2))
        if self.w is None:
            object.__setattr__(self, "w", np.ones((m, 2)))
        _freeze(self, "w", np.float64, (m, 2))
        if self.kind is None:
            object.__setattr__(self, "kind", np.zeros(m, dtype=np.int8))
        _freeze(self, "kind", np.int8, (m,))
        _freeze(self, "vcell", np.int64, (m,))
        _freeze(self, "group", np.int64, (m,))
        if self.end_groups is None:
            object.__setattr__(self, "end_groups", np.stack([self.group, self.group], axis=1))
        _freeze(self, "end_groups", np.int64, (m, 2))
        _freeze(self, "phase", np.int64, (n,))
        _freeze(self, "pinned", np.int64)
        _freeze(self, "component", np.int64, (n,))
        if self.embedding is not None and self.embedding.site.size != n:
            raise ValueError(f"`embedding.site` must have one entry per particle ({n}); got {self.embedding.site.size}.")
        if m and (b.min() < 0 or b.max() >= n):
            raise ValueError("`bonds` must index particles 0..n-1.")
        lines = self.boundary_lines
        if lines is not None and lines.n_lines and (lines.bonds.min() < 0 or lines.bonds.max() >= m):
            raise ValueError("`boundary_lines.bonds` must index bonds 0..m-1.")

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
