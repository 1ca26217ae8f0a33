"""Tests of rve.estimates: closed-form bounds and estimates.

Independent routes used as references: orientation averages of ``rotate_stiffness`` over
``scipy.spatial.transform.Rotation.random`` (3D) or an exact equispaced angle quadrature (2D),
direct minimisation of the two-layer strain energy with scipy for laminates, and the classic
two-phase / beta forms of the Hashin-Shtrikman formulas written out here in another algebraic form.
"""

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial.transform import Rotation

from rve import Cubic, Orthotropic, material
from rve import estimates as est
from rve.materials import MaterialError
from rve.tensors import (
    bulk_shear_from_stiffness,
    bulk_shear_from_young_poisson,
    isotropic_stiffness,
    isotropic_stiffness_2d,
    rotate_stiffness,
    rotation_matrix,
    rotation_matrix_2d,
)

GPa = 1e9
CU = (material("Cu").C11, material("Cu").C12, material("Cu").C44)
W = (material("W").C11, material("W").C12, material("W").C44)
AL = tuple(material("Al_2D").stiffness[[0, 0, 2], [0, 1, 2]])  # eq. 3.3.14 as cubic constants
FE = (230 * GPa, 135 * GPa, 117 * GPa)
LOW_C44 = (240 * GPa, 150 * GPa, 30 * GPa)  # C44 < (C11 - C12) / 2: the bounds swap roles


def close(a, b, rtol=1e-10, atol=0.0):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return bool(np.all(np.abs(a - b) <= atol + rtol * np.abs(b)))


def random_spd(rng, n, scale=100 * GPa):
    A = rng.normal(size=(n, n))
    return scale * (A @ A.T / n + 0.5 * np.eye(n))


def random_phases(rng, n, lo=1.0, hi=1000.0):
    K = rng.uniform(lo, hi, n) * GPa
    G = rng.uniform(lo, hi, n) * GPa
    f = rng.dirichlet(np.ones(n))
    return K, G, f


# ------------------------------------------------------------------------------------------
# isotropic projections
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("dim", [3, 2])
def test_projections_of_isotropic_stiffness_return_its_moduli(dim):
    K, G = 80 * GPa, 30 * GPa
    C = est.stiffness_from_bulk_shear(K, G, dim=dim)
    assert close(bulk_shear_from_stiffness(C), (K, G))
    assert close(est.isotropic_moduli_reuss(C), (K, G))


def test_stiffness_from_bulk_shear_matches_tensors_conventions():
    E, nu = 70 * GPa, 0.3
    K, G = bulk_shear_from_young_poisson(E, nu)
    assert close(est.stiffness_from_bulk_shear(K, G), isotropic_stiffness(E, nu), atol=1e-3)
    # 2D area bulk modulus: K + G/3 in plane strain, E / (2 (1 - nu)) in plane stress
    for plane, K2 in (("strain", K + G / 3.0), ("stress", E / (2.0 * (1.0 - nu)))):
        C2 = isotropic_stiffness_2d(E, nu, plane)
        assert close(bulk_shear_from_stiffness(C2), (K2, G))
        assert close(est.stiffness_from_bulk_shear(K2, G, dim=2), C2, atol=1e-3)


def test_2d_projections_equal_exact_in_plane_rotation_average():
    # An equispaced quadrature with 8 angles integrates the degree-4 trigonometric dependence of a
    # rotated 2D stiffness exactly, so this is an exact, independent orientation average.
    rng = np.random.default_rng(1234)
    C = random_spd(rng, 3)
    thetas = np.arange(8) * 2 * np.pi / 8 + 0.1
    Cs = np.array([rotate_stiffness(C, rotation_matrix_2d(t)) for t in thetas])
    Cv = Cs.mean(axis=0)
    Sv = np.mean(np.linalg.inv(Cs), axis=0)
    K_v, G_v = (Cv[0, 0] + Cv[0, 1]) / 2, Cv[2, 2]
    K_r, G_r = 1.0 / (2.0 * (Sv[0, 0] + Sv[0, 1])), 1.0 / Sv[2, 2]
    assert close(Cv[0, 0] - Cv[0, 1], 2 * Cv[2, 2], rtol=1e-10)  # the average is isotropic
    assert close(bulk_shear_from_stiffness(C), (K_v, G_v), rtol=1e-10)
    assert close(est.isotropic_moduli_reuss(C), (K_r, G_r), rtol=1e-10)


