"""Validated, frozen build options.

``GrainBoundaries`` gathers the options of scenes with one lattice per grain (polycrystals,
``lattice.grains``); ``discretize`` refuses it for other scenes, and refuses ``interface`` for
scenes that have no interface between phases on one lattice (homogeneous blocks, polycrystals),
so that an option never silently does nothing.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass, fields
from difflib import get_close_matches

import numpy as np

from rve.errors import InputError
from rve.scene import Homogeneous, Scene

from .structures import DIRECTION_SHELLS, Structure, get_structure

__all__ = ["resolve_cells", "check_dimension", "DEFAULT_CELLS", "GrainBoundaries", "GB_RULES", "GB_COMPENSATIONS",
           "DEFAULT_GB_THRESHOLD", "INTERFACE_RULES", "GRAIN_LATTICES", "resolve_grain_lattice",
           "as_grain_boundaries", "check_interface_rule", "check_flag"]

GB_RULES = ("mean", "min", "max")
GB_COMPENSATIONS = ("auto", "balance", "affine", "energy", "none")
#: How a polycrystal is put on lattices: one rotated lattice per grain (``lattice.grains``) or one
#: unrotated lattice with per-grain direction springs (``lattice.global_grains``).
GRAIN_LATTICES = ("auto", "rotated", "global")
#: Overlap threshold in particle radii (Chen 2015, Sec. 3.3.4).
DEFAULT_GB_THRESHOLD = 1.2
#: Conventional cells along the first box edge when ``cells`` is not given (heterogeneous scenes).
DEFAULT_CELLS = 32
#: Rules for the spring of a bond between two phases on one global lattice (``lattice.interfaces``).
INTERFACE_RULES = ("series", "particle", "arithmetic", "harmonic")


def check_flag(value, name: str) -> bool:
    """``value`` must be True or False (not 0, 1, "no" or None, which would be taken by truthiness)."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"`{name}` must be True or False; got {type(value).__name__} {value!r}.")
    return bool(value)


def _choice(value, name: str, options: tuple) -> str:
    if not isinstance(value, str) or value not in options:
        raise InputError(f"`{name}` must be one of {', '.join(map(repr, options))}; got {value!r}.")
    return value


@dataclass(frozen=True, slots=True)
class GrainBoundaries:
    """Grain-boundary options of a polycrystal build (``lattice.grains`` explains each one).

    Parameters
    ----------
    threshold : float
        Overlap distance in particle radii ``R = r_nn / 2``, in (0, 2); default 1.2 (Sec. 3.3.4).
    rule : {'mean', 'min', 'max'}
        Spring of a bond across a boundary from the two grains' springs (Fig. 3.3.6).
    compensation : {'auto', 'balance', 'affine', 'energy', 'none'}
        Boundary compensation (``docs/design/grain_boundaries.md`` item 6); 'auto' picks by the crystal.
    fill_gaps : bool or None
        Refill the gaps overlap resolution leaves; None: on in 2D, off in 3D.
    lattice : {'auto', 'rotated', 'global'}
        'rotated': one rotated lattice per grain, boundaries by overlap resolution (Chen 2015, Secs.
        3.3-3.5; ``lattice.grains``). 'global': one unrotated 3D lattice, each grain's rotated
        crystal in per-direction springs (``lattice.global_grains``; needs bcc with 4 shells or fcc
        with 3). ``threshold``, ``rule`` and ``fill_gaps`` are overlap options and must keep their
        defaults there; ``compensation`` is 'auto', 'balance' or 'none'. 'auto' (default,
        :func:`resolve_grain_lattice`): 'global' where it applies (3D, a cubic or isotropic crystal,
        'bcc' or 'fcc' with the default shells, overlap options at their defaults; whatever
        ``cells``, so that a resolution study stays on one kind of lattice), because only there do
        the elastic constants stay inside the Hashin-Shtrikman bounds at practical resolutions (Fe,
        40 grains: G within 0.8 % of the continuum at 16 cells, where the rotated lattices are 3.4 %
        low and below the HS lower bound up to 48 cells); 'rotated' elsewhere. Strength runs that
        calibrate a ``TensileStrength`` per grain or give per-direction thresholds need 'rotated'
        (the grains' own bond directions).
    """

    threshold: float = DEFAULT_GB_THRESHOLD
    rule: str = "mean"
    compensation: str = "auto"
    fill_gaps: bool | None = None
    lattice: str = "auto"

    def __post_init__(self) -> None:
        thr = self.threshold
        if isinstance(thr, bool) or not isinstance(thr, numbers.Real):
            raise TypeError(f"`threshold` must be a real number of particle radii; got {thr!r}.")
        if not 0.0 < float(thr) < 2.0:
            raise InputError(
                f"`threshold` must lie in (0, 2) particle radii; got {thr}. At 2 R or more, first "
                "neighbours inside a grain would count as overlapping."
            )
        object.__setattr__(self, "threshold", float(thr))
        _choice(self.rule, "rule", GB_RULES)
        _choice(self.compensation, "compensation", GB_COMPENSATIONS)
        if self.fill_gaps is not None and not isinstance(self.fill_gaps, (bool, np.bool_)):
            raise TypeError(f"`fill_gaps` must be True, False or None (default: on in 2D, off in 3D); "
                            f"got {self.fill_gaps!r}.")
        _choice(self.lattice, "lattice", GRAIN_LATTICES)
        if self.lattice == "global":
            changed = [f"{name}={getattr(self, name)!r}" for name, default in
                       (("threshold", DEFAULT_GB_THRESHOLD), ("rule", "mean"), ("fill_gaps", None))
                       if getattr(self, name) != default]
            if changed:
                raise InputError(
                    f"{', '.join(changed)} do(es) not apply to lattice='global' (there is no overlap to resolve: "
                    "every grain shares one lattice and a bond across a boundary takes the mean of its two grains' "
                    "springs); drop it, or use lattice='rotated'."
                )
            if self.compensation not in ("auto", "balance", "none"):
                raise InputError(f"`compensation` must be 'auto', 'balance' or 'none' with lattice='global'; "
                                 f"got {self.compensation!r}.")


