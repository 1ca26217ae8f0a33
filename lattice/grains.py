"""Discretize a polycrystal with one rotated lattice per grain (Chen 2015, Secs. 3.3.4 and 3.5.3).

:func:`build_rotated_grains` (chosen by ``lattice.discretize`` for ``boundaries={"lattice":
"rotated"}``) fills each grain ``g`` (crystal -> sample rotation ``R_g``) with its rotated lattice
``x = R_g y`` about the common origin and keeps the sites the periodic tessellation assigns to
``g``; resolves the overlaps at the boundaries (particles closer than ``threshold * R``,
``R = r_nn / 2``: the seam pairs of one grain merged and overlap deletion in 3D, cluster
replacement in 2D, optionally refilling gaps); finds every bond shorter than the cutoff with a
periodic neighbour search, each in the shell of its length (:func:`bond_cutoffs`); gives each bond
end the crystal's spring and volumetric weight for the direction group it sees in its own grain's
frame (``rule`` combines the two ends' springs across a boundary; a polycrystal of several
crystals, ``scene.crystal`` None, calibrates each grain to its own phase's crystal,
:func:`grain_calibrations`, and is not compensated); and compensates the soft
boundaries (``compensation``: the hydrostatic or affine balance of ``lattice.gb_balance``, or one
energy factor). Floating clusters are removed as in every build. The report is a
``lattice.report.RotatedGrainsReport`` (``gb_mask``: particles with a bond to another grain;
``irregular_mask``: those whose bond set differs from the perfect lattice's, the seam included).

The steps in detail, with the measurements behind each default (thresholds, gap filling,
compensations), are in ``docs/design/grain_boundaries.md``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from rve.errors import InputError
from rve.estimates import isotropic_moduli_reuss
from rve.periodic import min_image as _min_image
from rve.periodic import wrap as _wrap
from rve.tensors import bulk_shear_from_stiffness, young_poisson_from_bulk_shear

from .calibration import calibrate
from .gb_balance import affine_balance, hydrostatic_balance, is_hydrostatically_isotropic
from .graph import BondGraph, assemble, remove_floating
from .memory import check_memory, estimate_grain_memory
from .model import BOND_BULK, BOND_GRAIN_BOUNDARY, ParticleModel
from .options import GrainBoundaries, check_dimension, resolve_cells
from .report import RotatedGrainsReport
from .steps import boundary_particles, check_grains, check_relaxation, grain_sizes, report_counts
from .structures import get_structure

__all__ = ["build_rotated_grains", "AFFINE_GAP", "AFFINE_MAX_POISSON", "FILL_MIN_DISTANCE_3D", "bond_cutoffs",
           "grain_calibrations"]

_ETA = 0.01  # window shift in cells: keeps exact lattice sites off the periodic window edges
_MAX_REPLACE_ROUNDS = 100


def _lattice_lengths(st) -> np.ndarray:
    """Distinct neighbour distances of the untruncated lattice (units of a), ascending."""
    d = st.dim
    rng = np.arange(-3, 4)
    cells = np.stack(np.meshgrid(*([rng] * d), indexing="ij"), axis=-1).reshape(-1, d)
    pts = ((cells[:, None, :] + st.basis[None, :, :]).reshape(-1, d)) @ st.cell
    L = np.linalg.norm(pts, axis=1)
    return np.unique(np.round(L[L > 1e-9], 9))


def bond_cutoffs(structure: str, shells: int | None = None) -> np.ndarray:
    """Upper length limits ``m_s`` (units of a) of the shells; the last one is the cutoff ``r_c``.

    ``m_s = (l_s + l_{s+1}) / 2`` with ``l`` the shell lengths of the untruncated lattice.
    """
    st = get_structure(structure, shells)
    L = _lattice_lengths(st)
    S = st.n_shells
    return 0.5 * (L[:S] + L[1:S + 1])


def _grain_windows(scene, a, edge):
    """Per-grain bounding boxes (lo, hi) of the minimum-image offsets from the seed."""
    box = scene.box
    seeds = scene.seeds.points
    n = scene.n_grains
    shape = tuple(max(8, int(math.ceil(L / (a * e)))) for L, e in zip(box, edge))
    img = scene.label_image(shape)
    h = box / np.asarray(shape)
    axes = [(np.arange(m) + 0.5) * h[k] for k, m in enumerate(shape)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, scene.dim)
    lab = img.ravel()
    delta = _min_image(centres - seeds[lab], box)
    lo = np.zeros((n, scene.dim))  # the seed itself (offset 0) is always inside
    hi = np.zeros((n, scene.dim))
    for k in range(scene.dim):
        np.minimum.at(lo[:, k], lab, delta[:, k])
        np.maximum.at(hi[:, k], lab, delta[:, k])
    margin = 1.5 * float(np.linalg.norm(h)) + a * float(edge.max())
    half = 0.5 * box
    shift = _ETA * a
    lo = np.maximum(lo - margin, -half + shift)
    hi = np.minimum(hi + margin, half + shift)
    return lo, hi, img


def _fill_grains(scene, st, a, reserve_depth: float = 0.0):
    """Candidate sites of every grain's rotated lattice kept where the tessellation says so, and
    the reserve ``(x, grain)`` of sites up to ``reserve_depth`` outside their own cell (empty for 0)."""
    rxs, rgs = [], []
    d = st.dim
    edge = np.diag(st.cell)
    box = scene.box
    seeds = scene.seeds.points
    lo, hi, img = _grain_windows(scene, a, edge)
    half = 0.5 * box
    shift = _ETA * a
    xs, gs = [], []
    n_candidates = 0
    for g in range(scene.n_grains):
        R = scene.phases[g].rotation
        R = R if R.shape[0] == d else R[:d, :d]
        corners = np.stack(np.meshgrid(*[[lo[g, k], hi[g, k]] for k in range(d)], indexing="ij"), axis=-1)
        y = (corners.reshape(-1, d) + seeds[g]) @ R  # lattice-frame coordinates y = R^T x
        cmin = np.floor(y.min(axis=0) / (a * edge)).astype(np.int64) - 1
        cmax = np.ceil(y.max(axis=0) / (a * edge)).astype(np.int64) + 1
        ranges = [np.arange(cmin[k], cmax[k] + 1) for k in range(d)]
        cells = np.stack(np.meshgrid(*ranges, indexing="ij"), axis=-1).reshape(-1, d)
        for start in range(0, cells.shape[0], 1 << 18):
            c = cells[start:start + (1 << 18)]
            yy = ((c[:, None, :] + st.basis[None, :, :]) * edge * a).reshape(-1, d)
            delta = yy @ R.T - seeds[g]
            inside = np.all((delta >= lo[g]) & (delta < hi[g]) & (delta >= -half + shift) & (delta < half + shift),
                            axis=1)
            delta = delta[inside]
            n_candidates += delta.shape[0]
            x = _wrap(seeds[g] + delta, box)
            ph = scene.phase_at(x)
            keep = ph == g
            xs.append(x[keep])
            gs.append(np.full(int(keep.sum()), g, dtype=np.int64))
            if reserve_depth > 0.0:  # sites of g just outside its cell: candidates to fill gaps
                out = np.flatnonzero(~keep)
                depth = scene.boundary_depth(x[out], g, ph[out])
                near = out[depth <= reserve_depth]
                rxs.append(x[near])
                rgs.append(np.full(near.size, g, dtype=np.int64))
    X = np.concatenate(xs) if xs else np.zeros((0, d))
    grain = np.concatenate(gs) if gs else np.zeros(0, dtype=np.int64)
    reserve = (np.concatenate(rxs) if rxs else np.zeros((0, d)), np.concatenate(rgs) if rgs else np.zeros(0, np.int64))
    return X, grain, n_candidates, img, reserve


def _merge_seam_pairs(X, grain, box, thr):
    """Seam step of the 3D overlap resolution: overlapping pairs of *one* grain (its lattice
    against its own periodic image) become one particle at their periodic midpoint.

    Pairs are visited in lexicographic order and a particle joins at most one merge, so the
    result is deterministic. Returns the new positions (the lower index of each pair moved),
    the mask of the particles left and the number of overlapping pairs (of any grains).
    """
    n = X.shape[0]
    alive = np.ones(n, dtype=bool)
    if n < 2:
        return X, alive, 0
    pairs = cKDTree(X, boxsize=box).query_pairs(thr, output_type="ndarray")
    if pairs.shape[0] == 0:
        return X, alive, 0
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    seam = pairs[grain[pairs[:, 0]] == grain[pairs[:, 1]]]
    used = np.zeros(n, dtype=bool)
    first, second = [], []
    for i, j in seam.tolist():
        if not (used[i] or used[j]):
            used[i] = used[j] = True
            first.append(i)
            second.append(j)
    X = X.copy()
    if first:
        i, j = np.array(first), np.array(second)
        X[i] = _wrap(X[i] + 0.5 * _min_image(X[j] - X[i], box), box)
        alive[j] = False
    return X, alive, int(pairs.shape[0])


def _delete_overlaps(X, grain, box, thr):
    """3D overlap deletion (``docs/design/grain_boundaries.md`` item 2); returns the keep mask and the pair count."""
    n = X.shape[0]
    alive = np.ones(n, dtype=bool)
    if n < 2:
        return alive, 0
    pairs = cKDTree(X, boxsize=box).query_pairs(thr, output_type="ndarray")
    if pairs.shape[0] == 0:
        return alive, 0
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    deg = np.bincount(pairs.ravel(), minlength=n)
    # rank: more overlaps first, then higher grain, then higher index -> the one deleted
    key_i = (deg[pairs[:, 0]], grain[pairs[:, 0]], pairs[:, 0])
    key_j = (deg[pairs[:, 1]], grain[pairs[:, 1]], pairs[:, 1])
    ki = np.stack(key_i, axis=1)
    kj = np.stack(key_j, axis=1)
    first_diff = np.argmax(ki != kj, axis=1)
    rows = np.arange(len(pairs))
    i_loses = ki[rows, first_diff] > kj[rows, first_diff]
    victim = np.where(i_loses, pairs[:, 0], pairs[:, 1]).tolist()
    other = np.where(i_loses, pairs[:, 1], pairs[:, 0]).tolist()
    al = alive.tolist()
    for v, o in zip(victim, other):
        if al[v] and al[o]:
            al[v] = False
    return np.array(al, dtype=bool), int(pairs.shape[0])


def _fill_gaps(X, grain, reserve, box, thr):
    """Add reserve sites that overlap nothing (no particle closer than ``thr``), deepest gap first,
    so that the particle set is maximal: no reserve site can be added afterwards."""
    RX, Rg = reserve
    if RX.shape[0] == 0 or X.shape[0] == 0:
        return X, grain, 0
    dist, _ = cKDTree(X, boxsize=box).query(RX)
    ok = np.flatnonzero(dist >= thr)
    if ok.size == 0:
        return X, grain, 0
    order = ok[np.argsort(-dist[ok], kind="stable")]
    C = RX[order]
    pairs = cKDTree(C, boxsize=box).query_pairs(thr, output_type="ndarray")
    nbr = [[] for _ in range(C.shape[0])]
    for i, j in pairs.tolist():
        nbr[i].append(j)
        nbr[j].append(i)
    taken = np.zeros(C.shape[0], dtype=bool)
    blocked = np.zeros(C.shape[0], dtype=bool)
    for i in range(C.shape[0]):
        if not blocked[i]:
            taken[i] = True
            blocked[nbr[i]] = True
    return np.concatenate([X, C[taken]]), np.concatenate([grain, Rg[order][taken]]), int(taken.sum())


def _replace_clusters(X, grain, box, thr):
    """2D cluster replacement by the periodic centroid (``docs/design/grain_boundaries.md`` item 2)."""
    n_pairs_total = 0
    for _ in range(_MAX_REPLACE_ROUNDS):
        n = X.shape[0]
        pairs = cKDTree(X, boxsize=box).query_pairs(thr, output_type="ndarray") if n > 1 else np.zeros((0, 2), int)
        if pairs.shape[0] == 0:
            return X, grain, n_pairs_total
        n_pairs_total += int(pairs.shape[0])
        A = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        nc, lab = connected_components(A, directed=False)
        size = np.bincount(lab, minlength=nc)
        in_cluster = size[lab] > 1
        idx = np.flatnonzero(in_cluster)
        order = idx[np.argsort(lab[idx], kind="stable")]
        new_x, new_g = [], []
        bounds = np.flatnonzero(np.diff(lab[order])) + 1
        for members in np.split(order, bounds):
            ref = X[members[0]]
            c = ref + _min_image(X[members] - ref, box).mean(axis=0)
            counts = np.bincount(grain[members])
            new_x.append(_wrap(c, box))
            new_g.append(int(np.argmax(counts)))  # argmax takes the lowest grain on ties
        X = np.concatenate([X[~in_cluster], np.array(new_x)])
        grain = np.concatenate([grain[~in_cluster], np.array(new_g, dtype=np.int64)])
    raise RuntimeError(  # pragma: no cover - every round reduces the particle count
        f"cluster replacement did not converge in {_MAX_REPLACE_ROUNDS} rounds; lower `gb_threshold`."
    )


def _groups_per_end(st, n, R_end, shell):
    """Direction group of unit vectors ``n`` (sample frame) in the crystal frames ``R_end``."""
    nc = np.einsum("mi,mij->mj", n, R_end)  # n_c = R^T n
    out = np.empty(n.shape[0], dtype=np.int64)
    U = st.vectors / np.linalg.norm(st.vectors, axis=1)[:, None]
    for s in range(st.n_shells):
        sel = np.flatnonzero(shell == s)
        cand = np.flatnonzero(st.shell == s)
        if sel.size == 0:
            continue
        best = np.argmax(nc[sel] @ U[cand].T, axis=1)
        out[sel] = st.group[cand[best]]
    return out


def _energy_compensation(scene, X, box, bonds, vec, k, tau, shell, irregular, n_cells) -> float:
    """Common factor of the irregular particles' parameters that makes the hydrostatic affine energy exact."""
    C = np.asarray(getattr(scene.crystal, "stiffness", scene.crystal), float) if scene.dim == 3 else np.zeros(0)
    if C.shape != (6, 6):
        raise ValueError("`gb_compensation='energy'` needs a 3D crystal with a (6, 6) stiffness; "
                         f"got a {scene.dim}D scene.")
    K0 = float(C[:3, :3].sum()) / 9.0  # exact for any orientation set when the crystal is cubic
    n = X.shape[0]
    dl = 0.5 * np.linalg.norm(vec, axis=1)  # half elongations of eps0 = 1 hydrostatic strain
    # per-particle affine energy: 1/2 k dl^2 per bond end plus 1/2 P S per particle and cell
    U_pair = 0.5 * k * dl**2
    U_p = np.zeros(n)
    np.add.at(U_p, bonds[:, 0], U_pair)
    np.add.at(U_p, bonds[:, 1], U_pair)
    S = np.zeros((n, n_cells))
    P = np.zeros((n, n_cells))
    for e in (0, 1):
        np.add.at(S, (bonds[:, e], shell), dl)
        np.add.at(P, (bonds[:, e], shell), tau[:, e] * dl)
    U_p += 0.5 * np.sum(P * S, axis=1)
    U_irr = float(U_p[irregular].sum())
    if not irregular.any() or U_irr <= 0.0:
        return 1.0
    target = 4.5 * K0 * float(np.prod(box))
    s = (target - float(U_p[~irregular].sum())) / U_irr
    if not s > 0.0:
        raise ValueError(f"boundary energy compensation needs a positive factor; got {s:.3g}. Raise `cells`.")
    return s


