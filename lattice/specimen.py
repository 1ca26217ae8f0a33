"""Finite specimens: plates and blocks with free surfaces, pre-cracks, notches and holes.

``specimen(material, structure, size, spacing)`` builds a :class:`Specimen`: a ``ParticleModel``
of the lattice sites inside the box ``[0, size)`` (sample frame, metres) and the regions that
select particle sets for boundary conditions (:class:`Box`, :class:`Ball`).

How free surfaces are made
--------------------------
The builders of ``lattice.discretize`` make periodic models: voids remove sites, and the bonds to
removed sites drop out (``lattice.one_lattice``). A finite specimen is built the same way, by the
same steps on a ``lattice.graph.BondGraph``: the sites of a periodic lattice that covers the
(possibly rotated) box with a margin of one cell, with every bond that wraps around that covering
lattice cut (all of them, or those of the non-``periodic`` axes), then the sites outside the box
removed with their bonds. A particle at a surface, a hole or a crack face keeps the bonds it has and
sums its volumetric term over them (the rule of ``lattice.model`` for incomplete neighbour shells;
nothing is renormalized), which is exactly what a void does inside an RVE.

The model's periodic ``cell`` is the box, enlarged on every non-periodic axis by a void margin
longer than the longest bond: no bond crosses it, so the model read as a periodic RVE is the
specimen surrounded by vacuum, and every kernel of ``lattice.energy`` applies unchanged. (A void
margin inside ``lattice.discretize`` would not do: its connectivity step removes every cluster
that does not wrap around the box, which is the whole specimen.) Along a ``periodic`` axis the
cell is the box itself and bonds wrap (a plate periodic across its width: plane waves, a strip).

Defects
-------
* ``cracks``: :class:`Crack` segments (2D) or planar rectangles (3D); every bond whose two ends
  lie on opposite sides of the crack's line or plane and whose crossing point lies on the crack is
  removed (a point exactly on the plane counts as the positive side).
* ``holes``: regions (:class:`Box`, :class:`Ball`) whose particles are removed: holes, and notches
  (a thin box from an edge).

Particles left without any bond (a corner cut off by a rotated lattice, a site isolated by holes)
are removed and counted (``specimen.removed_isolated``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rve._validation import as_real, as_real_array
from rve.errors import InputError
from rve.materials import Material
from rve.scene import Homogeneous, Scene, homogeneous

from . import _kernels_graph
from .graph import BondGraph, assemble
from .interfaces import InterfaceContext
from .memory import check_memory, estimate_memory
from .model import ParticleModel
from .one_lattice import LatticePlan, _apply_interface_rule, calibrate_phases
from .options import check_flag, check_interface_rule
from .report import InterfaceReport, LatticeReport
from .steps import bulk_parameters, lattice_graph
from .structures import Structure, get_structure

__all__ = ["Box", "Ball", "Crack", "Specimen", "specimen", "select"]


# -- regions ------------------------------------------------------------------------------------------

def _vector(value, name: str, dim: int | None = None, finite: bool = True) -> tuple:
    a = as_real_array(value, name, finite=False)
    if a.ndim != 1 or a.size not in (2, 3) or (dim is not None and a.size != dim):
        want = f"{dim} entries" if dim is not None else "2 or 3 entries"
        raise InputError(f"`{name}` must be a vector of {want}; got {value!r}.")
    if np.any(np.isnan(a)) or (finite and not np.all(np.isfinite(a))):
        raise InputError(f"`{name}` must be {'finite' if finite else 'free of NaN'}; got {a.tolist()}.")
    return tuple(float(x) for x in a)


def _points(points, dim: int, name: str = "points") -> np.ndarray:
    x = np.asarray(points, dtype=np.float64)
    if x.ndim != 2 or x.shape[1] != dim:
        raise InputError(f"`{name}` must have shape (n, {dim}) to match the region; got {x.shape}.")
    return x


@dataclass(frozen=True, slots=True)
class Box:
    """The closed box ``lo <= x <= hi`` [m] (per axis; ``-inf`` / ``inf`` leave an axis unbounded)."""

    lo: tuple
    hi: tuple

    def __post_init__(self) -> None:
        lo = _vector(self.lo, "lo", finite=False)
        hi = _vector(self.hi, "hi", len(lo), finite=False)
        if any(a > b for a, b in zip(lo, hi)):
            raise InputError(f"`lo` must be <= `hi` on every axis; got lo = {list(lo)}, hi = {list(hi)}.")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    @property
    def dim(self) -> int:
        return len(self.lo)

    def contains(self, points) -> np.ndarray:
        """(n,) bool: the points (n, d) inside the box (surface included)."""
        x = _points(points, self.dim)
        return np.all((x >= np.asarray(self.lo)) & (x <= np.asarray(self.hi)), axis=1)


@dataclass(frozen=True, slots=True)
class Ball:
    """The closed ball (disc in 2D) ``|x - center| <= radius`` [m]."""

    center: tuple
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vector(self.center, "center"))
        r = as_real(self.radius, "radius", InputError)
        if r <= 0:
            raise InputError(f"`radius` must be > 0 [m]; got {r!r}.")
        object.__setattr__(self, "radius", r)

    @property
    def dim(self) -> int:
        return len(self.center)

    def contains(self, points) -> np.ndarray:
        x = _points(points, self.dim)
        return np.sum((x - np.asarray(self.center)) ** 2, axis=1) <= self.radius**2


REGIONS = (Box, Ball)


@dataclass(frozen=True, slots=True)
class Crack:
    """A pre-crack: the segment ``origin + s edges[0]`` (2D) or the rectangle
    ``origin + s edges[0] + t edges[1]`` (3D), ``0 <= s, t <= 1`` [m]."""

    origin: tuple
    edges: tuple

    def __post_init__(self) -> None:
        o = _vector(self.origin, "origin")
        e = as_real_array(self.edges, "edges")
        d = len(o)
        if e.ndim == 1 and d == 2:
            e = e[None, :]
        if e.shape != (d - 1, d):
            raise InputError(f"`edges` of a {d}D crack must be {d - 1} vector(s) of {d} entries (a segment in 2D, "
                             f"two edges of a rectangle in 3D); got shape {e.shape}.")
        n = self._normal(e)
        if not np.linalg.norm(n) > 1e-12 * max(float(np.abs(e).max()), 1e-300) ** (d - 1):
            raise InputError(f"`edges` must span a {'segment' if d == 2 else 'rectangle'} (nonzero, not parallel); "
                             f"got {e.tolist()}.")
        object.__setattr__(self, "origin", o)
        object.__setattr__(self, "edges", tuple(tuple(float(x) for x in row) for row in e))

    @staticmethod
    def _normal(e: np.ndarray) -> np.ndarray:
        return np.array([-e[0, 1], e[0, 0]]) if e.shape[1] == 2 else np.cross(e[0], e[1])

    @property
    def dim(self) -> int:
        return len(self.origin)

    def cuts(self, xi, xj) -> np.ndarray:
        """(m,) bool: the bonds from ``xi`` to ``xj`` (m, d) that cross the crack."""
        xi, xj = _points(xi, self.dim, "xi"), _points(xj, self.dim, "xj")
        e = np.asarray(self.edges)
        o = np.asarray(self.origin)
        nrm = self._normal(e)
        si, sj = (xi - o) @ nrm, (xj - o) @ nrm
        cross = (si < 0) != (sj < 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(cross, si / (si - sj), 0.0)
        hit = xi + t[:, None] * (xj - xi) - o
        coords = np.linalg.solve(e @ e.T, (hit @ e.T).T).T  # hit = coords @ e
        inside = np.all((coords >= 0.0) & (coords <= 1.0), axis=1)
        return cross & inside


def _check_regions(regions, name: str, types: tuple, dim: int) -> tuple:
    if isinstance(regions, types):
        regions = (regions,)
    if not isinstance(regions, (list, tuple)):
        raise TypeError(f"`{name}` must be a sequence of {' / '.join(t.__name__ for t in types)}; got "
                        f"{type(regions).__name__}.")
    for i, r in enumerate(regions):
        if not isinstance(r, types):
            raise TypeError(f"`{name}[{i}]` must be a {' / '.join(t.__name__ for t in types)}; got {type(r).__name__}.")
        if r.dim != dim:
            raise InputError(f"`{name}[{i}]` is {r.dim}D but the specimen is {dim}D.")
    return tuple(regions)


def select(model: ParticleModel, region) -> np.ndarray:
    """Indices (ascending, int64) of the particles of ``model`` inside ``region`` (a Box or a Ball)."""
    if not isinstance(region, REGIONS):
        raise TypeError(f"`region` must be a lattice.specimen.Box or Ball; got {type(region).__name__}.")
    if region.dim != model.dim:
        raise InputError(f"`region` is {region.dim}D but the model is {model.dim}D.")
    return np.flatnonzero(region.contains(model.positions)).astype(np.int64)


# -- the specimen -------------------------------------------------------------------------------------

@dataclass(frozen=True, slots=True, eq=False)
class Specimen:
    """A finite specimen: its model, the scene its phases come from and what the build did.

    Attributes
    ----------
    model : ParticleModel (sample frame; the box ``[0, size)`` inside a void margin, see the module docstring)
    scene : the rve scene of the phases (pass it as ``materials`` to ``lattice.failure.bond_thresholds``)
    size : (d,) box edges [m]
    periodic : (d,) bool, axes along which bonds wrap
    cut_bonds : bonds removed by the cracks
    removed_holes : particles removed by the holes and notches
    removed_isolated : particles removed because no bond was left
    """

    model: ParticleModel
    scene: Scene
    size: tuple
    periodic: tuple
    cut_bonds: int
    removed_holes: int
    removed_isolated: int

    @property
    def dim(self) -> int:
        return self.model.dim

    def select(self, region) -> np.ndarray:
        """Indices of the particles inside ``region`` (:func:`select`)."""
        return select(self.model, region)

    def densities(self) -> np.ndarray:
        """(n_phases,) mass density of every phase [kg/m^3] (the materials' ``density``; 1.0 for a void)."""
        rho = []
        for i, ph in enumerate(self.scene.phases):
            if ph is not None and ph.material.density is None:
                raise InputError(f"phase {i} ({ph.material!r}) has no `density`: give the material a density "
                                 "(e.g. rve.Isotropic(E, nu, density=2700.0)) or pass masses explicitly.")
            rho.append(1.0 if ph is None else ph.material.density)
        return np.asarray(rho, dtype=np.float64)


def _as_scene(material, dim: int, plane: str) -> Scene:
    if isinstance(material, Scene):
        if material.dim != dim:
            raise InputError(f"the scene is {material.dim}D but the structure is {dim}D.")
        return material
    if isinstance(material, Material):
        return homogeneous(material, dim=dim, plane=plane)
    raise TypeError(f"`material` must be an rve Material or an rve scene (its phase map is tiled over the "
                    f"specimen); got {type(material).__name__}.")


def _as_periodic(periodic, dim: int) -> np.ndarray:
    if periodic is None:
        return np.zeros(dim, dtype=bool)
    p = tuple(periodic) if isinstance(periodic, (list, tuple, np.ndarray)) else None
    if p is None or len(p) != dim or not all(isinstance(v, (bool, np.bool_)) for v in p):
        raise InputError(f"`periodic` must be None or {dim} booleans (one per axis); got {periodic!r}.")
    return np.asarray(p, dtype=bool)


def _rotation(orientation, dim: int) -> np.ndarray:
    from rve.scene import _rotation_from  # the one reading of 2D angles, Bunge angles and matrices

    try:
        return _rotation_from(orientation, dim)
    except (ValueError, TypeError) as err:
        raise InputError(f"`orientation` (the lattice rotation): {err}") from None


def _covering_grid(st: Structure, size, a: float, R: np.ndarray, periodic) -> tuple[np.ndarray, np.ndarray]:
    """(grid, first cell) of the lattice (lattice frame) covering the box rotated by ``R``, one cell of margin."""
    edge = np.diag(st.cell) * a
    corners = np.array(np.meshgrid(*[(0.0, s) for s in size], indexing="ij")).reshape(len(size), -1).T
    lat = corners @ R  # rows: R^T x
    lo = np.floor(lat.min(axis=0) / edge).astype(np.int64) - 1
    hi = np.ceil(lat.max(axis=0) / edge).astype(np.int64) + 1
    grid, first = hi - lo, lo
    cells = np.asarray(size) / edge
    whole = np.rint(cells)
    for ax in np.flatnonzero(periodic):
        if abs(cells[ax] - whole[ax]) > 1e-6 * max(whole[ax], 1.0) or whole[ax] < 1:
            fit = ", ".join(f"{w * edge[ax]:.6g}" for w in sorted({max(1.0, np.floor(cells[ax])), np.ceil(cells[ax])}))
            raise InputError(f"a periodic axis must hold a whole number of {st.name} cells: `size[{ax}]` = "
                             f"{size[ax]:.6g} m is {cells[ax]:.4f} cells of {edge[ax]:.6g} m; use {fit} m.")
        grid[ax], first[ax] = int(whole[ax]), 0
    return grid, first


def _check_args(structure, shells, size, spacing, periodic, orientation):
    st = get_structure(structure, shells)
    d = st.dim
    sz = _vector(size, "size", d)
    if not all(s > 0 for s in sz):
        raise InputError(f"`size` must be > 0 on every axis [m]; got {list(sz)}.")
    a = as_real(spacing, "spacing", InputError)
    if a <= 0:
        raise InputError(f"`spacing` (the conventional cell edge a) must be > 0 [m]; got {a!r}.")
    per = _as_periodic(periodic, d)
    R = _rotation(orientation, d)
    if per.any() and not np.allclose(R, np.eye(d), atol=1e-12):
        raise InputError("`periodic` axes need an unrotated lattice (`orientation` None): a rotated lattice does not "
                         "repeat along the box edges.")
    too_small = np.asarray(sz) < st.max_bond_length * a
    if too_small.any():
        raise InputError(f"`size` {list(sz)} m must be at least the longest bond ({st.max_bond_length * a:.4g} m, "
                         f"{st.n_shells} shell(s) of {st.name} at a = {a:.4g} m) on every axis; enlarge the "
                         "specimen or lower `spacing`.")
    return st, sz, a, per, R


def _sites(st: Structure, size, a: float, R: np.ndarray, periodic, max_memory) -> tuple[BondGraph, int]:
    """Sites and bonds of the covering lattice in the sample frame, cut to the box; (graph, sites)."""
    grid, first = _covering_grid(st, size, a, R, periodic)
    check_memory(estimate_memory(st.name, grid, st.n_shells), max_memory,
                 f"a {st.name} specimen on {grid.tolist()} covering cells")
    graph = lattice_graph(st, grid, a, offset=0.5 if st.n_basis == 1 else 0.25)
    edge = np.diag(st.cell) * a
    graph.keep_bonds(~np.any(graph.shifts[:, ~periodic] != 0, axis=1))
    graph.positions = (graph.positions + first * edge) @ R.T
    graph.vectors = graph.vectors @ R.T
    n_sites = graph.n_particles
    x = graph.positions
    inside = np.all((x >= 0.0) & (x < np.asarray(size)) | periodic, axis=1)
    graph.keep_particles(inside)
    box = np.where(periodic, grid * edge, np.asarray(size) + 2.0 * st.max_bond_length * a)
    graph.box = box
    return graph, n_sites


def _defects(graph: BondGraph, scene: Scene, holes, cracks) -> tuple[tuple, np.ndarray, int, int]:
    """Phases (voids removed), holes and cracks; returns (void phases, fractions, holes removed, bonds cut)."""
    if not isinstance(scene, Homogeneous):
        graph.phase = np.asarray(scene.phase_at(graph.positions % scene.box), dtype=np.int64)
    voids = tuple(i for i, p in enumerate(scene.phases) if p is None)
    solid = ~np.isin(graph.phase, voids) & (graph.phase >= 0)
    fractions = np.bincount(graph.phase[solid], minlength=len(scene.phases)) / max(int(solid.sum()), 1)
    holed = np.zeros(graph.n_particles, dtype=bool)
    for h in holes:
        holed |= h.contains(graph.positions)
    graph.keep_particles(solid & ~holed)
    cut = np.zeros(graph.n_bonds, dtype=bool)
    xi = graph.positions[graph.i]
    xj = xi + graph.vectors
    for c in cracks:
        cut |= c.cuts(xi, xj)
    graph.keep_bonds(~cut)
    return voids, fractions, int(holed.sum()), int(cut.sum())


def _drop_isolated(graph: BondGraph) -> int:
    has = np.zeros(graph.n_particles, dtype=bool)
    has[graph.i] = True
    has[graph.j] = True
    if not has.any():
        raise InputError("the specimen has no bonds left (holes or cracks removed everything); check the regions.")
    graph.keep_particles(has)
    return int((~has).sum())


def _parameters(graph: BondGraph, scene: Scene, st: Structure, a: float, R: np.ndarray, voids, rule: str,
                check_stability: bool) -> InterfaceReport | None:
    """Parameters step (as ``lattice.one_lattice``): calibrated phases, bulk bonds, the interface rule."""
    plan = LatticePlan(np.ones(st.dim, dtype=np.int64), a, R, np.zeros(st.dim, dtype=bool))
    phases = calibrate_phases(scene, st, plan, check_stability)
    bulk_parameters(graph, phases)
    homog = isinstance(scene, Homogeneous)
    ctx = InterfaceContext(scene, np.asarray(scene.box, float), np.ones(st.dim), phases.Kp, phases.Tp, voids)
    n_iface, n_void = _apply_interface_rule(graph, ctx, rule, homog)
    return None if homog else InterfaceReport(rule, n_iface, n_void)


def _model(graph: BondGraph, st: Structure, a: float, plane: str, thickness: float, report_args: dict) -> ParticleModel:
    comp, _ = _kernels_graph.components(graph.n_particles, graph.i, graph.j, graph.shifts)
    uniq, first = np.unique(comp, return_index=True)
    graph.counts.update(components=int(uniq.size), removed_floating=0)
    report = LatticeReport(structure=st.name, shells=st.n_shells, spacing=a, particles=graph.n_particles,
                           bonds=graph.n_bonds, components=int(uniq.size), removed_floating=0, **report_args)
    return assemble(graph, np.searchsorted(uniq, comp), first, structure=st.name, shells=st.n_shells, spacing=a,
                    n_vcells=st.n_vcells, plane=plane, thickness=thickness, report=report, embedding=None)


def specimen(material, structure: str, size, spacing: float, *, shells: int | None = None, orientation=None,
             periodic=None, cracks=(), holes=(), plane: str = "strain", thickness: float = 1.0,
             interface: str = "series", max_memory: float | None = None, check_stability: bool = True) -> Specimen:
    """A finite plate (2D) or block (3D) filling the box ``[0, size)`` (module docstring).

    Parameters
    ----------
    material : an rve ``Material`` (a homogeneous specimen) or an rve scene (composite, voxel image,
        laminate, ...), whose phase map ``phase_at(x mod scene.box)`` is tiled over the specimen.
    structure : 'hex', 'square' (2D) or 'sc', 'bcc', 'fcc' (3D); ``shells`` as ``lattice.discretize``.
    size : (d,) box edges [m]; each at least the longest bond.
    spacing : conventional cell edge ``a`` [m] (``lattice.structures``).
    orientation : lattice rotation, lattice -> sample frame (2D: one angle [rad]; 3D: Bunge ZXZ
        angles or a rotation matrix). A rotated anisotropic phase must be given as a scene whose
        phase is rotated the same way (``calibrate_phases`` refuses other rotations).
    periodic : None, or one bool per axis: bonds wrap along those axes (unrotated lattice, whole cells).
    cracks : :class:`Crack` objects; holes : :class:`Box` / :class:`Ball` regions removed.
    plane, thickness : 2D assumptions of a ``Material`` (a scene brings its own plane); thickness [m].
    interface : the interface rule of bonds between phases (``lattice.interfaces``).
    max_memory, check_stability : as ``lattice.discretize`` (the memory of the covering lattice).

    Raises
    ------
    InputError
        A bad value (named, with the fix), checked before the lattice is built; a specimen left without bonds.
    TypeError
        A material, crack or region of the wrong type.

    Examples
    --------
    >>> import rve
    >>> from lattice.specimen import Box, Crack, specimen
    >>> mat = rve.Isotropic(E=70e9, nu=0.3, density=2700.0)
    >>> sp = specimen(mat, "hex", (20e-3, 10e-3), 1e-3, cracks=[Crack((0.0, 5e-3), (8e-3, 0.0))])
    >>> sp.model.n_particles, sp.cut_bonds
    (240, 16)
    >>> len(sp.select(Box((-1.0, 9e-3), (1.0, 1.0))))
    40
    """
    st, size, a, per, R = _check_args(structure, shells, size, spacing, periodic, orientation)
    check_flag(check_stability, "check_stability")
    rule = check_interface_rule(interface)
    thickness = as_real(thickness, "thickness", InputError)
    if thickness <= 0:
        raise InputError(f"`thickness` must be > 0 [m]; got {thickness!r}.")
    scene = _as_scene(material, st.dim, plane)
    holes = _check_regions(holes, "holes", REGIONS, st.dim)
    cracks = _check_regions(cracks, "cracks", (Crack,), st.dim)
    graph, n_sites = _sites(st, size, a, R, per, max_memory)
    voids, fractions, n_holed, n_cut = _defects(graph, scene, holes, cracks)
    n_isolated = _drop_isolated(graph)
    iface = _parameters(graph, scene, st, a, R, voids, rule, check_stability)
    if st.dim == 2 and thickness != 1.0:  # springs per unit thickness (calibrate_phases uses 1 m); the rules are linear
        graph.k, graph.tau = graph.k * thickness, graph.tau * thickness
    grid = tuple(int(math.ceil(s / (e * a) - 1e-9)) for s, e in zip(size, np.diag(st.cell)))
    model = _model(graph, st, a, scene.plane, thickness,
                   dict(cells=grid[0], sites=n_sites, memory_estimate_bytes=0, schemes=(), grid=grid,
                        phase_fractions_discrete=tuple(fractions.tolist()), box_scale=(1.0,) * st.dim,
                        interface=iface))
    return Specimen(model, scene, size, tuple(bool(p) for p in per), n_cut, n_holed, n_isolated)
