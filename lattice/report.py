"""Typed build diagnostics of a ``ParticleModel`` (``model.report``).

``BuildReport`` holds what every build reports; a scene on one global lattice adds an
``InterfaceReport`` (``report.interface``), a polycrystal with one lattice per grain a
``GrainBoundaryReport`` (``report.grain_boundaries``). ``report.as_dict()`` (also
``model.info``) flattens them into one read-only mapping with the historical key names; the
JSON-safe scalars of it are ``report.scalars()``.

Keys of ``as_dict()`` (units SI; counts are plain integers):

=========================  =====================================================================
key                        meaning
=========================  =====================================================================
structure, shells          lattice and neighbour shells
cells                      conventional cells along the first box edge (the resolution asked for)
spacing                    conventional cell edge a [m]
sites                      candidate lattice sites before phases, voids and overlaps
particles, bonds           what the model holds
components                 connected clusters left (each wraps around the periodic box)
removed_floating           particles removed in clusters that do not wrap (carry no load)
memory_estimate_bytes      the estimate the memory guard checked
schemes                    calibration tie schemes used by the phases
interface_rule             global lattice: rule of bonds between phases ('series', ...)
interface_bonds            bonds that got the interface rule
void_bonds_removed         bonds through a void removed by the series rule
grid                       conventional cells per axis of the global lattice
phase_fractions_discrete   particle fraction of every phase (sites, voids excluded)
box_scale                  scene box over model box per axis (1 unless the box is not a whole
                           number of cells)
particle_radius            polycrystal: R = r_nn / 2 [m]
gb_threshold_R, gb_rule    overlap threshold [R] and the spring rule across boundaries
gb_method                  'overlap deletion' (3D) or 'cluster replacement' (2D)
bond_cutoffs               shell limits in units of a (the last is the cutoff)
candidates, filled         sites generated per grain window, and kept by the tessellation
overlap_pairs              overlapping pairs found; removed_overlaps: particles removed
gap_sites_added            sites added by gap filling
gb_bonds, gb_mask          bonds across a boundary; (n,) particles with such a bond
gb_particles, gb_fraction  their number and fraction
irregular_mask, ...        (n,) particles whose bond set differs from the perfect lattice's
grain_particles            (n_grains,) particles per grain; empty_grains: grains with none
grain_size_spacings        mean equivalent grain diameter over a
number_density_ratio       particles over those of a perfect lattice filling the box
gb_compensation            boundary compensation used ('balance', 'affine', 'energy', 'none')
gb_compensation_factor     factor of 'energy' (1 otherwise)
gb_balance                 Newton diagnostics of 'balance' / 'affine' (lattice.gb_balance)
scheme, calibration        the crystal's tie scheme and its ``BondParameters``
=========================  =====================================================================
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from types import MappingProxyType

import numpy as np

from rve._validation import readonly_copy

__all__ = ["BuildReport", "InterfaceReport", "GrainBoundaryReport"]


@dataclass(frozen=True, slots=True, eq=False)
class InterfaceReport:
    """Diagnostics of a scene on one global lattice (composites, laminates, voxel images)."""

    rule: str
    interface_bonds: int
    void_bonds_removed: int
    grid: tuple
    phase_fractions_discrete: tuple
    box_scale: tuple

    _KEYS = {"rule": "interface_rule"}


@dataclass(frozen=True, slots=True, eq=False)
class GrainBoundaryReport:
    """Diagnostics of a polycrystal with one rotated lattice per grain (``lattice.grains``)."""

    particle_radius: float
    threshold_R: float
    rule: str
    method: str
    bond_cutoffs: tuple
    candidates: int
    filled: int
    overlap_pairs: int
    removed_overlaps: int
    gap_sites_added: int
    gb_bonds: int
    gb_mask: np.ndarray
    irregular_mask: np.ndarray
    grain_particles: np.ndarray
    empty_grains: tuple
    grain_size_spacings: float
    number_density_ratio: float
    compensation: str
    compensation_factor: float
    balance: object  # read-only mapping of the balance's Newton diagnostics, or None
    calibration: object  # BondParameters of the crystal (crystal frame)

    _KEYS = {"threshold_R": "gb_threshold_R", "rule": "gb_rule", "method": "gb_method",
             "compensation": "gb_compensation", "compensation_factor": "gb_compensation_factor",
             "balance": "gb_balance"}

    def __post_init__(self) -> None:
        for name in ("gb_mask", "irregular_mask", "grain_particles"):
            object.__setattr__(self, name, readonly_copy(getattr(self, name)))
        if self.balance is not None and not isinstance(self.balance, MappingProxyType):
            object.__setattr__(self, "balance", MappingProxyType(dict(self.balance)))

    @property
    def gb_particles(self) -> int:
        return int(np.count_nonzero(self.gb_mask))

    @property
    def gb_fraction(self) -> float:
        return float(self.gb_mask.mean()) if self.gb_mask.size else 0.0

    @property
    def irregular_particles(self) -> int:
        return int(np.count_nonzero(self.irregular_mask))

    @property
    def irregular_fraction(self) -> float:
        return float(self.irregular_mask.mean()) if self.irregular_mask.size else 0.0


@dataclass(frozen=True, slots=True, eq=False)
class BuildReport:
    """What every build reports, plus the scene-specific part (see the module docstring)."""

    structure: str
    shells: int
    cells: int
    spacing: float
    sites: int
    particles: int
    bonds: int
    components: int
    removed_floating: int
    memory_estimate_bytes: int
    schemes: tuple
    interface: InterfaceReport | None = None
    grain_boundaries: GrainBoundaryReport | None = None

    def as_dict(self) -> MappingProxyType:
        """One flat read-only mapping with the historical keys (module docstring)."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("interface", "grain_boundaries")}
        for sub in (self.interface, self.grain_boundaries):
            if sub is None:
                continue
            for f in fields(sub):
                out[sub._KEYS.get(f.name, f.name)] = getattr(sub, f.name)
        gb = self.grain_boundaries
        if gb is not None:
            out.update(gb_particles=gb.gb_particles, gb_fraction=gb.gb_fraction,
                       irregular_particles=gb.irregular_particles, irregular_fraction=gb.irregular_fraction,
                       scheme=getattr(gb.calibration, "scheme", None))
        return MappingProxyType(out)

    def scalars(self) -> dict:
        """The JSON-safe scalar entries of ``as_dict()`` (numbers, strings, tuples of numbers)."""
        out = {}
        for key, v in self.as_dict().items():
            if isinstance(v, (bool, np.bool_)):
                out[key] = bool(v)
            elif isinstance(v, (int, np.integer)):
                out[key] = int(v)
            elif isinstance(v, (float, np.floating)):
                out[key] = float(v)
            elif isinstance(v, str):
                out[key] = v
            elif isinstance(v, tuple) and all(isinstance(x, (int, float, str, np.integer, np.floating)) for x in v):
                out[key] = [x.item() if isinstance(x, np.generic) else x for x in v]
        return out