#: ``gb_compensation='auto'`` balances every uniform strain (``'affine'``) when the crystal's Voigt
#: and Reuss shear moduli differ by less than this fraction (the polycrystal is then affine to
#: that accuracy, e.g. W) and its Poisson's ratio is at most ``AFFINE_MAX_POISSON``, and only the
#: hydrostatic one (``'balance'``) otherwise.
AFFINE_GAP = 1e-3
#: Above this Poisson's ratio the affine balance over-stiffens shear (isotropic grains, 4 grains,
#: 12 cells, isotropic part of the full C: nu 0.3 -1.65 % against -3.26 % with 'balance', nu 0.45
#: +8.1 % against +0.04 %; ``benchmarks/bench_grain_poisson.py``, BENCHMARKS.md).
AFFINE_MAX_POISSON = 0.35
#: In 3D a gap site is added only where no particle is closer than this many neighbour distances
#: (the 2D rule, the overlap threshold 0.6, adds poorly bonded sites there; measured in
#: ``docs/design/grain_boundaries.md`` item 2).
FILL_MIN_DISTANCE_3D = 0.8


def _auto_compensation(C) -> str:
    if not is_hydrostatically_isotropic(C):
        return "none"
    K_V, G_V = bulk_shear_from_stiffness(C)
    G_R = isotropic_moduli_reuss(C)[1]
    # 3D Poisson's ratio; in 2D the in-plane one of the area bulk and shear moduli
    nu = young_poisson_from_bulk_shear(K_V, G_V)[1] if np.shape(C) == (6, 6) else (K_V - G_V) / (K_V + G_V)
    if G_V - G_R < AFFINE_GAP * G_R and nu <= AFFINE_MAX_POISSON:
        return "affine"
    return "balance"