@pytest.mark.slow
def test_3d_projections_match_random_orientation_average():
    rng = np.random.default_rng(1234)
    C = random_spd(rng, 6)
    R = Rotation.random(3000, random_state=rng).as_matrix()
    Cs = np.array([rotate_stiffness(C, Rg) for Rg in R])
    Cv = Cs.mean(axis=0)
    Sv = np.linalg.inv(Cs).mean(axis=0)
    K_v = np.mean([(Cv[i, i] + 2 * Cv[i, (i + 1) % 3]) for i in range(3)]) / 3
    G_v = np.mean(np.diag(Cv)[3:])
    K_r = 1.0 / (3 * np.mean([Sv[i, i] + 2 * Sv[i, (i + 1) % 3] for i in range(3)]))
    G_r = 1.0 / np.mean(np.diag(Sv)[3:])
    assert close(bulk_shear_from_stiffness(C), (K_v, G_v), rtol=0.03)
    assert close(est.isotropic_moduli_reuss(C), (K_r, G_r), rtol=0.03)


def test_projections_of_void_are_zero_and_reuss_below_voigt():
    assert est.isotropic_moduli_reuss(np.zeros((6, 6))) == (0.0, 0.0)
    rng = np.random.default_rng(1234)
    for n in (3, 6):
        for _ in range(5):
            C = random_spd(rng, n)
            Kv, Gv = bulk_shear_from_stiffness(C)
            Kr, Gr = est.isotropic_moduli_reuss(C)
            assert 0 < Kr <= Kv * (1 + 1e-12) and 0 < Gr <= Gv * (1 + 1e-12)


# ------------------------------------------------------------------------------------------
# Voigt / Reuss / Hill
# ------------------------------------------------------------------------------------------


def test_voigt_reuss_hill_two_isotropic_phases_closed_form():
    K1, G1, K2, G2, f = 50 * GPa, 20 * GPa, 200 * GPa, 90 * GPa, 0.3
    r = est.voigt_reuss_hill(
        [est.stiffness_from_bulk_shear(K1, G1), est.stiffness_from_bulk_shear(K2, G2)], [1 - f, f]
    )
    assert close(r["K_voigt"], (1 - f) * K1 + f * K2)
    assert close(r["G_voigt"], (1 - f) * G1 + f * G2)
    assert close(r["K_reuss"], 1 / ((1 - f) / K1 + f / K2))
    assert close(r["G_reuss"], 1 / ((1 - f) / G1 + f / G2))
    assert close(r["K_hill"], 0.5 * (r["K_voigt"] + r["K_reuss"]))
    assert close(r["G_hill"], 0.5 * (r["G_voigt"] + r["G_reuss"]))
    w_diff = np.linalg.eigvalsh(r["C_voigt"] - r["C_reuss"])
    assert w_diff.min() >= -1e-6 * GPa


def test_voigt_reuss_hill_with_void_has_zero_reuss():
    C = est.stiffness_from_bulk_shear(70 * GPa, 26 * GPa)
    r = est.voigt_reuss_hill([C, np.zeros((6, 6))], [0.8, 0.2])
    assert r["K_reuss"] == 0.0 and r["G_reuss"] == 0.0 and not np.any(r["C_reuss"])
    assert close(r["C_voigt"], 0.8 * C)


# ------------------------------------------------------------------------------------------
# identical phases: every bound and estimate returns the phase
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("dim", [3, 2])
def test_identical_phases_give_the_phase_moduli(dim):
    K, G = 120 * GPa, 45 * GPa
    C = est.stiffness_from_bulk_shear(K, G, dim=dim)
    f = [0.2, 0.5, 0.3]
    vrh = est.voigt_reuss_hill([C, C, C], f)
    for key in ("K_voigt", "K_reuss", "K_hill"):
        assert close(vrh[key], K)
    for key in ("G_voigt", "G_reuss", "G_hill"):
        assert close(vrh[key], G)
    hs = est.hashin_shtrikman_isotropic([K] * 3, [G] * 3, f, dim=dim)
    assert close([hs["K_hs_lower"], hs["K_hs_upper"]], [K, K])
    assert close([hs["G_hs_lower"], hs["G_hs_upper"]], [G, G])
    for r in (
        est.dilute_spheres(K, G, K, G, 0.3, dim=dim),
        est.mori_tanaka_spheres(K, G, [(K, G, 0.2), (K, G, 0.3)], dim=dim),
        est.self_consistent_spheres([K] * 3, [G] * 3, f, dim=dim),
    ):
        assert close([r["K"], r["G"]], [K, G])
    for normal in range(dim):
        assert close(est.laminate_exact([C, C, C], f, normal=normal), C, atol=1e-6)


@pytest.mark.parametrize("dim", [3, 2])
def test_isotropic_crystal_makes_all_polycrystal_estimates_coincide(dim):
    G, C12 = 40 * GPa, 90 * GPa
    C11 = C12 + 2 * G  # C11 - C12 = 2 C44
    K = (C11 + 2 * C12) / 3 if dim == 3 else (C11 + C12) / 2
    hs = est.hashin_shtrikman_cubic_polycrystal(C11, C12, G, dim=dim)
    assert close([hs["K"], hs["G_hs_lower"], hs["G_hs_upper"]], [K, G, G])
    assert close(est.self_consistent_cubic_polycrystal(C11, C12, G, dim=dim), G)


