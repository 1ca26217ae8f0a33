"""The intermediate of every build: a bond graph whose per-bond arrays are kept in step.

Both builders (one global lattice: ``lattice.build``; one lattice per grain: ``lattice.grains``)
run the same sequence of named steps on a :class:`BondGraph`::

    sites -> phases -> bonds -> parameters -> interface or grain-boundary rule
          -> connectivity (remove_floating) -> model (assemble)

The scene type chooses the first steps; the last two are shared and live here. Selecting bonds
or particles goes through :meth:`BondGraph.keep_bonds` / :meth:`BondGraph.keep_particles`, so no
step can forget to filter one of the per-bond arrays.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from rve.errors import InputError

from . import _kernels_graph
from .model import LatticeEmbedding, ParticleModel
from .report import BuildReport

__all__ = ["BondGraph", "remove_floating", "assemble"]

_BOND_FIELDS = ("i", "j", "shifts", "vectors", "group", "vcell", "end_groups", "kind", "k", "tau", "w")
_PARTICLE_FIELDS = ("positions", "phase", "site")


@dataclass(eq=False)
class BondGraph:
    """Particles and bonds of a model under construction (mutable; private to the builders).

    ``positions`` and ``vectors`` are in the lattice frame, ``rotation`` turns them into the
    sample frame at assembly; ``site`` is the lattice-site index of each particle (global lattice)
    or None. Per-bond arrays may be None until the step that fills them.
    """

    box: np.ndarray
    positions: np.ndarray
    phase: np.ndarray
    i: np.ndarray
    j: np.ndarray
    shifts: np.ndarray
    vectors: np.ndarray
    group: np.ndarray
    vcell: np.ndarray
    site: np.ndarray | None = None
    rotation: np.ndarray | None = None
    end_groups: np.ndarray | None = None
    kind: np.ndarray | None = None
    k: np.ndarray | None = None
    tau: np.ndarray | None = None
    w: np.ndarray | None = None
    counts: dict = field(default_factory=dict)

    @property
    def n_particles(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_bonds(self) -> int:
        return int(self.i.shape[0])

    def keep_bonds(self, mask: np.ndarray) -> None:
        """Keep the bonds where ``mask`` is True (every per-bond array together)."""
        for name in _BOND_FIELDS:
            a = getattr(self, name)
            if a is not None:
                setattr(self, name, a[mask])

    def keep_particles(self, mask: np.ndarray) -> None:
        """Keep the particles where ``mask`` is True, drop their bonds and renumber."""
        mask = np.asarray(mask, dtype=bool)
        self.keep_bonds(mask[self.i] & mask[self.j])
        new = -np.ones(mask.size, dtype=np.int64)
        new[mask] = np.arange(int(mask.sum()))
        self.i, self.j = new[self.i], new[self.j]
        for name in _PARTICLE_FIELDS:
            a = getattr(self, name)
            if a is not None:
                setattr(self, name, a[mask])


def remove_floating(graph: BondGraph, *, complete: bool = False, stacklevel: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Connectivity step: drop particles whose cluster does not wrap around the periodic box.

    Such clusters (islands inside voids, fragments) carry no load and would make the stiffness
    singular. ``complete=True`` (a full periodic lattice, one wrapping cluster) skips the graph
    search. Returns ``(component, pinned)`` of the particles kept and records ``removed_floating``
    and ``components`` in ``graph.counts``. Raises ``InputError`` if nothing is left.
    """
    n = graph.n_particles
    if complete:
        comp = np.zeros(n, dtype=np.int64)
        floating = np.zeros(n, dtype=bool)
    else:
        comp, wraps = _kernels_graph.components(n, graph.i, graph.j, graph.shifts)
        has_bond = np.zeros(n, dtype=bool)
        has_bond[graph.i] = True
        has_bond[graph.j] = True
        floating = ~(wraps[comp] & has_bond)
    n_floating = int(floating.sum())
    if n_floating == n:
        raise InputError(
            "no load-bearing particles are left: the solid does not percolate through the periodic box (every "
            "cluster is floating). Check the label image, lower the void fraction, or raise `cells`."
        )
    if n_floating:
        warnings.warn(
            f"removed {n_floating} particle(s) in {len(np.unique(comp[floating]))} floating cluster(s) that are "
            "not connected around the periodic box (they carry no load).",
            stacklevel=stacklevel,
        )
        comp = comp[~floating]
        graph.keep_particles(~floating)
    uniq, first = np.unique(comp, return_index=True)
    graph.counts["removed_floating"] = n_floating
    graph.counts["components"] = int(len(uniq))
    return np.searchsorted(uniq, comp), first


def assemble(graph: BondGraph, component, pinned, *, structure, shells: int, spacing: float, n_vcells: int,
             plane: str, thickness: float, report: BuildReport, embedding: LatticeEmbedding | None) -> ParticleModel:
    """Model step: the immutable ``ParticleModel`` of the graph (sample frame)."""
    R = np.eye(graph.positions.shape[1]) if graph.rotation is None else graph.rotation
    rotate = not np.array_equal(R, np.eye(R.shape[0]))
    return ParticleModel(
        positions=graph.positions @ R.T if rotate else graph.positions,
        cell=np.diag(graph.box) @ R.T if rotate else np.diag(graph.box),
        bonds=np.stack([graph.i, graph.j], axis=1), shifts=graph.shifts,
        vectors=graph.vectors @ R.T if rotate else graph.vectors,
        k=graph.k, tau=graph.tau, w=graph.w, vcell=graph.vcell, group=graph.group, phase=graph.phase,
        n_vcells=n_vcells, pinned=pinned, component=component, structure=structure, shells=shells,
        spacing=spacing, plane=plane, thickness=thickness, kind=graph.kind, end_groups=graph.end_groups,
        embedding=embedding, report=report,
    )
