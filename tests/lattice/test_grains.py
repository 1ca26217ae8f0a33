"""Per-grain discretization: fill, overlap resolution, bonds, parameters, diagnostics, errors."""

import warnings

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.spatial import cKDTree

import lattice
import rve
import solvers
from lattice.build import discretize_grains
from lattice.grains import bond_cutoffs
from lattice.memory import ModelTooLargeError
from rve.polycrystal import polycrystal
from solvers.grain_preconditioner import GrainAMGPreconditioner, auxiliary_matrix
from solvers.operators import assemble_stiffness
from tests.conftest import METALS, discretize_rotated, rel_err

CU = METALS["Cu"]
AL2D = np.array([[108.24, 62.16, 0], [62.16, 108.24, 0], [0, 0, 28.41]]) * 1e9  # eq. 3.3.14


def _one_grain(angles, cells):
    p = polycrystal(1, CU, seed=0, orientations=np.atleast_2d(angles))
    return p, discretize_rotated(p, "bcc", cells)


@pytest.mark.parametrize("angles", [(0.0, 0.0, 0.0), (np.pi / 2, 0.0, 0.0), (0.0, np.pi / 2, np.pi)])
def test_one_grain_in_a_lattice_symmetry_orientation_is_the_perfect_crystal(angles):
    p, m = _one_grain(angles, 4)
    assert m.n_particles == 2 * 4**3 and m.info["irregular_particles"] == 0 and m.info["overlap_pairs"] == 0
    h = solvers.homogenize(m)
    assert rel_err(h.C, p.phases[0].stiffness(3)) < 1e-9


@pytest.mark.slow
def test_fully_textured_polycrystal_is_one_lattice():
    o = (0.0, 0.0, 0.0)
    p = polycrystal(6, CU, seed=1, orientations={"fraction": 1.0, "orientation": o})
    m = discretize_rotated(p, "bcc", 6)
    # grain labels differ across the (zero-misorientation) boundaries, but the lattice is perfect
    assert m.info["overlap_pairs"] == 0 and m.n_particles == 2 * 6**3 and m.n_bonds == 7 * 2 * 6**3
    assert rel_err(solvers.homogenize(m).C, CU.stiffness) < 1e-9