# ------------------------------------------------------------------------------------------
# Hashin-Shtrikman ordering
# ------------------------------------------------------------------------------------------


def _phase_sets():
    rng = np.random.default_rng(1234)
    sets = [random_phases(rng, n) for n in (2, 3, 4, 5) for _ in range(3)]
    K, G, f = random_phases(rng, 3)
    sets.append((np.append(K, 0.0), np.append(G, 0.0), np.append(0.7 * f, 0.3)))  # with a void
    sets.append((np.array([1.0, 1e3]) * GPa, np.array([0.5, 6e2]) * GPa, np.array([0.6, 0.4])))
    # not well ordered: the stiffer phase in K is the softer in G
    sets.append((np.array([1e3, 1.0]) * GPa, np.array([0.4, 5e2]) * GPa, np.array([0.5, 0.5])))
    return sets


@pytest.mark.parametrize("dim", [3, 2])
@pytest.mark.parametrize("case", range(len(_phase_sets())))
def test_reuss_hs_lower_hs_upper_voigt_are_ordered(dim, case):
    K, G, f = _phase_sets()[case]
    Cs = [est.stiffness_from_bulk_shear(k, g, dim=dim) for k, g in zip(K, G)]
    vrh = est.voigt_reuss_hill(Cs, f)
    hs = est.hashin_shtrikman_isotropic(K, G, f, dim=dim)
    tol = 1e-12 * max(K.max(), G.max())
    for m in ("K", "G"):
        lo, hi = hs[f"{m}_hs_lower"], hs[f"{m}_hs_upper"]
        assert vrh[f"{m}_reuss"] - tol <= lo <= hi + tol
        assert hi <= vrh[f"{m}_voigt"] + tol
        assert vrh[f"{m}_reuss"] < vrh[f"{m}_voigt"]  # distinct phases
    if np.any(K == 0):
        assert hs["K_hs_lower"] == 0.0 and hs["G_hs_lower"] == 0.0


@pytest.mark.parametrize("dim", [3, 2])
def test_two_phase_hs_matches_classic_two_phase_formulas(dim):
    # Hashin-Shtrikman (1963) / Hashin (1965) two-phase forms, well-ordered phases (1 softer).
    K1, G1, K2, G2, f2 = 40 * GPa, 15 * GPa, 300 * GPa, 140 * GPa, 0.35
    f1 = 1 - f2
    hs = est.hashin_shtrikman_isotropic([K1, K2], [G1, G2], [f1, f2], dim=dim)
    if dim == 3:
        K_lo = K1 + f2 / (1 / (K2 - K1) + 3 * f1 / (3 * K1 + 4 * G1))
        K_hi = K2 + f1 / (1 / (K1 - K2) + 3 * f2 / (3 * K2 + 4 * G2))
        G_lo = G1 + f2 / (1 / (G2 - G1) + 6 * f1 * (K1 + 2 * G1) / (5 * G1 * (3 * K1 + 4 * G1)))
        G_hi = G2 + f1 / (1 / (G1 - G2) + 6 * f2 * (K2 + 2 * G2) / (5 * G2 * (3 * K2 + 4 * G2)))
    else:
        K_lo = K1 + f2 / (1 / (K2 - K1) + f1 / (K1 + G1))
        K_hi = K2 + f1 / (1 / (K1 - K2) + f2 / (K2 + G2))
        G_lo = G1 + f2 / (1 / (G2 - G1) + f1 * (K1 + 2 * G1) / (2 * G1 * (K1 + G1)))
        G_hi = G2 + f1 / (1 / (G1 - G2) + f2 * (K2 + 2 * G2) / (2 * G2 * (K2 + G2)))
    got = [hs["K_hs_lower"], hs["K_hs_upper"], hs["G_hs_lower"], hs["G_hs_upper"]]
    assert close(got, [K_lo, K_hi, G_lo, G_hi], rtol=1e-12)


def test_hs_with_nearly_rigid_phase_stays_finite_and_ordered():
    K, G, f = np.array([50, 1e9]) * GPa, np.array([20, 1e9]) * GPa, np.array([0.6, 0.4])
    hs = est.hashin_shtrikman_isotropic(K, G, f)
    assert np.isfinite(list(hs.values())).all()
    # lower bound: rigid spheres in the soft phase, K = K1 + f2 (K1 + 4 G1 / 3) / f1 in the limit
    assert close(hs["K_hs_lower"], K[0] + 0.4 * (K[0] + 4 * G[0] / 3) / 0.6, rtol=1e-6)