def build_rotated_grains(scene, structure, cells, shells, opts: GrainBoundaries, max_memory,
                         check_stability) -> ParticleModel:
    """Builder of a polycrystal with one rotated lattice per grain (the steps of the module docstring)."""
    st, ncell, a = _grain_plan(scene, structure, shells, cells, opts.compensation)
    box = np.asarray(scene.box, float)
    R_particle = 0.5 * st.nn_distance * a
    mids = bond_cutoffs(st.name, st.n_shells) * a
    if np.any(box <= 2.0 * mids[-1]):
        raise InputError(
            f"the box {box.tolist()} must be longer than twice the bond cutoff {mids[-1]:.4g} m along every axis "
            f"(periodic neighbour search); raise `cells` (got {ncell})."
        )
    est = estimate_grain_memory(st.name, box, a, st.n_shells)
    check_memory(est, max_memory, f"a {st.name} polycrystal model with {ncell} cells per edge")
    size = grain_sizes(scene, st, a)
    bps, crystal_of = grain_calibrations(scene, st, a, check_stability)
    bp = bps[crystal_of[0]]  # the (first grain's) crystal: the report's calibration, the balance's target
    X, grain, sites = _grain_sites(scene, st, a, opts.threshold * R_particle, opts.fill_gaps)
    graph = _neighbour_graph(X, grain, box, mids)
    _grain_parameters(graph, st, (bps, crystal_of), scene, opts.rule)
    component, pinned = remove_floating(graph, stacklevel=4)
    gb_mask, irregular = _boundary_masks(graph, st, a)
    counts = check_grains(graph.phase, scene.n_grains)
    compensation = opts.compensation
    if compensation == "auto":  # grains of different crystals share no hydrostatic state to balance
        compensation = _auto_compensation(bp.stiffness) if len(bps) == 1 else "none"
    factor = 1.0
    if compensation == "energy":
        factor = _apply_energy_compensation(graph, scene, irregular, st.n_shells)
    report = RotatedGrainsReport(
        **report_counts(st, ncell, a, sites["candidates"], graph, est["bytes"],
                        tuple(dict.fromkeys(b.scheme for b in bps))),
        particle_radius=R_particle, threshold_R=opts.threshold, rule=opts.rule,
        boundary_method="overlap deletion" if st.dim == 3 else "cluster replacement",
        bond_cutoffs=tuple((mids / a).tolist()), candidates=sites["candidates"], filled=sites["filled"],
        overlap_pairs=sites["overlap_pairs"], removed_overlaps=sites["removed"],
        gap_sites_added=sites["gap_sites_added"], gb_bonds=int(np.count_nonzero(graph.kind == BOND_GRAIN_BOUNDARY)),
        gb_mask=gb_mask, irregular_mask=irregular, grain_particles=counts,
        empty_grains=tuple(int(g) for g in np.flatnonzero(counts == 0)), grain_size_spacings=float(size.mean()),
        number_density_ratio=float(graph.n_particles * st.particle_volume * (a ** st.dim) / np.prod(box)),
        compensation=compensation, compensation_factor=factor, balance=None, calibration=bp,
    )
    model = assemble(graph, component, pinned, structure=st.name, shells=st.n_shells, spacing=a,
                     n_vcells=st.n_shells, plane=scene.plane, thickness=1.0, report=report, embedding=None)
    if compensation in ("balance", "affine"):
        balance = hydrostatic_balance if compensation == "balance" else affine_balance
        k, record = balance(model, bp.stiffness, irregular)
        model = dataclasses.replace(model, k=k)
        record["hydrostatic_relaxation"] = check_relaxation(model, record, compensation)
        model = dataclasses.replace(model, report=dataclasses.replace(report, balance=record))
    return model


