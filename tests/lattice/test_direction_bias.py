"""Direction bias of the perfect lattice's strength against closed forms (issue 20, item 3).

Uniaxial stress ``sigma`` along the unit vector ``m`` of an isotropic block: ``eps = sigma / E ((1 + nu)
m m - nu I)``, so a bond along ``n`` has the strain ``n.eps.n = sigma / E ((1 + nu) (n.m)^2 - nu)``. With
one critical stretch ``alpha`` on every bond the most stretched bond direction decides the first break:

    sigma_1(m) = alpha E / ((1 + nu) c(m) - nu),    c(m) = max_b (n_b . m)^2 over the bond directions.

Bond directions: sc 2 and fcc 2 <100>, <110>; bcc 2 <111>, <100>; bcc 4 adds <110>, <311>; fcc 3
adds <211>. Hence ``alpha E`` along any bond direction, and

* sc, fcc 2 along [111]: <110> gives c = 2/3, ``sigma_1 = 3 alpha E / (2 - nu)``;
* bcc 2 along [110]: <111> gives c = 2/3, the same ``3 alpha E / (2 - nu)``; bcc 2 is strongest along
  ``(1, sqrt 3 - 1, 0)``, equidistant from [100], [111] and [11-1]: c = 1 / (5 - 2 sqrt 3);
* fcc 3 along [111]: <211> gives c = 8/9, ``9 alpha E / (8 - nu)``;
* bcc 4 and fcc 3 along [210]: <110> gives c = 9/10, ``10 alpha E / (9 - nu)``.

The route under test is ``perfect_lattice_strength`` (the event sequence on the lattice model's affine
states, itself tested against the fracture solver in ``tests/solvers/test_strength_calibration.py``).
"""

import math

import numpy as np
import pytest

import rve
from lattice.failure import CriticalStretch, TensileStrength, perfect_lattice_strength
from lattice.structures import get_structure

E, NU, ALPHA = 70e9, 0.25, 1e-3
MAT = rve.Isotropic(E=E, nu=NU)
S3 = math.sqrt(3.0)

CLOSED_FORMS = [  # (structure, shells, direction, first break / (alpha E) as a function of nu)
    ("sc", 2, (1, 0, 0), lambda nu: 1.0),
    ("sc", 2, (1, 1, 0), lambda nu: 1.0),
    ("sc", 2, (1, 1, 1), lambda nu: 3.0 / (2.0 - nu)),
    ("fcc", 2, (1, 1, 1), lambda nu: 3.0 / (2.0 - nu)),
    ("fcc", 2, (1, 0, 0), lambda nu: 1.0),
    ("fcc", 2, (1, 1, 0), lambda nu: 1.0),
    ("bcc", 2, (1, 1, 0), lambda nu: 3.0 / (2.0 - nu)),
    ("bcc", 2, (1, 1, 1), lambda nu: 1.0),
    ("bcc", 2, (1, S3 - 1, 0), lambda nu: (5 - 2 * S3) / (1 + nu - nu * (5 - 2 * S3))),
    ("fcc", 3, (1, 1, 1), lambda nu: 9.0 / (8.0 - nu)),
    ("fcc", 3, (2, 1, 0), lambda nu: 10.0 / (9.0 - nu)),
    ("bcc", 4, (2, 1, 0), lambda nu: 10.0 / (9.0 - nu)),
    ("bcc", 4, (1, 1, 0), lambda nu: 1.0),
]


@pytest.mark.parametrize("structure, shells, direction, factor", CLOSED_FORMS)
@pytest.mark.parametrize("nu", [NU, 0.3])
def test_first_break_of_one_critical_stretch_is_the_closed_form(structure, shells, direction, factor, nu):
    mat = rve.Isotropic(E=E, nu=nu)
    first, peak = perfect_lattice_strength(CriticalStretch(ALPHA), mat, structure, shells=shells, direction=direction)
    assert first == pytest.approx(ALPHA * E * factor(nu), rel=1e-8)
    assert peak >= first * (1 - 1e-12)


def _c_max(structure, shells, m):
    st = get_structure(structure, shells)
    u = st.vectors[st.half] / np.linalg.norm(st.vectors[st.half], axis=1)[:, None]
    return float(np.max((u @ (m / np.linalg.norm(m))) ** 2))


@pytest.mark.parametrize("structure, shells", [("sc", 2), ("bcc", 2), ("fcc", 2), ("bcc", 4), ("fcc", 3)])
def test_first_break_in_any_direction_is_set_by_the_closest_bond_direction(structure, shells, rng):
    for m in rng.standard_normal((3, 3)):
        first, _ = perfect_lattice_strength(CriticalStretch(ALPHA), MAT, structure, shells=shells, direction=m)
        assert first == pytest.approx(ALPHA * E / ((1 + NU) * _c_max(structure, shells, m) - NU), rel=1e-8)