# ------------------------------------------------------------------------------------------
# Mori-Tanaka, self-consistent, dilute
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("dim", [3, 2])
def test_mt_and_sc_lie_between_hs_bounds_for_two_phases(dim):
    rng = np.random.default_rng(1234)
    cases = [random_phases(rng, 2) for _ in range(10)]
    cases.append((np.array([70.0, 0.0]) * GPa, np.array([26.0, 0.0]) * GPa, np.array([0.8, 0.2])))
    cases.append((np.array([2.0, 2e3]) * GPa, np.array([1.0, 1e3]) * GPa, np.array([0.5, 0.5])))
    for K, G, f in cases:
        hs = est.hashin_shtrikman_isotropic(K, G, f, dim=dim)
        tol = 1e-10 * max(K.max(), G.max())
        sc = est.self_consistent_spheres(K, G, f, dim=dim)
        for matrix in (0, 1):
            if K[matrix] == 0:
                continue
            other = 1 - matrix
            mt = est.mori_tanaka_spheres(K[matrix], G[matrix], [(K[other], G[other], f[other])], dim=dim)
            for m in ("K", "G"):
                assert hs[f"{m}_hs_lower"] - tol <= mt[m] <= hs[f"{m}_hs_upper"] + tol
        for m in ("K", "G"):
            assert hs[f"{m}_hs_lower"] - tol <= sc[m] <= hs[f"{m}_hs_upper"] + tol
            assert sc[m] > 0


@pytest.mark.parametrize("dim", [3, 2])
def test_mt_with_softest_matrix_equals_hs_lower_and_stiffest_equals_hs_upper(dim):
    rng = np.random.default_rng(1234)
    for _ in range(10):
        K, G, f = random_phases(rng, 3)
        K.sort()
        G.sort()  # phase 0 softest in both, phase 2 stiffest in both
        hs = est.hashin_shtrikman_isotropic(K, G, f, dim=dim)
        lo = est.mori_tanaka_spheres(K[0], G[0], [(K[1], G[1], f[1]), (K[2], G[2], f[2])], dim=dim)
        hi = est.mori_tanaka_spheres(K[2], G[2], [(K[0], G[0], f[0]), (K[1], G[1], f[1])], dim=dim)
        assert close([lo["K"], lo["G"]], [hs["K_hs_lower"], hs["G_hs_lower"]], rtol=1e-12)
        assert close([hi["K"], hi["G"]], [hs["K_hs_upper"], hs["G_hs_upper"]], rtol=1e-12)


@pytest.mark.parametrize("dim", [3, 2])
@pytest.mark.parametrize("inclusion", [(400 * GPa, 180 * GPa), (0.0, 0.0)])
def test_dilute_agrees_with_mt_to_first_order(dim, inclusion):
    Km, Gm = 70 * GPa, 26 * GPa
    Ki, Gi = inclusion
    ratios = []
    for phi in (1e-2, 1e-3, 1e-4):
        d = est.dilute_spheres(Km, Gm, Ki, Gi, phi, dim=dim)
        mt = est.mori_tanaka_spheres(Km, Gm, [(Ki, Gi, phi)], dim=dim)
        diff = np.array([mt["K"] - d["K"], mt["G"] - d["G"]])
        slope = np.array([d["K"] - Km, d["G"] - Gm]) / phi  # first-order coefficient
        assert np.all(np.abs(slope) > 0.1 * GPa)
        ratios.append(diff / phi**2)
    ratios = np.array(ratios)
    # difference is O(phi^2): diff / phi^2 converges to a finite non-zero constant
    assert np.all(np.abs(ratios) > 1e-3 * GPa)
    # (an O(phi) difference would make the ratios grow tenfold per decade)
    assert close(ratios[2], ratios[1], rtol=1e-2) and close(ratios[1], ratios[0], rtol=1e-1)


@pytest.mark.parametrize("dim", [3, 2])
def test_self_consistent_solves_its_equations(dim):
    rng = np.random.default_rng(1234)
    for _ in range(5):
        K, G, f = random_phases(rng, 3)
        sc = est.self_consistent_spheres(K, G, f, dim=dim)
        Ks = 4 * sc["G"] / 3 if dim == 3 else sc["G"]
        z = (sc["G"] * (9 * sc["K"] + 8 * sc["G"]) / (6 * (sc["K"] + 2 * sc["G"])) if dim == 3
             else sc["K"] * sc["G"] / (sc["K"] + 2 * sc["G"]))
        res_K = np.sum(f * (K - sc["K"]) / (K + Ks))
        res_G = np.sum(f * (G - sc["G"]) / (G + z))
        assert abs(res_K) <= 1e-12 and abs(res_G) <= 1e-11