def as_grain_boundaries(value) -> GrainBoundaries:
    """``GrainBoundaries`` from None (defaults), an instance, or a mapping of its fields."""
    if value is None:
        return GrainBoundaries()
    if isinstance(value, GrainBoundaries):
        return value
    if isinstance(value, dict):
        valid = [f.name for f in fields(GrainBoundaries)]
        unknown = [k for k in value if k not in valid]
        if unknown:
            hints = [f" (did you mean {m[0]!r}?)" if (m := get_close_matches(str(k), valid, 1)) else ""
                     for k in unknown]
            raise InputError(
                "unknown grain-boundary option(s) " + ", ".join(f"{k!r}{h}" for k, h in zip(unknown, hints))
                + f"; valid: {', '.join(valid)}."
            )
        return GrainBoundaries(**value)
    raise TypeError(f"`boundaries` must be a lattice.GrainBoundaries, a dict of its fields or None; "
                    f"got {type(value).__name__}.")


def resolve_grain_lattice(opts: GrainBoundaries, scene, structure, shells) -> str:
    """'rotated' or 'global' for ``opts.lattice`` (the rule of 'auto' in :class:`GrainBoundaries`).

    The choice does not depend on ``cells``, so that every resolution of a study is the same kind of
    lattice (a box of too few cells for the global lattice's bonds is refused by its build).
    """
    if opts.lattice != "auto":
        return opts.lattice
    overlap_defaults = (opts.threshold == DEFAULT_GB_THRESHOLD and opts.rule == "mean" and opts.fill_gaps is None
                        and opts.compensation in ("auto", "balance", "none"))
    need = DIRECTION_SHELLS.get(structure) if isinstance(structure, str) else None
    crystal = getattr(scene, "crystal", None)
    crystals = [crystal] if crystal is not None else [p.material for p in scene.phases]
    if (scene.dim != 3 or need is None or shells not in (None, need) or not overlap_defaults
            or any(getattr(c, "symmetry", None) not in ("cubic", "isotropic") for c in crystals)):
        return "rotated"
    return "global"


def check_interface_rule(rule) -> str:
    return _choice(rule, "interface", INTERFACE_RULES)


def resolve_cells(scene: Scene, cells, default: int = DEFAULT_CELLS) -> int:
    """The resolution: ``cells`` checked (a positive integer), or the scene's default."""
    if cells is None:
        return 1 if isinstance(scene, Homogeneous) else default
    if isinstance(cells, bool) or not isinstance(cells, (int, np.integer)):
        raise TypeError(f"`cells` must be a positive integer; got {type(cells).__name__} {cells!r}.")
    if cells < 1:
        raise InputError(f"`cells` must be >= 1; got {cells}.")
    return int(cells)


def check_dimension(structure: str, shells, scene: Scene) -> Structure:
    """The structure, refused when its dimension is not the scene's."""
    st = get_structure(structure, shells)
    if st.dim != scene.dim:
        lat = "'sc', 'bcc', 'fcc'" if scene.dim == 3 else "'hex', 'square'"
        raise InputError(f"`structure` {structure!r} is a {st.dim}D lattice but the scene is {scene.dim}D; use one of "
                         f"{lat}.")
    return st
