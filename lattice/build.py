"""Discretize a scene into a ``ParticleModel`` on one global lattice.

``discretize(scene, structure, cells)`` places the lattice's particles in the scene's periodic box,
gives each particle the phase at its position (voids remove it), builds every bond of the
neighbour shells with its periodic image shift, and assigns bond parameters from each phase's
calibration. Bonds whose two ends lie in different phases get their spring from an *interface
rule*:

``"series"`` (default)
    the bond is a chain of springs, one per phase it crosses, each as long as the part of the bond
    inside that phase: ``1/k = sum_p f_p / k_p`` with ``f_p`` the length fraction in phase ``p``
    (sampled at 16 points along the bond). A bond through a void gets ``k = 0`` and is removed.
    Each end weighs the bond in its volumetric term by the spring's softening
    ``w_end = k / k_phase(end)`` (``tau_end = tau_phase(end) w_end``), so that an interface
    particle's volumetric energy ``1/2 T (sum w dl)^2`` is softened with its springs and stays
    positive semi-definite (a per-bond tau alone would make the bilinear form indefinite).
``"arithmetic"`` / ``"harmonic"``
    dissertation eqs. 4.5.1-4.5.2: the arithmetic or harmonic mean of the two end phases' ``k``
    (and of their ``tau``).

The series rule is best or tied best in all five laminates of ``benchmarks/bench_interface_rules.py``
(first-order convergence to the exact laminate stiffness, including contrast 1e3 and a
nu = 0.4999 phase, where the arithmetic and harmonic rules of the dissertation fail), which is
why it is the default; see BENCHMARKS.md.

Particles left in clusters that do not wrap around the periodic box (islands inside voids) carry
no load and would make the stiffness matrix singular; they are removed and counted in
``model.info['removed_floating']``.
"""

from __future__ import annotations

import os
import warnings

import numpy as np

from rve.scene import Homogeneous, Laminate, Scene
from rve.errors import InputError

from . import _kernels_graph
from .calibration import BondParameters, calibrate
from .model import BOND_BULK, BOND_INTERFACE, ParticleModel
from .structures import get_structure

__all__ = ["discretize", "estimate_memory", "perfect_lattice", "ModelTooLargeError", "INTERFACE_RULES"]

INTERFACE_RULES = ("series", "arithmetic", "harmonic")
DEFAULT_CELLS = 32


class ModelTooLargeError(InputError):
    """The requested model would not fit in memory."""


def _available_memory() -> int:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:  # pragma: no cover - non-Linux
        pass
    return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))  # pragma: no cover


def check_memory(est: dict, max_memory: float | None, what: str) -> None:
    """Refuse a model whose estimate ``est`` (from ``estimate_memory``) exceeds the limit."""
    limit = _available_memory() if max_memory is None else float(max_memory)
    if est["bytes"] > limit:
        raise ModelTooLargeError(
            f"{what} has about {est['particles']:,} particles and {est['bonds']:,} bonds and needs about "
            f"{est['bytes'] / 2**30:.2f} GiB, more than the {limit / 2**30:.2f} GiB available; lower `cells` "
            "or raise `max_memory`."
        )


def estimate_memory(structure: str, grid, shells: int | None = None, n_rhs: int = 6) -> dict:
    """Estimated peak bytes of building and homogenizing a full lattice on ``grid`` cells.

    Counted: site arrays and bond arrays with their build temporaries, CG work vectors for
    ``n_rhs`` load cases and the FFT preconditioner blocks. Measured against the benchmark to be
    within about 30 %.
    """
    st = get_structure(structure, shells)
    grid = np.asarray(grid, dtype=np.int64)
    n = int(np.prod(grid)) * st.n_basis
    m = n * st.n_groups
    d = st.dim
    G = st.n_vcells
    build = n * (8 * d * 4 + 64) + m * (8 * (2 + 2 * d + 5) * 2)
    solve = n * d * 8 * n_rhs * 7 + n * G * 8 * 2 * n_rhs + m * 8 * 2 * n_rhs
    fft = int(np.prod(grid)) * (d * st.n_basis) ** 2 * 16
    return {"particles": n, "bonds": m, "bytes": int(build + solve + fft)}