@pytest.mark.parametrize(("dim", "threshold"), [(3, 0.5), (2, 1.0 / 3.0)])
def test_self_consistent_voids_lose_rigidity_at_threshold(dim, threshold):
    K, G = [70 * GPa, 0.0], [26 * GPa, 0.0]
    below = est.self_consistent_spheres(K, G, [1 - (threshold - 0.01), threshold - 0.01], dim=dim)
    above = est.self_consistent_spheres(K, G, [1 - (threshold + 0.01), threshold + 0.01], dim=dim)
    assert below["G"] > 1e-3 * 26 * GPa and below["K"] > 1e-3 * 70 * GPa
    assert above == {"K": 0.0, "G": 0.0}


def test_self_consistent_reports_non_convergence():
    with pytest.raises(est.SelfConsistentError, match="did not converge"):
        est.self_consistent_spheres([1.0, 1e3], [1.0, 5e2], [0.5, 0.5], maxiter=2)


# ------------------------------------------------------------------------------------------
# laminate
# ------------------------------------------------------------------------------------------


def _laminate_by_energy_minimisation(Cs, f, normal):
    """Reference: minimise the energy of a piecewise-uniform strain field over the free strains.

    For a macro strain E, layer 0 carries eps_N = x (free), layer 1 carries (E_N - f0 x) / f1, and
    both carry E in the in-plane components; the effective stiffness follows from the minimum
    energies by polarisation, C_ab = W(e_a + e_b) - W(e_a) - W(e_b).
    """
    n = Cs[0].shape[0]
    dim = 3 if n == 6 else 2
    pairs = [(0, 0), (1, 1), (2, 2), (1, 2), (0, 2), (0, 1)] if dim == 3 else [(0, 0), (1, 1), (0, 1)]
    N = [a for a, p in enumerate(pairs) if normal in p]
    scale = max(np.abs(C).max() for C in Cs)
    Cn = [C / scale for C in Cs]

    def w_min(E):
        def energy(x):
            e0, e1 = E.copy(), E.copy()
            e0[N] = x
            e1[N] = (E[N] - f[0] * x) / f[1]
            return 0.5 * (f[0] * e0 @ Cn[0] @ e0 + f[1] * e1 @ Cn[1] @ e1)

        r = minimize(energy, E[N].copy(), method="BFGS", options={"gtol": 1e-12})
        return r.fun

    I = np.eye(n)
    Wd = [w_min(I[a]) for a in range(n)]
    C = np.zeros((n, n))
    for a in range(n):
        C[a, a] = 2 * Wd[a]
        for b in range(a + 1, n):
            C[a, b] = C[b, a] = w_min(I[a] + I[b]) - Wd[a] - Wd[b]
    return C * scale


@pytest.mark.parametrize(("dim", "normal"), [pytest.param(3, n, marks=pytest.mark.slow) for n in range(3)]
                         + [(2, 0), (2, 1)])
def test_laminate_isotropic_layers_match_energy_minimisation(dim, normal):
    C1 = est.stiffness_from_bulk_shear(60 * GPa, 25 * GPa, dim=dim)
    C2 = est.stiffness_from_bulk_shear(300 * GPa, 90 * GPa, dim=dim)
    f = np.array([0.35, 0.65])
    C = est.laminate_exact([C1, C2], f, normal=normal)
    ref = _laminate_by_energy_minimisation([C1, C2], f, normal)
    assert close(C[normal, normal], ref[normal, normal], rtol=1e-7)
    assert close(C, ref, rtol=0, atol=1e-7 * np.abs(ref).max())
    # the out-of-plane shear components follow the series (harmonic) rule exactly
    G_series = 1 / (f[0] / 25 + f[1] / 90) * GPa
    shear_idx = {0: (4, 5), 1: (3, 5), 2: (3, 4)}[normal] if dim == 3 else (2,)
    for a in shear_idx:
        assert close(C[a, a], G_series, rtol=1e-12)


@pytest.mark.parametrize("dim", [pytest.param(3, marks=pytest.mark.slow), 2])
def test_laminate_anisotropic_layers_match_energy_minimisation(dim):
    rng = np.random.default_rng(1234)
    n = 6 if dim == 3 else 3
    Cs = [random_spd(rng, n), random_spd(rng, n, scale=10 * GPa)]
    f = np.array([0.6, 0.4])
    for normal in range(dim):
        C = est.laminate_exact(Cs, f, normal=normal)
        ref = _laminate_by_energy_minimisation(Cs, f, normal)
        assert close(C, ref, rtol=0, atol=1e-7 * np.abs(ref).max())