@pytest.mark.slow
def test_general_rotation_leaves_a_seam_but_no_grain_boundary():
    p, m = _one_grain((0.3, 0.7, 1.1), 6)
    assert m.info["gb_particles"] == 0 and m.info["irregular_particles"] > 0
    K0 = p.extra_bounds()["K_exact_cubic"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        raw = discretize_rotated(p, "bcc", 6, boundaries={"compensation": "none"})
    assert 0.5 < solvers.homogenize(raw, only="KG").K / K0 < 0.99  # the raw seam is softer
    assert solvers.homogenize(m, only="KG").K == pytest.approx(K0, rel=5e-3)  # balanced like a boundary


@pytest.mark.slow
def test_seam_error_of_one_rotated_grain_falls_with_resolution():
    """Measured C errors: 6.4 / 3.3 / 2.5 / 3.6 / 1.9 % at 8 / 16 / 20 / 24 / 32 cells (first order
    in the spacing, with a scatter of the seam's position against the lattice; BENCHMARKS.md, before
    the seam pairs were merged: 7.1 % at 8 and 1.9 % at 32, 14.6 % at 24). Halving the spacing
    halves it here (ratio 0.51)."""
    errs = []
    for cells in (8, 16):
        p, m = _one_grain((0.3, 0.7, 1.1), cells)
        h = solvers.homogenize(m, method="cg", preconditioner=GrainAMGPreconditioner(m), rtol=1e-8)
        errs.append(rel_err(h.C, p.phases[0].stiffness(3)))
    print("seam C error at cells 8 / 16:", errs)
    assert errs[1] < 0.6 * errs[0] and errs[1] < 0.04


def _K_of(m):
    return solvers.homogenize(m, only="KG", method="cg", preconditioner=GrainAMGPreconditioner(m), rtol=1e-9).K


K_CU = (CU.stiffness[0, 0] + 2 * CU.stiffness[0, 1]) / 3  # cubic crystal: (C11 + 2 C12) / 3


@pytest.mark.slow
@pytest.mark.parametrize("cells, c_err", [(8, 0.0598), (12, 0.0354)])
def test_one_rotated_grain_is_the_crystal_in_K_at_low_resolution(cells, c_err):
    """Issue 9 defect 4: one rotated Cu grain (seed 0) at 8 / 12 cells was 21.5 / 27.5 % soft in
    K (C 51 / 57 % off), silently: its seam (the lattice against its own periodic image,
    translated by about half a neighbour distance) lost a layer to overlap deletion and opened
    gaps. Seam pairs are now merged at their midpoint: K exact (measured -0.004 / -0.045 %), C
    off by the seam's first-order error only (measured ``c_err``), no warning."""
    from lattice.gb_balance import BoundaryBalanceWarning

    p = polycrystal(1, CU, seed=0)
    assert p.extra_bounds()["K_exact_cubic"] == pytest.approx(K_CU)
    with warnings.catch_warnings():
        warnings.simplefilter("error", BoundaryBalanceWarning)
        m = discretize_rotated(p, "bcc", cells)
    assert m.info["gb_balance"]["hydrostatic_relaxation"] < 1e-3
    h = solvers.homogenize(m, method="cg", preconditioner=GrainAMGPreconditioner(m), rtol=1e-9)
    assert h.C[:3, :3].sum() / 9 == pytest.approx(K_CU, rel=1e-3)
    C0 = p.phases[0].stiffness(3)
    assert np.abs(h.C - C0).max() / np.abs(C0).max() == pytest.approx(c_err, abs=2e-3)


@pytest.mark.slow
def test_two_grains_at_low_resolution_are_exact_in_K():
    """Issue 9 defect 4, 2 grains at 8 cells (seed 0): was -3.2 % (a grain against its own image
    across the box); measured now -0.05 %."""
    m = discretize_rotated(polycrystal(2, CU, seed=0), "bcc", 8)
    assert _K_of(m) == pytest.approx(K_CU, rel=1e-3)


@pytest.mark.slow
def test_unbalanced_boundaries_warn_with_the_K_deficit_the_solve_confirms():
    """Where the balance still fails, the build says so with the K deficit (a lower bound that
    the solve confirms): a 2D single hex grain of the square-symmetric Al crystal at 12 cells
    (cluster replacement leaves seam gaps, measured 4.85 %) and 3D overlap deletion up to
    1.6 R (Cu, 4 grains, 8 cells, measured 2.54 %)."""
    from lattice.gb_balance import BoundaryBalanceWarning

    for p, st, cells, kw, K0, pattern in (
            (polycrystal(1, AL2D, dim=2, seed=0), "hex", 12, {}, 0.5 * (AL2D[0, 0] + AL2D[0, 1]), r"4\.9 %"),
            (polycrystal(4, CU, seed=3), "bcc", 8, {"boundaries": {"threshold": 1.6}}, K_CU, r"2\.5 %")):
        with pytest.warns(BoundaryBalanceWarning, match=r"K at least " + pattern + r" too soft.*Raise `cells`"):
            m = discretize_rotated(p, st, cells, **kw)
        x = m.info["gb_balance"]["hydrostatic_relaxation"]
        deficit = 1.0 - _K_of(m) / K0
        print(f"relaxation share {x:.4f}, solved K deficit {deficit:.4f}")
        assert 0.02 < deficit and 0.99 * deficit < x < deficit + 1e-4  # a lower bound (energy exact to 1e-4)


@pytest.fixture(scope="module")
def poly_model():
    p = polycrystal(8, CU, seed=2, hard_core=0.3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = discretize_rotated(p, "bcc", 8, boundaries={"compensation": "none"})  # raw parameters are checked below
    return p, m


@pytest.fixture(scope="module")
def poly_kg_direct(poly_model):
    """K and G of poly_model from the sparse direct solve: the reference of the CG runs below."""
    return solvers.homogenize(poly_model[1], only="KG", method="direct")


def test_no_overlap_is_left_and_bonds_are_actual_distances(poly_model):
    p, m = poly_model
    thr = m.info["gb_threshold_R"] * m.info["particle_radius"]
    d, _ = cKDTree(m.positions, boxsize=p.box).query(m.positions, k=2)
    assert d[:, 1].min() >= thr
    recon = m.positions[m.bonds[:, 1]] + m.shifts @ m.cell - m.positions[m.bonds[:, 0]]
    np.testing.assert_allclose(recon, m.vectors, atol=1e-12)
    L = np.linalg.norm(m.vectors, axis=1) / m.spacing
    cut = bond_cutoffs("bcc")
    assert L.max() < cut[-1]
    np.testing.assert_array_equal(m.vcell, np.searchsorted(cut, L, side="right"))


def test_parameters_follow_the_grain_frames_and_gb_rules(poly_model):
    p, m = poly_model
    bp = m.info["calibration"]
    gi, gj = m.phase[m.bonds[:, 0]], m.phase[m.bonds[:, 1]]
    st = bp.structure
    R = p.rotations
    n = m.unit_vectors
    for end, g in ((0, gi), (1, gj)):
        nc = np.einsum("mi,mij->mj", n, R[g])
        U = st.vectors / np.linalg.norm(st.vectors, axis=1)[:, None]
        best = np.argmax(np.where(st.shell[None, :] == m.vcell[:, None], nc @ U.T, -2.0), axis=1)
        np.testing.assert_allclose(m.tau[:, end], bp.tau[st.group[best]])
        if end == 0:
            k0 = bp.k[st.group[best]]
        else:
            k1 = bp.k[st.group[best]]
    cross = gi != gj
    assert cross.any()
    np.testing.assert_allclose(m.k[~cross], k0[~cross])
    np.testing.assert_allclose(m.k[cross], 0.5 * (k0 + k1)[cross])
    lo = discretize_rotated(p, "bcc", 8, boundaries={"rule": "min", "compensation": "none"})
    hi = discretize_rotated(p, "bcc", 8, boundaries={"rule": "max", "compensation": "none"})
    assert np.all(lo.k <= m.k + 1e-12) and np.all(hi.k >= m.k - 1e-12)


def test_build_is_deterministic(poly_model):
    p, m = poly_model
    m2 = discretize_rotated(p, "bcc", 8, boundaries={"compensation": "none"})
    np.testing.assert_array_equal(m.positions, m2.positions)
    np.testing.assert_array_equal(m.bonds, m2.bonds)
    np.testing.assert_array_equal(m.k, m2.k)


def test_gb_diagnostics(poly_model):
    _, m = poly_model
    assert m.info["gb_particles"] == int(m.info["gb_mask"].sum()) > 0
    assert 0 < m.info["gb_fraction"] <= m.info["irregular_fraction"] <= 1
    assert not m.on_lattice and m.site.size == 0


@pytest.mark.slow
def test_larger_threshold_deletes_more():
    from lattice.gb_balance import BoundaryBalanceWarning

    p = polycrystal(4, CU, seed=3)
    n = []
    for t in (0.8, 1.2, 1.6):
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always", BoundaryBalanceWarning)
            n.append(discretize_rotated(p, "bcc", 8, boundaries={"threshold": t}).info["removed_overlaps"])
        # deleting up to 1.6 R leaves gaps the balance cannot hold (measured: K 2.5 % soft), and says so
        assert [x.category for x in w] == ([BoundaryBalanceWarning] if t == 1.6 else [])
    assert n[0] < n[1] < n[2]


def test_2d_cluster_replacement_leaves_no_overlap():
    p = polycrystal(6, AL2D, dim=2, seed=0)
    m = discretize_rotated(p, "hex", 12)
    assert m.info["gb_method"] == "cluster replacement" and m.info["overlap_pairs"] > 0
    thr = 1.2 * m.info["particle_radius"]
    d, _ = cKDTree(m.positions, boxsize=p.box).query(m.positions, k=2)
    assert d[:, 1].min() >= thr
    h = solvers.homogenize(m, only="KG")
    assert 0.5 < h.K / p.extra_bounds()["K_exact_cubic"] < 1.05


@pytest.mark.slow
def test_tiny_grains_warn_with_size_in_spacings():
    p = polycrystal(40, CU, seed=0)
    with pytest.warns(UserWarning, match=r"lattice spacings across"):
        discretize_rotated(p, "bcc", 6)


def test_coinciding_seeds_raise():
    with pytest.raises(ValueError, match="coincide"):
        polycrystal(2, CU, points=[[0.5, 0.5, 0.5], [0.5, 0.5, 0.5]])


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"boundaries": {"rule": "avg"}}, ValueError, r"`rule` must be one of 'mean', 'min', 'max'; got 'avg'"),
        ({"boundaries": {"threshold": 2.5}}, ValueError, r"`threshold` must lie in \(0, 2\)"),
        ({"boundaries": {"threshold": "1"}}, TypeError, "`threshold` must be a real number"),
        ({"boundaries": {"rul": "min"}}, ValueError, "did you mean 'rule'"),
        ({"boundaries": "min"}, TypeError, "`boundaries` must be a lattice.GrainBoundaries"),
        ({"interface": "series"}, ValueError, "`interface` applies to bonds between phases on one global lattice"),
        ({"cells": 2}, ValueError, "twice the bond cutoff"),
        ({"max_memory": 1.0}, ModelTooLargeError, "GiB"),
        ({"structure": "hex"}, ValueError, "2D lattice"),
    ],
)
def test_bad_inputs(kwargs, exc, match):
    p = polycrystal(2, CU, seed=0)
    args = {"structure": "bcc", "cells": 6, **kwargs}
    with pytest.raises(exc, match=match):
        discretize_rotated(p, args.pop("structure"), args.pop("cells"), **args)


