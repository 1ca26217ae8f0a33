"""Mixed-control load paths: constraints, work conjugacy and initial slopes against a given stiffness."""

import numpy as np
import pytest

from rve.errors import InputError
from rve.tensors import stress_voigt_from_tensor
from solvers import loading


def _spd(nv, rng):
    X = rng.standard_normal((nv, nv))
    return X @ X.T + nv * np.eye(nv)


@pytest.mark.parametrize("dim", [2, 3])
def test_uniaxial_stress_has_zero_lateral_stress_and_slope_one_over_NSN(dim, rng):
    nv = 6 if dim == 3 else 3
    C = _spd(nv, rng)
    n = rng.standard_normal(dim)
    n /= np.linalg.norm(n)
    p = loading.uniaxial_stress(n, dim)
    e = p.direction(C)
    sig = C @ e
    N = stress_voigt_from_tensor(np.outer(n, n)) if dim == 3 else np.array([n[0] ** 2, n[1] ** 2, n[0] * n[1]])
    s = float(sig @ N / (N @ N))
    assert np.allclose(sig, s * N, atol=1e-12 * np.abs(sig).max())  # sigma parallel to n (x) n: lateral stresses 0
    assert float(N @ e) == pytest.approx(1.0, rel=1e-12)  # lambda = n.eps.n
    S = np.linalg.inv(C)
    assert float(e @ C @ e) == pytest.approx(1.0 / (N @ S @ N), rel=1e-12)  # slope = directional Young's modulus
    assert p.relax_work(1.0, rng.standard_normal(nv)) == 0.0


def test_strain_paths_need_no_stiffness_and_mixed_paths_do(rng):
    C = _spd(6, rng)
    for p in (loading.uniaxial_strain([1, 1, 0]), loading.shear(0, 2), loading.strain_path([1, 2, 3, 0, 0, 1])):
        assert p.strain_controlled
        e = p.direction()
        assert np.allclose(p.G @ e, p.g)
    e = loading.uniaxial_strain([1, 1, 0]).direction()
    assert np.allclose(e, [0.5, 0.5, 0, 0, 0, 1.0])  # engineering shear gamma_12 = 2 n1 n2
    m = loading.mixed({0: 1.0, 1: 0.0}, {2: 0.0, 3: 0.0, 4: 0.0, 5: 0.0})
    e = m.direction(C)
    sig = C @ e
    assert e[0] == pytest.approx(1.0) and abs(e[1]) < 1e-14
    assert np.allclose(sig[2:], 0.0, atol=1e-12 * np.abs(sig).max())


def test_stress_path_and_mixed_work(rng):
    C = _spd(6, rng)
    S = np.array([1.0, 1.0, 0, 0, 0, 0])
    p = loading.stress_path(S)
    e = p.direction(C)
    sig = C @ e
    assert np.allclose(sig, (sig @ S / (S @ S)) * S, atol=1e-12 * np.abs(sig).max())
    m = loading.mixed({0: 1.0}, {1: 2.0, 2: 0.0, 3: 0.0, 4: 0.0, 5: 0.0})
    de = np.zeros(6)
    de[1] = 0.5
    assert m.relax_work(3.0, de) == pytest.approx(3.0 * 2.0 * 0.5)


def test_a_cut_rve_carries_no_stress_under_strain_control_and_cannot_carry_a_stress():
    C = np.diag([0.0, 1.0, 1.0, 1.0, 1.0, 1.0])  # nothing carries sigma_11 (a crack normal to x)
    e = loading.uniaxial_stress([1, 0, 0]).direction(C)  # the axial strain is controlled: it opens at zero stress
    assert np.allclose(C @ e, 0.0)
    pure = loading.mixed({}, {0: 1.0, 1: 0.0, 2: 0.0, 3: 0.0, 4: 0.0, 5: 0.0})  # stress control: singular
    assert pure.direction(C) is None


def test_bad_paths_are_refused():
    with pytest.raises(InputError, match="nonzero"):
        loading.uniaxial_stress([0, 0, 0])
    with pytest.raises(InputError, match="once"):
        loading.mixed({0: 1.0}, {1: 0.0})
    with pytest.raises(InputError, match="load"):
        loading.load_path("torsion", 3)
    with pytest.raises(InputError, match="orthogonal"):
        Q = np.eye(6)[1:].copy()
        Q[0, 0] = 1.0  # not orthogonal to the strain row e_11
        loading.LoadPath("x", 3, np.eye(6)[:1], [1.0], Q, np.zeros(5))


@pytest.mark.parametrize("dim", [2, 3])
def test_strain_basis_minimizer_is_the_path_direction(dim, rng):
    # the one-right-hand-side route of solvers.fracture: e = e_G + Q^T beta with beta minimizing
    # 1/2 e.C e - q.beta, against the [G; Q C] e = [g; q] solve of LoadPath.direction
    nv = 6 if dim == 3 else 3
    C = _spd(nv, rng)
    n = rng.standard_normal(dim)
    paths = [loading.uniaxial_stress(n, dim), loading.stress_path(rng.standard_normal(nv), dim),
             loading.mixed({0: 1.5}, {k: float(rng.standard_normal()) for k in range(1, nv)}, dim),
             loading.mixed({0: 1.0, nv - 1: -0.5}, {k: 0.0 for k in range(1, nv - 1)}, dim),
             loading.mixed({}, {k: float(rng.standard_normal()) for k in range(nv)}, dim)]
    for p in paths:
        e_G, Q = p.strain_basis()
        assert np.allclose(p.G @ e_G, p.g, rtol=0, atol=1e-14) and np.allclose(Q @ e_G, 0.0, atol=1e-14)
        beta = np.linalg.solve(Q @ C @ Q.T, p.q - Q @ C @ e_G)
        e = e_G + Q.T @ beta
        assert np.allclose(e, p.direction(C), rtol=0, atol=1e-12 * np.abs(e).max()), p.name
