"""Typed build diagnostics of a ``ParticleModel`` (``model.report``): one report type per build method.

Every report follows the :class:`BuildReport` protocol: the build ``method`` and the counts every
build has (below, first block), ``as_dict()`` (also ``model.info``: one flat read-only mapping
with the historical key names) and ``scalars()`` (its JSON-safe entries). Each method adds only
what it measures:

* :class:`LatticeReport` -- one global lattice (homogeneous blocks, laminates, voxel images, sphere
  composites, ``perfect_lattice``), with an :class:`InterfaceReport` where phases meet;
* :class:`RotatedGrainsReport` -- a polycrystal with one rotated lattice per grain (``lattice.grains``);
* :class:`GlobalGrainsReport` -- a polycrystal on one unrotated lattice (``lattice.global_grains``).

Keys of ``as_dict()`` (units SI; counts are plain integers):

=========================  =====================================================================
key                        meaning
=========================  =====================================================================
method                     'lattice', 'rotated grains' or 'global grains' (the report type)
structure, shells          lattice and neighbour shells
cells                      conventional cells along the first box edge (the resolution asked for)
spacing                    conventional cell edge a [m]
sites                      candidate lattice sites before phases, voids and overlaps
particles, bonds           what the model holds
components                 connected clusters left (each wraps around the periodic box)
removed_floating           particles removed in clusters that do not wrap (carry no load)
memory_estimate_bytes      the estimate the memory guard checked
schemes                    calibration tie schemes used by the phases
-------------------------  ---------------------------------------------------------------------
grid                       lattice: conventional cells per axis of the global lattice
phase_fractions_discrete   lattice: particle fraction of every phase (sites, voids excluded)
box_scale                  lattice: scene box over model box per axis (1 unless the box is not a
                           whole number of cells)
interface_rule             lattice with an interface: rule of bonds between phases ('series', ...)
interface_bonds            bonds that got the interface rule
void_bonds_removed         bonds through a void removed by the series rule
-------------------------  ---------------------------------------------------------------------
particle_radius            grains: R = r_nn / 2 [m]
gb_method                  'overlap deletion' (3D), 'cluster replacement' (2D), 'global lattice'
gb_bonds, gb_mask          grains: bonds across a boundary; (n,) particles with such a bond
gb_particles, gb_fraction  their number and fraction
grain_particles            (n_grains,) particles per grain; empty_grains: grains with none
grain_size_spacings        mean equivalent grain diameter over a
gb_compensation            boundary compensation used ('balance', 'affine', 'energy', 'none')
gb_balance                 Newton diagnostics of 'balance' / 'affine' (lattice.gb_balance)
scheme, calibration        the crystal's tie scheme and its ``BondParameters``
gb_threshold_R, gb_rule    rotated grains: overlap threshold [R] and the spring rule across boundaries
bond_cutoffs               rotated grains: shell limits in units of a (the last is the cutoff)
candidates, filled         sites generated per grain window, and kept by the tessellation
overlap_pairs              overlapping pairs found; removed_overlaps: particles removed
gap_sites_added            sites added by gap filling
irregular_mask, ...        (n,) particles whose bond set differs from the perfect lattice's
number_density_ratio       particles over those of a perfect lattice filling the box
gb_compensation_factor     factor of 'energy' (1 otherwise)
=========================  =====================================================================
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from types import MappingProxyType
from typing import ClassVar, Protocol, runtime_checkable

import numpy as np

from rve._validation import readonly_copy

__all__ = ["BuildReport", "LatticeReport", "InterfaceReport", "RotatedGrainsReport", "GlobalGrainsReport",
           "REPORT_TYPES"]


@runtime_checkable
class BuildReport(Protocol):
    """What every build report has: its method, the counts of the build and the flat mapping of it."""

    method: ClassVar[str]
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

    def as_dict(self) -> MappingProxyType: ...

    def scalars(self) -> dict: ...


def _scalars(mapping) -> dict:
    """The JSON-safe scalar entries of ``mapping`` (numbers, strings, tuples of numbers)."""
    out = {}
    for key, v in mapping.items():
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


def _mask_count(mask: np.ndarray) -> int:
    return int(np.count_nonzero(mask))


def _mask_fraction(mask: np.ndarray) -> float:
    return float(mask.mean()) if mask.size else 0.0


@dataclass(frozen=True, slots=True, eq=False)
class _Report:
    """The counts every build has; subclasses add their method's fields (``_KEYS`` renames them)."""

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

    method: ClassVar[str] = ""
    _KEYS: ClassVar[dict] = {}

    def _derived(self) -> dict:
        return {}

    def as_dict(self) -> MappingProxyType:
        """One flat read-only mapping with the historical keys (module docstring)."""
        out = {"method": self.method}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "interface":
                out.update(value.as_dict() if value is not None else {})
            else:
                out[self._KEYS.get(f.name, f.name)] = value
        out.update(self._derived())
        return MappingProxyType(out)

    def scalars(self) -> dict:
        """The JSON-safe scalar entries of ``as_dict()`` (numbers, strings, tuples of numbers)."""
        return _scalars(self.as_dict())


