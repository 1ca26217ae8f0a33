"""Polycrystals on one global lattice: each grain's rotated crystal carried by direction springs.

``discretize(polycrystal, "bcc", cells, shells=4, boundaries={"lattice": "global"})`` (or
``"fcc"`` with 3 shells; the default of a 3D cubic polycrystal) builds the polycrystal on one
*unrotated* periodic lattice instead of one rotated lattice per grain (``lattice.grains``);
:func:`build_global_grains` is the builder ``lattice.discretize`` chooses:

1. **Sites and grains.** The full periodic lattice (sites at quarter points, as for every global
   lattice scene); each site takes the grain of the tessellation at its position. No site is
   removed or added: there is no overlap, no gap and no seam.
2. **Springs.** Each grain ``g`` gets one spring per direction group and one volumetric weight
   (``lattice.calibration.calibrate_directions``) that reproduce its rotated crystal
   ``C_g = R_g C R_g^T`` exactly on the unrotated lattice. A rotated cubic (or isotropic) stiffness
   is representable because its part that is not fully symmetric is isotropic (the volumetric
   term carries it, with the same weight in every grain) and because the bcc 4-shell and fcc
   3-shell directions span every fully symmetric 4th-order tensor (the calibration's docstring
   has the derivation).
3. **Boundaries.** A bond whose two ends lie in different grains is a grain-boundary bond
   (``BOND_GRAIN_BOUNDARY``: what ``alpha_GB`` strength criteria weaken). Its spring is the mean of
   the grains' springs for its direction weighted by the length of the bond inside each grain
   (``BOUNDARY_SAMPLES`` samples along the bond; a bond through a third grain counts it too); each
   end keeps its own grain's volumetric weight. Under a uniform strain a boundary bond then
   carries the energy of the crystal that fills it.
4. **Compensation.** The boundary springs do not balance the forces at a boundary particle under a
   hydrostatic strain (the grains share the hydrostatic stress but not the per-direction
   springs), so ``K`` comes out slightly low. ``compensation='auto'`` (default) runs the
   hydrostatic balance of ``lattice.gb_balance`` on the particles with a boundary bond when the
   crystal's hydrostatic stress is hydrostatic (cubic, isotropic); bonds whose fitted spring is
   not positive are left as they are. ``K`` is then exact. ``'none'`` leaves the springs alone.
5. **Boundary lines.** A boundary bond is one spring under the mean of its two grains' strains,
   where the continuum of the two crystals stores each part of it under its own grain's strain;
   the difference is first order in the strain jump and makes the lattice stiff at boundaries.
   For each boundary bond that crosses one boundary between two grains and whose line continues
   by a whole bond inside each of them, ``BoundaryLines`` records those two collinear bonds, which
   read each grain's strain along the bond, and the coefficients of the missing energy
   (``lattice.model.BoundaryLines`` has the formula). ``solvers.homogenize`` adds that energy at
   the relaxed solution (a first-order perturbation of the minimum) and returns the corrected
   ``C`` beside ``C_lattice``. It vanishes under uniform strains, so ``K`` stays exact.

A grain is never disordered here, a polycrystal of isotropic grains is the homogeneous lattice,
and a single rotated grain is its crystal exactly. What it gives up: grains have no lattice
orientation of their own (the cleavage planes of the rotated lattices), the lattice has 50 (bcc)
or 42 (fcc) bonds per particle instead of 14, it is 3D only, and strength runs
(``solvers.fracture``) use the lattice's own energy (no correction). The report is a
``lattice.report.GlobalGrainsReport``. The measurements behind these choices (bicrystals against
their exact laminate, convergence against the continuum limit) are in
``docs/design/grain_boundaries.md``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from rve.errors import InputError
from rve.tensors import rotate_stiffness

from .calibration import BondParameters, _target_for, calibrate_directions
from .gb_balance import hydrostatic_balance, is_hydrostatically_isotropic
from .graph import assemble, remove_floating
from .memory import check_memory, estimate_memory
from .model import BOND_BULK, BOND_GRAIN_BOUNDARY, BoundaryLines, LatticeEmbedding, ParticleModel
from .options import GrainBoundaries, check_dimension, resolve_cells
from .report import GlobalGrainsReport
from .steps import (
    PhaseParameters,
    boundary_particles,
    bulk_parameters,
    check_grains,
    check_relaxation,
    grain_sizes,
    lattice_graph,
    report_counts,
)
from .structures import DIRECTION_SHELLS

__all__ = ["build_global_grains", "grain_direction_springs", "BOUNDARY_SAMPLES"]


def grain_direction_springs(scene, st, spacing: float, check_stability: bool = True) -> tuple:
    """(crystal-frame parameters, springs (n_grains, G), volumetric weights (n_grains, G)) of every grain.

    Each grain's own crystal (its phase's material) is rotated: a polycrystal of several crystals
    (``scene.crystal`` None, e.g. ``rve.polycrystal_from_labels`` with ``phases``) takes the same
    route; the crystal-frame parameters returned are then those of the first grain's crystal.
    """
    targets: dict = {}
    cache: dict = {}
    K = np.zeros((scene.n_grains, st.n_groups))
    T = np.zeros_like(K)
    for g, (phase, R) in enumerate(zip(scene.phases, scene.rotations)):
        mat = phase.material
        if id(mat) not in targets:
            targets[id(mat)] = _target_for(mat, 3, scene.plane)
        key = (id(mat), np.round(R, 12).tobytes())
        if key not in cache:
            cache[key] = calibrate_directions(rotate_stiffness(targets[id(mat)], R), st.name, shells=st.n_shells,
                                              spacing=spacing, check_stability=check_stability)
        K[g], T[g] = cache[key].k, cache[key].tau
    first = scene.crystal if scene.crystal is not None else scene.phases[0].material
    crystal = calibrate_directions(_target_for(first, 3, scene.plane), st.name, shells=st.n_shells, spacing=spacing,
                                   check_stability=False)
    return crystal, K, T


#: Points sampled along a boundary bond to measure the length of it inside each grain.
BOUNDARY_SAMPLES = 16


def _boundary_springs(graph, scene, scale, Kg, ib) -> np.ndarray:
    """Spring of each boundary bond ``ib``: the mean of the grains' springs for its direction,
    weighted by the length of the bond inside each grain (sampled at ``BOUNDARY_SAMPLES`` points).
    Returns the sampled grains, (len(ib), BOUNDARY_SAMPLES)."""
    s = (np.arange(BOUNDARY_SAMPLES) + 0.5) / BOUNDARY_SAMPLES
    pts = graph.positions[graph.i[ib]][:, None, :] + s[None, :, None] * graph.vectors[ib][:, None, :]
    if ib.size == 0:
        return np.zeros((0, BOUNDARY_SAMPLES), dtype=np.int64)
    grains = np.asarray(scene.phase_at((pts.reshape(-1, 3) % graph.box) * scale), dtype=np.int64)
    grains = grains.reshape(len(ib), BOUNDARY_SAMPLES)
    graph.k[ib] = Kg[grains, graph.group[ib][:, None]].mean(axis=1)
    return grains


def _line_neighbours(graph, a: float) -> tuple[np.ndarray, np.ndarray]:
    """For every bond ``b = (i, j)`` with vector ``d``: the bond ``(i - d, i)`` and the bond
    ``(j, j + d)`` (same vector, continuing its line), or -1 where there is none."""
    q = graph.vectors / (0.25 * a)  # sites at quarter points: bond vectors are whole quarter cells
    key = np.rint(q).astype(np.int64)
    if not np.allclose(q, key, atol=1e-6):
        raise AssertionError("global-lattice bond vectors must be whole quarter cells")
    span = int(np.abs(key).max()) + 1
    def code(start, v):  # one integer per (start particle, vector)
        v = v + span
        return (start * (2 * span + 1) + v[:, 0]) * (2 * span + 1) ** 2 + v[:, 1] * (2 * span + 1) + v[:, 2]
    m = graph.i.size
    table = np.concatenate([code(graph.i, key), code(graph.j, -key)])
    owner = np.concatenate([np.arange(m), np.arange(m)])
    order = np.argsort(table, kind="stable")
    table, owner = table[order], owner[order]
    def find(start, v):
        c = code(start, v)
        pos = np.minimum(np.searchsorted(table, c), table.size - 1)
        return np.where(table[pos] == c, owner[pos], -1)
    return find(graph.i, -key), find(graph.j, key)


def _boundary_lines(graph, a: float, Kg, ib, grains) -> BoundaryLines:
    """``BoundaryLines`` of the boundary bonds ``ib`` (``grains``: their sampled grains) that cross
    one boundary between two grains and whose line continues by a whole bond inside each of them."""
    gi, gj = graph.phase[graph.i[ib]], graph.phase[graph.j[ib]]
    minus, plus = _line_neighbours(graph, a)
    mi, pl = minus[ib], plus[ib]
    ok = np.all((grains == gi[:, None]) | (grains == gj[:, None]), axis=1) & (mi >= 0) & (pl >= 0)
    mi, pl = np.where(ok, mi, 0), np.where(ok, pl, 0)
    ph = graph.phase
    ok &= (ph[graph.i[mi]] == gi) & (ph[graph.j[mi]] == gi) & (ph[graph.i[pl]] == gj) & (ph[graph.j[pl]] == gj)
    w = np.mean(grains == gi[:, None], axis=1)[ok]
    g = graph.group[ib][ok]
    kA, kB = Kg[gi[ok], g], Kg[gj[ok], g]
    return BoundaryLines(np.stack([ib[ok], mi[ok], pl[ok]], axis=1), w * (1 - w) * (kB - kA),
                         w * (1 - w) * ((1 - w) * kA + w * kB))


def _plan(scene, structure, shells, cells):
    if scene.dim != 3:
        raise InputError("lattice='global' is for 3D polycrystals (its springs represent rotated 3D crystals); "
                         "use lattice='rotated' for a 2D polycrystal.")
    if shells is None and isinstance(structure, str):
        shells = DIRECTION_SHELLS.get(structure)
    st = check_dimension(structure, shells, scene)
    need = DIRECTION_SHELLS.get(st.name)
    if need is None or st.n_shells < need:
        raise InputError(
            f"lattice='global' needs bond directions that can carry any rotated crystal: 'bcc' with shells=4 or "
            f"'fcc' with shells=3; got {st.name!r} with {st.n_shells} shell(s)."
        )
    ncell = resolve_cells(scene, cells)
    box = np.asarray(scene.box, float)
    a = float(box[0] / ncell)
    grid = np.maximum(np.rint(box / a).astype(np.int64), 1)
    small = int(np.ceil(2.0 * st.max_bond_length)) + 1
    if np.any(grid < small):
        raise InputError(
            f"the lattice needs at least {small} cells along every axis for {st.n_shells} {st.name} shells (bonds "
            f"up to {st.max_bond_length:.3g} cells long must not meet their own periodic image); got "
            f"{grid.tolist()}. Raise `cells`, or put the grains on rotated lattices (boundaries={{'lattice': "
            "'rotated'}; the global lattice is the default of a 3D cubic polycrystal on bcc or fcc)."
        )
    return st, ncell, a, grid


def build_global_grains(scene, structure, cells, shells, opts: GrainBoundaries, max_memory,
                        check_stability) -> ParticleModel:
    """Builder of a 3D polycrystal on one global lattice (the steps of the module docstring).

    Returns an on-lattice model (``embedding`` set, so the FFT preconditioner and the direct solver
    apply) whose ``phase`` is the grain of each particle, with a ``GlobalGrainsReport``.
    """
    st, ncell, a, grid = _plan(scene, structure, shells, cells)
    est = estimate_memory(st.name, grid, st.n_shells)
    check_memory(est, max_memory, f"a {st.name} global-lattice polycrystal with {grid.tolist()} cells")
    size = grain_sizes(scene, st, a)
    crystal, Kg, Tg = grain_direction_springs(scene, st, a, check_stability)
    graph = lattice_graph(st, grid, a, offset=0.25)
    n_sites = graph.n_particles
    scale = np.asarray(scene.box, float) / graph.box
    graph.phase = np.asarray(scene.phase_at(graph.positions * scale), dtype=np.int64)
    bulk_parameters(graph, PhaseParameters((), Kg, Tg, np.tile(np.arange(st.n_groups), (scene.n_grains, 1))))
    cross = graph.phase[graph.i] != graph.phase[graph.j]
    ib = np.flatnonzero(cross)
    grains = _boundary_springs(graph, scene, scale, Kg, ib)
    lines = _boundary_lines(graph, a, Kg, ib, grains)
    graph.kind = np.where(cross, BOND_GRAIN_BOUNDARY, BOND_BULK).astype(np.int8)
    component, pinned = remove_floating(graph, complete=True, stacklevel=4)
    gb_mask = boundary_particles(graph, cross)
    counts = check_grains(graph.phase, scene.n_grains)
    C = crystal.target
    compensation = opts.compensation
    if scene.crystal is None and compensation not in ("auto", "none"):
        raise InputError(f"compensation={compensation!r} balances the boundaries of one crystal's grains; a "
                         "polycrystal of several crystals takes compensation='auto' or 'none'.")
    if compensation == "auto":
        one = scene.crystal is not None  # grains of different crystals share no hydrostatic state to balance
        compensation = "balance" if one and is_hydrostatically_isotropic(C) and gb_mask.any() else "none"
    graph.rotation = np.eye(3)
    weights = counts / counts.sum()
    reference = BondParameters(st, weights @ Kg, weights @ Tg, a, 1.0, "reference")
    report = GlobalGrainsReport(
        **report_counts(st, ncell, a, n_sites, graph, est["bytes"], ("direction",)),
        particle_radius=0.5 * st.nn_distance * a, gb_bonds=int(cross.sum()), gb_mask=gb_mask, grain_particles=counts,
        empty_grains=tuple(int(g) for g in np.flatnonzero(counts == 0)), grain_size_spacings=float(size.mean()),
        compensation=compensation, balance=None, calibration=crystal,
    )
    embedding = LatticeEmbedding(grid, graph.site, graph.rotation, reference, n_sites)
    model = assemble(graph, component, pinned, structure=st.name, shells=st.n_shells, spacing=a,
                     n_vcells=st.n_vcells, plane=scene.plane, thickness=1.0, report=report, embedding=embedding)
    model = dataclasses.replace(model, boundary_lines=lines)
    if compensation == "balance":
        k, record = hydrostatic_balance(model, C, gb_mask, full_lattice=True)
        model = dataclasses.replace(model, k=k)
        # A full lattice has no one-sided particle: the balance leaves no residual force (checked by
        # the balance itself), so the 30-step relaxation check of the rotated build (a third of
        # this build's time at 32 cells) runs only when some particle stayed unbalanced.
        record["hydrostatic_relaxation"] = (check_relaxation(model, record, compensation)
                                            if record["unbalanced_particles"] else 0.0)
        model = dataclasses.replace(model, report=dataclasses.replace(report, balance=record))
    return model
