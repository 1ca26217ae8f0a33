"""``discretize(scene, structure, cells)``: the one entry point from a scene to a ``ParticleModel``.

The build is a sequence of named steps on one intermediate bond graph (``lattice.graph``)::

    sites -> phases -> bonds -> parameters -> interface or grain-boundary rule
          -> connectivity -> model

The scene type chooses the first steps. Scenes on **one global lattice** (homogeneous blocks,
laminates, voxel images, sphere composites; this module): the lattice's sites fill the scene's
periodic box (:func:`lattice_plan` picks the grid per scene type), each site takes the phase at its
position (voids remove it), every bond of the neighbour shells is built with its periodic image
shift, the bonds take their phases' calibrated parameters, and bonds between phases get an
*interface rule* (``lattice.interfaces``: ``"series"`` by default). **Polycrystals** get one
rotated lattice per grain (``lattice.grains``), or with ``boundaries={"lattice": "global"}`` one
unrotated lattice with per-grain direction springs (``lattice.global_grains``). Both end with the shared connectivity step
(particles in clusters that do not wrap around the box carry no load and are removed, counted in
``model.report.removed_floating``) and the model step.

Options that do not apply to a scene are refused: ``interface`` on a homogeneous block or a
polycrystal, ``boundaries`` (``lattice.GrainBoundaries``) on anything but a polycrystal.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, replace
from functools import singledispatch

import numpy as np

from rve.composite import Spheres
from rve.errors import InputError
from rve.polycrystal import Polycrystal
from rve.scene import Homogeneous, Laminate, Scene

from .calibration import BondParameters, calibrate
from .graph import BondGraph, assemble, remove_floating
from .interfaces import RULES, InterfaceContext
from .memory import ModelTooLargeError, check_memory, estimate_memory
from .model import BOND_BULK, BOND_INTERFACE, LatticeEmbedding, ParticleModel
from .references import model_bounds
from .grains import discretize_grains
from .options import (INTERFACE_RULES, as_grain_boundaries, check_dimension, check_flag, check_interface_rule,
                      resolve_cells)
from .report import BuildReport, InterfaceReport
from .structures import Structure, get_structure

__all__ = ["discretize", "estimate_memory", "perfect_lattice", "lattice_plan", "lattice_graph", "ModelTooLargeError",
           "INTERFACE_RULES", "MIN_SPHERE_CELLS", "MAX_BOX_STRETCH", "BoxStretchWarning"]

#: Spheres whose diameter spans fewer lattice cells than this trigger a warning.
MIN_SPHERE_CELLS = 4.0
#: A scene box that is not a whole number of cells along a heterogeneous axis is mapped onto the
#: model's box; a relative change of an edge above this triggers a ``BoxStretchWarning``.
MAX_BOX_STRETCH = 0.01


class BoxStretchWarning(UserWarning):
    """The scene was mapped onto a model box of other proportions (a box that is not a whole
    number of lattice cells along some axis): its geometry is stretched by the amount stated."""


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
    lattice.CalibrationError
        A phase cannot be represented on (or is unstable on) this lattice.
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"`scene` must be a scene from rve (e.g. rve.homogeneous); got {type(scene).__name__}.")
    check_flag(check_stability, "check_stability")
    if isinstance(scene, Polycrystal):
        if interface is not None:
            raise InputError("`interface` applies to bonds between phases on one global lattice; a polycrystal's "
                             "boundaries take `boundaries=lattice.GrainBoundaries(rule=...)` instead.")
        opts = as_grain_boundaries(boundaries)
        if scene.n_grains == 1 and opts.lattice != "global":
            # One grain is its rotated crystal: the crystal's own lattice, without the seam a rotated
            # lattice has against its own periodic image (which made it 7 % off in C and break at 40-85 %
            # of a calibrated sigma_t).
            model = _discretize_lattice(_single_crystal(scene), check_dimension(structure, shells, scene),
                                        resolve_cells(scene, cells), "series", max_memory, check_stability)
        else:
            model = discretize_grains(scene, structure, cells, shells=shells, boundaries=opts, max_memory=max_memory,
                                      check_stability=check_stability)
        return replace(model, bounds=model_bounds(scene, model))
    if boundaries is not None:
        raise InputError(
            f"`boundaries` (grain-boundary options) applies only to polycrystals (rve.polycrystal); this is a "
            f"{scene.kind} scene."
        )
    if interface is not None and isinstance(scene, Homogeneous):
        raise InputError("`interface` does not apply to a homogeneous scene (it has no interface); drop it.")
    rule = check_interface_rule("series" if interface is None else interface)
    model = _discretize_lattice(scene, check_dimension(structure, shells, scene), resolve_cells(scene, cells), rule,
                                max_memory, check_stability)
    return replace(model, bounds=model_bounds(scene, model))


def _single_crystal(scene: Polycrystal) -> Homogeneous:
    """The homogeneous scene of a one-grain polycrystal (its crystal, turned by the grain's rotation)."""
    phase = scene.phases[0]
    return Homogeneous(box=scene.box, phases=(phase,), dim=scene.dim, plane=scene.plane)


# -- step 0: the plan (grid, spacing, lattice frame) per scene type ---------------------------------


@dataclass(frozen=True, eq=False)
class LatticePlan:
    """Grid of conventional cells, cell edge ``a`` [m], lattice -> sample rotation, and the axes
    along which the scene is heterogeneous (they need room for the bonds)."""

    grid: np.ndarray
    spacing: float
    rotation: np.ndarray
    hetero: np.ndarray


def _first_oriented(scene) -> np.ndarray:
    oriented = [p for p in scene.phases if p is not None and p.material.symmetry != "isotropic"]
    return (oriented or [p for p in scene.phases if p is not None])[0].rotation


@singledispatch
def lattice_plan(scene: Scene, st: Structure, ncell: int) -> LatticePlan:
    """Voxel images and sphere composites: an axis-aligned lattice, ``ncell`` cells along x (the
    other axes get the nearest whole number of cells, which changes each edge, ``|model / scene - 1|``,
    least; ``_warn_stretched`` says by how much)."""
    edge = np.diag(st.cell)
    a = float(scene.box[0] / (ncell * edge[0]))
    grid = np.maximum(1, np.round(scene.box / (a * edge)).astype(np.int64))
    return LatticePlan(grid, a, np.eye(st.dim), np.ones(st.dim, dtype=bool))


@lattice_plan.register
def _(scene: Homogeneous, st: Structure, ncell: int) -> LatticePlan:
    """A homogeneous block: ``ncell`` cells per axis, the lattice turned with the material."""
    edge = np.diag(st.cell)
    return LatticePlan(np.full(st.dim, ncell, dtype=np.int64), float(scene.box[0] / (ncell * edge[0])),
                       _first_oriented(scene), np.zeros(st.dim, dtype=bool))


@lattice_plan.register
def _(scene: Laminate, st: Structure, ncell: int) -> LatticePlan:
    """A laminate: one column of cells along the normal, turned with the first anisotropic ply (the
    other plies must differ from it by lattice symmetries, e.g. multiples of 90 degrees)."""
    edge = np.diag(st.cell)
    grid = np.ones(st.dim, dtype=np.int64)
    grid[scene.normal] = ncell
    hetero = np.zeros(st.dim, dtype=bool)
    hetero[scene.normal] = True
    return LatticePlan(grid, float(scene.box[scene.normal] / (ncell * edge[scene.normal])), _first_oriented(scene), hetero)


def _check_plan(plan: LatticePlan, st: Structure, ncell: int) -> None:
    edge = np.diag(st.cell)
    too_small = plan.hetero & (plan.grid * edge < 2 * st.max_bond_length - 1e-12)
    if np.any(too_small):
        need = int(np.ceil(2 * st.max_bond_length / edge[too_small].min()))
        raise InputError(
            f"`cells` = {ncell} is too small for {st.n_shells} neighbour shell(s) (`shells` = {st.n_shells}) of "
            f"{st.name!r}: bonds reach "
            f"{st.max_bond_length:.3g} cells, so each heterogeneous box edge needs at least {need} cells "
            f"(got {plan.grid.tolist()}). Increase `cells` or lower `shells`."
        )


def _warn_unresolved(scene: Scene, plan: LatticePlan, ncell: int) -> None:
    if isinstance(scene, Spheres):
        cells_per_diameter = 2.0 * float(scene.radii.min()) / plan.spacing
        if cells_per_diameter < MIN_SPHERE_CELLS:
            warnings.warn(
                f"the smallest sphere spans only {cells_per_diameter:.1f} lattice cells across (cells = {ncell}): "
                f"its shape and volume fraction are poorly resolved. Use at least {MIN_SPHERE_CELLS:g} cells per "
                f"diameter (cells >= {math.ceil(MIN_SPHERE_CELLS * ncell / cells_per_diameter)}).",
                UserWarning, stacklevel=4,
            )


def _box_stretch(scene: Scene, st: Structure, plan: LatticePlan) -> np.ndarray:
    """Per axis: the model box over the scene box, minus 1, on the heterogeneous axes (0 elsewhere:
    a homogeneous direction has no geometry to distort)."""
    model_box = plan.grid * np.diag(st.cell) * plan.spacing
    return np.where(plan.hetero, model_box / scene.box - 1.0, 0.0)


def _warn_stretched(scene: Scene, st: Structure, plan: LatticePlan, ncell: int) -> None:
    """Warn (at the user's call) when the scene is mapped onto a box of other proportions; the
    remedies are the nearest ``cells`` that fit better and the box that fits exactly."""
    stretch = _box_stretch(scene, st, plan)
    worst = float(np.abs(stretch).max())
    if worst <= MAX_BOX_STRETCH:
        return
    edge = np.diag(st.cell)
    parts = [f"{abs(e) * 100:.2f} % {'longer' if e > 0 else 'shorter'} along {'xyz'[i]} "
             f"({scene.box[i] / (plan.spacing * edge[i]):.2f} cells in the scene, {plan.grid[i]} in the model)"
             for i, e in enumerate(stretch) if abs(e) > MAX_BOX_STRETCH]
    better = []
    for direction in (-1, 1):
        for c in range(ncell + direction, ncell // 2 if direction < 0 else 2 * ncell + 9, direction):
            s = float(np.abs(_box_stretch(scene, st, lattice_plan(scene, st, c))).max())
            if s <= MAX_BOX_STRETCH:
                better.append(f"cells={c} ({s * 100:.2f} %)")
                break
    fit = " x ".join(f"{v:.4g}" for v in plan.grid * edge * plan.spacing)
    remedy = (f"use {' or '.join(better)}, or " if better else "use ") + f"a box of {fit} m (whole cells)"
    warnings.warn(
        f"the scene box is not a whole number of {st.name} cells: with cells = {ncell} the model box is "
        + "; ".join(parts) + ". The scene is stretched onto the model box (report.interface.box_scale), which "
        "distorts its geometry, and per-volume results refer to the model's box (model.volume). To stay within "
        f"{MAX_BOX_STRETCH * 100:g} %, {remedy}.",
        BoxStretchWarning, stacklevel=4,
    )


# -- steps 1-3: sites, phases, bonds -----------------------------------------------------------------


def _lattice_bonds(st: Structure, grid):
    """Sites and bonds of a full periodic lattice of ``grid`` conventional cells.

    Returns fractional site coordinates (cell units, cell-major / basis-minor order) and one bond
    per site and direction group: (i, j, group, shift), plus the direction-group vectors in
    half-units.
    """
    d = st.dim
    edge = np.diag(st.cell)
    cidx = np.stack(np.meshgrid(*[np.arange(g) for g in grid], indexing="ij"), axis=-1).reshape(-1, d)
    frac = (cidx[:, None, :] + st.basis[None, :, :]).reshape(-1, d)
    h = np.rint(2 * frac).astype(np.int64)
    lookup = -np.ones(tuple(2 * grid), dtype=np.int64)
    lookup[tuple(h.T)] = np.arange(len(h))
    hv = np.rint(2 * st.vectors[st.half] / edge).astype(np.int64)  # (G, d) half-units
    G = st.n_groups
    ht = h[:, None, :] + hv[None, :, :]
    q = np.floor_divide(ht, 2 * grid)
    hw = ht - q * 2 * grid
    j = lookup[tuple(hw.reshape(-1, d).T)]
    i = np.repeat(np.arange(len(h)), G)
    g = np.tile(np.arange(G), len(h))
    return frac, i, j, g, q.reshape(-1, d), hv


def lattice_graph(st: Structure, grid, spacing: float, offset: float = 0.0) -> BondGraph:
    """Sites and bonds step: every site and bond of the periodic lattice (lattice frame).

    ``offset`` shifts the sites by that fraction of a cell (so that no particle sits on a phase
    boundary that coincides with a cell face).
    """
    grid = np.asarray(grid, dtype=np.int64)
    edge = np.diag(st.cell)
    frac, bi, bj, bg, bs, hv = _lattice_bonds(st, grid)
    n = len(frac)
    return BondGraph(
        box=grid * edge * spacing, positions=(frac + offset) * edge * spacing, phase=np.zeros(n, dtype=np.int64),
        i=bi, j=bj, shifts=bs, vectors=(hv[bg] / 2.0) * edge * spacing, group=bg, vcell=st.vcell[st.half][bg],
        site=np.arange(n),
    )


def _assign_phases(graph: BondGraph, scene: Scene, scale: np.ndarray) -> tuple:
    """Phases step: each site takes the phase at its position; void sites are removed.

    Returns the void phase indices and the discrete phase fractions (over all sites).
    """
    n_sites = graph.n_particles
    if not isinstance(scene, Homogeneous):
        graph.phase = np.asarray(scene.phase_at(graph.positions * scale), dtype=np.int64)
    voids = tuple(i for i, p in enumerate(scene.phases) if p is None)
    solid = graph.phase >= 0
    if voids:
        solid &= ~np.isin(graph.phase, voids)
    fractions = np.bincount(graph.phase[solid], minlength=len(scene.phases)) / n_sites
    if not solid.all():
        graph.keep_particles(solid)
    return voids, fractions


# -- steps 4-5: parameters and the interface rule ---------------------------------------------------------


def _lattice_group_map(st, R_rel: np.ndarray, material) -> np.ndarray | None:
    """perm[g_lattice] = crystal-frame group seen by a phase whose crystal frame is R_rel from the lattice's."""
    if material.symmetry == "isotropic" or np.allclose(R_rel, np.eye(st.dim), atol=1e-12):
        return np.arange(st.n_groups)
    reps = st.vectors[st.half]
    n = reps / np.linalg.norm(reps, axis=1)[:, None]
    perm = st.group_of_directions(n @ R_rel)  # rows: R_rel^T n
    return None if np.any(perm < 0) else perm


@dataclass(frozen=True, eq=False)
class PhaseParameters:
    """Per phase: calibrated parameters, their per-lattice-group springs and weights, group maps."""

    params: tuple
    Kp: np.ndarray
    Tp: np.ndarray
    perms: np.ndarray


def calibrate_phases(scene: Scene, st: Structure, plan: LatticePlan, check_stability: bool) -> PhaseParameters:
    """Calibrate every phase once (lattice frame) and map its groups onto the global lattice's."""
    G, d = st.n_groups, st.dim
    n_ph = len(scene.phases)
    Kp, Tp = np.zeros((n_ph, G)), np.zeros((n_ph, G))
    perms = np.zeros((n_ph, G), dtype=np.int64)
    params = [None] * n_ph
    cache: dict = {}
    for p, ph in enumerate(scene.phases):
        if ph is None:
            continue
        key = (ph.material, scene.plane)
        if key not in cache:
            cache[key] = calibrate(ph.material, st.name, shells=st.n_shells, spacing=plan.spacing, plane=scene.plane,
                                   thickness=1.0, check_stability=check_stability)
        bp = cache[key]
        R_rel = plan.rotation.T @ (ph.rotation if ph.rotation.shape[0] == d else ph.rotation[:d, :d])
        perm = _lattice_group_map(st, R_rel, ph.material)
        if perm is None:
            raise InputError(
                f"phase {p} ({ph.name or ph.material!r}) is rotated by a rotation that is not a symmetry of the "
                f"{st.name} lattice, so it cannot share one global lattice with the other phases. Laminate "
                "plies on one column of cells must differ from the first ply by multiples of 90 degrees "
                "(e.g. 0/90 or +45/-45, not 0/45); "
                "rotate the material instead (e.g. an Anisotropic stiffness in the sample frame) if the "
                "lattice can represent it, or use an orientation the lattice carries."
            )
        Kp[p], Tp[p], perms[p], params[p] = bp.k[perm], bp.tau[perm], perm, bp
    return PhaseParameters(tuple(params), Kp, Tp, perms)


def _bulk_parameters(graph: BondGraph, phases: PhaseParameters) -> None:
    """Parameters step: each bond takes its end phases' parameters (end 0's spring)."""
    pi, pj, g = graph.phase[graph.i], graph.phase[graph.j], graph.group
    graph.k = phases.Kp[pi, g].copy()
    graph.tau = np.stack([phases.Tp[pi, g], phases.Tp[pj, g]], axis=1)
    graph.w = np.ones_like(graph.tau)
    graph.end_groups = np.stack([phases.perms[pi, g], phases.perms[pj, g]], axis=1)


def _apply_interface_rule(graph: BondGraph, ctx: InterfaceContext, rule: str, homogeneous: bool) -> tuple[int, int]:
    """Interface step: mark bonds between phases (or through a third one), apply the rule, drop
    bonds left without any stiffness (through a void). Returns (interface bonds, removed)."""
    pi = graph.phase[graph.i]
    if homogeneous:
        iface = np.zeros(graph.n_bonds, dtype=bool)
    else:
        mid_phase = ctx.phase_at(graph.positions[graph.i] + 0.5 * graph.vectors)
        iface = (pi != graph.phase[graph.j]) | (mid_phase != pi)
    graph.kind = np.where(iface, BOND_INTERFACE, BOND_BULK).astype(np.int8)
    ib = np.flatnonzero(iface)
    if ib.size == 0:
        return 0, 0
    RULES[rule](graph, ib, ctx)
    dead = (graph.k == 0.0) & np.all(graph.tau == 0.0, axis=1)
    removed = int(dead.sum())
    if removed:
        graph.keep_bonds(~dead)
    return ib.size - removed, removed


def _discretize_lattice(scene: Scene, st: Structure, ncell: int, rule: str, max_memory, check_stability) -> ParticleModel:
    """Scenes on one global lattice: the steps of the module docstring."""
    plan = lattice_plan(scene, st, ncell)
    _check_plan(plan, st, ncell)
    est = estimate_memory(st.name, plan.grid, st.n_shells)
    check_memory(est, max_memory, f"a {st.name} model with {plan.grid.tolist()} cells")
    _warn_unresolved(scene, plan, ncell)
    _warn_stretched(scene, st, plan, ncell)
    # sc/square: voxel centres; bcc/fcc/hex: quarter points (no site on a cell-face phase boundary)
    graph = lattice_graph(st, plan.grid, plan.spacing, offset=0.5 if st.n_basis == 1 else 0.25)
    n_sites = graph.n_particles
    scale = scene.box / graph.box
    voids, fractions = _assign_phases(graph, scene, scale)
    phases = calibrate_phases(scene, st, plan, check_stability)
    _bulk_parameters(graph, phases)
    ctx = InterfaceContext(scene, graph.box, scale, phases.Kp, phases.Tp, voids)
    n_iface, n_void_bonds = _apply_interface_rule(graph, ctx, rule, isinstance(scene, Homogeneous))
    complete = graph.n_particles == n_sites and n_void_bonds == 0
    component, pinned = remove_floating(graph, complete=complete, stacklevel=4)
    graph.rotation = plan.rotation
    weights = np.bincount(graph.phase, minlength=len(scene.phases)).astype(float)
    weights /= weights.sum()
    reference = BondParameters(st, weights @ phases.Kp, weights @ phases.Tp, plan.spacing, 1.0, "reference")
    report = BuildReport(
        structure=st.name, shells=st.n_shells, cells=ncell, spacing=plan.spacing, sites=n_sites,
        particles=graph.n_particles, bonds=graph.n_bonds, components=graph.counts["components"],
        removed_floating=graph.counts["removed_floating"], memory_estimate_bytes=est["bytes"],
        schemes=tuple(sorted({bp.scheme for bp in phases.params if bp is not None})),
        interface=InterfaceReport(rule=rule, interface_bonds=n_iface, void_bonds_removed=n_void_bonds,
                                  grid=tuple(int(g) for g in plan.grid), phase_fractions_discrete=tuple(fractions.tolist()),
                                  box_scale=tuple(scale.tolist())),
    )
    embedding = LatticeEmbedding(plan.grid, graph.site, plan.rotation, reference, n_sites)
    return assemble(graph, component, pinned, structure=st.name, shells=st.n_shells, spacing=plan.spacing,
                    n_vcells=st.n_vcells, plane=scene.plane, thickness=1.0, report=report, embedding=embedding)


def perfect_lattice(params: BondParameters, grid, rotation=None) -> ParticleModel:
    """A defect-free periodic lattice with uniform parameters (the FFT reference medium).

    ``grid`` : (d,) positive integers, conventional cells per axis; ``rotation`` : (d, d) proper
    rotation (lattice -> sample frame) or None. Checked before the lattice is built.
    """
    if not isinstance(params, BondParameters):
        raise TypeError(f"`params` must be lattice.BondParameters (from lattice.calibrate); got {type(params).__name__}.")
    st = params.structure
    d = st.dim
    counts = np.asarray(grid)
    if counts.dtype.kind not in "iu" or counts.shape != (d,) or np.any(counts < 1):
        raise InputError(f"`grid` must be {d} positive integers (cells per axis); got {grid!r}.")
    if rotation is not None:  # checked before the build (LatticeEmbedding refuses a non-rotation)
        LatticeEmbedding(counts, np.zeros(0, dtype=np.int64), rotation, None, 0)
    graph = lattice_graph(st, grid, params.spacing)
    n = graph.n_particles
    g = graph.group
    graph.k = params.k[g]
    graph.tau = np.stack([params.tau[g], params.tau[g]], axis=1)
    graph.w = np.ones_like(graph.tau)
    graph.rotation = np.eye(d) if rotation is None else np.asarray(rotation, float)
    grid = np.asarray(grid, dtype=np.int64)
    report = BuildReport(structure=st.name, shells=st.n_shells, cells=int(grid[0]), spacing=params.spacing, sites=n,
                         particles=n, bonds=graph.n_bonds, components=1, removed_floating=0, memory_estimate_bytes=0,
                         schemes=(params.scheme,))
    return assemble(graph, np.zeros(n, dtype=np.int64), np.zeros(1, dtype=np.int64), structure=st.name,
                    shells=st.n_shells, spacing=params.spacing, n_vcells=st.n_vcells, plane="strain",
                    thickness=params.thickness,
                    report=report, embedding=LatticeEmbedding(grid, np.arange(n), graph.rotation, params, n))