# -- the steps ------------------------------------------------------------------------------------------


def grain_calibrations(scene, st, a: float, check_stability: bool) -> tuple[list, np.ndarray]:
    """(bond parameters of each distinct crystal in its own frame, index of every grain's crystal).

    One crystal (``scene.crystal``) gives one calibration; a polycrystal of several crystals
    (``scene.crystal`` None, e.g. ``rve.polycrystal_from_labels`` with ``phases``) calibrates each
    grain's phase material once, on the same spacing ``a``, so every grain's lattice has the same
    sites and only the springs and volumetric weights differ.
    """
    mats = [scene.crystal] if scene.crystal is not None else [p.material for p in scene.phases]
    first: dict = {}
    for m in mats:
        first.setdefault(id(m), m)
    order = {key: i for i, key in enumerate(first)}
    bps = [calibrate(m, st.name, shells=st.n_shells, spacing=a, plane=scene.plane, check_stability=check_stability)
           for m in first.values()]
    index = np.array([order[id(m)] for m in mats] if scene.crystal is None else [0] * scene.n_grains, dtype=np.int64)
    return bps, index


def _grain_plan(scene, structure, shells, cells, compensation: str = "auto"):
    """Structure (dimension and volumetric cells checked), resolution and cell edge ``a``."""
    if scene.crystal is None and compensation not in ("auto", "none"):
        raise InputError(f"compensation={compensation!r} balances the boundaries of one crystal's grains; a "
                         "polycrystal of several crystals takes compensation='auto' or 'none'.")
    st = check_dimension(structure, shells, scene)
    if not np.array_equal(st.vcell, st.shell):
        raise InputError(
            f"{st.name!r} with {st.n_shells} shells has volumetric cells that are not whole shells (the chiral "
            "hexagonal fourth shell); a bond across a grain boundary would belong to different cells at its two "
            "ends. Use at most 3 shells."
        )
    ncell = resolve_cells(scene, cells)
    return st, ncell, float(scene.box[0] / (ncell * np.diag(st.cell)[0]))