def test_grain_boundary_options_are_rejected_for_global_lattice_scenes():
    """Issue 10: an explicit default (rule 'mean') on a voxel scene was accepted while 'min' was refused."""
    import rve

    for rule in ("min", "mean"):
        with pytest.raises(ValueError, match="applies only to polycrystals"):
            lattice.discretize(rve.homogeneous(CU), "bcc", 2, boundaries={"rule": rule})
        with pytest.raises(ValueError, match="applies only to polycrystals"):
            lattice.discretize(rve.voxels(np.zeros((4, 4, 4), int), [CU]), "bcc", 4, boundaries={"rule": rule})
    with pytest.raises(ValueError, match="does not apply to a homogeneous scene"):
        lattice.discretize(rve.homogeneous(CU), "bcc", 2, interface="series")


@pytest.mark.slow
def test_auxiliary_matrix_is_spd_and_preconditions(poly_model, poly_kg_direct):
    _, m = poly_model
    A = auxiliary_matrix(m)
    K = assemble_stiffness(m)
    assert A.nnz < K.nnz / 3
    fixed = np.zeros(m.n_particles, bool)
    fixed[m.pinned] = True
    free = np.flatnonzero(np.repeat(~fixed, 3))
    Af = A[free][:, free].toarray()
    assert np.array_equal(Af, Af.T)
    np.linalg.cholesky(Af)  # raises LinAlgError unless positive definite (an eigvalsh at a tenth of its time)
    M = GrainAMGPreconditioner(m)
    h1 = solvers.homogenize(m, only="KG", method="cg", preconditioner=M)
    h0 = poly_kg_direct
    assert h1.K == pytest.approx(h0.K, rel=1e-6) and h1.G == pytest.approx(h0.G, rel=1e-6)
    assert h1.solve_info.preconditioner == "grain-amg"