def test_tensile_strength_100_MPa_is_one_critical_stretch_of_1_over_700_on_every_3d_lattice():
    """Every 3D lattice has a bond along [100], which carries the axial strain sigma / E."""
    for structure, shells in [("sc", 2), ("bcc", 2), ("fcc", 2), ("bcc", 4), ("fcc", 3)]:
        ts = perfect_lattice_strength(TensileStrength(100e6), MAT, structure, shells=shells)
        cs = perfect_lattice_strength(CriticalStretch(1 / 700), MAT, structure, shells=shells)
        assert ts == pytest.approx(cs, rel=1e-12) and ts[0] == pytest.approx(100e6, rel=1e-12)


@pytest.mark.parametrize("structure, shells", [("sc", 2), ("bcc", 2), ("fcc", 3)])
def test_the_response_has_the_symmetry_of_the_cube(structure, shells, rng):
    """(first, peak) are the same for m and any signed permutation of m (the fundamental-triangle
    sampling of benchmarks/bench_direction_bias.py relies on it)."""
    m = rng.standard_normal(3)
    ref = perfect_lattice_strength(CriticalStretch(ALPHA), MAT, structure, shells=shells, direction=m)
    for perm, signs in (((1, 2, 0), (1, -1, 1)), ((2, 1, 0), (-1, -1, 1))):
        got = perfect_lattice_strength(CriticalStretch(ALPHA), MAT, structure, shells=shells,
                                       direction=m[list(perm)] * np.array(signs))
        assert got == pytest.approx(ref, rel=1e-9)


@pytest.mark.parametrize("structure, shells, strongest", [("sc", 2, (1, 1, 1)), ("bcc", 2, (1, S3 - 1, 0)),
                                                          ("fcc", 2, (1, 1, 1))])
def test_per_shell_thresholds_never_lower_the_first_break_spread(structure, shells, strongest, rng):
    """With thresholds alpha_s per shell, loading along a bond of the weakest shell breaks it at
    alpha_min E (its strain sigma / E is the largest any bond has), and nowhere does the first break
    fall below alpha_min E; in the uniformly strongest direction every threshold is at least alpha_min,
    so max/min >= the uniform value (3 / (2 - nu) on sc and fcc 2)."""
    st = get_structure(structure, shells)
    uniform = [perfect_lattice_strength(CriticalStretch(ALPHA), MAT, structure, shells=shells, direction=d)[0]
               for d in ((1, 0, 0), strongest)]
    for factors in rng.uniform(0.4, 2.5, size=(4, shells)):
        alpha = tuple(ALPHA * factors[st.shell[st.half]])
        weak = np.flatnonzero(st.shell[st.half] == np.argmin(factors))[0]
        lo = perfect_lattice_strength(CriticalStretch(alpha), MAT, structure, shells=shells,
                                      direction=st.vectors[st.half[weak]])[0]
        hi = perfect_lattice_strength(CriticalStretch(alpha), MAT, structure, shells=shells, direction=strongest)[0]
        assert lo == pytest.approx(ALPHA * factors.min() * E, rel=1e-9)
        assert hi / lo >= uniform[1] / uniform[0] * (1 - 1e-9)


@pytest.mark.parametrize("structure, shells, direction", [("bcc", 4, (2, 1, 0)), ("fcc", 3, (1, 1, 1)),
                                                          ("bcc", 3, (1, 1, 1))])
def test_the_shell_equal_lattices_fail_as_the_fracture_solver_says_on_a_block(structure, shells, direction):
    """An independent route: the event-driven fracture solver on a periodic block built by
    ``discretize`` (with the 'shell-equal' springs of ``calibrate``) gives the perfect lattice's first
    break and peak."""
    import lattice
    from lattice.failure import FailureCriteria
    from solvers import fracture, loading

    scene = rve.homogeneous(MAT)
    m = lattice.discretize(scene, structure, cells=3, shells=shells)
    assert m.report.schemes == ("shell-equal",)
    first, peak = perfect_lattice_strength(CriticalStretch(ALPHA), MAT, structure, shells=shells, direction=direction)
    r = fracture.run(m, FailureCriteria(CriticalStretch(ALPHA)), loading.uniaxial_stress(direction))
    assert r.first_break == pytest.approx(first, rel=1e-6) and r.strength == pytest.approx(peak, rel=1e-6)
