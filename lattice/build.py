"""``discretize(scene, structure, cells)``: the one entry point from a scene to a ``ParticleModel``.

Every build is a sequence of named steps on one intermediate bond graph (``lattice.graph``;
the shared steps are in ``lattice.steps``)::

    sites -> phases -> bonds -> parameters -> interface or grain-boundary rule
          -> connectivity -> model

The scene type and the lattice mode choose the builder, through one registry (:data:`BUILDERS`,
keyed by ``(scene type, mode)``; :func:`builder_for`):

=======================  =========  ======================================================
scene                    mode       builder
=======================  =========  ======================================================
any ``rve`` scene        lattice    ``lattice.one_lattice.build_lattice``: one global lattice
                                    (homogeneous blocks, laminates, voxel images, spheres)
polycrystal              rotated    ``lattice.grains.build_rotated_grains``: one rotated
                                    lattice per grain
polycrystal              global     ``lattice.global_grains.build_global_grains``: one unrotated
                                    lattice with per-grain direction springs
=======================  =========  ======================================================

A polycrystal's mode is ``boundaries.lattice`` ('auto': ``lattice.options.resolve_grain_lattice``);
a polycrystal of one grain (unless 'global' is asked for) is its rotated crystal, built on the
crystal's own lattice (mode 'lattice'). Every builder has the signature
``builder(scene, structure, cells, shells, options, max_memory, check_stability)``, where
``options`` is the interface rule (mode 'lattice') or the ``GrainBoundaries``. Every model gets
the scene's bounds (``model.bounds``).

Options that do not apply to a scene are refused: ``interface`` on a homogeneous block or a
polycrystal, ``boundaries`` (``lattice.GrainBoundaries``) on anything but a polycrystal.
"""

from __future__ import annotations

from dataclasses import replace

from rve.errors import InputError
from rve.polycrystal import Polycrystal
from rve.scene import Homogeneous, Scene

from .global_grains import build_global_grains
from .grains import build_rotated_grains
from .model import ParticleModel
from .one_lattice import (
    build_lattice,
)
from .options import (
    GrainBoundaries,
    as_grain_boundaries,
    check_flag,
    check_interface_rule,
    resolve_grain_lattice,
)
from .references import model_bounds

__all__ = ["discretize", "discretize_grains", "discretize_global_grains", "BUILDERS", "builder_for"]

#: The builder of each (scene type, lattice mode); :func:`builder_for` looks a scene up by its MRO.
BUILDERS = {
    (Scene, "lattice"): build_lattice,
    (Polycrystal, "rotated"): build_rotated_grains,
    (Polycrystal, "global"): build_global_grains,
}


def builder_for(scene: Scene, mode: str):
    """The registered builder of ``scene`` (its type or the nearest base type) in lattice ``mode``."""
    for cls in type(scene).__mro__:
        builder = BUILDERS.get((cls, mode))
        if builder is not None:
            return builder
    modes = sorted({m for (cls, m) in BUILDERS if isinstance(scene, cls)})
    raise InputError(f"lattice mode {mode!r} does not apply to a {type(scene).__name__} scene; "
                     f"it can be built in mode(s) {', '.join(map(repr, modes))}.")