def _resolve_cells(scene: Scene, cells) -> int:
    if cells is None:
        return 1 if isinstance(scene, Homogeneous) else DEFAULT_CELLS
    if isinstance(cells, bool) or not isinstance(cells, (int, np.integer)):
        raise TypeError(f"`cells` must be a positive integer; got {type(cells).__name__} {cells!r}.")
    if cells < 1:
        raise ValueError(f"`cells` must be >= 1; got {cells}.")
    return int(cells)


def _param_key(phase, plane):
    return (phase.material, plane)


def _lattice_group_map(st, R_rel: np.ndarray, material) -> np.ndarray:
    """perm[g_lattice] = crystal-frame group seen by a phase whose crystal frame is R_rel from the lattice's."""
    if material.symmetry == "isotropic" or np.allclose(R_rel, np.eye(st.dim), atol=1e-12):
        return np.arange(st.n_groups)
    reps = st.vectors[st.half]
    n = reps / np.linalg.norm(reps, axis=1)[:, None]
    perm = st.group_of_directions(n @ R_rel)  # rows: R_rel^T n
    if np.any(perm < 0):
        return None
    return perm



def _lattice_bonds(st, grid):
    """Sites and bonds of a full periodic lattice of ``grid`` conventional cells.

    Returns fractional site coordinates (cell units, cell-major / basis-minor order), their
    half-integer codes, and one bond per site and direction group: (i, j, group, shift), plus the
    direction-group vectors in half-units.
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
    return frac, h, i, j, g, q.reshape(-1, d), hv


def perfect_lattice(params: BondParameters, grid, rotation=None) -> ParticleModel:
    """A defect-free periodic lattice with uniform parameters (the FFT reference medium)."""
    st = params.structure
    d = st.dim
    grid = np.asarray(grid, dtype=np.int64)
    R = np.eye(d) if rotation is None else np.asarray(rotation, float)
    edge = np.diag(st.cell)
    a = params.spacing
    frac, h, bi, bj, bg, bs, hv = _lattice_bonds(st, grid)
    vec = (hv[bg] / 2.0) * edge * a
    n = len(frac)
    return ParticleModel(
        positions=(frac * edge * a) @ R.T, cell=np.diag(grid * edge * a) @ R.T,
        bonds=np.stack([bi, bj], axis=1), shifts=bs, vectors=vec @ R.T, k=params.k[bg],
        tau=np.stack([params.tau[bg], params.tau[bg]], axis=1), vcell=st.vcell[st.half][bg], group=bg,
        phase=np.zeros(n, dtype=np.int64), n_vcells=st.n_vcells, pinned=np.zeros(1, dtype=np.int64),
        component=np.zeros(n, dtype=np.int64), structure=st.name, shells=st.n_shells, spacing=a,
        thickness=params.thickness, grid=grid, site=np.arange(n), lattice_rotation=R, reference=params,
        info={"reference": True},
    )


def discretize(scene: Scene, structure: str = "bcc", cells: int | None = None, *, shells: int | None = None,
               interface: str = "series", max_memory: float | None = None, check_stability: bool = True,
               gb_threshold: float | None = None, gb_rule: str = "mean",
               gb_compensation: str | None = None, gb_fill_gaps: bool | None = None) -> ParticleModel:
    """Build the particle model of ``scene`` on a ``structure`` lattice with ``cells`` cells per box edge.

    Parameters
    ----------
    scene : a scene from ``rve`` (homogeneous, laminate, voxels, ...).
    structure : 'sc', 'bcc', 'fcc' (3D scenes) or 'hex', 'square' (2D scenes).
    cells : conventional lattice cells along the box edge (along the stacking normal for a
        laminate, along x for a voxel image). Default: 1 for a homogeneous scene (its smallest
        periodic cell), 32 otherwise.
    shells : neighbour shells (default 2 in 3D and on 'square', 1 on 'hex').
    interface : 'series' (default), 'arithmetic' or 'harmonic'; see the module docstring.
    max_memory : refuse models estimated above this many bytes (default: available memory).
    check_stability : passed to ``calibrate``.
    gb_threshold, gb_rule : grain-boundary options of scenes that carry one lattice per grain
        (polycrystals; see ``lattice.grains``): overlap distance in particle radii (default 1.2)
        and the rule for bonds across a boundary ('mean', 'min' or 'max').
    gb_compensation : polycrystals only (``lattice.grains``, item 6): 'auto' (default) is
        'affine' for nearly isotropic crystals, 'balance' for other crystals whose hydrostatic
        stress is hydrostatic (cubic, square-symmetric 2D) and 'none' otherwise; 'balance'
        re-weights the boundary springs so that a uniform hydrostatic strain is an exact
        equilibrium with the crystal's energy (``K`` exact, ``lattice.gb_balance``), 'affine'
        does so for all six strain modes at once (least squares); 'energy' scales the irregular
        particles' parameters to the crystal's affine hydrostatic energy; 'none' keeps the raw
        overlap-deletion boundaries.
    gb_fill_gaps : polycrystals only (``lattice.grains``, item 2): refill the gaps that overlap
        resolution leaves with each grain's own sites just outside its cell. Default: True in 2D
        (cluster replacement), False in 3D.

    Raises
    ------
    ValueError
        Unknown structure or rule, a lattice of the wrong dimension, ``cells`` too small for the
        shells along a heterogeneous axis, a phase orientation the global lattice cannot carry.
    ModelTooLargeError
        The memory estimate exceeds ``max_memory``.
    lattice.CalibrationError
        A phase cannot be represented on (or is unstable on) this lattice.
    """
    if not isinstance(scene, Scene):
        raise TypeError(f"`scene` must be a scene from rve (e.g. rve.homogeneous); got {type(scene).__name__}.")
    if getattr(scene, "lattice_per_phase", False):
        from .grains import discretize_grains

        if gb_compensation is None:
            gb_compensation = "auto"
        return discretize_grains(scene, structure, cells, shells=shells, max_memory=max_memory,
                                 check_stability=check_stability, gb_threshold=gb_threshold, gb_rule=gb_rule,
                                 gb_compensation=gb_compensation, gb_fill_gaps=gb_fill_gaps)
    if gb_threshold is not None or gb_rule != "mean" or gb_compensation is not None or gb_fill_gaps is not None:
        raise ValueError(
            "`gb_threshold`, `gb_rule`, `gb_compensation` and `gb_fill_gaps` apply only to scenes with one lattice per grain "
            "(rve.polycrystal); "
            f"this is a {scene.kind} scene."
        )
    if interface not in INTERFACE_RULES:
        raise ValueError(f"`interface` must be one of {', '.join(map(repr, INTERFACE_RULES))}; got {interface!r}.")
    st = get_structure(structure, shells)
    if st.dim != scene.dim:
        lat = "'sc', 'bcc', 'fcc'" if scene.dim == 3 else "'hex', 'square'"
        raise ValueError(
            f"`structure` {structure!r} is a {st.dim}D lattice but the scene is {scene.dim}D; use one of {lat}."
        )
    ncell = _resolve_cells(scene, cells)
    d = st.dim
    conv = st.cell  # (d, d) diagonal for all structures
    edge = np.diag(conv)
    rmax = st.max_bond_length
    # -- grid and spacing ---------------------------------------------------------------------
    if isinstance(scene, Homogeneous):
        grid = np.full(d, ncell, dtype=np.int64)
        a = float(scene.box[0] / (ncell * edge[0]))
        oriented = [p for p in scene.phases if p.material.symmetry != "isotropic"] or list(scene.phases)
        R_lat = oriented[0].rotation
        hetero = np.zeros(d, dtype=bool)
    elif isinstance(scene, Laminate):
        grid = np.ones(d, dtype=np.int64)
        grid[scene.normal] = ncell
        a = float(scene.box[scene.normal] / (ncell * edge[scene.normal]))
        # the one-column lattice is turned with the first anisotropic ply; the others must differ from it by
        # lattice symmetries (multiples of 90 degrees about the normal for cubic lattices)
        oriented = [p for p in scene.phases if p.material.symmetry != "isotropic"] or list(scene.phases)
        R_lat = oriented[0].rotation
        hetero = np.zeros(d, dtype=bool)
        hetero[scene.normal] = True
    else:
        a = float(scene.box[0] / (ncell * edge[0]))
        grid = np.maximum(1, np.round(scene.box / (a * edge)).astype(np.int64))
        R_lat = np.eye(d)
        hetero = np.ones(d, dtype=bool)
    too_small = hetero & (grid * edge < 2 * rmax - 1e-12)
    if np.any(too_small):
        need = int(np.ceil(2 * rmax / edge[too_small].min()))
        raise ValueError(
            f"`cells` = {ncell} is too small for {st.n_shells} neighbour shell(s) of {st.name!r}: bonds reach "
            f"{rmax:.3g} cells, so each heterogeneous box edge needs at least {need} cells "
            f"(got {grid.tolist()}). Increase `cells`."
        )
    est = estimate_memory(st.name, grid, st.n_shells)
    check_memory(est, max_memory, f"a {st.name} model with {grid.tolist()} cells")
    model_box = grid * edge * a
    frac, h, bi, bj, bg, bs, hv = _lattice_bonds(st, grid)
    G = st.n_groups
    # Shift the lattice off the cell faces (sc/square: voxel centres; bcc/fcc/hex: quarter points)
    # so that no particle sits on a phase boundary that coincides with a cell face.
    offset = 0.5 if st.n_basis == 1 else 0.25
    x_lat = (frac + offset) * edge * a  # lattice frame, axis-aligned box (0, model_box)
    scale = scene.box / model_box
    if isinstance(scene, Homogeneous):
        phase = np.zeros(len(frac), dtype=np.int64)
    else:
        phase = np.asarray(scene.phase_at(x_lat * scale), dtype=np.int64)
    void_phase = [i for i, p in enumerate(scene.phases) if p is None]
    solid = phase >= 0
    if void_phase:
        solid &= ~np.isin(phase, void_phase)
    keep = solid[bi] & solid[bj]
    bi, bj, bg, bs = bi[keep], bj[keep], bg[keep], bs[keep]
    # -- parameters -------------------------------------------------------------------------------
    thickness = 1.0
    cache: dict = {}
    n_ph = len(scene.phases)
    Kp = np.zeros((n_ph, G))
    Tp = np.zeros((n_ph, G))
    params = [None] * n_ph
    perms = np.zeros((n_ph, G), dtype=np.int64)
    for p, ph in enumerate(scene.phases):
        if ph is None:
            continue
        key = _param_key(ph, scene.plane)
        if key not in cache:
            cache[key] = calibrate(ph.material, st.name, shells=st.n_shells, spacing=a, plane=scene.plane,
                                   thickness=thickness, check_stability=check_stability)
        bp = cache[key]
        R_rel = R_lat.T @ (ph.rotation if ph.rotation.shape[0] == d else ph.rotation[:d, :d])
        perm = _lattice_group_map(st, R_rel, ph.material)
        if perm is None:
            raise ValueError(
                f"phase {p} ({ph.name or ph.material!r}) is rotated by a rotation that is not a symmetry of the "
                f"{st.name} lattice, so it cannot share one global lattice with the other phases. Laminate "
                "plies on one column of cells must differ from the first ply by multiples of 90 degrees "
                "(e.g. 0/90 or +45/-45, not 0/45); "
                "rotate the material instead (e.g. an Anisotropic stiffness in the sample frame) if the "
                "lattice can represent it, or use an orientation the lattice carries."
            )
        Kp[p] = bp.k[perm]
        Tp[p] = bp.tau[perm]
        perms[p] = perm
        params[p] = bp
    pi, pj = phase[bi], phase[bj]
    ki, kj = Kp[pi, bg], Kp[pj, bg]
    ti, tj = Tp[pi, bg], Tp[pj, bg]
    k = ki.copy()
    tau = np.stack([ti, tj], axis=1)
    w = np.ones_like(tau)
    vec_lat = (hv[bg] / 2.0) * edge * a  # (m, d) lattice frame
    # bonds needing an interface treatment: ends in different phases, or crossing a third phase
    mid = (x_lat[bi] + 0.5 * vec_lat)
    mid_phase = np.asarray(scene.phase_at((mid % model_box) * scale), dtype=np.int64) if not isinstance(scene, Homogeneous) else pi
    iface = (pi != pj) | (mid_phase != pi)
    n_iface = int(iface.sum())
    kind = np.where(iface, BOND_INTERFACE, BOND_BULK).astype(np.int8)
    end_groups = np.stack([perms[pi, bg], perms[pj, bg]], axis=1)
    removed_void_bonds = 0
    if n_iface:
        ib = np.flatnonzero(iface)
        if interface == "series":
            ns = 16
            s = (np.arange(ns) + 0.5) / ns
            pts = x_lat[bi[ib]][:, None, :] + s[None, :, None] * vec_lat[ib][:, None, :]
            ph_s = np.asarray(scene.phase_at((pts.reshape(-1, d) % model_box) * scale), dtype=np.int64).reshape(len(ib), ns)
            is_void = (ph_s < 0) | np.isin(ph_s, void_phase) if void_phase else (ph_s < 0)
            ph_c = np.where(is_void, 0, ph_s)
            kk = Kp[ph_c, bg[ib][:, None]]
            if np.any(kk[~is_void] <= 0):
                raise ValueError(
                    "the 'series' interface rule needs positive springs in every phase, but a phase has a "
                    "spring <= 0 on this lattice; use interface='arithmetic'."
                )
            with np.errstate(divide="ignore"):
                comp = np.where(is_void, np.inf, 1.0 / np.where(is_void, 1.0, kk)).sum(axis=1) / ns
            k[ib] = np.where(np.isfinite(comp), 1.0 / comp, 0.0)
            # Each end weighs the bond in its volumetric sums by the spring's softening w = k/k_end:
            # the volumetric term 1/2 T (sum w dl)^2 of an interface particle is softened with its
            # springs and stays positive semi-definite (a negative tau of a nu < 1/4 phase would
            # otherwise eat the bulk stiffness of interface particles, and an unweighted sum with a
            # per-bond tau is an indefinite bilinear form), and no huge tau of a nearly
            # incompressible phase is spread onto its compressible neighbours.
            with np.errstate(divide="ignore", invalid="ignore"):
                wi = np.where(ki[ib] != 0, k[ib] / ki[ib], 1.0)
                wj = np.where(kj[ib] != 0, k[ib] / kj[ib], 1.0)
            w[ib, 0], w[ib, 1] = wi, wj
            tau[ib, 0], tau[ib, 1] = ti[ib] * wi, tj[ib] * wj
        elif interface == "arithmetic":
            k[ib] = 0.5 * (ki[ib] + kj[ib])
            tau[ib, 0] = tau[ib, 1] = 0.5 * (ti[ib] + tj[ib])
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                kh = 2.0 * ki[ib] * kj[ib] / (ki[ib] + kj[ib])
                th = 2.0 * ti[ib] * tj[ib] / (ti[ib] + tj[ib])
            if not (np.all(np.isfinite(kh)) and np.all(np.isfinite(th))):
                raise ValueError(
                    "the 'harmonic' interface rule is undefined here (two phases have opposite parameters "
                    "summing to zero); use interface='series' or 'arithmetic'."
                )
            k[ib] = kh
            tau[ib, 0] = tau[ib, 1] = th
        dead = k == 0.0
        if interface == "series" and np.any(dead):
            dead &= (tau[:, 0] == 0.0)
            removed_void_bonds = int(dead.sum())
            live = ~dead
            bi, bj, bg, bs, k, tau, w, vec_lat, kind, end_groups = (
                bi[live], bj[live], bg[live], bs[live], k[live], tau[live], w[live], vec_lat[live], kind[live],
                end_groups[live])
            n_iface -= removed_void_bonds
    # -- connectivity: drop particles that do not wrap around the box ---------------------------------
    n_sites = len(frac)
    present = np.zeros(n_sites, dtype=bool)
    present[solid] = True
    if present.all() and removed_void_bonds == 0:
        # a complete periodic lattice is one wrapping cluster: skip the graph search
        comp = np.zeros(n_sites, dtype=np.int64)
        floating = np.zeros(n_sites, dtype=bool)
    else:
        comp, wraps = _kernels_graph.components(n_sites, bi, bj, bs)
        has_bond = np.zeros(n_sites, dtype=bool)
        has_bond[bi] = True
        has_bond[bj] = True
        floating = present & ~(wraps[comp] & has_bond)
    n_floating = int(floating.sum())
    keep_site = present & ~floating
    if not np.any(keep_site):
        raise ValueError(
            "no load-bearing particles are left: the solid phase does not percolate through the periodic box "
            "(every cluster is floating). Check the label image or lower the void fraction."
        )
    new_index = -np.ones(n_sites, dtype=np.int64)
    new_index[keep_site] = np.arange(int(keep_site.sum()))
    live = keep_site[bi] & keep_site[bj]
    bi, bj, bg, bs, k, tau, w, vec_lat, kind, end_groups = (
        bi[live], bj[live], bg[live], bs[live], k[live], tau[live], w[live], vec_lat[live], kind[live], end_groups[live])
    bonds = np.stack([new_index[bi], new_index[bj]], axis=1)
    comp_kept = comp[keep_site]
    uniq, first = np.unique(comp_kept, return_index=True)
    comp_new = np.searchsorted(uniq, comp_kept)
    if floating.any():
        warnings.warn(
            f"removed {n_floating} particle(s) in {len(np.unique(comp[floating]))} floating cluster(s) that "
            "are not connected around the periodic box (they carry no load).",
            stacklevel=2,
        )
    # -- assemble the model ------------------------------------------------------------------------------
    positions = x_lat[keep_site] @ R_lat.T
    cell = (np.diag(model_box)) @ R_lat.T
    vectors = vec_lat @ R_lat.T
    vcell = st.vcell[st.half][bg]
    ph_kept = phase[keep_site]
    weights = np.bincount(ph_kept, minlength=n_ph).astype(float)
    weights /= weights.sum()
    ref = BondParameters(st, weights @ Kp, weights @ Tp, a, thickness, "reference")
    fractions = np.bincount(phase[present], minlength=n_ph) / n_sites
    info = {
        "structure": st.name,
        "shells": st.n_shells,
        "grid": grid.tolist(),
        "spacing": a,
        "sites": n_sites,
        "particles": int(keep_site.sum()),
        "bonds": int(len(bonds)),
        "interface_rule": interface,
        "interface_bonds": n_iface,
        "void_bonds_removed": removed_void_bonds,
        "removed_floating": n_floating,
        "components": int(len(uniq)),
        "phase_fractions_discrete": fractions.tolist(),
        "box_scale": scale.tolist(),
        "memory_estimate_bytes": est["bytes"],
        "schemes": sorted({bp.scheme for bp in params if bp is not None}),
    }
    return ParticleModel(
        positions=positions, cell=cell, bonds=bonds, shifts=bs, vectors=vectors, k=k, tau=tau, w=w,
        vcell=vcell, group=bg, phase=ph_kept, n_vcells=st.n_vcells, pinned=first,
        component=comp_new, structure=st.name, shells=st.n_shells, spacing=a, plane=scene.plane,
        thickness=thickness, grid=grid, site=np.flatnonzero(keep_site), lattice_rotation=R_lat,
        reference=ref, info=info, kind=kind, end_groups=end_groups,
    )
