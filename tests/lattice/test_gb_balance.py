"""Hydrostatic balance of grain-boundary springs (lattice.gb_balance).

The balance is a construction (springs re-weighted so that the affine hydrostatic state is an
equilibrium with the crystal's energy); the tests check it by independent routes: the force
kernels at the affine state, the energy kernel, and the homogenization, which *solves* for the
relaxed state and so would find any residual the construction left.
"""

import warnings

import numpy as np
import pytest

import lattice
import rve
import solvers
from lattice import _kernels_graph
from lattice.energy import Evaluator, affine_matrix
from lattice.gb_balance import _OPEN_STAR as gbb_open
from lattice.gb_balance import BalanceError, _sphere_directions, hydrostatic_balance, hydrostatic_voigt
from rve import Anisotropic, Cubic
from rve.polycrystal import polycrystal
from solvers.grain_preconditioner import GrainAMGPreconditioner
from tests.conftest import METALS, discretize_rotated

AL_2D = np.array([[108.24, 62.16, 0.0], [62.16, 108.24, 0.0], [0.0, 0.0, 28.41]]) * 1e9
ZENER8 = Cubic(C11=100e9, C12=80e9, C44=80e9)
#: C to solver precision (measured 4e-15 to 9e-15 from method='direct' on the 8-cell permuted models) in a
#: fraction of the sparse factorization's time (3 s against 16 s on the 10-cell W model, loaded machine)
EXACT = {"method": "cg", "rtol": 1e-12}