def _grain_sites(scene, st, a, thr, fill_gaps):
    """Sites and phases steps (``docs/design/grain_boundaries.md`` items 1-2): fill every grain with
    its lattice, resolve overlaps (deletion in 3D, cluster replacement in 2D), refill gaps.
    Returns positions, grain of each particle and the counts of the report."""
    d = st.dim
    box = np.asarray(scene.box, float)
    fill = (d == 2) if fill_gaps is None else bool(fill_gaps)
    X, grain, n_candidates, _, reserve = _fill_grains(scene, st, a, reserve_depth=st.nn_distance * a if fill else 0.0)
    n_filled = X.shape[0]
    if d == 3:
        X, alive, n_overlap = _merge_seam_pairs(X, grain, box, thr)
        keep = np.flatnonzero(alive)[_delete_overlaps(X[alive], grain[alive], box, thr)[0]]
        removed = n_filled - keep.size
        X, grain = X[keep], grain[keep]
    else:
        X, grain, n_overlap = _replace_clusters(X, grain, box, thr)
        removed = n_filled - X.shape[0]
    n_gap = 0
    if fill:
        min_distance = thr if d == 2 else FILL_MIN_DISTANCE_3D * st.nn_distance * a
        X, grain, n_gap = _fill_gaps(X, grain, reserve, box, min_distance)
    return X, grain, {"candidates": int(n_candidates), "filled": int(n_filled), "overlap_pairs": int(n_overlap),
                      "removed": int(removed), "gap_sites_added": int(n_gap)}