@pytest.mark.parametrize("dim", [3, 2])
def test_laminate_is_spd_and_between_reuss_and_voigt_matrices(dim):
    rng = np.random.default_rng(1234)
    n = 6 if dim == 3 else 3
    for _ in range(5):
        Cs = [random_spd(rng, n, scale=s * GPa) for s in (1.0, 30.0, 500.0)]
        f = rng.dirichlet(np.ones(3))
        vrh = est.voigt_reuss_hill(Cs, f)
        for normal in range(dim):
            C = est.laminate_exact(Cs, f, normal=normal)
            assert np.abs(C - C.T).max() == 0.0
            tol = 1e-10 * np.abs(vrh["C_voigt"]).max()
            assert np.linalg.eigvalsh(C).min() > 0
            assert np.linalg.eigvalsh(vrh["C_voigt"] - C).min() >= -tol
            assert np.linalg.eigvalsh(C - vrh["C_reuss"]).min() >= -tol


def test_laminate_cross_ply_of_orthotropic_plies_is_square_symmetric():
    ply = Orthotropic(E1=140 * GPa, E2=10 * GPa, E3=10 * GPa, nu12=0.3, nu13=0.3, nu23=0.45,
                      G12=5 * GPa, G13=5 * GPa, G23=3.5 * GPa).stiffness
    C0 = rotate_stiffness(ply, rotation_matrix([0.0, 0.0, 0.0]))
    C90 = rotate_stiffness(ply, rotation_matrix([np.pi / 2, 0.0, 0.0]))  # 90 deg about the normal z
    C = est.laminate_exact([C0, C90], [0.5, 0.5], normal=2)
    assert close(C[0, 0], C[1, 1], rtol=1e-12)
    assert close(C[0, 2], C[1, 2], rtol=1e-12)
    assert close(C[3, 3], C[4, 4], rtol=1e-12)
    assert C[0, 0] > 2 * C[2, 2]  # the fibres stiffen the in-plane directions only
    # unbalanced plies break the symmetry
    C_unbal = est.laminate_exact([C0, C90], [0.7, 0.3], normal=2)
    assert C_unbal[0, 0] > 1.1 * C_unbal[1, 1]


# ------------------------------------------------------------------------------------------
# cubic polycrystals
# ------------------------------------------------------------------------------------------


def _numerical_average_moduli(C_crystal, n, rng):
    R = Rotation.random(n, random_state=rng).as_matrix()
    Cs = np.array([rotate_stiffness(C_crystal, Rg) for Rg in R])
    Cv, Sv = Cs.mean(axis=0), np.linalg.inv(Cs).mean(axis=0)
    # shear moduli from the averaged shear entries only (a sampled estimate, not an invariant)
    return np.mean(np.diag(Cv)[3:]), 1.0 / np.mean(np.diag(Sv)[3:])


@pytest.mark.slow
@pytest.mark.parametrize("consts", [CU, AL, FE, LOW_C44])
def test_cubic_hs_bounds_between_numerical_voigt_and_reuss(consts):
    C11, C12, C44 = consts
    G_v_num, G_r_num = _numerical_average_moduli(Cubic(*consts).stiffness, 3000, np.random.default_rng(1234))
    hs = est.hashin_shtrikman_cubic_polycrystal(C11, C12, C44)
    sc = est.self_consistent_cubic_polycrystal(C11, C12, C44)
    assert G_r_num < hs["G_hs_lower"] < sc < hs["G_hs_upper"] < G_v_num
    assert close(hs["K"], (C11 + 2 * C12) / 3)
    # closed-form Voigt / Reuss averages from polycrystal_voigt_reuss_hill agree with the sampling
    r = est.polycrystal_voigt_reuss_hill(Cubic(*consts).stiffness, rotation_matrix(np.zeros((1, 3))))
    assert close(r["G_voigt"], (C11 - C12 + 3 * C44) / 5)
    assert close(r["G_reuss"], 5 * (C11 - C12) * C44 / (4 * C44 + 3 * (C11 - C12)))
    assert close(G_v_num, r["G_voigt"], rtol=0.01) and close(G_r_num, r["G_reuss"], rtol=0.01)


@pytest.mark.parametrize("consts", [CU, AL, LOW_C44])
def test_cubic_hs_matches_hashin_shtrikman_beta_form(consts):
    # Hashin & Shtrikman (1962), as restated e.g. by Watt & Peselnick (1980): with
    # G1 = (C11 - C12)/2 < G2 = C44 (or swapped), beta_i = -3 (K + 2 G_i) / (5 G_i (3K + 4 G_i)),
    # G_lo = G1 + 3 / (5 / (G2 - G1) - 4 beta1),   G_hi = G2 + 2 / (5 / (G1 - G2) - 6 beta2).
    C11, C12, C44 = consts
    K, G1, G2 = (C11 + 2 * C12) / 3, (C11 - C12) / 2, C44
    beta = lambda g: -3 * (K + 2 * g) / (5 * g * (3 * K + 4 * g))  # noqa: E731
    via_G1 = G1 + 3 / (5 / (G2 - G1) - 4 * beta(G1))
    via_G2 = G2 + 2 / (5 / (G1 - G2) - 6 * beta(G2))
    hs = est.hashin_shtrikman_cubic_polycrystal(C11, C12, C44)
    assert close([hs["G_hs_lower"], hs["G_hs_upper"]], sorted([via_G1, via_G2]), rtol=1e-12)