def discretize(scene: Scene, structure: str = "bcc", cells: int | None = None, *, shells: int | None = None,
               interface: str | None = None, boundaries=None, max_memory: float | None = None,
               check_stability: bool = True) -> ParticleModel:
    """Build the particle model of ``scene`` on a ``structure`` lattice with ``cells`` cells per box edge.

    Parameters
    ----------
    scene : a scene from ``rve`` (homogeneous, laminate, voxels, spheres, polycrystal).
    structure : 'sc', 'bcc', 'fcc' (3D scenes) or 'hex', 'square' (2D scenes).
    cells : conventional lattice cells along the box edge (along the stacking normal for a
        laminate, along x for a voxel image and a polycrystal). Default: 1 for a homogeneous scene
        (its smallest periodic cell), 32 otherwise.
    shells : neighbour shells (default 2 in 3D and on 'square', 1 on 'hex').
    interface : scenes on one global lattice with several phases: 'series' (default),
        'arithmetic' or 'harmonic' (``lattice.interfaces``). Refused for homogeneous scenes and
        polycrystals.
    boundaries : polycrystals only: a ``lattice.GrainBoundaries`` (or a dict of its fields:
        ``threshold``, ``rule``, ``compensation``, ``fill_gaps``, ``lattice``); see ``lattice.grains``.
        ``{"lattice": "global"}`` puts a 3D polycrystal on one unrotated lattice with per-grain
        direction springs (``lattice.global_grains``; ``shells`` then defaults to 4 for bcc, 3 for fcc).
    max_memory : refuse models estimated above this many bytes (default: available memory).
    check_stability : passed to ``calibrate``.

    Raises
    ------
    InputError (ValueError)
        Unknown structure or rule, an option that does not apply to the scene, a lattice of the
        wrong dimension, ``cells`` too small for the shells along a heterogeneous axis, a phase
        orientation the global lattice cannot carry.
    ModelTooLargeError
        The memory estimate exceeds ``max_memory`` (checked before any heavy work).
    lattice.calibration.CalibrationError
        A phase cannot be represented on (or is unstable on) this lattice.
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"`scene` must be a scene from rve (e.g. rve.homogeneous); got {type(scene).__name__}.")
    check_flag(check_stability, "check_stability")
    scene_built, mode, options = _resolve(scene, structure, shells, interface, boundaries)
    model = builder_for(scene_built, mode)(scene_built, structure, cells, shells, options, max_memory, check_stability)
    return replace(model, bounds=model_bounds(scene, model))


def _resolve(scene: Scene, structure, shells, interface, boundaries) -> tuple:
    """(scene to build, lattice mode, builder options) of a ``discretize`` call; refuses options
    that do not apply to the scene."""
    if isinstance(scene, Polycrystal):
        if interface is not None:
            raise InputError("`interface` applies to bonds between phases on one global lattice; a polycrystal's "
                             "boundaries take `boundaries=lattice.GrainBoundaries(rule=...)` instead.")
        opts = as_grain_boundaries(boundaries)
        if scene.n_grains == 1 and opts.lattice != "global":
            # One grain is its rotated crystal: the crystal's own lattice, without the seam a rotated
            # lattice has against its own periodic image (which made it 7 % off in C and break at 40-85 %
            # of a calibrated sigma_t).
            return _single_crystal(scene), "lattice", "series"
        return scene, *_grain_mode(scene, structure, shells, opts)
    if boundaries is not None:
        raise InputError(
            f"`boundaries` (grain-boundary options) applies only to polycrystals (rve.polycrystal); this is a "
            f"{scene.kind} scene."
        )
    if interface is not None and isinstance(scene, Homogeneous):
        raise InputError("`interface` does not apply to a homogeneous scene (it has no interface); drop it.")
    return scene, "lattice", check_interface_rule("series" if interface is None else interface)


def _grain_mode(scene: Polycrystal, structure, shells, opts: GrainBoundaries) -> tuple:
    """('rotated' or 'global', the options with that lattice) of a polycrystal."""
    mode = resolve_grain_lattice(opts, scene, structure, shells)
    return mode, replace(opts, lattice=mode)


def _single_crystal(scene: Polycrystal) -> Homogeneous:
    """The homogeneous scene of a one-grain polycrystal (its crystal, turned by the grain's rotation)."""
    phase = scene.phases[0]
    return Homogeneous(box=scene.box, phases=(phase,), dim=scene.dim, plane=scene.plane)


def discretize_grains(scene, structure: str = "bcc", cells: int | None = None, *, shells: int | None = None,
                      boundaries: GrainBoundaries | None = None, max_memory: float | None = None,
                      check_stability: bool = True) -> ParticleModel:
    """Particle model of a polycrystal with one rotated lattice per grain (``lattice.grains``).

    Usually called through ``lattice.discretize(polycrystal, ...)``.

    Parameters
    ----------
    scene : rve.polycrystal.Polycrystal
        The polycrystal (one phase per grain; one crystal, or several when ``scene.crystal`` is
        None, each grain then calibrated to its own phase's crystal).
    structure : {'sc', 'bcc', 'fcc', 'hex', 'square'}
        Lattice of every grain; its dimension must match the scene's.
    cells : int, optional
        Conventional cells along the first box edge (default 32); ``a = box[0] / (cells * edge)``.
    shells : int, optional
        Neighbour shells (default of the structure). The hexagonal fourth shell (two chiral
        volumetric cells) is not supported.
    boundaries : lattice.GrainBoundaries, optional
        The grain-boundary options (``threshold``, ``rule``, ``compensation``, ``fill_gaps``,
        ``lattice``: each explained on ``GrainBoundaries``); ``lattice='global'`` (or 'auto' where
        it applies) hands the call to ``lattice.global_grains``.
    max_memory : float, optional
        Refuse models estimated above this many bytes (default: available memory).
    check_stability : bool
        Passed to ``calibrate``.

    Returns
    -------
    ParticleModel
        Off-lattice model (no ``embedding``); ``phase`` is the grain of each particle, ``kind``
        marks grain-boundary bonds; ``report`` (a ``RotatedGrainsReport``; a ``GlobalGrainsReport``
        on the global lattice) holds the diagnostics (``gb_mask``, ``irregular_mask``,
        ``overlap_pairs``, ``removed_overlaps``, ``gap_sites_added``, ``empty_grains``,
        ``grain_size_spacings``, the balance's Newton record ...).

    Raises
    ------
    InputError (ValueError)
        Wrong dimension, a box shorter than twice the bond cutoff, an unsupported shell count.
    ModelTooLargeError
        The memory estimate exceeds ``max_memory``.
    lattice.calibration.CalibrationError
        The crystal cannot be represented on (or is unstable on) the lattice.
    lattice.gb_balance.BalanceError
        The boundary springs cannot be balanced (e.g. nearly incompressible grains).

    Warns
    -----
    UserWarning
        Grains smaller than about three lattice spacings, grains without particles, floating
        clusters removed.
    lattice.gb_balance.BoundaryBalanceWarning (a UserWarning)
        After 'balance' / 'affine', when the balanced model still relaxes more than ``RELAXATION_WARN``
        (1 %) of the hydrostatic energy (the share is ``info['gb_balance']['hydrostatic_relaxation']``).
    """
    if not isinstance(scene, Polycrystal):
        raise TypeError(f"`scene` must be a polycrystal (rve.polycrystal); got {type(scene).__name__}.")
    mode, opts = _grain_mode(scene, structure, shells, as_grain_boundaries(boundaries))
    return builder_for(scene, mode)(scene, structure, cells, shells, opts, max_memory, check_stability)


def discretize_global_grains(scene, structure: str = "bcc", cells: int | None = None, *, shells: int | None = None,
                             boundaries=None, max_memory: float | None = None,
                             check_stability: bool = True) -> ParticleModel:
    """Particle model of a 3D polycrystal on one global lattice (``lattice.global_grains``).

    Usually called through ``lattice.discretize(poly, "bcc", cells, boundaries={"lattice": "global"})``;
    ``shells`` defaults to 4 for bcc and 3 for fcc. Returns an on-lattice model (``embedding``
    set, so the FFT preconditioner and the direct solver apply) whose ``phase`` is the grain of
    each particle; ``report`` is a ``GlobalGrainsReport`` (``info['gb_method']`` is 'global lattice').

    Raises
    ------
    InputError
        A 2D scene, a structure or shell count whose directions cannot carry a rotated crystal, a
        box of too few cells, overlap options (``threshold``, ``rule``, ``fill_gaps``).
    lattice.calibration.CalibrationError
        A crystal whose rotated stiffness cannot be represented (not cubic or isotropic) or is unstable.
    lattice.gb_balance.BalanceError
        ``compensation='balance'`` where some boundary spring is not positive.
    """
    if not isinstance(scene, Polycrystal):
        raise TypeError(f"`scene` must be a polycrystal (rve.polycrystal); got {type(scene).__name__}.")
    opts = as_grain_boundaries(boundaries)
    if opts.lattice != "global":
        opts = replace(opts, lattice="global")
    return build_global_grains(scene, structure, cells, shells, opts, max_memory, check_stability)