def _neighbour_graph(X, grain, box, mids) -> BondGraph:
    """Bonds step (item 3): all pairs closer than the cutoff, each in the shell of its length."""
    r_cut = float(mids[-1])
    pairs = cKDTree(X, boxsize=box).query_pairs(r_cut, output_type="ndarray")
    pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]
    bi, bj = pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64)
    vec = _min_image(X[bj] - X[bi], box)
    ok = np.linalg.norm(vec, axis=1) < r_cut
    bi, bj, vec = bi[ok], bj[ok], vec[ok]
    shift = np.rint((X[bi] + vec - X[bj]) / box).astype(np.int64)
    shell = np.searchsorted(mids, np.linalg.norm(vec, axis=1), side="right").astype(np.int64)
    return BondGraph(box=box, positions=X, phase=grain, i=bi, j=bj, shifts=shift, vectors=vec,
                     group=np.zeros(bi.size, dtype=np.int64), vcell=shell)


def _grain_parameters(graph: BondGraph, st, calibrations, scene, rule: str) -> None:
    """Parameters and grain-boundary steps (item 4): per-end direction groups in each grain's
    crystal frame, the springs and weights of each end's own crystal (``calibrations``: the bond
    parameters of each crystal and the crystal of every grain), ``rule`` across boundaries."""
    bps, crystal_of = calibrations
    Kg = np.stack([bps[c].k for c in crystal_of])  # (n_grains, groups): each grain's crystal-frame springs
    Tg = np.stack([bps[c].tau for c in crystal_of])
    d = st.dim
    nvec = graph.vectors / np.linalg.norm(graph.vectors, axis=1)[:, None]
    Rs = np.array([p.rotation if p.rotation.shape[0] == d else p.rotation[:d, :d] for p in scene.phases])
    gi, gj = graph.phase[graph.i], graph.phase[graph.j]
    grp_i = _groups_per_end(st, nvec, Rs[gi], graph.vcell)
    grp_j = _groups_per_end(st, nvec, Rs[gj], graph.vcell)
    ki, kj = Kg[gi, grp_i], Kg[gj, grp_j]
    cross = gi != gj
    combine = {"mean": lambda: 0.5 * (ki + kj), "min": lambda: np.minimum(ki, kj), "max": lambda: np.maximum(ki, kj)}
    graph.k = np.where(cross, combine[rule](), ki)
    graph.tau = np.stack([Tg[gi, grp_i], Tg[gj, grp_j]], axis=1)
    graph.w = np.ones_like(graph.tau)
    graph.group = grp_i
    graph.end_groups = np.stack([grp_i, grp_j], axis=1)
    graph.kind = np.where(cross, BOND_GRAIN_BOUNDARY, BOND_BULK).astype(np.int8)


