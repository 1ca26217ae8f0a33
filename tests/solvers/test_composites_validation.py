"""Physics of sphere composites (Chen 2015, sec. 4.5) against bounds, estimates and resolutions.

Phases of Table 4.5.1: matrix E = 70 GPa, nu = 0.3; spheres E = 450 GPa, nu = 0.17. All models
are bcc with the default two shells; K and G come from the two loadings of eq. 4.5.4.

Measured behaviour the tolerances are built on (30 spheres, phi = 0.3, seed 0, only="KG"; HS
bounds K in [80.81, 95.17], G in [43.20, 59.15] GPa): the default series rule gives
K = 82.21 / 81.81 and G = 43.69 / 43.93 GPa at cells 12 / 24, inside the bounds at both
resolutions and close to the HS lower bound (the Mori-Tanaka estimate, as expected for
well-separated stiff spheres). Every rule carries an O(h) interface error of its own sign and
size; the rules approach one limit, which the convergence tests check. (Before interface ends
weighed bonds by their spring softening, the series rule left K 9 % below the lower bound at
cells 24: the nu = 0.17 spheres have a negative volumetric weight.)
"""

import functools
import warnings

import numpy as np
import pytest

import lattice
import lattice.options
import rve
import solvers
from rve import Isotropic
from rve.composite import spheres
from solvers.convergence import richardson

MATRIX = Isotropic(E=70e9, nu=0.3)
SPHERE = Isotropic(E=450e9, nu=0.17)

pytestmark = pytest.mark.slow


def scene(phi, n, seed, inclusion="sphere", gap=None):
    return _scene(phi, n, seed, inclusion, gap)


@functools.cache
def _scene(phi, n, seed, inclusion, gap):
    inc = {"sphere": SPHERE, "void": None, "rigid": Isotropic(E=70e12, nu=0.3)}[inclusion]
    kw = dict(min_gap_spacings=gap, cells=32) if gap else {}
    return spheres(phi, n=n, matrix=MATRIX, inclusion=inc, seed=seed, **kw)


def run(phi, n, seed, cells, rule="series", inclusion="sphere", gap=None):
    """The homogenization and model of one case, computed once per process for all its tests."""
    # one cache key per case, however the call spells it (functools.cache keys on the arguments as
    # passed: run(..., 24) and run(..., 24, "series") were two keys and two solves of one model)
    return _run(phi, n, seed, cells, rule, inclusion, gap)


@functools.cache
def _run(phi, n, seed, cells, rule, inclusion, gap):
    s = scene(phi, n, seed, inclusion, gap)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        m = lattice.discretize(s, "bcc", cells=cells, interface=rule)
    h = solvers.homogenize(m, only="KG")
    return h, m


def hs(s):
    return rve.bounds(s)


def inside(x, lo, hi, rtol=1e-9):
    return lo * (1 - rtol) <= x <= hi * (1 + rtol)


# ---------------------------------------------------------------------------------------------
# validation: bounds, seeds, convergence


@pytest.mark.parametrize("phi", [0.3, 0.5])
@pytest.mark.parametrize("rule", ["series", "harmonic"])
def test_within_hs_bounds_at_finer_resolution_spread_over_seeds(phi, rule):
    Ks, Gs = [], []
    for seed in (0, 1, 2):
        h, _ = run(phi, 30, seed, 24, rule)
        b = hs(scene(phi, 30, seed))
        assert inside(h.K, b["K_hs_lower"], b["K_hs_upper"]), (seed, h.K / 1e9)
        assert inside(h.G, b["G_hs_lower"], b["G_hs_upper"]), (seed, h.G / 1e9)
        Ks.append(h.K)
        Gs.append(h.G)
    sK, sG = np.std(Ks) / np.mean(Ks), np.std(Gs) / np.mean(Gs)
    print(f"phi = {phi}: K = {np.mean(Ks) / 1e9:.2f} +- {np.std(Ks) / 1e9:.2f} GPa, "
          f"G = {np.mean(Gs) / 1e9:.2f} +- {np.std(Gs) / 1e9:.2f} GPa over 3 seeds")
    assert sK < 0.02 and sG < 0.02  # 30 spheres are a statistically adequate RVE (Fig. 4.5.3)