@pytest.mark.slow
def test_auxiliary_matrix_assembly_equals_the_sparse_product(poly_model):
    """The numba block assembly is ``B^T diag(h) B`` (scipy product), exactly symmetric, and its
    ``fixed`` rows and columns are the ones dropped; the kernels' py_func give the same blocks."""
    from lattice.energy import elongation_matrix
    from solvers import _kernels
    from solvers.grain_preconditioner import lumped_bond_diagonal

    _, m = poly_model
    B = elongation_matrix(m)
    ref = (B.T @ (sp.diags_array(lumped_bond_diagonal(m)) @ B)).toarray()
    A = auxiliary_matrix(m)
    assert np.abs(A.toarray() - ref).max() < 1e-12 * np.abs(ref).max()
    assert (A - A.T).count_nonzero() == 0
    fixed = np.zeros(m.n_particles, bool)
    fixed[[0, 7]] = True
    free = np.flatnonzero(np.repeat(~fixed, 3))
    Af = auxiliary_matrix(m, fixed=fixed).toarray()
    assert np.abs(Af - ref[np.ix_(free, free)]).max() < 1e-12 * np.abs(ref).max()
    from lattice.energy import Evaluator

    ev = Evaluator(m)
    keep = np.arange(m.n_particles, dtype=np.int64)
    md = int(np.diff(ev.inc_ptr).max())
    c1, c2 = np.empty(keep.size, np.int64), np.empty(keep.size, np.int64)
    _kernels.pair_block_counts(ev.inc_ptr, ev.inc_bond, ev.inc_end, m.bonds, keep, keep, md, c1)
    _kernels.pair_block_counts.py_func(ev.inc_ptr, ev.inc_bond, ev.inc_end, m.bonds, keep, keep, md, c2)
    assert np.array_equal(c1, c2)
    ptr = np.r_[0, np.cumsum(c1)]
    out = [(np.empty(ptr[-1], np.int64), np.empty((ptr[-1], 3, 3))) for _ in range(2)]
    h = lumped_bond_diagonal(m)
    _kernels.pair_block_fill(ev.inc_ptr, ev.inc_bond, ev.inc_end, m.bonds, ev.nvec, h, keep, keep, md, ptr, *out[0])
    _kernels.pair_block_fill.py_func(ev.inc_ptr, ev.inc_bond, ev.inc_end, m.bonds, ev.nvec, h, keep, keep, md, ptr,
                                     *out[1])
    assert np.array_equal(out[0][0], out[1][0]) and np.allclose(out[0][1], out[1][1], rtol=0, atol=1e-9 * h.max())


