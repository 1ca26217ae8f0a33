"""Option objects: defaults defined once, built from mappings with unknown keys refused, run as keywords."""

import inspect

import numpy as np
import pytest

import lattice
import rve
import solvers
from rve._options import from_mapping, to_mapping
from rve.errors import InputError
from solvers.fracture import FractureSettings


def test_homogenize_and_solve_defaults_are_the_option_objects():
    for fn, cls in ((solvers.homogenize, solvers.HomogenizeOptions), (solvers.solve, solvers.SolveOptions)):
        params = inspect.signature(fn).parameters
        for name, value in to_mapping(cls()).items():
            assert params[name].default == value, (fn.__name__, name)


def test_from_mapping_builds_refuses_unknown_keys_with_a_hint_and_round_trips():
    o = from_mapping(solvers.HomogenizeOptions, {"only": "KG", "rtol": 1e-9})
    assert (o.only, o.rtol, o.bc) == ("KG", 1e-9, "periodic")
    assert from_mapping(solvers.HomogenizeOptions, to_mapping(o)) == o
    assert from_mapping(solvers.HomogenizeOptions, None) == solvers.HomogenizeOptions()
    with pytest.raises(InputError, match="'rtl' \\(did you mean 'rtol'\\?\\)"):
        from_mapping(solvers.HomogenizeOptions, {"rtl": 1e-9})
    with pytest.raises(TypeError, match="mapping"):
        from_mapping(FractureSettings, [("rtol", 1e-9)])
    assert from_mapping(FractureSettings, {"max_events": 3}).max_events == 3


@pytest.mark.parametrize("bad", [{"bc": "kub"}, {"only": "K"}, {"rtol": 2.0}, {"strain": -1.0},
                                 {"boundary_correction": 1}, {"method": "direct", "maxiter": 5}])
def test_bad_options_are_refused_on_construction(bad):
    with pytest.raises((ValueError, TypeError)):
        solvers.HomogenizeOptions(**bad)


def test_an_options_object_runs_as_the_same_keywords():
    m = lattice.discretize(rve.homogeneous(rve.Isotropic(E=70e9, nu=0.3)), "bcc", cells=3)
    o = solvers.HomogenizeOptions(only="KG", rtol=1e-10)
    a, b = solvers.homogenize(m, **o.kwargs()), solvers.homogenize(m, only="KG", rtol=1e-10)
    np.testing.assert_array_equal(a.energies, b.energies)