def test_interface_rules_converge_to_one_limit_inside_hs_bounds():
    """Each rule changes with resolution, the rules approach each other (O(h)), and their O(h)
    Richardson limits agree and lie within the HS bounds (2 % allowance below the lower K bound
    for the extrapolation itself: the spread of the three limits is 1.7 GPa)."""
    b = hs(scene(0.3, 30, 0))
    lim = {}
    spread = {}
    for cells in (12, 24):
        vals = {r: run(0.3, 30, 0, cells, r)[0] for r in lattice.options.INTERFACE_RULES}
        spread[cells] = max(v.K for v in vals.values()) - min(v.K for v in vals.values())
    assert spread[24] < 0.6 * spread[12]
    for r in lattice.options.INTERFACE_RULES:
        c, f = run(0.3, 30, 0, 12, r)[0], run(0.3, 30, 0, 24, r)[0]
        lim[r] = (richardson(c.K, f.K, 12, 24)[0], richardson(c.G, f.G, 12, 24)[0])
    Kl = np.array([v[0] for v in lim.values()])
    Gl = np.array([v[1] for v in lim.values()])
    print({r: (round(k / 1e9, 2), round(g / 1e9, 2)) for r, (k, g) in lim.items()})
    assert np.ptp(Kl) < 0.03 * Kl.mean() and np.ptp(Gl) < 0.03 * Gl.mean()
    assert np.all(Kl >= 0.98 * b["K_hs_lower"]) and np.all(Kl <= b["K_hs_upper"])
    assert np.all(Gl >= 0.98 * b["G_hs_lower"]) and np.all(Gl <= b["G_hs_upper"])


def test_series_rule_converged_within_bounds_at_both_resolutions():
    b = hs(scene(0.3, 30, 0))
    K = [run(0.3, 30, 0, c)[0].K for c in (12, 24)]
    G = [run(0.3, 30, 0, c)[0].G for c in (12, 24)]
    assert all(inside(k, b["K_hs_lower"], b["K_hs_upper"]) for k in K)
    assert all(inside(g, b["G_hs_lower"], b["G_hs_upper"]) for g in G)
    assert abs(K[1] - K[0]) < 0.01 * K[1] and abs(G[1] - G[0]) < 0.01 * G[1]


def test_series_rule_K_within_hs_bounds_after_extrapolation():
    """Default rule: the O(h) Richardson limit from cells 12 and 24 lies inside the HS bounds
    (1 % allowance below the lower bound for the extrapolation itself)."""
    b = hs(scene(0.3, 30, 0))
    c, f = run(0.3, 30, 0, 12)[0], run(0.3, 30, 0, 24)[0]
    K_lim, K_err = richardson(c.K, f.K, 12, 24)
    G_lim, _ = richardson(c.G, f.G, 12, 24)
    print(f"series: K(24) = {f.K / 1e9:.2f}, limit {K_lim / 1e9:.2f} +- {K_err / 1e9:.2f}; G(24) = {f.G / 1e9:.2f}, "
          f"limit {G_lim / 1e9:.2f} GPa")
    assert f.K >= 0.97 * b["K_hs_lower"]
    assert 0.99 * b["K_hs_lower"] <= K_lim <= b["K_hs_upper"]
    assert inside(G_lim, b["G_hs_lower"], b["G_hs_upper"])


# ---------------------------------------------------------------------------------------------
# dilute limit


def test_dilute_limit_agrees_with_eshelby_within_discretization_error():
    """One sphere at phi = 0.01 (R = 0.134 box, 3.1 and 4.1 first-neighbour distances at
    cells 24 and 32): the O(h) Richardson limit of the series rule agrees with the Eshelby
    estimate within the estimated discretization error plus the O(phi**2) model error
    ``|MT - dilute|``. The error estimate must be small against the Eshelby increment itself,
    otherwise the comparison would say nothing."""
    R = (3 * 0.01 / (4 * np.pi)) ** (1 / 3)
    s = spheres(centers=[[0.5, 0.5, 0.5]], radii=R, matrix=MATRIX, inclusion=SPHERE)
    b = rve.bounds(s)
    hs_ = {}
    for cells in (24, 32):
        m = lattice.discretize(s, "bcc", cells=cells)
        hs_[cells] = solvers.homogenize(m, only="KG")
    for mod, ref in (("K", MATRIX.K), ("G", MATRIX.G)):
        lim, err = richardson(getattr(hs_[24], mod), getattr(hs_[32], mod), 24, 32)
        esh = b[f"{mod}_dilute"]
        model_err = abs(b[f"{mod}_mt"] - esh)
        incr = esh - ref
        print(f"{mod}: lattice {getattr(hs_[32], mod) / 1e9:.4f}, Richardson {lim / 1e9:.4f} +- {err / 1e9:.4f}, "
              f"Eshelby {esh / 1e9:.4f} GPa (increment {incr / 1e9:.4f})")
        assert err < 0.25 * incr
        assert abs(lim - esh) <= err + model_err


# ---------------------------------------------------------------------------------------------
# hard cases