def test_copper_and_tungsten_reference_values():
    hs = est.hashin_shtrikman_cubic_polycrystal(*CU)
    sc = est.self_consistent_cubic_polycrystal(*CU)
    # Values of this module for C11, C12, C44 = 168.4, 121.4, 75.4 GPa: K = 137.07 GPa,
    # 45.96 <= G_HS <= 49.45 GPa, G_SC = 48.17 GPa; Voigt / Reuss G = 54.64 / 40.03 GPa. A published
    # table for these constants was not found; the range "44.8-46.8 GPa" quoted in the task would
    # exclude the self-consistent value, which provably lies between the HS bounds. The values are
    # cross-checked above against the HS beta form and sampled orientation averages.
    assert close([hs["K"], hs["G_hs_lower"], hs["G_hs_upper"], sc],
                 np.array([137.0667, 45.9637, 49.4452, 48.1720]) * GPa, rtol=1e-5)
    hsw = est.hashin_shtrikman_cubic_polycrystal(*W)
    scw = est.self_consistent_cubic_polycrystal(*W)
    r = est.polycrystal_voigt_reuss_hill(Cubic(*W).stiffness, np.eye(3))
    for g in (hsw["G_hs_lower"], hsw["G_hs_upper"], scw, r["G_reuss"]):
        assert close(g, r["G_voigt"], rtol=5e-3)
    # aluminium: the dissertation (Chen 2015, sec. 3.3.6) quotes E_HS = 70.5 GPa, nu_HS = 0.348
    hsa = est.hashin_shtrikman_cubic_polycrystal(*AL)
    Ka, Ga = hsa["K"], 0.5 * (hsa["G_hs_lower"] + hsa["G_hs_upper"])
    assert close(9 * Ka * Ga / (3 * Ka + Ga), 70.5 * GPa, rtol=1e-3)
    assert close((3 * Ka - 2 * Ga) / (2 * (3 * Ka + Ga)), 0.348, rtol=2e-3)


@pytest.mark.parametrize("consts", [AL, CU, LOW_C44])
def test_2d_square_crystal_hs_and_sc_between_exact_in_plane_averages(consts):
    C11, C12, C66 = consts
    C = np.array([[C11, C12, 0.0], [C12, C11, 0.0], [0.0, 0.0, C66]])
    thetas = np.arange(16) * 2 * np.pi / 16
    R = np.array([rotation_matrix_2d(t) for t in thetas])
    r = est.polycrystal_voigt_reuss_hill(C, R)
    Cs = np.array([rotate_stiffness(C, Rg) for Rg in R])
    G_v, G_r = Cs.mean(axis=0)[2, 2], 1 / np.linalg.inv(Cs).mean(axis=0)[2, 2]
    assert close([r["G_voigt"], r["G_reuss"]], [G_v, G_r], rtol=1e-10)
    hs = est.hashin_shtrikman_cubic_polycrystal(C11, C12, C66, dim=2)
    sc = est.self_consistent_cubic_polycrystal(C11, C12, C66, dim=2)
    assert G_r < hs["G_hs_lower"] < sc < hs["G_hs_upper"] < G_v
    assert close(hs["K"], (C11 + C12) / 2) and close(r["K_voigt"], hs["K"]) and close(r["K_reuss"], hs["K"])
    # the SC root solves the 2D self-consistency condition directly
    K, G1 = (C11 + C12) / 2, (C11 - C12) / 2
    z = K * sc / (K + 2 * sc)
    assert abs(0.5 * (sc - G1) / (G1 + z) + 0.5 * (sc - C66) / (C66 + z)) <= 1e-12


@pytest.mark.slow
def test_polycrystal_vrh_texture_and_weights():
    C = Cubic(*CU).stiffness
    rng = np.random.default_rng(1234)
    R = Rotation.random(2000, random_state=rng).as_matrix()
    r = est.polycrystal_voigt_reuss_hill(C, R)
    Cv = r["C_voigt"]
    # random texture: nearly isotropic average
    assert close(Cv[0, 0] - Cv[0, 1], 2 * Cv[3, 3], rtol=0.03)
    # a single orientation (all weight on the identity) returns the crystal itself
    R2 = np.stack([np.eye(3), R[0]])
    r1 = est.polycrystal_voigt_reuss_hill(C, R2, weights=[1.0, 0.0])
    assert close(r1["C_voigt"], C, atol=1e-3)
    with pytest.raises(ValueError, match="`weights` must sum to 1"):
        est.polycrystal_voigt_reuss_hill(C, R2, weights=[0.5, 0.4])


