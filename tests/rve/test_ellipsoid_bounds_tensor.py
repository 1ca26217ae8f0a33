"""Tensor bounds of aligned spheroids: the Hashin-Shtrikman-Willis bounds, ``rve.bounds`` and the bound check.

Independent routes: the isotropic HS bounds (aspect ratio 1), the exact laminate (the flat limit),
the Voigt and Reuss bounds (quadratic-form order), the dilute slope from the Eshelby tensor by
quadrature, and eigenvalues computed here for the quadratic-form check.
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np
import pytest

import lattice
import rve
import solvers
from lattice.references import ModelBounds, quadratic_form_excess
from rve.estimates import (
    eshelby_ellipsoid,
    hashin_shtrikman_isotropic,
    hashin_shtrikman_spheroids,
    laminate_exact,
    mori_tanaka,
    stiffness_from_bulk_shear,
    voigt_reuss_hill,
)
from rve.tensors import bulk_shear_from_stiffness

MATRIX = rve.material("composite_matrix")
FIBRE = rve.material("composite_particle")
CM = stiffness_from_bulk_shear(58.3e9, 26.9e9)
CI = stiffness_from_bulk_shear(227e9, 192e9)
W = np.array([1, 1, 1, math.sqrt(2), math.sqrt(2), math.sqrt(2)])


def _min_eig(A):
    """Smallest eigenvalue of a Voigt stiffness in Mandel form (the quadratic form on strains)."""
    return float(np.linalg.eigvalsh(A * np.outer(W, W)).min())


def test_aspect_one_is_the_isotropic_hashin_shtrikman_bound():
    hs = hashin_shtrikman_spheroids(CM, CI, 0.3, 1.0)
    iso = hashin_shtrikman_isotropic([58.3e9, 227e9], [26.9e9, 192e9], [0.7, 0.3])
    for side in ("lower", "upper"):
        C = stiffness_from_bulk_shear(iso[f"K_hs_{side}"], iso[f"G_hs_{side}"])
        assert np.abs(hs[f"C_hs_{side}"] - C).max() < 1e-10 * np.abs(C).max(), side


def test_the_flat_limit_is_the_exact_laminate_at_first_order():
    # an oblate spheroid of aspect ratio alpha -> 0 has the laminate's polarisation tensor; the HS
    # formula with it is exact for a laminate whatever the reference, so both bounds meet there
    L = laminate_exact([CM, CI], [0.7, 0.3], normal=2)
    err = {}
    for alpha in (1e-4, 1e-6):
        hs = hashin_shtrikman_spheroids(CM, CI, 0.3, alpha)
        err[alpha] = max(np.abs(hs[k] - L).max() for k in ("C_hs_lower", "C_hs_upper")) / np.abs(L).max()
    assert err[1e-6] < 1e-5
    assert 50 < err[1e-4] / err[1e-6] < 200  # first order in alpha


@pytest.mark.parametrize("alpha", [0.2, 1.0, 5.0, 20.0])
@pytest.mark.parametrize("f", [0.05, 0.3, 0.6])
def test_reuss_hs_lower_hs_upper_voigt_are_ordered_as_quadratic_forms(alpha, f):
    hs = hashin_shtrikman_spheroids(CM, CI, f, alpha)
    vr = voigt_reuss_hill([CM, CI], [1 - f, f])
    scale = np.abs(vr["C_voigt"]).max()
    chain = [vr["C_reuss"], hs["C_hs_lower"], hs["C_hs_upper"], vr["C_voigt"]]
    for lo, hi in zip(chain, chain[1:]):
        assert _min_eig(hi - lo) > -1e-12 * scale


def test_dilute_slope_of_the_lower_bound_is_the_eshelby_dilute_estimate_by_quadrature():
    # d C_low / d f at f = 0: (Ci - Cm) A, A = [I + S Cm^-1 (Ci - Cm)]^-1 with S from the
    # quadrature route (eshelby_ellipsoid), not the closed form the bound uses
    S = eshelby_ellipsoid(CM, (1.0, 1.0, 5.0))
    Sm = np.array([[S[i, j, k, l] for (k, l) in rve.estimates._mori_tanaka._PAIRS]
                   for (i, j) in rve.estimates._mori_tanaka._PAIRS]) * np.outer(W, W)
    M = np.outer(W, W)
    dC = (CI - CM) * M
    A = np.linalg.inv(np.eye(6) + Sm @ np.linalg.inv(CM * M) @ dC)
    slope = (dC @ A) / M
    f = 1e-6
    num = (hashin_shtrikman_spheroids(CM, CI, f, 5.0)["C_hs_lower"] - CM) / f
    assert np.abs(num - 0.5 * (slope + slope.T)).max() < 1e-5 * np.abs(slope).max()


@functools.lru_cache(maxsize=1)
def _aligned():
    return rve.ellipsoids(0.05, 20, 5.0, matrix=MATRIX, inclusion=FIBRE, orientation="aligned", seed=0)


def test_bounds_of_an_aligned_scene_are_the_hs_willis_tensors_and_their_projections():
    s = _aligned()
    b = rve.bounds(s)
    hs = hashin_shtrikman_spheroids(MATRIX.stiffness_for(3, "strain"), FIBRE.stiffness_for(3, "strain"), 0.05, 5.0)
    for side in ("lower", "upper"):
        C = hs[f"C_hs_{side}"]
        assert np.abs(b[f"C_hs_{side}"] - C).max() < 1e-9 * np.abs(C).max()
        K, G = bulk_shear_from_stiffness(C)  # the Voigt projections, monotone in the quadratic form
        assert b[f"K_hs_{side}"] == pytest.approx(K, rel=1e-12)
        assert b[f"G_hs_{side}"] == pytest.approx(G, rel=1e-12)
    assert np.array_equal(b["C_hs_lower"], s.mori_tanaka())  # soft matrix: the lower bound is MT
    KG = [bulk_shear_from_stiffness(m.stiffness_for(3, "strain")) for m in (MATRIX, FIBRE)]
    iso = hashin_shtrikman_isotropic([k for k, _ in KG], [g for _, g in KG], s.phase_fractions())
    assert b["G_hs_lower"] > 1.001 * iso["G_hs_lower"]  # not the isotropic bound any more
    at = rve.bounds(s, fractions=[0.9, 0.1])  # at given (model) fractions
    C = mori_tanaka(MATRIX.stiffness_for(3, "strain"), FIBRE.stiffness_for(3, "strain"), 0.1, 5.0)
    assert np.abs(at["C_hs_lower"] - C).max() < 1e-9 * np.abs(C).max()


def test_other_orientations_and_shapes_keep_the_isotropic_entries_only():
    for kw in (dict(orientation="random"), dict(orientation=np.diag([0.4, 0.4, 0.2])),
               dict(orientation="aligned", shape="cylinder")):
        s = rve.ellipsoids(0.05, 20, 5.0, matrix=MATRIX, inclusion=FIBRE, seed=0, **kw)
        b = rve.bounds(s)
        assert "C_hs_lower" not in b and not s.hs_willis_applies()
        KG = [bulk_shear_from_stiffness(m.stiffness_for(3, "strain")) for m in (MATRIX, FIBRE)]
        iso = hashin_shtrikman_isotropic([k for k, _ in KG], [g for _, g in KG], s.phase_fractions())
        assert b["K_hs_lower"] == pytest.approx(iso["K_hs_lower"], rel=1e-9)


def _model_bounds(b):
    return ModelBounds(fractions=b["fractions"], K_voigt=b["K_voigt"], K_reuss=b["K_reuss"], G_voigt=b["G_voigt"],
                       G_reuss=b["G_reuss"], C_voigt=b["C_voigt"], C_reuss=b["C_reuss"], K_hs_lower=b["K_hs_lower"],
                       K_hs_upper=b["K_hs_upper"], G_hs_lower=b["G_hs_lower"], G_hs_upper=b["G_hs_upper"],
                       hs="aligned spheroids", C_hs_lower=b["C_hs_lower"], C_hs_upper=b["C_hs_upper"])


def test_the_check_takes_the_tensor_bounds_in_the_quadratic_form_sense():
    b = rve.bounds(_aligned())
    mb = _model_bounds(b)
    lo, up = b["C_hs_lower"], b["C_hs_upper"]
    mid = 0.5 * (lo + up)
    K, G = bulk_shear_from_stiffness(mid)
    assert mb.check(K, G, mid).inside
    assert "C (HS quadratic form)" in mb.check(K, G, mid).checked
    # a shear coupling that leaves every diagonal entry, K and G inside but makes C - C_low indefinite
    d = lo.copy()
    d[3, 3] += 0.25 * (up[3, 3] - lo[3, 3])
    d[4, 4] += 0.25 * (up[4, 4] - lo[4, 4])
    d[3, 4] = d[4, 3] = 0.3 * (up[3, 3] - lo[3, 3])
    Kd, Gd = bulk_shear_from_stiffness(d)
    check = mb.check(Kd, Gd, d)
    assert [v.quantity for v in check.violations] == ["C (quadratic form)"]
    e = float(np.linalg.eigvalsh((d - lo) * np.outer(W, W)).min())
    assert check.violations[0].excess == pytest.approx(-e / np.linalg.norm(lo * np.outer(W, W), 2), rel=1e-12)
    assert quadratic_form_excess(mid, lo) < 0 < quadratic_form_excess(d, lo)
    # below the lower bound by a uniform 1 %: diagonal entries, K, G and the form all flagged
    low = mb.check(*bulk_shear_from_stiffness(0.99 * lo), 0.99 * lo)
    assert {v.quantity for v in low.violations} >= {"K", "G", "C33", "C (quadratic form)"}
    assert mb.check(K, G, mid, hs=False).violations == ()  # kubc: Voigt/Reuss only


def test_other_scenes_have_no_tensor_bounds_in_their_check():
    s = rve.spheres(0.2, 10, matrix=MATRIX, inclusion=FIBRE, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = lattice.discretize(s, "bcc", cells=6)
    assert m.bounds.C_hs_lower is None and m.bounds.hs == "random spheres of isotropic phases"


@pytest.mark.slow
def test_homogenize_checks_an_aligned_fibre_model_against_the_tensor_bounds():
    s = _aligned()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = lattice.discretize(s, "bcc", cells=8)
        h = solvers.homogenize(m)
    assert m.bounds.hs.startswith("aligned spheroids")
    assert np.abs(m.bounds.C_hs_lower - s.mori_tanaka()).max() < 1e-9 * np.abs(s.mori_tanaka()).max()
    assert "C (HS quadratic form)" in h.info["bounds_checked"]
    excess = quadratic_form_excess(h.C, m.bounds.C_hs_lower)
    below = [v for v in h.info["bounds"].violations if v.quantity == "C (quadratic form)"]
    assert (excess > 1e-3) == bool(below)  # 8 cells: fibres a cell thick, below MT at this resolution


def test_voids_and_soft_fibres_take_mori_tanaka_as_the_upper_bound():
    pores = rve.ellipsoids(0.05, 20, 5.0, matrix=MATRIX, inclusion=None, orientation="aligned", seed=0)
    b = rve.bounds(pores)
    assert pores.hs_willis_applies() and not np.any(b["C_hs_lower"])
    assert np.abs(b["C_hs_upper"] - pores.mori_tanaka()).max() < 1e-12 * np.abs(b["C_hs_upper"]).max()
    assert b["K_hs_lower"] == 0.0 and b["K_hs_upper"] < b["K_voigt"]
    assert quadratic_form_excess(b["C_hs_upper"], b["C_hs_lower"]) == 0.0  # zero bound: nothing to fail
    soft = rve.ellipsoids(0.05, 20, 5.0, matrix=FIBRE, inclusion=MATRIX, orientation="aligned", seed=0)
    b = rve.bounds(soft)
    hs = hashin_shtrikman_spheroids(FIBRE.stiffness_for(3, "strain"), MATRIX.stiffness_for(3, "strain"), 0.05, 5.0)
    assert np.abs(b["C_hs_upper"] - soft.mori_tanaka()).max() < 1e-9 * np.abs(b["C_hs_upper"]).max()
    assert np.abs(b["C_hs_lower"] - hs["C_hs_lower"]).max() < 1e-9 * np.abs(b["C_hs_upper"]).max()
    assert _min_eig(b["C_hs_upper"] - b["C_hs_lower"]) > 0