@pytest.mark.parametrize("phi", [0.2, 0.4])
def test_porous_solid_within_bounds_connected_no_floating(phi):
    """Voids with a 1.2-spacing gap (cells 32): the matrix percolates; the model has one
    component, no particle inside a void, and K, G between 0 (HS lower) and the HS upper bound."""
    s = scene(phi, 30, 0, "void", 1.2)
    h, m = run(phi, 30, 0, 24, "series", "void", 1.2)
    b = hs(s)
    print(f"voids phi = {phi}: K = {h.K / 1e9:.2f} (HS upper {b['K_hs_upper'] / 1e9:.2f}), G = {h.G / 1e9:.2f} "
          f"(HS upper {b['G_hs_upper'] / 1e9:.2f}) GPa, removed_floating = {m.info['removed_floating']}")
    assert b["K_hs_lower"] == 0.0 and b["G_hs_lower"] == 0.0
    assert 0 < h.K <= b["K_hs_upper"] and 0 < h.G <= b["G_hs_upper"]
    assert h.K > 0.3 * b["K_hs_upper"]  # a connected porous solid, not a crumbling one
    assert isinstance(m.info["removed_floating"], int) and m.info["removed_floating"] == 0
    assert m.info["components"] == 1 and len(np.unique(m.component)) == 1
    assert np.all(s.phase_at(m.positions) == 0)
    deg = np.bincount(m.bonds.ravel(), minlength=m.n_particles)
    assert deg.min() >= 1
    assert m.n_particles / m.info["sites"] == pytest.approx(1 - phi, abs=0.02)


def test_floating_clusters_inside_voids_are_removed_and_counted():
    """Negative control for the test above: a small solid sphere inside a void shell is an island
    that the discretization must drop and count."""
    # Spheres cannot nest, so the island is built as a voxel scene of that geometry.
    img = np.zeros((16, 16, 16), dtype=np.int64)
    x = (np.arange(16) + 0.5) / 16 - 0.5
    r = np.sqrt(x[:, None, None] ** 2 + x[None, :, None] ** 2 + x[None, None, :] ** 2)
    img[r < 0.3] = 1
    img[r < 0.12] = 0
    vs = rve.voxels(img, [MATRIX, None], voxel_size=1 / 16)
    with pytest.warns(UserWarning, match="floating"):
        m = lattice.discretize(vs, "bcc", cells=16)
    assert m.info["removed_floating"] > 0 and m.info["components"] == 1


def test_near_rigid_inclusions_contrast_1e3():
    """E_i / E_m = 1000: the solver converges and K, G lie within the (wide) HS bounds, above
    MT = HS lower and far below the rigid-contrast upper bounds."""
    s = scene(0.3, 30, 0, "rigid")
    b = hs(s)
    h, m = run(0.3, 30, 0, 12, "series", "rigid")
    print(f"rigid: K = {h.K / 1e9:.1f} [{b['K_hs_lower'] / 1e9:.1f}, {b['K_hs_upper'] / 1e9:.0f}], "
          f"G = {h.G / 1e9:.1f} [{b['G_hs_lower'] / 1e9:.1f}, {b['G_hs_upper'] / 1e9:.0f}] GPa, "
          f"SC {b['K_sc'] / 1e9:.1f}, {b['G_sc'] / 1e9:.1f}; CG iterations {h.solve_info.n_iter}")
    # the default tolerance is adequate at this contrast: a 100 times tighter solve moves K and G
    # by far less than the discretization error (a badly scaled residual test would not)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        tight = solvers.homogenize(m, only="KG", rtol=1e-8)
    assert h.solve_info.preconditioner == "grain-amg"
    assert h.K == pytest.approx(tight.K, rel=1e-6) and h.G == pytest.approx(tight.G, rel=1e-6)
    assert inside(h.K, b["K_hs_lower"], b["K_hs_upper"]) and inside(h.G, b["G_hs_lower"], b["G_hs_upper"])
    assert h.G < 2 * b["G_sc"] and h.K < 2 * b["K_sc"]  # far below the rigid-contrast upper bounds


def test_dense_packing_phi_0_6():
    s = scene(0.6, 30, 0)
    assert abs(s.volume_fraction - 0.6) < 1e-9
    b = hs(s)
    h, m = run(0.6, 30, 0, 24, "harmonic")
    hs_series, _ = run(0.6, 30, 0, 24, "series")
    print(f"phi = 0.6: harmonic K = {h.K / 1e9:.2f}, G = {h.G / 1e9:.2f}; series K = {hs_series.K / 1e9:.2f}, "
          f"G = {hs_series.G / 1e9:.2f}; HS K [{b['K_hs_lower'] / 1e9:.2f}, {b['K_hs_upper'] / 1e9:.2f}], "
          f"G [{b['G_hs_lower'] / 1e9:.2f}, {b['G_hs_upper'] / 1e9:.2f}] GPa")
    assert inside(h.K, b["K_hs_lower"], b["K_hs_upper"]) and inside(h.G, b["G_hs_lower"], b["G_hs_upper"])
    assert inside(hs_series.G, b["G_hs_lower"], b["G_hs_upper"])
    assert m.info["phase_fractions_discrete"][1] == pytest.approx(0.6, abs=0.02)
