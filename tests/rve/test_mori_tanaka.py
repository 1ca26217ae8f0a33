"""Eshelby tensors of spheroids and the Mori-Tanaka estimate of ellipsoidal inclusions.

Each closed form is checked against an independent route: the sphere's textbook Eshelby tensor,
the Fourier-space quadrature of Hill's tensor (``eshelby_ellipsoid``), the needle and penny
limits (Mura 1987, eqs. 11.22-11.23 as limits of the spheroid), Hill's and Hashin-Rosen's exact
composite-cylinder moduli for aligned long fibres, and the isotropic Hashin-Shtrikman bounds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rve import errors
from rve.estimates import (
    EstimateError,
    anisotropy_index,
    eshelby_ellipsoid,
    eshelby_spheroid,
    hashin_shtrikman_isotropic,
    hashin_shtrikman_spheroids,
    mori_tanaka,
    mori_tanaka_spheres,
    stiffness_from_bulk_shear,
    transversely_isotropic_constants,
)
from rve.tensors import bulk_shear_from_stiffness

KM, GM, KI, GI = 58.3e9, 26.9e9, 227e9, 192e9
CM, CI = stiffness_from_bulk_shear(KM, GM), stiffness_from_bulk_shear(KI, GI)


def _nu(K, G):
    return (3 * K - 2 * G) / (2 * (3 * K + G))


@pytest.mark.parametrize("nu", [-0.5, 0.0, 0.2, 0.3, 0.49])
def test_sphere_limit_is_the_textbook_tensor(nu):
    S = eshelby_spheroid(nu, 1.0)
    q = 15 * (1 - nu)
    assert S[0, 0, 0, 0] == pytest.approx((7 - 5 * nu) / q, rel=1e-13)
    assert S[0, 0, 1, 1] == pytest.approx((5 * nu - 1) / q, rel=1e-12, abs=1e-15)
    assert S[0, 1, 0, 1] == pytest.approx((4 - 5 * nu) / q, rel=1e-13)
    assert S[2, 2, 2, 2] == pytest.approx(S[0, 0, 0, 0], rel=1e-13)


@pytest.mark.parametrize("alpha", [0.2, 0.7, 0.995, 1.0 + 1e-7, 1.003, 1.5, 5.0])
@pytest.mark.parametrize("K, G", [(2.0, 1.0), (1.0, 1.0), (10.0, 0.5)])
def test_closed_form_equals_quadrature_of_hill_tensor(alpha, K, G):
    S = eshelby_spheroid(_nu(K, G), alpha)
    Sq = eshelby_ellipsoid(stiffness_from_bulk_shear(K, G), (1.0, 1.0, alpha), n=64)
    assert np.abs(S - Sq).max() < 1e-9


@pytest.mark.parametrize("alpha", [0.05, 20.0])
def test_closed_form_equals_quadrature_for_slender_and_flat_bodies(alpha):
    # the quadrature converges more slowly for extreme shapes (1e-4 at n = 64, 1e-7 at 128)
    Sq = eshelby_ellipsoid(stiffness_from_bulk_shear(2.0, 1.0), (1.0, 1.0, alpha), n=256)
    assert np.abs(eshelby_spheroid(_nu(2.0, 1.0), alpha) - Sq).max() < 1e-9


def test_needle_limit():
    nu = 0.3
    S = eshelby_spheroid(nu, 1e6)
    q = 8 * (1 - nu)
    expected = {(0, 0, 0, 0): (5 - 4 * nu) / q, (0, 0, 1, 1): (4 * nu - 1) / q, (0, 0, 2, 2): nu / (2 * (1 - nu)),
                (0, 1, 0, 1): (3 - 4 * nu) / q, (0, 2, 0, 2): 0.25, (2, 2, 2, 2): 0.0, (2, 2, 0, 0): 0.0}
    for idx, v in expected.items():
        assert S[idx] == pytest.approx(v, abs=1e-5)


def test_penny_limit():
    nu = 0.3
    S = eshelby_spheroid(nu, 1e-7)
    expected = {(2, 2, 2, 2): 1.0, (2, 2, 0, 0): nu / (1 - nu), (0, 2, 0, 2): 0.5, (0, 0, 0, 0): 0.0,
                (0, 1, 0, 1): 0.0, (0, 0, 2, 2): 0.0}
    for idx, v in expected.items():
        assert S[idx] == pytest.approx(v, abs=1e-5)


def test_triaxial_quadrature_reduces_to_spheroid_under_relabelling():
    # the same spheroid with its axis along x: S_xxxx of the relabelled body equals S_zzzz
    S = eshelby_ellipsoid(CM, (5.0, 1.0, 1.0))
    Sz = eshelby_spheroid(_nu(KM, GM), 5.0)
    assert S[0, 0, 0, 0] == pytest.approx(Sz[2, 2, 2, 2], abs=1e-10)
    assert S[1, 1, 0, 0] == pytest.approx(Sz[0, 0, 2, 2], abs=1e-10)
    assert S[0, 1, 0, 1] == pytest.approx(Sz[0, 2, 0, 2], abs=1e-10)


def test_mori_tanaka_of_spheres_equals_the_sphere_formula():
    C = mori_tanaka(CM, CI, 0.3, 1.0)
    ref = mori_tanaka_spheres(KM, GM, [(KI, GI, 0.3)])
    K, G = bulk_shear_from_stiffness(C)
    assert K == pytest.approx(ref["K"], rel=1e-12)
    assert G == pytest.approx(ref["G"], rel=1e-12)
    assert anisotropy_index(C) < 1e-13


def test_aligned_long_fibres_give_the_composite_cylinder_moduli():
    f = 0.4
    C = mori_tanaka(CM, CI, f, 1e7)
    d = transversely_isotropic_constants(C)
    km, kf = KM + GM / 3, KI + GI / 3  # plane-strain bulk moduli
    k_hill = km + f / (1 / (kf - km) + (1 - f) / (km + GM))  # Hill (1964), composite cylinders
    ga = GM * ((GI + GM) + f * (GI - GM)) / ((GI + GM) - f * (GI - GM))  # Hashin-Rosen axial shear
    assert 0.5 * (d["C11"] + d["C12"]) == pytest.approx(k_hill, rel=1e-5)
    assert d["C44"] == pytest.approx(ga, rel=1e-5)


def test_aligned_estimate_is_transversely_isotropic_and_the_lower_willis_bound():
    C = mori_tanaka(CM, CI, 0.2, 5.0)
    assert transversely_isotropic_constants(C)["residual"] < 1e-13
    hs = hashin_shtrikman_spheroids(CM, CI, 0.2, 5.0)
    assert np.abs(hs["C_hs_lower"] - C).max() < 1e-9 * C.max()
    assert np.linalg.eigvalsh(hs["C_hs_upper"] - C).min() > 0  # upper bound above, as quadratic forms


def test_orientation_along_x_is_the_rotated_estimate():
    Cz = transversely_isotropic_constants(mori_tanaka(CM, CI, 0.2, 5.0), axis=2)
    Cx = transversely_isotropic_constants(mori_tanaka(CM, CI, 0.2, 5.0, orientation=[1.0, 0.0, 0.0]), axis=0)
    for k in ("C11", "C12", "C13", "C33", "C44"):
        assert Cx[k] == pytest.approx(Cz[k], rel=1e-12)


def _icosahedron_axes():
    g = (1 + math.sqrt(5)) / 2
    return np.array([[0, 1, g], [0, 1, -g], [1, g, 0], [1, -g, 0], [g, 0, 1], [-g, 0, 1]], dtype=float)


def test_random_average_equals_a_spherical_design():
    # the six icosahedral axes integrate polynomials of degree 4 in p exactly (a spherical 5-design),
    # and a spheroid's concentration tensors are of that degree in its axis
    exact = mori_tanaka(CM, CI, 0.25, 5.0, orientation="random")
    design = mori_tanaka(CM, CI, 0.25, 5.0, orientation=_icosahedron_axes())
    assert np.abs(exact - design).max() < 1e-10 * exact.max()
    assert anisotropy_index(exact) < 1e-13


@pytest.mark.parametrize("alpha", [0.05, 0.3, 3.0, 5.0, 30.0])
@pytest.mark.parametrize("f", [0.1, 0.3, 0.5])
def test_random_estimate_lies_inside_the_isotropic_hs_bounds(alpha, f):
    K, G = bulk_shear_from_stiffness(mori_tanaka(CM, CI, f, alpha, orientation="random"))
    hs = hashin_shtrikman_isotropic([KM, KI], [GM, GI], [1 - f, f])
    assert hs["K_hs_lower"] * (1 - 1e-12) <= K <= hs["K_hs_upper"]
    assert hs["G_hs_lower"] * (1 - 1e-12) <= G <= hs["G_hs_upper"]
    iso = hashin_shtrikman_spheroids(CM, CI, f, orientation="random")
    assert bulk_shear_from_stiffness(iso["C_hs_lower"])[1] == pytest.approx(hs["G_hs_lower"], rel=1e-12)


def test_voids_and_zero_fraction():
    assert np.allclose(mori_tanaka(CM, CI, 0.0, 5.0), CM, rtol=1e-13, atol=1e-3)
    Cv = mori_tanaka(CM, np.zeros((6, 6)), 0.2, 5.0)
    assert np.all(np.linalg.eigvalsh(CM - Cv) > 0)


def test_ti_constants_and_anisotropy_index_of_known_tensors():
    d = transversely_isotropic_constants(CM)
    assert d["C11"] == pytest.approx(KM + 4 * GM / 3) and d["C44"] == pytest.approx(GM)
    assert anisotropy_index(CM) < 1e-15
    cubic = np.diag([3.0, 3.0, 3.0, 0.5, 0.5, 0.5])
    cubic[:3, :3] += 1.0 - np.eye(3)
    assert transversely_isotropic_constants(cubic)["residual"] > 0.05
    assert anisotropy_index(cubic) > 0.05


@pytest.mark.parametrize("call, match", [
    (lambda: eshelby_spheroid(0.5, 2.0), "nu"),
    (lambda: eshelby_spheroid(0.3, 0.0), "aspect_ratio"),
    (lambda: eshelby_spheroid(0.3, float("nan")), "aspect_ratio"),
    (lambda: eshelby_ellipsoid(CM, (1.0, -1.0, 2.0)), "semi_axes"),
    (lambda: eshelby_ellipsoid(CM, (1.0, 1.0, 2.0), n=2), "quadrature"),
    (lambda: mori_tanaka(CM, CI, 1.5, 2.0), "fraction"),
    (lambda: mori_tanaka(CM, CI, 0.2, 2.0, orientation="sideways"), "orientation"),
    (lambda: mori_tanaka(CM, CI, 0.2, 2.0, orientation=np.zeros(3)), "orientation"),
    (lambda: mori_tanaka(CM, CI, 0.2, 2.0, semi_axes=(1, 2, 3)), "shape once"),
    (lambda: mori_tanaka(np.diag([3.0, 3.0, 3.0, 0.5, 0.5, 0.5]) + np.pad(np.ones((3, 3)) - np.eye(3), ((0, 3), (0, 3))),
                         CI, 0.2, 2.0), "isotropic"),
    (lambda: hashin_shtrikman_spheroids(stiffness_from_bulk_shear(1.0, 3.0), stiffness_from_bulk_shear(3.0, 1.0),
                                        0.2, 2.0), "well ordered"),
    (lambda: transversely_isotropic_constants(CM, axis=3), "axis"),
])
def test_bad_input_gives_one_clear_error(call, match):
    with pytest.raises(EstimateError, match=match) as info:
        call()
    assert isinstance(info.value, errors.InputError) and isinstance(info.value, ValueError)
    assert "\n" not in str(info.value)


def test_triaxial_quadrature_equals_mura_integrals():
    # any three semi-axes: Mura's formulas with I_i, I_ij by 1D quadrature of their definitions
    # (a real-space route) against the Fourier-space quadrature of Hill's tensor
    from scipy.integrate import quad

    from rve.estimates._mori_tanaka import _eshelby_from_integrals

    ax = np.array([1.0, 2.0, 4.0])
    pre = 2 * math.pi * np.prod(ax)

    def delta(u):
        return np.sqrt(np.prod(ax**2 + u))

    def integral(f):  # u = t / (1 - t) maps [0, inf) to [0, 1)
        return pre * quad(lambda t: f(t / (1 - t)) / (1 - t) ** 2, 0, 1, epsabs=0, epsrel=1e-13, limit=200)[0]

    Ii = np.array([integral(lambda u, a=a: 1 / ((a * a + u) * delta(u))) for a in ax])
    Iij = np.array([[integral(lambda u, a=a, b=b: 1 / ((a * a + u) * (b * b + u) * delta(u))) for b in ax]
                    for a in ax])
    assert Ii.sum() == pytest.approx(4 * math.pi, rel=1e-11)
    S = _eshelby_from_integrals(ax, Ii, Iij, _nu(KM, GM))
    assert np.abs(S - eshelby_ellipsoid(CM, ax, n=96)).max() < 1e-9
