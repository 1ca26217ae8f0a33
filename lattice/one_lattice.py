"""Scenes on one global lattice: homogeneous blocks, laminates, voxel images and sphere composites.

The build (:func:`build_lattice`, chosen by ``lattice.build.discretize``) is a sequence of named
steps on one intermediate bond graph (``lattice.graph``)::

    plan -> sites and bonds -> phases -> parameters -> interface rule -> connectivity -> model

The lattice's sites fill the scene's periodic box (:func:`lattice_plan` picks the grid per scene
type), each site takes the phase at its position (voids remove it), every bond of the neighbour
shells is built with its periodic image shift (``lattice.steps.lattice_graph``), the bonds take
their phases' calibrated parameters, and bonds between phases get an *interface rule*
(``lattice.interfaces``: ``"series"`` by default). Particles in clusters that do not wrap around
the box carry no load and are removed (``model.report.removed_floating``). The report is a
``lattice.report.LatticeReport``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from functools import singledispatch

import numpy as np

from rve.composite import Spheres
from rve.errors import InputError
from rve.scene import Homogeneous, Laminate, Scene

from .calibration import BondParameters, calibrate
from .graph import BondGraph, assemble, remove_floating
from .interfaces import RULES, InterfaceContext
from .memory import check_memory, estimate_memory
from .model import BOND_BULK, BOND_INTERFACE, LatticeEmbedding, ParticleModel
from .options import check_dimension, resolve_cells
from .report import InterfaceReport, LatticeReport
from .steps import PhaseParameters, bulk_parameters, lattice_graph, report_counts
from .structures import Structure

__all__ = ["build_lattice", "perfect_lattice", "lattice_plan", "LatticePlan", "calibrate_phases",
           "MIN_SPHERE_CELLS", "MAX_BOX_STRETCH", "BoxStretchWarning"]

#: Spheres whose diameter spans fewer lattice cells than this trigger a warning.
MIN_SPHERE_CELLS = 4.0
#: A scene box that is not a whole number of cells along a heterogeneous axis is mapped onto the
#: model's box; a relative change of an edge above this triggers a ``BoxStretchWarning``.
MAX_BOX_STRETCH = 0.01


class BoxStretchWarning(UserWarning):
    """The scene was mapped onto a model box of other proportions (a box that is not a whole
    number of lattice cells along some axis): its geometry is stretched by the amount stated."""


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
    spacing = float(scene.box[scene.normal] / (ncell * edge[scene.normal]))
    return LatticePlan(grid, spacing, _first_oriented(scene), hetero)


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
        + "; ".join(parts) + ". The scene is stretched onto the model box (model.info['box_scale']), which "
        "distorts its geometry, and per-volume results refer to the model's box (model.volume). To stay within "
        f"{MAX_BOX_STRETCH * 100:g} %, {remedy}.",
        BoxStretchWarning, stacklevel=4,
    )


# -- phases, parameters and the interface rule ---------------------------------------------------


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


def _lattice_group_map(st, R_rel: np.ndarray, material) -> np.ndarray | None:
    """perm[g_lattice] = crystal-frame group seen by a phase whose crystal frame is R_rel from the lattice's."""
    if material.symmetry == "isotropic" or np.allclose(R_rel, np.eye(st.dim), atol=1e-12):
        return np.arange(st.n_groups)
    reps = st.vectors[st.half]
    n = reps / np.linalg.norm(reps, axis=1)[:, None]
    perm = st.group_of_directions(n @ R_rel)  # rows: R_rel^T n
    return None if np.any(perm < 0) else perm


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


def build_lattice(scene: Scene, structure, cells, shells, rule: str, max_memory, check_stability) -> ParticleModel:
    """Builder of scenes on one global lattice (the steps of the module docstring); ``rule`` is
    the interface rule, checked by the caller."""
    st = check_dimension(structure, shells, scene)
    ncell = resolve_cells(scene, cells)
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
    bulk_parameters(graph, phases)
    ctx = InterfaceContext(scene, graph.box, scale, phases.Kp, phases.Tp, voids)
    homogeneous = isinstance(scene, Homogeneous)
    n_iface, n_void_bonds = _apply_interface_rule(graph, ctx, rule, homogeneous)
    complete = graph.n_particles == n_sites and n_void_bonds == 0
    component, pinned = remove_floating(graph, complete=complete, stacklevel=4)
    graph.rotation = plan.rotation
    weights = np.bincount(graph.phase, minlength=len(scene.phases)).astype(float)
    weights /= weights.sum()
    reference = BondParameters(st, weights @ phases.Kp, weights @ phases.Tp, plan.spacing, 1.0, "reference")
    report = LatticeReport(
        **report_counts(st, ncell, plan.spacing, n_sites, graph, est["bytes"],
                        tuple(sorted({bp.scheme for bp in phases.params if bp is not None}))),
        grid=tuple(int(g) for g in plan.grid), phase_fractions_discrete=tuple(fractions.tolist()),
        box_scale=tuple(scale.tolist()),
        interface=None if homogeneous else InterfaceReport(rule, n_iface, n_void_bonds),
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
        raise TypeError("`params` must be lattice.calibration.BondParameters (from lattice.calibrate); got "
                        f"{type(params).__name__}.")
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
    report = LatticeReport(structure=st.name, shells=st.n_shells, cells=int(grid[0]), spacing=params.spacing,
                           sites=n, particles=n, bonds=graph.n_bonds, components=1, removed_floating=0,
                           memory_estimate_bytes=0, schemes=(params.scheme,), grid=tuple(int(c) for c in grid),
                           phase_fractions_discrete=(1.0,), box_scale=(1.0,) * d)
    return assemble(graph, np.zeros(n, dtype=np.int64), np.zeros(1, dtype=np.int64), structure=st.name,
                    shells=st.n_shells, spacing=params.spacing, n_vcells=st.n_vcells, plane="strain",
                    thickness=params.thickness,
                    report=report, embedding=LatticeEmbedding(grid, np.arange(n), graph.rotation, params, n))