@pytest.mark.slow
def test_block_gauss_seidel_sweeps_each_column_like_pyamg(poly_model):
    from pyamg.relaxation.relaxation import gauss_seidel

    from solvers import _kernels

    A = auxiliary_matrix(poly_model[1], fixed=np.r_[True, np.zeros(poly_model[1].n_particles - 1, bool)])
    rng = np.random.default_rng(5)
    X0, Bk = rng.standard_normal((A.shape[0], 4)), rng.standard_normal((A.shape[0], 4))
    X = X0.copy()
    n = A.shape[0]
    _kernels.gauss_seidel_block(A.indptr, A.indices, A.data, X, Bk, 0, n, 1)
    _kernels.gauss_seidel_block(A.indptr, A.indices, A.data, X, Bk, n - 1, -1, -1)
    Xp = X0.copy()
    _kernels.gauss_seidel_block.py_func(A.indptr, A.indices, A.data, Xp, Bk, 0, n, 1)
    _kernels.gauss_seidel_block.py_func(A.indptr, A.indices, A.data, Xp, Bk, n - 1, -1, -1)
    Ac = sp.csr_matrix(A)
    for r in range(4):
        x = X0[:, r].copy()
        gauss_seidel(Ac, x, Bk[:, r].copy(), iterations=1, sweep="symmetric")
        assert rel_err(X[:, r], x) < 1e-12
    assert rel_err(X, Xp) < 1e-12


def _reference_v_cycle(M, b, smoother):
    """V-cycle on M's hierarchy with pyamg's single-vector Gauss-Seidel (CSR, pointwise)."""
    from pyamg.relaxation.relaxation import gauss_seidel

    levels = M.ml.levels
    pre, post = ("forward", "backward") if smoother == "gauss_seidel_fb" else ("symmetric", "symmetric")

    def cycle(lvl, b):
        if lvl == len(levels) - 1:
            return M._coarse_inv(b)
        A = sp.csr_matrix(levels[lvl].A)
        x = np.zeros_like(b)
        gauss_seidel(A, x, b, iterations=1, sweep=pre)
        x += levels[lvl].P @ cycle(lvl + 1, levels[lvl].R @ (b - A @ x))
        gauss_seidel(A, x, b, iterations=1, sweep=post)
        return x

    return cycle(0, b)


@pytest.mark.slow
@pytest.mark.parametrize("smoother", ["gauss_seidel_fb", "gauss_seidel", "chebyshev"])
def test_block_v_cycle_matches_the_column_v_cycle(poly_model, poly_kg_direct, smoother):
    _, m = poly_model
    M = GrainAMGPreconditioner(m, smoother=smoother)
    R = np.random.default_rng(1234).standard_normal((6, m.n_particles, m.dim))
    Z = M(R).reshape(6, -1)
    if smoother != "chebyshev":  # the same cycle written with pyamg's pointwise sweeps, one case at a time
        Z1 = np.zeros_like(Z)
        for r in range(6):
            Z1[r, M.free] = _reference_v_cycle(M, R.reshape(6, -1)[r, M.free], smoother)
        assert rel_err(Z, Z1) < 1e-10
    # symmetric positive preconditioner on the free DOFs: r . M r > 0
    assert np.all(np.einsum("ri,ri->r", R.reshape(6, -1), Z) > 0)
    h = solvers.homogenize(m, only="KG", method="cg", preconditioner=M, rtol=1e-8)
    h0 = poly_kg_direct
    assert h.K == pytest.approx(h0.K, rel=1e-6)