@dataclass(frozen=True, slots=True, eq=False)
class InterfaceReport:
    """The bonds between phases of a scene on one global lattice (composites, laminates, voxel images)."""

    rule: str
    interface_bonds: int
    void_bonds_removed: int

    def as_dict(self) -> dict:
        return {"interface_rule": self.rule, "interface_bonds": self.interface_bonds,
                "void_bonds_removed": self.void_bonds_removed}


@dataclass(frozen=True, slots=True, eq=False)
class LatticeReport(_Report):
    """A scene on one global lattice; ``interface`` is None where no phases meet (a homogeneous
    block, ``perfect_lattice``)."""

    grid: tuple
    phase_fractions_discrete: tuple
    box_scale: tuple
    interface: InterfaceReport | None = None

    method: ClassVar[str] = "lattice"


def _freeze_grain_fields(report) -> None:
    for name in ("gb_mask", "irregular_mask", "grain_particles"):
        if hasattr(report, name):
            object.__setattr__(report, name, readonly_copy(getattr(report, name)))
    if report.balance is not None and not isinstance(report.balance, MappingProxyType):
        object.__setattr__(report, "balance", MappingProxyType(dict(report.balance)))


@dataclass(frozen=True, slots=True, eq=False)
class GlobalGrainsReport(_Report):
    """A polycrystal on one unrotated lattice with per-grain direction springs (``lattice.global_grains``)."""

    particle_radius: float
    gb_bonds: int
    gb_mask: np.ndarray
    grain_particles: np.ndarray
    empty_grains: tuple
    grain_size_spacings: float
    compensation: str
    balance: object  # read-only mapping of the balance's Newton diagnostics, or None
    calibration: object  # BondParameters of the crystal (crystal frame)

    method: ClassVar[str] = "global grains"
    boundary_method: ClassVar[str] = "global lattice"
    _KEYS: ClassVar[dict] = {"compensation": "gb_compensation", "balance": "gb_balance"}

    def __post_init__(self) -> None:
        _freeze_grain_fields(self)

    @property
    def gb_particles(self) -> int:
        return _mask_count(self.gb_mask)

    @property
    def gb_fraction(self) -> float:
        return _mask_fraction(self.gb_mask)

    def _derived(self) -> dict:
        return {"gb_method": self.boundary_method, "gb_particles": self.gb_particles, "gb_fraction": self.gb_fraction,
                "scheme": getattr(self.calibration, "scheme", None)}


@dataclass(frozen=True, slots=True, eq=False)
class RotatedGrainsReport(_Report):
    """A polycrystal with one rotated lattice per grain and overlap-resolved boundaries (``lattice.grains``)."""

    particle_radius: float
    threshold_R: float
    rule: str
    boundary_method: str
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

    method: ClassVar[str] = "rotated grains"
    _KEYS: ClassVar[dict] = {"threshold_R": "gb_threshold_R", "rule": "gb_rule", "boundary_method": "gb_method",
                             "compensation": "gb_compensation", "compensation_factor": "gb_compensation_factor",
                             "balance": "gb_balance"}

    def __post_init__(self) -> None:
        _freeze_grain_fields(self)

    @property
    def gb_particles(self) -> int:
        return _mask_count(self.gb_mask)

    @property
    def gb_fraction(self) -> float:
        return _mask_fraction(self.gb_mask)

    @property
    def irregular_particles(self) -> int:
        return _mask_count(self.irregular_mask)

    @property
    def irregular_fraction(self) -> float:
        return _mask_fraction(self.irregular_mask)

    def _derived(self) -> dict:
        return {"gb_particles": self.gb_particles, "gb_fraction": self.gb_fraction,
                "irregular_particles": self.irregular_particles, "irregular_fraction": self.irregular_fraction,
                "scheme": getattr(self.calibration, "scheme", None)}


#: The report type of each build method.
REPORT_TYPES = {cls.method: cls for cls in (LatticeReport, RotatedGrainsReport, GlobalGrainsReport)}
