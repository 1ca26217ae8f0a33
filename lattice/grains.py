"""Discretize a polycrystal with one rotated lattice per grain (Chen 2015, Secs. 3.3.4 and 3.5.3).

``discretize_grains(scene, structure, cells)`` builds a :class:`lattice.model.ParticleModel` that
does not sit on one global lattice:

1. **Fill.** Grain ``g`` (seed ``s_g``, crystal -> sample rotation ``R_g``) gets the lattice
   ``x = R_g y``, ``y = (c + b) a`` (conventional cells ``c``, basis ``b``, edge ``a``), rotated
   about the common origin, so that grains of equal orientation share one perfect lattice (the
   fully textured polycrystal is the rotated single crystal, up to the periodic seam);
   a particle is kept when the periodic tessellation assigns it to ``g``
   (``grain_labels(x) == g``). Candidates are the lattice sites whose minimum-image offset from
   the seed lies in the grain's bounding box (measured on a voxel image with one voxel per
   conventional cell, widened by 1.5 voxel diagonals plus one cell) and in the half-open
   periodic window ``[-L/2 + eta, L/2 + eta)`` with ``eta = 0.01 a``, so no site is generated
   twice.
2. **Grain boundaries.** Particles closer than ``gb_threshold * R`` (``R = r_nn / 2``, default
   1.2 R) overlap. 3D (overlap deletion, Sec. 3.5.3): first the overlapping pairs of one
   grain (its lattice against its own periodic image: the seam) are merged at their periodic
   midpoint (lexicographic order, each particle in at most one merge); then the overlapping
   pairs left are visited in lexicographic order and, while both are still present, the
   particle with more overlaps is deleted (ties: the one of the higher grain index, then the
   higher particle index); that pass leaves no overlap because deleting never creates one.
   (Deleting one particle of each seam pair instead left gaps where the image is translated by
   about half a neighbour distance: one Cu grain, seed 0, 8 / 12 cells, K -21.5 / -27.5 %; merged:
   -0.004 / -0.045 %, C error against the rotated crystal 51 / 57 % -> 6.0 / 3.5 %.) 2D (cluster replacement, Sec. 3.3.4):
   each connected cluster of overlapping particles is replaced by one particle at its periodic
   centroid, belonging to the grain with most members in the cluster (ties: lowest index);
   repeated until no overlap is left. Both are deterministic. With ``gb_threshold < 2`` only
   particles of different grains (or of different periodic images of one grain's lattice, the
   seam of a single rotated grain) can overlap, since lattice neighbours are ``2 R`` apart.
   Cluster replacement collapses chains of overlaps into one particle and leaves gaps wider than
   the cutoff, whose face particles have all their bonds in a half-space (they relax into the
   gap, and no positive spring balance holds them). ``gb_fill_gaps`` (default: on in 2D, off in
   3D) then adds each grain's own lattice sites up to one neighbour distance outside its cell
   where no particle is closer than the threshold, deepest gap first, until the set is maximal.
   Measured (hex aluminium of eq. 3.3.14, 20 grains, seed 0, ``only='KG'``; K over the exact 2D
   value, G over the 2D HS lower bound; one-sided particles)::

       cells  fill   K / K_exact   G / G_HS,lo   one-sided
          24  off       0.936         0.842          11
          24  on        0.987         0.857           3
          48  off       0.981         0.918          17
          48  on        0.997         0.928           2

   In 3D overlap deletion leaves few gaps, and refilling every spot the threshold allows adds
   poorly bonded sites (100-grain Cu, 24 cells: G 47.67 -> 41.49 GPa, below the HS lower bound
   45.96); a site is therefore added in 3D only where no particle is closer than
   ``FILL_MIN_DISTANCE_3D = 0.8`` neighbour distances. Measured with ``gb_fill_gaps=True``
   (K error, G; W: 8 grains, seed 1, 16 cells, G error against the isotropic value)::

       minimum distance    W K err   W G err    Cu (100 grains, 24 cells) K err   G GPa
       off                 -0.093 %  -2.42 %    -0.067 %                          47.67
       0.7 r_nn            -0.034 %  -2.06 %    -0.013 %                          47.03
       0.8 r_nn            -0.048 %  -2.21 %    -0.040 %                          47.73
       0.9 r_nn            -0.092 %  -2.39 %    -0.054 %                          47.69

   The gain at 0.8 is small, so 3D keeps it off by default (every 3D figure in BENCHMARKS.md is
   without it). The seam of a single rotated grain gets no reserve sites (its one cell is the
   whole box) and is unchanged.
3. **Bonds.** A periodic neighbour search (``scipy.spatial.cKDTree`` with ``boxsize``) finds all
   pairs closer than the cutoff ``r_c``. A pair of length ``l`` belongs to shell ``s`` when
   ``m_{s-1} <= l < m_s`` with ``m_s = (l_s + l_{s+1}) / 2`` the midpoints of consecutive
   shell lengths of the *untruncated* lattice (``m_{-1} = 0``), and ``r_c = m_{S-1}`` for ``S``
   shells: the tolerance is half the gap to the next shell (bcc, 2 shells: ``0.933 a`` between
   shells 1 and 2 and ``r_c = 1.207 a``). Inside a grain every length is exact. The box must be
   longer than ``2 r_c`` along every axis. The rest length of every bond is the actual reference
   distance, so the reference state is stress-free by construction.
4. **Parameters.** The crystal is calibrated once (``lattice.calibrate``, crystal frame). Each
   bond end ``e`` in grain ``g_e`` sees the direction ``n_e = R_{g_e}^T n`` in its crystal frame;
   its direction group is that of the nearest lattice vector of the bond's shell. The spring is
   ``k = k_{g_i}`` inside a grain; across a boundary the ``gb_rule`` combines the two ends'
   springs: ``'mean'`` (default) ``(k_i + k_j) / 2``, ``'min'``, ``'max'`` (Fig. 3.3.6). The
   volumetric weight ``tau`` of each end is its own grain's (the volumetric term belongs to the
   particle, as for every interface of the engine). ``model.group`` holds the group seen from
   end 0 and ``model.vcell`` the shell (the volumetric cell of the cubic lattices and of the
   first three hexagonal shells).
5. **Incomplete neighbour shells.** A particle at a grain boundary (or at the seam) has more or
   fewer bonds per shell than the perfect lattice and bonds of irregular length. Its volumetric
   term ``1/2 (sum_b tau_b dl_b)(sum_b dl_b)`` sums over the bonds it has in each cell; nothing
   is renormalized (as everywhere in ``lattice.model``).
6. **Boundary compensation** (``gb_compensation``). The raw boundaries of items 1-5 (``'none'``)
   are soft: an irregular particle misses bonds (its affine energy is low) and its bond star is
   not balanced (a uniform strain is not an equilibrium, the boundary relaxes). For a crystal
   whose stress under a hydrostatic strain is hydrostatic (cubic; square-symmetric or isotropic
   in 2D), a uniform hydrostatic strain is the exact solution of any polycrystal with perfect
   boundaries, so ``K = (C11 + 2 C12) / 3`` exactly (2D: ``(C11 + C12) / 2``). ``'balance'`` makes
   the lattice pass this patch test: the springs of the bonds at irregular particles are
   re-weighted, positively and as little as possible, so that the affine hydrostatic state is an
   equilibrium with the crystal's energy ``1/2 e_h . C e_h V`` (``lattice.gb_balance``; particles on
   the face of a gap wider than the cutoff cannot be balanced and are counted in
   ``info['gb_balance']['one_sided_particles']``). ``'auto'`` (the default) is ``'balance'`` for
   such crystals and ``'none'`` otherwise. ``'energy'`` (the earlier scheme) multiplies the
   parameters of every irregular particle by one factor that only restores the affine
   hydrostatic energy. Measured (Cu, bcc, 4 grains, seed 0, hard core 0.3, cells 12, ``only='KG'``;
   HS bounds of G [45.96, 49.45] GPa)::

       compensation   K err      G GPa
       none          -16.3 %     37.38
       energy         -6.5 %     41.69
       balance       -0.02 %     44.78

   (100 grains at 24 / 32 / 48 / 64 cells: K -0.07 / -0.10 / -0.04 / -0.04 %, G 47.67 / 47.82 /
   48.00 / 48.08 GPa, inside the HS bounds; BENCHMARKS.md.) The balance keeps each grain of one
   orientation without a seam a perfect lattice (no irregular particle, nothing changes), and it
   makes the grain-boundary rule nearly irrelevant for elasticity (the re-weighting starts from
   the rule's springs; the 2D Fig. 3.3.6 spread is 0.03 %).

   The shear response is not a patch test of an anisotropic polycrystal (grains interact) and
   is left alone: in shear the disordered boundary network still relaxes non-affinely, only
   through its springs (the volumetric term adds < 0.01 % of the relaxation, measured on W),
   and ``G`` converges from below at first order in ``1 / cells`` (``studies.polycrystal``).
   Only when the grains are (nearly) isotropic is every uniform strain the exact solution;
   ``'affine'`` then balances the residual forces of all six strain modes together
   (``lattice.gb_balance.affine_balance``: a deviatoric basis orthonormal in the strain-tensor
   inner product, so that the balance and ``C`` are rotation invariant, scaled by
   ``_DEV_WEIGHT = 0.3``) and ``'auto'`` picks it when the crystal's Voigt and Reuss shear moduli
   differ by less than ``AFFINE_GAP = 1e-3`` and the Poisson's ratio is at most
   ``AFFINE_MAX_POISSON = 0.35`` (W; above it the affine balance over-stiffens shear). With
   springs alone the six modes ask for ten
   conditions per particle, more than its bonds can meet, so the shear residual is only reduced:
   measured on W (8 grains, seed 1, hard core 0.3; K and G (isotropic part of the full C) error
   against the isotropic moduli)::

       cells  compensation   K err     G err
          16  balance        -0.04 %   -3.79 %
          16  affine         -0.08 %   -2.26 %
          24  balance        -0.02 %   -2.50 %
          24  affine         -0.05 %   -1.48 %

   (a larger deviatoric weight trades K for G, ``lattice.gb_balance._DEV_WEIGHT``; the former,
   rotation-dependent basis gave -0.09 % / -2.42 % and -0.06 % / -1.58 %).
   The boundary error of G grows away from the Cauchy value nu = 1/4 (isotropic grains, 4
   grains, 12 cells, two loadings, 'affine': -14.8 % at nu = -0.5 and -3.0 % at 0.3;
   ``benchmarks/bench_grain_poisson.py``), and for
   nearly incompressible grains (nu = 0.49: the springs carry 3 % of the hydrostatic energy)
   positive springs cannot balance the boundary's volumetric forces: the build raises
   ``lattice.BalanceError`` rather than return a degenerate model.
   **Check.** After a balance the affine hydrostatic energy is the crystal's, so the homogenized
   ``K`` is ``K_crystal (1 - x)`` with ``x`` the share of that energy the relaxation of the residual
   forces releases; ``lattice.gb_balance.hydrostatic_relaxation`` bounds ``x`` from below (30
   conjugate-gradient steps, exact to 1 % of ``x`` in the cases below) and the build warns
   (``BoundaryBalanceWarning``) when ``x > RELAXATION_WARN = 1 %``: the balance fails where it
   meets gaps wider than the cutoff, whose faces no positive spring balance holds. Measured
   (``x`` with 30 steps / the solved K deficit)::

       Cu, 1 grain, seed 0, 8 / 12 cells, seam pairs deleted (before)   21.50 / 27.15 %   21.53 / 27.48 %
       the same, seam pairs merged (item 2)                              0.004 / 0.045 %
       Cu, 2 grains, seed 0, 8 cells: deleted / merged                  3.16 / 0.05 %     3.16 % / -
       Cu, 4 grains, seed 3, 8 cells, gb_threshold 1.6 (warns)          2.54 %            2.54 %
       2D Al (eq. 3.3.14), 1 hex grain, 12 cells (warns)                4.85 %            4.85 %
       Cu, 4 grains, hard core 0.3, 8 cells / 20 grains, 6 cells        0.28 / 0.27 %
7. **Floating clusters** (particles not connected around the periodic box) are removed as in
   ``lattice.build`` (the shared connectivity step of ``lattice.graph``).

Grain-boundary particles (with a bond to another grain) are flagged in
``model.info['gb_mask']`` and counted (``gb_particles``, ``gb_fraction``); ``irregular_mask``
additionally flags particles whose bond set differs from the perfect lattice's (including the
periodic seam of a rotated single grain).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import replace
import warnings

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from rve.errors import InputError
from rve.estimates import isotropic_moduli_reuss, isotropic_moduli_voigt
from rve.periodic import min_image as _min_image, wrap as _wrap
from rve.polycrystal import Polycrystal
from rve.tensors import young_poisson_from_bulk_shear

from .calibration import calibrate
from .gb_balance import (RELAXATION_WARN, BoundaryBalanceWarning, affine_balance, hydrostatic_balance,
                         hydrostatic_relaxation, is_hydrostatically_isotropic)
from .graph import BondGraph, assemble, remove_floating
from .global_grains import discretize_global_grains
from .memory import check_memory, estimate_grain_memory
from .model import BOND_BULK, BOND_GRAIN_BOUNDARY, ParticleModel
from .options import (DEFAULT_GB_THRESHOLD, GB_COMPENSATIONS, GB_RULES, GrainBoundaries, as_grain_boundaries,
                      resolve_grain_lattice,
                      check_dimension, resolve_cells)
from .report import BuildReport, GrainBoundaryReport
from .structures import get_structure

__all__ = ["discretize_grains", "estimate_grain_memory", "GB_RULES", "GB_COMPENSATIONS", "DEFAULT_GB_THRESHOLD", "AFFINE_GAP",
           "AFFINE_MAX_POISSON", "bond_cutoffs"]

#: Grains smaller than this many conventional cells (equivalent diameter) trigger a warning.
MIN_GRAIN_SPACINGS = 3.0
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
    w_ = getattr(scene.seeds, "weights", None)
    wts = np.zeros(scene.n_grains) if w_ is None else np.asarray(w_, float)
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
            inside = np.all((delta >= lo[g]) & (delta < hi[g]) & (delta >= -half + shift) & (delta < half + shift), axis=1)
            delta = delta[inside]
            n_candidates += delta.shape[0]
            x = _wrap(seeds[g] + delta, box)
            ph = scene.phase_at(x)
            keep = ph == g
            xs.append(x[keep])
            gs.append(np.full(int(keep.sum()), g, dtype=np.int64))
            if reserve_depth > 0.0:  # sites of g just outside its cell: candidates to fill gaps
                out = np.flatnonzero(~keep)
                h_ = ph[out]
                sep = _min_image(seeds[h_] - seeds[g], box)
                pg = np.sum(_min_image(x[out] - seeds[g], box) ** 2, axis=1) - wts[g]
                ph_ = np.sum(_min_image(x[out] - seeds[h_], box) ** 2, axis=1) - wts[h_]
                depth = (pg - ph_) / (2.0 * np.linalg.norm(sep, axis=1))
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
    """3D overlap deletion (see the module docstring); returns the keep mask and the pair count."""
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
    """2D cluster replacement by the periodic centroid (see the module docstring)."""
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
#: (the 2D rule, the overlap threshold 0.6, adds poorly bonded sites there; measured in item 2).
FILL_MIN_DISTANCE_3D = 0.8


def _auto_compensation(C) -> str:
    if not is_hydrostatically_isotropic(C):
        return "none"
    K_V, G_V = isotropic_moduli_voigt(C)
    G_R = isotropic_moduli_reuss(C)[1]
    # 3D Poisson's ratio; in 2D the in-plane one of the area bulk and shear moduli
    nu = young_poisson_from_bulk_shear(K_V, G_V)[1] if np.shape(C) == (6, 6) else (K_V - G_V) / (K_V + G_V)
    if G_V - G_R < AFFINE_GAP * G_R and nu <= AFFINE_MAX_POISSON:
        return "affine"
    return "balance"


def discretize_grains(scene, structure: str = "bcc", cells: int | None = None, *, shells: int | None = None,
                      boundaries: GrainBoundaries | None = None, max_memory: float | None = None,
                      check_stability: bool = True) -> ParticleModel:
    """Particle model of a polycrystal with one rotated lattice per grain (module docstring).

    Usually called through ``lattice.discretize(polycrystal, ...)``.

    Parameters
    ----------
    scene : rve.polycrystal.Polycrystal
        The polycrystal (one phase per grain, all of the same crystal).
    structure : {'sc', 'bcc', 'fcc', 'hex', 'square'}
        Lattice of every grain; its dimension must match the scene's.
    cells : int, optional
        Conventional cells along the first box edge (default 32); ``a = box[0] / (cells * edge)``.
    shells : int, optional
        Neighbour shells (default of the structure). The hexagonal fourth shell (two chiral
        volumetric cells) is not supported.
    boundaries : lattice.GrainBoundaries, optional
        ``threshold`` (overlap distance in particle radii ``R = r_nn / 2``, in (0, 2); default 1.2),
        ``rule`` ('mean', 'min', 'max': spring of a bond across a boundary), ``compensation``
        (item 6: 'auto' is 'affine' for (nearly) isotropic crystals (Voigt and Reuss shear moduli
        within ``AFFINE_GAP``, Poisson's ratio at most ``AFFINE_MAX_POISSON``), 'balance' for
        other crystals whose hydrostatic stress is hydrostatic (cubic, square-symmetric 2D) and
        'none' otherwise), ``fill_gaps`` (item 2; default on in 2D, off in 3D), ``lattice``
        ('rotated', this module; 'global': ``lattice.global_grains``, to which the call is handed).
    max_memory : float, optional
        Refuse models estimated above this many bytes (default: available memory).
    check_stability : bool
        Passed to ``calibrate``.

    Returns
    -------
    ParticleModel
        Off-lattice model (no ``embedding``); ``phase`` is the grain of each particle, ``kind``
        marks grain-boundary bonds; ``report.grain_boundaries`` holds the diagnostics (``gb_mask``,
        ``irregular_mask``, ``overlap_pairs``, ``removed_overlaps``, ``gap_sites_added``,
        ``empty_grains``, ``grain_size_spacings``, the balance's Newton record ...).

    Raises
    ------
    InputError (ValueError)
        Wrong dimension, a box shorter than twice the bond cutoff, an unsupported shell count.
    ModelTooLargeError
        The memory estimate exceeds ``max_memory``.
    lattice.CalibrationError
        The crystal cannot be represented on (or is unstable on) the lattice.
    lattice.BalanceError
        The boundary springs cannot be balanced (e.g. nearly incompressible grains).

    Warns
    -----
    UserWarning
        When the mean grain is smaller than about three lattice spacings (the message gives the
        grain size in spacings), when grains end up without particles, and when floating
        clusters are removed.
    lattice.gb_balance.BoundaryBalanceWarning (a UserWarning)
        After 'balance' / 'affine', when the balanced model still relaxes more than
        ``RELAXATION_WARN`` (1 %) of the hydrostatic energy: K is too soft by at least that share
        (item 6; the share is ``info['gb_balance']['hydrostatic_relaxation']``).
    """
    if not isinstance(scene, Polycrystal):
        raise TypeError(f"`scene` must be a polycrystal (rve.polycrystal); got {type(scene).__name__}.")
    opts = as_grain_boundaries(boundaries)
    opts = replace(opts, lattice=resolve_grain_lattice(opts, scene, structure, shells))
    if opts.lattice == "global":
        return discretize_global_grains(scene, structure, cells, shells=shells, boundaries=opts,
                                        max_memory=max_memory, check_stability=check_stability)
    st, ncell, a = _grain_plan(scene, structure, shells, cells)
    d = st.dim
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
    size = _grain_sizes(scene, st, a)
    bp = calibrate(scene.crystal, st.name, shells=st.n_shells, spacing=a, plane=scene.plane,
                   check_stability=check_stability)
    X, grain, sites = _grain_sites(scene, st, a, opts.threshold * R_particle, opts.fill_gaps)
    graph = _neighbour_graph(X, grain, box, mids)
    _grain_parameters(graph, st, bp, scene, opts.rule)
    component, pinned = remove_floating(graph, stacklevel=4)
    gb_mask, irregular = _boundary_masks(graph, st, a)
    counts = _check_grains(graph.phase, scene.n_grains)
    compensation = _auto_compensation(bp.stiffness) if opts.compensation == "auto" else opts.compensation
    factor = 1.0
    if compensation == "energy":
        factor = _apply_energy_compensation(graph, scene, irregular, st.n_shells)
    gbr = GrainBoundaryReport(
        particle_radius=R_particle, threshold_R=opts.threshold, rule=opts.rule,
        method="overlap deletion" if d == 3 else "cluster replacement", bond_cutoffs=tuple((mids / a).tolist()),
        candidates=sites["candidates"], filled=sites["filled"], overlap_pairs=sites["overlap_pairs"],
        removed_overlaps=sites["removed"], gap_sites_added=sites["gap_sites_added"],
        gb_bonds=int(np.count_nonzero(graph.kind == BOND_GRAIN_BOUNDARY)), gb_mask=gb_mask, irregular_mask=irregular,
        grain_particles=counts, empty_grains=tuple(int(g) for g in np.flatnonzero(counts == 0)),
        grain_size_spacings=float(size.mean()),
        number_density_ratio=float(graph.n_particles * st.particle_volume * (a ** d) / np.prod(box)),
        compensation=compensation, compensation_factor=factor, balance=None, calibration=bp,
    )
    report = BuildReport(
        structure=st.name, shells=st.n_shells, cells=ncell, spacing=a, sites=sites["candidates"],
        particles=graph.n_particles, bonds=graph.n_bonds, components=graph.counts["components"],
        removed_floating=graph.counts["removed_floating"], memory_estimate_bytes=est["bytes"], schemes=(bp.scheme,),
        grain_boundaries=gbr,
    )
    model = assemble(graph, component, pinned, structure=st.name, shells=st.n_shells, spacing=a,
                     n_vcells=st.n_shells, plane=scene.plane, thickness=1.0, report=report, embedding=None)
    if compensation in ("balance", "affine"):
        balance = hydrostatic_balance if compensation == "balance" else affine_balance
        k, record = balance(model, bp.stiffness, irregular)
        model = dataclasses.replace(model, k=k)
        record["hydrostatic_relaxation"] = _check_relaxation(model, record, compensation)
        report = dataclasses.replace(report, grain_boundaries=dataclasses.replace(gbr, balance=record))
        model = dataclasses.replace(model, report=report)
    return model


# -- the steps ------------------------------------------------------------------------------------------


def _grain_plan(scene, structure, shells, cells):
    """Structure (dimension and volumetric cells checked), resolution and cell edge ``a``."""
    st = check_dimension(structure, shells, scene)
    if not np.array_equal(st.vcell, st.shell):
        raise InputError(
            f"{st.name!r} with {st.n_shells} shells has volumetric cells that are not whole shells (the chiral "
            "hexagonal fourth shell); a bond across a grain boundary would belong to different cells at its two "
            "ends. Use at most 3 shells."
        )
    ncell = resolve_cells(scene, cells)
    return st, ncell, float(scene.box[0] / (ncell * np.diag(st.cell)[0]))


def _grain_sizes(scene, st, a):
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


def _grain_sites(scene, st, a, thr, fill_gaps):
    """Sites and phases steps: fill every grain with its lattice (item 1), resolve overlaps
    (item 2: deletion in 3D, cluster replacement in 2D), refill gaps. Returns positions, grain of
    each particle and the counts of the report."""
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
        X, grain, n_gap = _fill_gaps(X, grain, reserve, box, thr if d == 2 else FILL_MIN_DISTANCE_3D * st.nn_distance * a)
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


def _grain_parameters(graph: BondGraph, st, bp, scene, rule: str) -> None:
    """Parameters and grain-boundary steps (item 4): per-end direction groups in each grain's
    crystal frame, the crystal's springs and weights, ``rule`` across boundaries."""
    d = st.dim
    nvec = graph.vectors / np.linalg.norm(graph.vectors, axis=1)[:, None]
    Rs = np.array([p.rotation if p.rotation.shape[0] == d else p.rotation[:d, :d] for p in scene.phases])
    gi, gj = graph.phase[graph.i], graph.phase[graph.j]
    grp_i = _groups_per_end(st, nvec, Rs[gi], graph.vcell)
    grp_j = _groups_per_end(st, nvec, Rs[gj], graph.vcell)
    ki, kj = bp.k[grp_i], bp.k[grp_j]
    cross = gi != gj
    combine = {"mean": lambda: 0.5 * (ki + kj), "min": lambda: np.minimum(ki, kj), "max": lambda: np.maximum(ki, kj)}
    graph.k = np.where(cross, combine[rule](), ki)
    graph.tau = np.stack([bp.tau[grp_i], bp.tau[grp_j]], axis=1)
    graph.w = np.ones_like(graph.tau)
    graph.group = grp_i
    graph.end_groups = np.stack([grp_i, grp_j], axis=1)
    graph.kind = np.where(cross, BOND_GRAIN_BOUNDARY, BOND_BULK).astype(np.int8)


def _boundary_masks(graph: BondGraph, st, a):
    """Particles with a bond across a boundary, and those whose bond set differs from the perfect
    lattice's (missing or extra bonds, or a bond of irregular length; includes the seam)."""
    n = graph.n_particles
    cross = graph.kind == BOND_GRAIN_BOUNDARY
    gb_mask = np.zeros(n, dtype=bool)
    gb_mask[graph.i[cross]] = True
    gb_mask[graph.j[cross]] = True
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


def _check_relaxation(model, record, compensation) -> float:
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


def _check_grains(grain, n_grains):
    """Particles per grain; warns when grains received none."""
    counts = np.bincount(grain, minlength=n_grains)
    empty = np.flatnonzero(counts == 0)
    if empty.size:
        warnings.warn(
            f"{empty.size} grain(s) received no particle at this resolution (e.g. grain {int(empty[0])}); "
            "they are absent from the model. Raise `cells`.", UserWarning, stacklevel=4,
        )
    return counts


def _apply_energy_compensation(graph: BondGraph, scene, irregular, n_cells) -> float:
    """'energy' compensation: one factor on the irregular particles' parameters (item 6)."""
    bonds = np.stack([graph.i, graph.j], axis=1)
    s_irr = _energy_compensation(scene, graph.positions, graph.box, bonds, graph.vectors, graph.k, graph.tau,
                                 graph.vcell, irregular, n_cells)
    s_p = np.where(irregular, s_irr, 1.0)
    graph.k = graph.k * 0.5 * (s_p[graph.i] + s_p[graph.j])
    graph.tau = graph.tau * np.stack([s_p[graph.i], s_p[graph.j]], axis=1)
    return float(s_irr)