# ------------------------------------------------------------------------------------------
# bad input
# ------------------------------------------------------------------------------------------


def test_bad_fractions_raise():
    C = est.stiffness_from_bulk_shear(1.0, 1.0)
    with pytest.raises(ValueError, match="`fractions` must sum to 1; got 0.9"):
        est.voigt_reuss_hill([C, C], [0.5, 0.4])
    with pytest.raises(ValueError, match="must be non-negative"):
        est.hashin_shtrikman_isotropic([1.0, 2.0], [1.0, 2.0], [1.2, -0.2])
    with pytest.raises(ValueError, match="one entry per phase"):
        est.laminate_exact([C, C], [1.0])
    with pytest.raises(ValueError, match="`fractions` must sum to 1"):
        est.self_consistent_spheres([1.0, 2.0], [1.0, 2.0], [0.5, 0.6])
    with pytest.raises(ValueError, match="sum to at most 1"):
        est.mori_tanaka_spheres(1.0, 1.0, [(2.0, 2.0, 0.7), (3.0, 3.0, 0.4)])


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match=r"must be a \(6, 6\) or \(3, 3\) Voigt matrix; got shape \(4, 4\)"):
        bulk_shear_from_stiffness(np.eye(4))
    with pytest.raises(ValueError, match="all \\(6, 6\\) or all \\(3, 3\\)"):
        est.voigt_reuss_hill([np.eye(6), np.eye(3)], [0.5, 0.5])
    with pytest.raises(ValueError, match=r"`rotations` must have shape \(n, 3, 3\)"):
        est.polycrystal_voigt_reuss_hill(np.eye(6), np.eye(2)[None])
    with pytest.raises(ValueError, match="must be orthogonal"):
        est.polycrystal_voigt_reuss_hill(np.eye(6), 2 * np.eye(3)[None])
    with pytest.raises(ValueError, match="`K` and `G` must have the same length"):
        est.hashin_shtrikman_isotropic([1.0, 2.0], [1.0], [0.5, 0.5])
    with pytest.raises(ValueError, match="`normal` must be one of \\(0, 1\\)"):
        est.laminate_exact([np.eye(3)], [1.0], normal=2)
    with pytest.raises(ValueError, match="`inclusions` must have shape \\(n, 3\\)"):
        est.mori_tanaka_spheres(1.0, 1.0, [(2.0, 2.0)])
    with pytest.raises(ValueError, match="`dim` must be 2 or 3"):
        est.hashin_shtrikman_isotropic([1.0], [1.0], [1.0], dim=1)


def test_bad_moduli_raise():
    with pytest.raises(ValueError, match="`G` must be non-negative"):
        est.hashin_shtrikman_isotropic([1.0, 2.0], [1.0, -2.0], [0.5, 0.5])
    with pytest.raises(ValueError, match="`Km` must be > 0"):
        est.mori_tanaka_spheres(0.0, 1.0, [(2.0, 2.0, 0.1)])
    with pytest.raises(ValueError, match="`Gi` must be non-negative"):
        est.dilute_spheres(1.0, 1.0, 1.0, -1.0, 0.1)
    with pytest.raises(ValueError, match="`phi` must lie in"):
        est.dilute_spheres(1.0, 1.0, 1.0, 1.0, 1.5)
    with pytest.raises(ValueError, match="must be positive definite"):
        est.laminate_exact([np.diag([1.0, 1, 1, 1, 1, -1]), np.eye(6)], [0.5, 0.5])
    with pytest.raises(ValueError, match="must be symmetric"):
        est.isotropic_moduli_reuss(np.eye(3) + np.triu(np.ones((3, 3)), 1))
    with pytest.raises(MaterialError, match="C11 - C12 = .* must be > 0"):
        est.hashin_shtrikman_cubic_polycrystal(100.0, 120.0, 50.0)
    with pytest.raises(ValueError, match="C44 = .* must be > 0"):
        est.self_consistent_cubic_polycrystal(200.0, 120.0, -5.0)
    with pytest.raises(TypeError, match="`C11` must be a real number"):
        est.hashin_shtrikman_cubic_polycrystal("168", 121.4, 75.4)
    with pytest.raises(ValueError, match="`K` must be finite"):
        est.self_consistent_spheres([1.0, np.inf], [1.0, 1.0], [0.5, 0.5])
