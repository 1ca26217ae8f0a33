"""The one record of each result (``Homogenization.to_record``, ``FractureResult.to_record``)."""

import json
import math

import numpy as np
import pytest

import lattice
import rve
import solvers
from lattice import CriticalStretch, FailureCriteria
from solvers import fracture, loading


@pytest.fixture(scope="module")
def composite():
    s = rve.spheres(0.2, n=4, matrix=rve.Isotropic(70e9, 0.3), inclusion=rve.Isotropic(450e9, 0.17), seed=0)
    return s, lattice.discretize(s, "bcc", 6)


def _json_safe(rec):
    json.dumps({k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in rec.items()})


@pytest.mark.slow
def test_homogenization_record_has_units_in_its_keys_and_the_values_of_the_result(composite):
    _, m = composite
    h = solvers.homogenize(m)
    r = h.to_record()
    assert r["K_Pa"] == h.K and r["G_Pa"] == h.G and r["only"] == "full" and np.array_equal(r["C_Pa"], h.C)
    assert r["C12_Pa"] == h.C[0, 1] and r["C66_Pa"] == h.C[5, 5] and "C21_Pa" not in r
    assert r["bounds_violation"] == h.info["bounds_violation"] and r["particles"] == m.n_particles
    assert r["solver_iterations"] == h.solve_info.n_iter and r["wall_time_s"] > 0
    _json_safe(r)
    kg = solvers.homogenize(m, only="KG").to_record()
    assert kg["only"] == "KG" and "C_Pa" not in kg and "C11_Pa" not in kg and "virial_mismatch" not in kg
    unitless = {"nu", "bc", "only", "bounds_violation", "bounds_excess", "virial_mismatch", "virial_asymmetry",
                "min_eigenvalue_ratio", "particles", "bonds", "dof", "load_cases", "solver_method",
                "solver_preconditioner", "solver_iterations", "solver_converged"}
    assert all(k in unitless or k.endswith(("_Pa", "_N", "_s")) for k in r), sorted(r)


def test_2d_records_use_the_voigt_labels_1_2_6():
    s = rve.homogeneous(rve.Isotropic(70e9, 0.3), dim=2)
    r = solvers.homogenize(lattice.discretize(s, "hex", 1)).to_record()
    assert {k for k in r if k.startswith("C") and k.endswith("_Pa") and k != "C_Pa"} == {
        "C11_Pa", "C12_Pa", "C16_Pa", "C22_Pa", "C26_Pa", "C66_Pa"}


def test_fracture_record_has_the_strength_and_counts_of_the_result():
    s = rve.spheres(0.3, n=3, matrix=rve.Isotropic(70e9, 0.3), inclusion=rve.Isotropic(450e9, 0.17), seed=0, dim=2)
    m = lattice.discretize(s, "hex", 9)
    res = fracture.run(m, FailureCriteria((CriticalStretch(4e-4), CriticalStretch(8e-4))),
                       loading.uniaxial_stress([1, 0], dim=2), settings=fracture.FractureSettings(max_events=5))
    r = res.to_record()
    assert r["strength_Pa"] == res.strength and r["broken"] == len(res.broken) and r["status"] == res.status
    assert r["broken_bulk"] + r["broken_interface"] + r["broken_grain_boundary"] == r["broken"]
    assert r["first_break_Pa"] == res.curve[res.curve.stage == "critical"].stress.iloc[0]
    assert math.isclose(r["dissipated_energy_J_m3"], res.dissipated_energy / m.volume)
    assert r["events"] == 5 and r["particles"] == m.n_particles
    _json_safe(r)