def _build(scene, structure, cells, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return discretize_rotated(scene, structure, cells, **kw)


@pytest.fixture(scope="module")
def cu_pair():
    p = polycrystal(4, METALS["Cu"], seed=0, hard_core=0.3)
    return p, _build(p, "bcc", 10, boundaries={"compensation": "none"}), _build(p, "bcc", 10, boundaries={"compensation": "balance"})


@pytest.mark.slow
def test_affine_hydrostatic_state_is_an_equilibrium_with_the_crystal_energy(cu_pair):
    p, raw, bal = cu_pair
    eh = hydrostatic_voigt(3)
    rms_of = {}
    for m, balanced in ((raw, False), (bal, True)):
        ev = Evaluator(m)
        dl = (affine_matrix(m) @ eh)[None]
        f = ev.forces_from_gradient(ev.bond_gradient(dl))[0]
        g = np.abs(ev.bond_gradient(dl)).max()
        U = ev.energy_of(dl)[0]
        U_exact = 4.5 * rve.bounds(p)["K_exact_cubic"] * m.volume
        rms_of[balanced] = float(np.sqrt(np.mean(np.sum(f**2, axis=1)))) / g
        if balanced:
            assert U == pytest.approx(U_exact, rel=1e-9)
        else:  # the raw boundaries miss energy (so the check above can fail)
            assert U < 0.95 * U_exact
    print(f"rms residual force / max bond gradient: raw {rms_of[False]:.3g}, balanced {rms_of[True]:.3g}")
    assert rms_of[True] < 0.2 * rms_of[False]


def test_balance_keeps_springs_positive_and_touches_only_the_boundary(cu_pair):
    _, raw, bal = cu_pair
    assert np.array_equal(raw.bonds, bal.bonds) and np.array_equal(raw.tau, bal.tau)
    irr = bal.info["irregular_mask"]
    zone = irr[bal.bonds[:, 0]] | irr[bal.bonds[:, 1]]
    assert np.array_equal(raw.k[~zone], bal.k[~zone])
    assert bal.k.min() > 0.0
    info = bal.info["gb_balance"]
    assert info["bonds_changed"] == int(zone.sum())
    assert 0.0 < info["k_ratio_min"] < 1.0 < info["k_ratio_max"]
    assert bal.info["gb_compensation"] == "balance"


@pytest.mark.slow
def test_smaller_regularization_leaves_a_smaller_K_error(monkeypatch):
    """The documented trade-off: the K error is set by _REG and vanishes with it."""
    import lattice.gb_balance as gbb

    p = polycrystal(6, METALS["Cu"], seed=4, hard_core=0.3)
    K0 = rve.bounds(p)["K_exact_cubic"]
    errs = []
    for reg in (0.3, 0.03, 0.003):
        monkeypatch.setattr(gbb, "_REG", reg)
        m = _build(p, "bcc", 10)
        h = solvers.homogenize(m, only="KG", method="cg", preconditioner=GrainAMGPreconditioner(m), rtol=1e-9)
        errs.append(abs(h.K / K0 - 1))
    print("K error at _REG 0.3 / 0.03 / 0.003:", errs)
    assert errs[0] > errs[1] > errs[2]
    assert errs[1] < 1e-3


@pytest.mark.slow
def test_balance_is_deterministic(cu_pair):
    p, _, bal = cu_pair
    again = _build(p, "bcc", 10, boundaries={"compensation": "balance"})
    assert np.array_equal(again.k, bal.k)


@pytest.mark.slow
@pytest.mark.parametrize("crystal", ["Cu", "Al", "Fe", "W", "Zener8"])
def test_homogenized_K_is_the_exact_polycrystal_value(crystal):
    c = ZENER8 if crystal == "Zener8" else METALS[crystal]
    p = polycrystal(4, c, seed=3, hard_core=0.3)
    m = _build(p, "bcc", 8)
    # the default: every uniform strain balanced for the nearly isotropic W, the hydrostatic one otherwise
    assert m.info["gb_compensation"] == ("affine" if crystal == "W" else "balance")
    h = solvers.homogenize(m, only="KG", method="cg", preconditioner=GrainAMGPreconditioner(m), rtol=1e-9)
    K0 = rve.bounds(p)["K_exact_cubic"]
    assert h.K == pytest.approx(K0, rel=5e-3)  # cells 8: the _REG residual of a thick boundary zone
    raw = _build(p, "bcc", 8, boundaries={"compensation": "none"})
    h0 = solvers.homogenize(raw, only="KG", method="cg", preconditioner=GrainAMGPreconditioner(raw), rtol=1e-9)
    assert h0.K < 0.95 * K0  # without the balance the same scene is far off


@pytest.mark.slow
def test_tiny_grains_are_still_balanced():
    p = polycrystal(20, METALS["Cu"], seed=1, hard_core=0.3)
    with pytest.warns(UserWarning, match="lattice spacings across"):
        m = discretize_rotated(p, "bcc", 6)
    h = solvers.homogenize(m, only="KG", method="cg", preconditioner=GrainAMGPreconditioner(m), rtol=1e-9)
    assert h.K == pytest.approx(rve.bounds(p)["K_exact_cubic"], rel=5e-3)


@pytest.mark.slow
def test_2d_square_symmetric_aluminium_on_hex_approaches_the_exact_2d_bulk_modulus():
    """2D (cluster replacement) leaves gaps whose face particles cannot be balanced; the default
    gap filling removes them. Measured K / K_exact at 16 cells: balanced 0.9990 with the gaps
    filled (0 one-sided particles), 0.9895 without (2); raw boundaries 0.947 and 0.858."""
    p = polycrystal(6, AL_2D, dim=2, seed=0, hard_core=0.4)
    K2 = 0.5 * (AL_2D[0, 0] + AL_2D[0, 1])
    assert rve.bounds(p)["K_exact_cubic"] == pytest.approx(K2)
    K = {}
    for fill in (None, False):
        for comp in ("auto", "none"):
            m = _build(p, "hex", 16, boundaries={"compensation": comp, "fill_gaps": fill})
            h = solvers.homogenize(m, only="KG", method="cg", preconditioner=GrainAMGPreconditioner(m), rtol=1e-9)
            K[fill, m.info["gb_compensation"]] = h.K / K2
            if fill is None:
                assert m.info["gap_sites_added"] > 0
    assert K[None, "balance"] == pytest.approx(1.0, abs=3e-3)
    assert K[False, "balance"] == pytest.approx(1.0, abs=0.02) and K[False, "balance"] < K[None, "balance"]
    assert K[False, "none"] < 0.9 < K[None, "none"] < 0.96


def test_gap_filling_leaves_a_maximal_set_without_overlaps():
    """After the filling no particle pair is closer than the threshold, and no reserve site
    (a grain's own site up to one neighbour distance outside its cell) could still be added."""
    from lattice.grains import _fill_gaps, _fill_grains, _replace_clusters
    from lattice.structures import get_structure

    p = polycrystal(6, AL_2D, dim=2, seed=0, hard_core=0.4)
    st = get_structure("hex", 1)
    a = float(p.box[0] / (16 * st.cell[0, 0]))
    thr = 1.2 * 0.5 * st.nn_distance * a
    X, g, _, _, reserve = _fill_grains(p, st, a, reserve_depth=st.nn_distance * a)
    X, g, _ = _replace_clusters(X, g, p.box, thr)
    X2, g2, added = _fill_gaps(X, g, reserve, p.box, thr)
    assert added > 0 and X2.shape[0] == X.shape[0] + added
    from scipy.spatial import cKDTree

    tree = cKDTree(X2, boxsize=p.box)
    assert tree.query_pairs(thr * (1 - 1e-12)).__len__() == 0
    d, _ = tree.query(reserve[0])
    assert np.all(d < thr)  # every reserve site now overlaps something: the set is maximal
    assert np.array_equal(_fill_gaps(X, g, reserve, p.box, thr)[0], X2)  # deterministic


def test_balance_is_refused_for_a_crystal_without_hydrostatic_symmetry():
    C = np.array([[281e9, 133e9, 9e9], [133e9, 200e9, -7e9], [9e9, -7e9, 114e9]])  # eq. 3.3.5 test crystal
    p = polycrystal(4, Anisotropic(C), dim=2, seed=0, hard_core=0.3)
    with pytest.raises(BalanceError, match="hydrostatic strain is hydrostatic"):
        _build(p, "hex", 10, shells=1, boundaries={"compensation": "balance"})
    m = _build(p, "hex", 10, shells=1)
    assert m.info["gb_compensation"] == "none"
    assert issubclass(BalanceError, ValueError)


def test_balance_refuses_non_positive_starting_springs(cu_pair):
    _, raw, _ = cu_pair
    import dataclasses

    bad = dataclasses.replace(raw, k=-np.abs(raw.k))
    with pytest.raises(BalanceError, match="positive springs"):
        hydrostatic_balance(bad, np.asarray(METALS["Cu"].stiffness), raw.info["irregular_mask"])


def test_star_openness_separates_full_and_one_sided_stars():
    st = lattice.structures.get_structure("bcc", 2)
    U = st.vectors / np.linalg.norm(st.vectors, axis=1)[:, None]
    dirs = _sphere_directions(3)
    half = U[U[:, 2] <= 1e-12]  # a particle on a (001) free face: no bond points up
    for star, lo, hi in ((U, 0.7, 0.85), (half, -1.0, gbb_open)):
        m = star.shape[0]
        inc_ptr = np.array([0, m], dtype=np.int64)
        args = (inc_ptr, np.arange(m, dtype=np.int64), np.zeros(m, dtype=np.int64), np.ascontiguousarray(star), dirs)
        out, ref = np.empty(1), np.empty(1)
        args = (np.zeros(1, dtype=np.int64),) + args
        _kernels_graph.star_openness(*args, out)
        _kernels_graph.star_openness.py_func(*args, ref)
        assert out[0] == ref[0]
        assert lo < out[0] < hi


# -- affine balance (all six strain modes, for nearly isotropic crystals) ------------------------


@pytest.fixture(scope="module")
def w_pair():
    p = polycrystal(4, METALS["W"], seed=0, hard_core=0.3)
    return p, _build(p, "bcc", 10, boundaries={"compensation": "balance"}), _build(p, "bcc", 10, boundaries={"compensation": "affine"})


def _relaxation(m):
    """Fraction of the affine energy of each Voigt unit strain that the relaxed solution releases."""
    ev = Evaluator(m)
    U_aff = ev.energy_of(np.eye(6) @ affine_matrix(m).T)
    U_rel = 0.5 * np.diag(solvers.homogenize(m, **EXACT).C) * m.volume
    return 1.0 - U_rel / U_aff


@pytest.mark.slow
def test_affine_balance_reduces_the_shear_relaxation_and_keeps_the_hydrostatic_energy(w_pair):
    """The boundary relaxation (affine energy minus the solved one) is what makes G soft; balancing
    all six modes cuts it in shear (measured 0.072 / 0.064 / 0.069 -> 0.050 / 0.044 / 0.049)."""
    p, hyd, aff = w_pair
    r_h, r_a = _relaxation(hyd), _relaxation(aff)
    print("relaxed fraction of the affine energy: hydrostatic balance", np.round(r_h, 4),
          "affine balance", np.round(r_a, 4))
    assert np.all(r_a[3:] < 0.9 * r_h[3:]) and r_a[3:].mean() < 0.8 * r_h[3:].mean()
    ev = Evaluator(aff)
    eh = hydrostatic_voigt(3)
    U = ev.energy_of((affine_matrix(aff) @ eh)[None])[0]
    assert U == pytest.approx(4.5 * rve.bounds(p)["K_exact_cubic"] * aff.volume, rel=1e-4)  # Newton's tol
    assert np.all(aff.k > 0)
    regular = ~np.asarray(aff.info["irregular_mask"])
    both = regular[aff.bonds[:, 0]] & regular[aff.bonds[:, 1]]
    assert np.array_equal(aff.k[both], hyd.k[both])
    assert aff.info["gb_balance"]["modes"] == 6 and hyd.info["gb_balance"]["modes"] == 1


@pytest.mark.slow
def test_affine_balance_reduces_the_shear_deficit_of_an_isotropic_polycrystal():
    """Isotropic grains: the exact polycrystal is the crystal, so every error is the boundary's
    (measured at 12 cells, G of the 'KG' loading: -2.47 % with the hydrostatic balance, -0.23 %
    with the affine one; -1.75 % with its former, rotation-dependent deviatoric basis)."""
    iso = rve.Isotropic(E=200e9, nu=0.3)
    p = polycrystal(6, iso, seed=3, hard_core=0.3)
    K0, G0 = rve.bounds(p)["K_voigt"], rve.bounds(p)["G_voigt"]
    err = {}
    for comp in ("balance", "affine"):
        m = _build(p, "bcc", 12, boundaries={"compensation": comp})
        h = solvers.homogenize(m, only="KG", method="cg", preconditioner=GrainAMGPreconditioner(m), rtol=1e-8)
        err[comp] = (h.K / K0 - 1, h.G / G0 - 1)
    print("K, G error [%]:", {c: np.round(100 * np.array(e), 3).tolist() for c, e in err.items()})
    assert abs(err["affine"][0]) < 3e-3 and abs(err["balance"][0]) < 3e-3
    assert err["balance"][1] < err["affine"][1] < 0
    assert abs(err["affine"][1]) < 0.75 * abs(err["balance"][1])


def test_auto_compensation_follows_the_crystal_anisotropy():
    from lattice.grains import _auto_compensation

    assert _auto_compensation(METALS["W"].stiffness) == "affine"  # Voigt-Reuss gap ~1e-6
    assert _auto_compensation(rve.Isotropic(E=1e9, nu=-0.5).stiffness) == "affine"
    assert _auto_compensation(rve.Isotropic(E=1e9, nu=0.35).stiffness) == "affine"
    assert _auto_compensation(rve.Isotropic(E=1e9, nu=0.36).stiffness) == "balance"  # over-stiffens above
    for name in ("Cu", "Al", "Fe"):
        assert _auto_compensation(METALS[name].stiffness) == "balance"
    assert _auto_compensation(AL_2D) == "balance"
    hexa = np.array([[100.0, 40.0, 10.0], [40.0, 60.0, 5.0], [10.0, 5.0, 20.0]]) * 1e9
    assert _auto_compensation(hexa) == "none"


# -- hard cases: Poisson's ratio of the grains ---------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("comp", ["balance", "affine"])
def test_near_incompressible_grains_raise_a_balance_error_naming_the_spring_share(comp):
    """nu = 0.49: the springs carry 3 % of the hydrostatic energy, positive springs cannot balance
    the boundary's volumetric forces; the build refuses (at 8 cells the affine Newton would
    otherwise end in a degenerate state with G 79 % too high)."""
    p = polycrystal(4, rve.Isotropic(E=100e9, nu=0.49), seed=0, hard_core=0.3)
    with pytest.raises(BalanceError, match=r"springs carry 3 % of the hydrostatic energy"):
        _build(p, "bcc", 8, boundaries={"compensation": comp})


@pytest.mark.slow
@pytest.mark.parametrize("nu, comp, measured", [(-0.5, "affine", (-23.5, -15.0)), (0.45, "balance", (10.6, -3.2))])
def test_auxetic_and_high_poisson_grains_K_exact_and_G_error_shrinks(nu, comp, measured):
    """Isotropic grains (exact answer: the crystal). K stays within 1 %; the boundary error of G,
    large far from nu = 1/4 (measured G error at 8 / 12 cells: ``measured`` %), falls with
    resolution."""
    p = polycrystal(4, rve.Isotropic(E=100e9, nu=nu), seed=0, hard_core=0.3)
    b = rve.bounds(p)
    err = []
    for cells in (8, 12):
        m = _build(p, "bcc", cells)
        assert m.info["gb_compensation"] == comp  # the 'auto' choice
        h = solvers.homogenize(m, only="KG", method="cg", preconditioner=GrainAMGPreconditioner(m), rtol=1e-8)
        err.append(100 * (h.G / b["G_voigt"] - 1))
        if cells == 12:
            assert h.K == pytest.approx(b["K_voigt"], rel=0.01)
    print(f"nu {nu}: G error at 8 / 12 cells {err[0]:+.2f} / {err[1]:+.2f} %")
    assert np.allclose(err, measured, atol=0.2)
    assert abs(err[1]) < 0.7 * abs(err[0])


@pytest.mark.slow
def test_optional_3d_gap_filling_adds_distant_sites_and_helps_K_and_G():
    """boundaries={"fill_gaps": True} in 3D (off by default): sites only where nothing is within 0.8 r_nn;
    measured on W at 16 cells: K error -0.093 -> -0.048 %, G error -2.42 -> -2.21 %."""
    from scipy.spatial import cKDTree

    p = polycrystal(8, METALS["W"], seed=1, hard_core=0.3)
    b = rve.bounds(p)
    res = {}
    for fill in (False, True):
        m = _build(p, "bcc", 16, boundaries={"fill_gaps": fill})
        h = solvers.homogenize(m, method="cg", preconditioner=GrainAMGPreconditioner(m), rtol=1e-8)
        res[fill] = (h.K / b["K_exact_cubic"] - 1, h.G / b["G_hill"] - 1, m)
    m = res[True][2]
    assert res[False][2].info["gap_sites_added"] == 0 and m.info["gap_sites_added"] > 0
    r_nn = np.sqrt(3) / 2 * m.spacing  # bcc nearest-neighbour distance
    assert len(cKDTree(m.positions, boxsize=p.box).query_pairs(0.6 * r_nn * (1 - 1e-9))) == 0  # no overlap
    assert abs(res[True][0]) < abs(res[False][0]) and res[True][1] > res[False][1]


# -- rotation invariance of the affine balance (issue 12) ----------------------------------------


def _voigt_strain_rotation(R):
    """Matrix T with T e = voigt(R eps(e) R^T) (engineering shear), column by column."""
    from rve.tensors import strain_tensor_from_voigt, strain_voigt_from_tensor

    n = 6 if R.shape[0] == 3 else 3
    return np.stack([strain_voigt_from_tensor(R @ strain_tensor_from_voigt(e) @ R.T) for e in np.eye(n)], axis=1)


@pytest.mark.parametrize("dim", [3, 2])
def test_isotropic_modes_are_an_orthonormal_deviatoric_basis_whose_sum_is_rotation_invariant(dim):
    """sum_m e_m e_m^T over the deviatoric modes is the deviatoric projector (in the tensor
    inner product), so it commutes with every rotation; the former basis of unit Voigt entries
    (tensor norms^2 2, 6 and 1/2) does not, which made the affine balance favour some axes."""
    from scipy.spatial.transform import Rotation

    from lattice.gb_balance import isotropic_modes, strain_metric

    W = np.diag(strain_metric(dim))
    modes = isotropic_modes(dim)
    eh, dev = modes[0], modes[1:]
    assert np.array_equal(eh, hydrostatic_voigt(dim))
    assert np.allclose(dev @ W @ dev.T, np.eye(dim * (dim + 1) // 2 - 1), atol=1e-14)  # orthonormal
    assert np.allclose(dev @ W @ eh, 0.0, atol=1e-14)  # traceless
    n = eh.size
    proj = np.eye(n) - np.outer(eh, eh) @ W / dim  # deviatoric projector on Voigt strains
    assert np.allclose(dev.T @ dev @ W, proj, atol=1e-14)
    old = (np.array([[1, -1, 0, 0, 0, 0], [1, 1, -2, 0, 0, 0], [0, 0, 0, 1, 0, 0], [0, 0, 0, 0, 1, 0],
                     [0, 0, 0, 0, 0, 1]], float) if dim == 3 else np.array([[1, -1, 0], [0, 0, 1]], float))
    rots = (Rotation.random(5, random_state=0).as_matrix() if dim == 3
            else [rve.tensors.rotation_matrix_2d(t) for t in (0.3, 0.7854, 2.0)])
    for R in rots:
        T = _voigt_strain_rotation(np.asarray(R))
        for basis, invariant in ((dev, True), (old, False)):
            S = basis.T @ basis
            assert np.allclose(T @ S @ T.T, S, atol=1e-12) == invariant


P_CYCLIC = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # x' = P x: (x, y, z) -> (y, z, x)


def _permuted_pair(crystal, n, seed):
    """A polycrystal of explicit seeds and orientations, and its image under x' = P x (seeds P s,
    orientations P R): every grain's lattice maps exactly onto the image's."""
    from rve.tensors import euler_from_matrix, rotation_matrix

    rng = np.random.default_rng(seed)
    pts = rng.random((n, 3))
    angles = np.stack([rng.uniform(0, 2 * np.pi, n), np.arccos(rng.uniform(-1, 1, n)), rng.uniform(0, 2 * np.pi, n)], 1)
    angles_p = np.array([euler_from_matrix(P_CYCLIC @ R) for R in rotation_matrix(angles)])
    return (polycrystal(n, crystal, points=pts, orientations=angles),
            polycrystal(n, crystal, points=pts @ P_CYCLIC.T, orientations=angles_p))


@pytest.mark.slow
# ("W", "auto") is not run: 'auto' is 'affine' for W (test_auto_compensation_follows_the_crystal_anisotropy,
# and the W build of test_homogenized_K_is_the_exact_polycrystal_value), the same models as ("W", "affine");
# ("Cu", "auto") is the one 'balance' run.
@pytest.mark.parametrize("crystal, comp", [("W", "none"), ("W", "affine"), ("W", "balance"),
                                           ("W", "energy"), ("Cu", "auto"), ("Cu", "affine")])
def test_polycrystal_with_permuted_axes_gives_the_permuted_stiffness(crystal, comp):
    """Issue 12: C of the permuted polycrystal is P C P^T for every compensation. 'none' checks
    the construction (the same particles, permuted: measured 2e-15); the balances converge to a
    Newton tolerance (measured 1e-9 to 1e-8). With the former deviatoric basis the affine
    balance (the 'auto' choice for W) was off by 5.8e-2 here (11.4 GPa for W at 32 cells)."""
    from rve.tensors import rotate_stiffness

    a, b = _permuted_pair(METALS[crystal], 8, 1)
    C = []
    for scene in (a, b):
        m = _build(scene, "bcc", 8, boundaries={"compensation": comp})
        C.append(solvers.homogenize(m, **EXACT).C)
    if comp == "auto":
        assert m.info["gb_compensation"] == ("affine" if crystal == "W" else "balance")
    err = np.abs(rotate_stiffness(C[0], P_CYCLIC) - C[1]).max() / np.abs(C[1]).max()
    print(f"{crystal} {comp}: permuted C mismatch {err:.2e}")
    assert err < (1e-10 if comp == "none" else 1e-4)
    assert np.abs(C[0] - C[1]).max() / np.abs(C[1]).max() > 1e-3  # the two models differ unpermuted


def test_2d_polycrystal_mirrored_across_the_diagonal_gives_the_mirrored_stiffness():
    """2D: swapping x and y (seeds swapped, angle theta -> pi/2 - theta, which maps the hex
    lattice onto itself) permutes C, for the affine balance (forced: 'auto' picks 'balance' for
    plane-strain W, whose in-plane Poisson's ratio exceeds AFFINE_MAX_POISSON). A mirror keeps
    the former basis invariant too; its 2D rotation defect is the modes test's."""
    from rve.tensors import rotate_stiffness

    S = np.array([[0.0, 1.0], [1.0, 0.0]])
    rng = np.random.default_rng(2)
    pts, th = rng.random((6, 2)), rng.uniform(0, 2 * np.pi, 6)
    C = []
    for p, t in ((pts, th), (pts[:, ::-1], np.pi / 2 - th)):
        m = _build(polycrystal(6, METALS["W"], dim=2, points=p, orientations=t), "hex", 12,
                   boundaries={"compensation": "affine"})
        C.append(solvers.homogenize(m, method="direct").C)
    err = np.abs(rotate_stiffness(C[0], S) - C[1]).max() / np.abs(C[1]).max()
    assert err < 1e-4


# -- the patch-test check after the balance --------------------------------------------------------


@pytest.mark.slow
def test_hydrostatic_relaxation_is_a_lower_bound_of_the_solved_relaxation(cu_pair):
    """On the raw boundaries (K 16 % low) the bound is checked against the solve: the released
    share 1 - U_relaxed / U_affine with U_relaxed = 9/2 K V from the homogenized K."""
    from lattice.gb_balance import hydrostatic_relaxation

    _, raw, bal = cu_pair
    for m in (raw, bal):
        ev = Evaluator(m)
        U_aff = ev.energy_of((affine_matrix(m) @ hydrostatic_voigt(3))[None])[0]
        h = solvers.homogenize(m, only="KG", method="cg", preconditioner=GrainAMGPreconditioner(m), rtol=1e-10)
        solved = 1.0 - 4.5 * h.K * m.volume / U_aff
        x = hydrostatic_relaxation(m)
        print(f"relaxation share: bound {x:.5f}, solved {solved:.5f}")
        assert x <= solved + 1e-9
        assert x >= 0.95 * solved
    assert hydrostatic_relaxation(raw) > 0.05 > 0.01 > hydrostatic_relaxation(bal)


def test_hydrostatic_relaxation_of_a_perfect_lattice_is_zero():
    from lattice.gb_balance import hydrostatic_relaxation

    p = polycrystal(1, METALS["Cu"], orientations=np.array([[np.pi / 2, 0.0, 0.0]]))  # a lattice symmetry
    m = _build(p, "bcc", 4, boundaries={"compensation": "balance"})
    assert m.info["irregular_particles"] == 0
    assert hydrostatic_relaxation(m) == 0.0 and m.info["gb_balance"]["hydrostatic_relaxation"] == 0.0
