"""Fibre composites through the pipeline (``rve.ellipsoids`` -> ``lattice.discretize`` -> ``solvers.homogenize``).

The references are independent of the lattice: Mori-Tanaka with the spheroid's closed-form
Eshelby tensor (the lower Hashin-Shtrikman-Willis bound of aligned spheroidal statistics, and
first-order exact at dilute fractions) and the isotropic HS bounds. Resolutions and measured
deviations: BENCHMARKS.md, "Ellipsoid and fibre composites" (``benchmarks/bench_ellipsoids.py``).
"""

from __future__ import annotations

import warnings

import pytest

import lattice
import rve
import solvers
from rve.estimates import anisotropy_index, transversely_isotropic_constants
from rve.tensors import bulk_shear_from_stiffness

MATRIX = rve.material("composite_matrix")
FIBRE = rve.material("composite_particle")
KEYS = ("C11", "C12", "C13", "C33", "C44")

pytestmark = pytest.mark.slow


def _C(scene, cells):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # thin fibres trigger the resolution warning of spheres' rule
        return solvers.homogenize(lattice.discretize(scene, "bcc", cells=cells)).C


def test_aligned_dilute_fibres_are_transversely_isotropic_within_2_percent_of_mori_tanaka():
    # 40 fibres of aspect 5 at phi = 0.05 on 24 bcc cells (a fibre is 1.9 cells thick): the five
    # constants are within 1.1 % of MT (C33 converges from below: -2.1 % at 16 cells, -1.0 % at 24),
    # and the part of C that is not transversely isotropic (finite arrangement) is a small fraction
    # of its anisotropy
    s = rve.ellipsoids(0.05, 40, 5.0, matrix=MATRIX, inclusion=FIBRE, orientation="aligned", seed=0)
    mt = transversely_isotropic_constants(s.mori_tanaka())
    C = _C(s, 24)
    d = transversely_isotropic_constants(C)
    assert d["residual"] < 0.05 * anisotropy_index(C)
    for k in KEYS:
        assert abs(d[k] / mt[k] - 1) < 0.02, k


def test_random_fibres_give_an_isotropic_stiffness_inside_hs():
    # 120 random fibres (aspect 5, phi = 0.2) on 16 cells: the anisotropy index is that of MT over
    # the same orientations (finite-sample scatter; 200 fibres: 0.003), a thirtieth of the aligned one
    s = rve.ellipsoids(0.2, 120, 5.0, matrix=MATRIX, inclusion=FIBRE, orientation="random", seed=0)
    C = _C(s, 16)
    aligned = anisotropy_index(rve.estimates.mori_tanaka(MATRIX.stiffness_for(3, "strain"),
                                                         FIBRE.stiffness_for(3, "strain"), 0.2, 5.0))
    assert anisotropy_index(C) < max(2 * anisotropy_index(s.mori_tanaka()), 0.1 * aligned)
    b = rve.bounds(s)
    K, _ = bulk_shear_from_stiffness(C)
    assert b["K_hs_lower"] <= K <= b["K_hs_upper"]
