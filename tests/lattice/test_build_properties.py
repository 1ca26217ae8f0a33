"""``lattice.discretize`` keyword arguments under random corruption (hypothesis, derandomized).

One argument at a time gets a wrong type, a bool or a string for a number, NaN, an unknown name
or an out-of-range value; each call must raise one ValueError or TypeError whose message names
the argument, before any heavy work (tiny scenes, 2 cells), and nothing else.
"""

from __future__ import annotations

import hypothesis.strategies as st
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

import lattice
import lattice.structures
import rve
from lattice.options import INTERFACE_RULES
from lattice.structures import MAX_SHELLS, STRUCTURES

from .. import corruptions as bad
from ..rve.test_constructor_properties import _expect_refusal

SETTINGS = settings(max_examples=300, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow])

ISO = rve.Isotropic(E=70e9, nu=0.3)
STIFF = rve.Isotropic(E=450e9, nu=0.17)
SCENES = {
    "homogeneous-bcc": (rve.homogeneous(ISO), dict(structure="bcc", cells=2)),
    "homogeneous-hex": (rve.homogeneous(ISO, dim=2), dict(structure="hex", cells=2)),
    "laminate-sc": (rve.laminate([(ISO, 0.5, 0.0), (STIFF, 0.5, 0.0)]), dict(structure="sc", cells=4)),
    "voxels-square": (rve.voxels(np.array([[0, 1], [1, 0]]), [ISO, STIFF]), dict(structure="square", cells=4)),
}
OTHER = st.one_of(st.none(), st.just(object()), st.just(np.array([1, 2])), st.complex_numbers(max_magnitude=2))


def _corruptions(scene, base):
    """(argument, strategy of invalid values) for ``discretize(scene, **base)``."""
    wrong_dim = [s for s in STRUCTURES if lattice.structures.get_structure(s).dim != scene.dim]
    out = [
        ("structure", st.one_of(bad.choice(STRUCTURES), st.sampled_from(wrong_dim), OTHER.filter(lambda v: v is not None))),
        ("cells", st.one_of(bad.integer(lo=1), st.just(10**9), st.just(np.float64(2.0)), st.just(np.bool_(True)),
                            OTHER.filter(lambda v: v is not None))),
        ("shells", st.one_of(bad.integer(lo=1, hi=MAX_SHELLS[base["structure"]]), st.just(np.bool_(True)),
                             OTHER.filter(lambda v: v is not None))),
        ("max_memory", st.one_of(bad.real(lo=0.0, lo_open=True, huge_ok=True), st.just(1.0), st.just(np.bool_(True)),
                                 OTHER.filter(lambda v: v is not None))),
        ("check_stability", st.one_of(st.integers(0, 1), bad.TEXT, st.none(), st.floats(0, 1), OTHER)),
        ("boundaries", st.one_of(st.just({}), st.just(lattice.GrainBoundaries()), bad.TEXT, st.integers(),
                                 OTHER.filter(lambda v: v is not None))),
    ]
    interface = bad.choice(INTERFACE_RULES)
    if isinstance(scene, rve.scene.Homogeneous):
        interface = st.one_of(interface, st.sampled_from(INTERFACE_RULES))  # no interface to apply it to
    out.append(("interface", st.one_of(interface, OTHER.filter(lambda v: v is not None))))
    return out


TARGETS = [(name, arg, strategy) for name, (scene, base) in SCENES.items() for arg, strategy in _corruptions(scene, base)]


@pytest.mark.slow
@SETTINGS
@given(data=st.data())
def test_one_corrupted_keyword_is_refused_naming_it(data):
    name, arg, strategy = data.draw(st.sampled_from(TARGETS))
    scene, base = SCENES[name]

    def discretize(**kwargs):
        return lattice.discretize(scene, **kwargs)

    _expect_refusal(discretize, {**base, arg: data.draw(strategy)}, arg)


@pytest.mark.parametrize("name", sorted(SCENES))
def test_every_base_call_is_valid(name):
    scene, base = SCENES[name]
    assert lattice.discretize(scene, **base).n_particles > 0


@pytest.mark.parametrize("kwargs, error, match", [
    (dict(cells=True), TypeError, "`cells` must be a positive integer; got bool True"),
    (dict(shells="2"), TypeError, "`shells` must be an integer; got str '2'"),
    (dict(shells=2.0), TypeError, "`shells` must be an integer; got float 2.0"),
    (dict(shells=True), TypeError, "`shells` must be an integer; got bool True"),
    (dict(check_stability="no"), TypeError, "`check_stability` must be True or False; got str 'no'"),
    (dict(check_stability=0), TypeError, "`check_stability` must be True or False; got int 0"),
])
def test_bools_strings_and_floats_are_not_taken_as_options(kwargs, error, match):
    lattice.structures.get_structure("bcc", 1), lattice.structures.get_structure("bcc", 2)  # cached: True == 1 and 2.0 == 2 would hit them
    with pytest.raises(error, match=match):
        lattice.discretize(rve.homogeneous(ISO), **{"structure": "bcc", "cells": 2, **kwargs})
