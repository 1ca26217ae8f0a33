"""TensileStrength calibrated to the first break or to the peak of the perfect lattice, against the
fracture solver on a periodic block (an independent route: the event-driven solver with its solves)."""

import numpy as np
import pytest

import lattice
import rve
from lattice.failure import FailureCriteria, TensileStrength, perfect_lattice_strength
from rve.errors import InputError
from solvers import fracture, loading

MAT = rve.Isotropic(E=70e9, nu=0.25)
SIGMA = 100e6


@pytest.mark.slow
@pytest.mark.parametrize("structure, cells, direction", [("sc", 3, [1, 0, 0]), ("bcc", 3, [1, 0, 0]),
                                                        ("fcc", 2, [1, 0, 0]), ("sc", 3, [1, 1, 1]),
                                                        ("bcc", 3, [1, 1, 0]), ("hex", 6, [1, 0])])
def test_first_and_peak_calibrations_match_the_fracture_solver_on_a_block(structure, cells, direction):
    dim = len(direction)
    scene = rve.homogeneous(MAT, dim=dim)
    m = lattice.discretize(scene, structure, cells=cells)
    path = loading.uniaxial_stress(direction, dim)
    first, peak = perfect_lattice_strength(TensileStrength(SIGMA, direction=tuple(direction)), MAT, structure)
    assert first == pytest.approx(SIGMA, rel=1e-9)
    runs = {}
    for cal in ("first", "peak"):
        crit = FailureCriteria((TensileStrength(SIGMA, direction=tuple(direction), calibrate=cal),))
        runs[cal] = fracture.run(m, crit, path, materials=scene)
    assert runs["first"].first_break == pytest.approx(SIGMA, rel=1e-6)
    assert runs["first"].strength == pytest.approx(peak, rel=1e-6)
    assert runs["peak"].strength == pytest.approx(SIGMA, rel=1e-6)
    assert runs["peak"].first_break == pytest.approx(SIGMA * SIGMA / peak, rel=1e-6)
    rec = runs["peak"].to_record()
    assert rec["strength_Pa"] == runs["peak"].strength and rec["first_break_Pa"] == runs["peak"].first_break


def test_the_perfect_lattice_peaks_above_its_first_break_by_the_documented_factors():
    """Along [100] the axial group breaks first; sc and fcc then carry 1.6 times more, bcc 1.2."""
    ratios = {s: np.divide(*perfect_lattice_strength(TensileStrength(SIGMA), MAT, s)[::-1]) for s in ("sc", "bcc", "fcc")}
    assert ratios == pytest.approx({"sc": 1.6, "bcc": 1.2, "fcc": 1.6}, rel=1e-9)


def test_an_unknown_calibration_is_refused_with_the_choices():
    with pytest.raises(InputError, match="'first', 'peak'"):
        TensileStrength(SIGMA, calibrate="max")


@pytest.mark.slow
def test_a_global_lattice_grain_is_calibrated_on_its_rotated_crystal_to_first_break_or_peak():
    cu = rve.material("Cu")
    scene = rve.polycrystal(1, cu, seed=3)
    m = lattice.discretize(scene, "bcc", cells=5, boundaries={"lattice": "global"})
    d = np.asarray(scene.rotations[0]) @ np.array([1.0, 0.0, 0.0])  # the crystal's [100] in the sample frame
    first = fracture.run(m, FailureCriteria((TensileStrength(SIGMA),)), loading.uniaxial_stress(d), materials=scene)
    peak = fracture.run(m, FailureCriteria((TensileStrength(SIGMA, calibrate="peak"),)), loading.uniaxial_stress(d),
                        materials=scene)
    assert first.first_break == pytest.approx(SIGMA, rel=1e-6) and first.strength > 1.5 * SIGMA
    assert peak.strength == pytest.approx(SIGMA, rel=1e-6)
    assert peak.first_break == pytest.approx(SIGMA * SIGMA / first.strength, rel=1e-6)