def test_unknown_smoother_is_refused(poly_model):
    with pytest.raises(ValueError, match="`smoother` must be one of"):
        GrainAMGPreconditioner(poly_model[1], smoother="sor")


def test_energy_compensation_makes_the_hydrostatic_affine_energy_exact(poly_model):
    from lattice.energy import Evaluator

    p, m0 = poly_model
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        m = discretize_grains(p, "bcc", m0.info["cells"], boundaries={"compensation": "energy"})
    ev = Evaluator(m)
    dl = ev.half_elongations(np.zeros((1, m.n_particles, 3)), np.array([[1.0, 1, 1, 0, 0, 0]]))
    K_aff = 2 * ev.energy_of(dl)[0] / (9 * m.volume)
    C = p.crystal.stiffness
    assert K_aff == pytest.approx(C[:3, :3].sum() / 9, rel=1e-9)
    assert 1.0 < m.info["gb_compensation_factor"] < 1.5
    regular = ~np.asarray(m.info["irregular_mask"])
    both = regular[m.bonds[:, 0]] & regular[m.bonds[:, 1]]
    assert np.allclose(m.k[both], m0.k[both], rtol=1e-12)  # perfect particles untouched


def test_energy_compensation_leaves_a_perfect_lattice_unchanged():
    o = np.radians([0.0, 0.0, 90.0])
    p = polycrystal(4, CU, seed=0, orientations={"fraction": 1.0, "orientation": tuple(o)})
    m0 = discretize_grains(p, "bcc", 4, boundaries={"lattice": "rotated"})
    m = discretize_grains(p, "bcc", 4, boundaries={"compensation": "energy"})
    assert m.info["gb_compensation_factor"] == 1.0
    assert np.array_equal(m.k, m0.k) and np.array_equal(m.tau, m0.tau)


def test_unknown_gb_compensation_is_refused(poly_model):
    with pytest.raises(ValueError, match="`compensation` must be one of"):
        discretize_grains(poly_model[0], "bcc", 6, boundaries={"compensation": "voronoi"})


def test_discretize_defaults_to_the_hydrostatic_balance_for_copper():
    """The default compensation ('auto') is the balance for a cubic, anisotropic crystal: its Newton
    record is there, only boundary springs changed, and every changed spring stays positive."""
    p = polycrystal(8, CU, seed=2, hard_core=0.3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = discretize_rotated(p, "bcc", 8)
        raw = discretize_rotated(p, "bcc", 8, boundaries={"compensation": "none"})
    assert m.info["gb_compensation"] == "balance" and raw.info["gb_compensation"] == "none"
    assert m.report.balance is not None and raw.report.balance is None
    changed = m.k != raw.k
    assert changed.any() and np.all(m.k[changed] > 0)
    irregular = m.info["irregular_mask"]
    assert np.all(irregular[m.bonds[changed]].any(axis=1))  # only bonds touching irregular particles
    with pytest.raises(ValueError, match="applies only to polycrystals"):
        lattice.discretize(rve.homogeneous(CU), "bcc", boundaries={"compensation": "energy"})


@pytest.mark.slow
def test_grain_amg_benchmark_measures_what_it_prints():
    """The benchmark's measurement function (its table is printed from these values): the numba
    assembly equals the sparse triple product, and both smoothers give the same moduli."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_grain_amg.py"
    spec = importlib.util.spec_from_file_location("bench_grain_amg", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    r = bench.measure(8, 4, smoothers=("gauss_seidel_fb", "gauss_seidel"))
    assert r["assembly_difference"] < 1e-12
    assert [row["smoother"] for row in r["rows"]] == ["gauss_seidel_fb", "gauss_seidel"]
    a, b = r["rows"]
    assert a["K"] == pytest.approx(b["K"], rel=1e-6) and a["G"] == pytest.approx(b["G"], rel=1e-6)
    assert 0 < a["iterations"] < 200 and 0 < b["iterations"] < 200


def test_gb_fill_gaps_must_be_a_bool(poly_model):
    p, _ = poly_model
    with pytest.raises(TypeError, match="`fill_gaps` must be True, False or None"):
        discretize_rotated(p, "bcc", 8, boundaries={"fill_gaps": "yes"})
    with pytest.raises(ValueError, match="applies only to polycrystals"):
        lattice.discretize(rve.homogeneous(CU), "bcc", 2, boundaries={"fill_gaps": True})
