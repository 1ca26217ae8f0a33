"""Build steps shared by the builders of ``lattice.discretize`` (one module, imported by each builder).

Each step is a function of plain data and a ``lattice.graph.BondGraph``: the sites and bonds of a
full periodic lattice (:func:`lattice_graph`), the bulk parameters of bonds between phases or grains
(:func:`bulk_parameters`), the grain checks and the counts every build report carries
(:func:`report_counts`). The builders are ``lattice.one_lattice`` (scenes on one global lattice),
``lattice.grains`` (one rotated lattice per grain) and ``lattice.global_grains`` (grains on one
unrotated lattice); ``lattice.build`` chooses between them.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from .gb_balance import RELAXATION_WARN, BoundaryBalanceWarning, hydrostatic_relaxation
from .graph import BondGraph
from .structures import Structure

__all__ = ["lattice_graph", "PhaseParameters", "bulk_parameters", "MIN_GRAIN_SPACINGS", "grain_sizes",
           "check_grains", "check_relaxation", "boundary_particles", "report_counts"]

#: Grains smaller than this many conventional cells (equivalent diameter) trigger a warning.
MIN_GRAIN_SPACINGS = 3.0


# -- sites and bonds of a full periodic lattice -----------------------------------------------------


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


# -- parameters ---------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PhaseParameters:
    """Per phase: calibrated parameters, their per-lattice-group springs and weights, group maps."""

    params: tuple
    Kp: np.ndarray
    Tp: np.ndarray
    perms: np.ndarray


def bulk_parameters(graph: BondGraph, phases: PhaseParameters) -> None:
    """Parameters step: each bond takes its end phases' parameters (end 0's spring)."""
    pi, pj, g = graph.phase[graph.i], graph.phase[graph.j], graph.group
    graph.k = phases.Kp[pi, g].copy()
    graph.tau = np.stack([phases.Tp[pi, g], phases.Tp[pj, g]], axis=1)
    graph.w = np.ones_like(graph.tau)
    graph.end_groups = np.stack([phases.perms[pi, g], phases.perms[pj, g]], axis=1)


# -- grains -------------------------------------------------------------------------------------------


def grain_sizes(scene, st, a):
    """Equivalent grain diameters in cell edges; warns when the grains are not resolved."""
    d = st.dim
    size = (scene.volumes * (6.0 / math.pi if d == 3 else 4.0 / math.pi)) ** (1.0 / d) / (a * np.diag(st.cell).max())
    if float(size.mean()) < MIN_GRAIN_SPACINGS:
        warnings.warn(
            f"grains are only {size.mean():.2f} lattice spacings across on average (smallest {size.min():.2f}; "
            f"equivalent diameter over the cell edge a = {a:.3g} m): grain boundaries dominate and the grains "
            f"are not resolved. Use at least {MIN_GRAIN_SPACINGS:g} spacings per grain (raise `cells` or lower "
            "the number of grains).",
            UserWarning, stacklevel=4,
        )
    return size



def check_relaxation(model, record, compensation) -> float:
    """Patch-test check of a balanced model (``lattice.gb_balance.hydrostatic_relaxation``): warns
    when the relaxation of the residual forces makes K too soft by more than ``RELAXATION_WARN``."""
    share = hydrostatic_relaxation(model)
    if share > RELAXATION_WARN:
        warnings.warn(
            f"the '{compensation}' boundary balance did not make the hydrostatic patch test pass: relaxing the "
            f"residual forces makes K at least {100 * share:.1f} % too soft (and C with it; "
            f"{record['unbalanced_particles']} of {model.n_particles} particles unbalanced, "
            f"{record.get('one_sided_particles', 0)} on the face of a gap). The boundaries, or the periodic seam of a "
            "grain that meets its own image across the box (one grain, or grains as large as the box), are "
            "resolved by too few lattice spacings. Raise `cells` (the seam changes with how the box fits the "
            "lattice; check that model.info['gb_balance']['hydrostatic_relaxation'] falls below "
            f"{RELAXATION_WARN:g}).",
            BoundaryBalanceWarning, stacklevel=4,
        )
    return share


def check_grains(grain, n_grains):
    """Particles per grain; warns when grains received none."""
    counts = np.bincount(grain, minlength=n_grains)
    empty = np.flatnonzero(counts == 0)
    if empty.size:
        warnings.warn(
            f"{empty.size} grain(s) received no particle at this resolution (e.g. grain {int(empty[0])}); "
            "they are absent from the model. Raise `cells`.", UserWarning, stacklevel=4,
        )
    return counts


def boundary_particles(graph: BondGraph, cross: np.ndarray) -> np.ndarray:
    """(n,) bool: the particles with a bond across a grain boundary (``cross``: (m,) bool per bond)."""
    mask = np.zeros(graph.n_particles, dtype=bool)
    mask[graph.i[cross]] = True
    mask[graph.j[cross]] = True
    return mask


# -- the report ---------------------------------------------------------------------------------------


def report_counts(st: Structure, cells: int, spacing: float, sites: int, graph: BondGraph, memory_bytes: int,
                  schemes: tuple) -> dict:
    """The fields every build report has (``lattice.report.BuildReport``), after the connectivity step."""
    return dict(structure=st.name, shells=st.n_shells, cells=cells, spacing=spacing, sites=sites,
                particles=graph.n_particles, bonds=graph.n_bonds, components=graph.counts["components"],
                removed_floating=graph.counts["removed_floating"], memory_estimate_bytes=memory_bytes,
                schemes=schemes)
