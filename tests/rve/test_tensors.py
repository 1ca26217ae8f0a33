"""Isotropic moduli in rve.tensors: the one Voigt projection and the E, nu <-> K, G conversions.

Independent routes: Lame constants written out here, the closed-form Voigt averages of a cubic
crystal, rotated stiffnesses (the projection is a rotation invariant) and the plane-strain /
plane-stress reductions of ``rve.tensors.plane_stiffness``.
"""

import sys

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import solvers
from rve import Cubic, Isotropic, material
from rve.tensors import (
    bulk_shear_from_stiffness,
    bulk_shear_from_young_poisson,
    isotropic_stiffness,
    plane_stiffness,
    rotate_stiffness,
    rotation_matrix_2d,
    young_poisson_from_bulk_shear,
)

GPa = 1e9
POISSON = (-0.5, 0.0, 0.17, 0.3, 0.45, 0.4999)


def lame(E, nu):
    return E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu))


@pytest.mark.parametrize("nu", POISSON)
def test_isotropic_stiffness_returns_its_moduli_3d(nu):
    E = 70 * GPa
    lam, mu = lame(E, nu)
    K, G = bulk_shear_from_stiffness(isotropic_stiffness(E, nu))
    assert K == pytest.approx(lam + 2 * mu / 3, rel=1e-12) and G == pytest.approx(mu, rel=1e-12)
    assert bulk_shear_from_young_poisson(E, nu) == pytest.approx((K, G), rel=1e-12)
    E2, nu2 = young_poisson_from_bulk_shear(K, G)
    assert E2 == pytest.approx(E, rel=1e-11) and nu2 == pytest.approx(nu, rel=1e-11, abs=1e-14)


@pytest.mark.parametrize("plane", ["strain", "stress"])
@pytest.mark.parametrize("nu", POISSON)
def test_plane_reductions_of_an_isotropic_solid(plane, nu):
    E = 70 * GPa
    lam, mu = lame(E, nu)
    Q = plane_stiffness(isotropic_stiffness(E, nu), plane)
    K2, G2 = bulk_shear_from_stiffness(Q)
    # closed forms of the reduced stiffness: plane strain Q11 = lam + 2 mu, Q12 = lam; plane
    # stress Q11 = E / (1 - nu^2), Q12 = nu E / (1 - nu^2); Q66 = mu in both
    q11, q12 = (lam + 2 * mu, lam) if plane == "strain" else (E / (1 - nu**2), nu * E / (1 - nu**2))
    assert Q[0, 0] == pytest.approx(q11, rel=1e-10) and Q[0, 1] == pytest.approx(q12, rel=1e-10, abs=1e-3)
    assert K2 == pytest.approx((q11 + q12) / 2, rel=1e-10) and G2 == pytest.approx(mu, rel=1e-12)
    assert bulk_shear_from_young_poisson(E, nu, 2, plane) == pytest.approx((K2, G2), rel=1e-10)
    E2, nu2 = young_poisson_from_bulk_shear(K2, G2, dim=2, plane=plane)
    assert E2 == pytest.approx(E, rel=1e-10) and nu2 == pytest.approx(nu, rel=1e-10, abs=1e-13)


def test_rotated_cubic_crystal_keeps_its_voigt_projection():
    cu = material("Cu")
    c11, c12, c44 = cu.C11, cu.C12, cu.C44
    C = cu.stiffness
    K_v, G_v = (c11 + 2 * c12) / 3, (c11 - c12 + 3 * c44) / 5  # Voigt (1928) averages of a cubic crystal
    assert bulk_shear_from_stiffness(C) == pytest.approx((K_v, G_v), rel=1e-13)
    for R in Rotation.random(5, random_state=7).as_matrix():
        Cr = rotate_stiffness(C, R)
        assert np.abs(Cr - C).max() > 10 * GPa  # really rotated
        assert bulk_shear_from_stiffness(Cr) == pytest.approx((K_v, G_v), rel=1e-12)


def test_2d_projection_is_rotation_invariant():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(3, 3))
    C = (A @ A.T + np.eye(3)) * GPa
    ref = bulk_shear_from_stiffness(C)
    for t in (0.3, 1.1, 2.5):
        assert bulk_shear_from_stiffness(rotate_stiffness(C, rotation_matrix_2d(t))) == pytest.approx(ref, rel=1e-12)


def test_materials_use_the_one_projection():
    cu = Cubic(100 * GPa, 60 * GPa, 40 * GPa)
    assert cu.bulk_modulus == pytest.approx((100 + 2 * 60) / 3 * GPa, rel=1e-14)
    al = Isotropic(E=70 * GPa, nu=0.3)
    lam, mu = lame(70 * GPa, 0.3)
    assert (al.K, al.G) == pytest.approx((lam + 2 * mu / 3, mu), rel=1e-13)
    assert al.bulk_modulus == pytest.approx(al.K, rel=1e-13)


def test_the_isotropic_projection_has_one_name():
    """``rve.tensors.bulk_shear_from_stiffness``; the solvers and the estimates use it, under no other name."""
    import rve.estimates
    from solvers.homogenize import homogenize  # noqa: F401 (loads the module)

    homogenize_module = sys.modules["solvers.homogenize"]
    for ns in (rve.estimates, solvers, homogenize_module):
        assert not {"isotropic_part", "young_poisson", "isotropic_moduli_voigt"} & set(dir(ns)), ns.__name__
    assert homogenize_module.bulk_shear_from_stiffness is bulk_shear_from_stiffness
    assert homogenize_module.young_poisson_from_bulk_shear is young_poisson_from_bulk_shear


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: bulk_shear_from_stiffness(np.eye(4)), r"`C` must be a \(6, 6\) or \(3, 3\) Voigt matrix"),
        (lambda: young_poisson_from_bulk_shear(1.0, 1.0, dim=1), "`dim` must be 2 or 3"),
        (lambda: young_poisson_from_bulk_shear(1.0, 1.0, dim=2, plane="plane"), "`plane` must be one of"),
        (lambda: bulk_shear_from_young_poisson(1.0, 0.2, dim=True), "`dim` must be 2 or 3"),
    ],
)
def test_bad_arguments_raise(call, match):
    with pytest.raises(ValueError, match=match):
        call()