def _boundary_masks(graph: BondGraph, st, a):
    """Particles with a bond across a boundary, and those whose bond set differs from the perfect
    lattice's (missing or extra bonds, or a bond of irregular length; includes the seam)."""
    n = graph.n_particles
    cross = graph.kind == BOND_GRAIN_BOUNDARY
    gb_mask = boundary_particles(graph, cross)
    shell = graph.vcell
    off = np.abs(np.linalg.norm(graph.vectors, axis=1) - (st.shell_lengths() * a)[shell]) > 1e-9 * a
    z_full = np.bincount(st.shell, minlength=st.n_shells)
    coord = np.zeros((n, st.n_shells), dtype=np.int64)
    np.add.at(coord, (graph.i, shell), 1)
    np.add.at(coord, (graph.j, shell), 1)
    irregular = np.any(coord != z_full[None, :], axis=1)
    irregular[graph.i[off]] = True
    irregular[graph.j[off]] = True
    return gb_mask, irregular | gb_mask


def _apply_energy_compensation(graph: BondGraph, scene, irregular, n_cells) -> float:
    """'energy' compensation: one factor on the irregular particles' parameters (item 6)."""
    bonds = np.stack([graph.i, graph.j], axis=1)
    s_irr = _energy_compensation(scene, graph.positions, graph.box, bonds, graph.vectors, graph.k, graph.tau,
                                 graph.vcell, irregular, n_cells)
    s_p = np.where(irregular, s_irr, 1.0)
    graph.k = graph.k * 0.5 * (s_p[graph.i] + s_p[graph.j])
    graph.tau = graph.tau * np.stack([s_p[graph.i], s_p[graph.j]], axis=1)
    return float(s_irr)
