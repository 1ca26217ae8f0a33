"""The preconditioner rebuild rules of a fracture run (``solvers.preconditioners.PreconditionerCache``).

The repeat rule (a solve above ``rebuild_factor`` times the base is redone with a new preconditioner)
and the schedule rule (a converged solve above ``REBUILD_SCHEDULE * rebuild_factor`` times the base is
kept and the next solve builds anew), driven by a scripted ``attempt`` whose iteration counts are
given, so that each threshold is hit exactly; the preconditioner a solve used is read from what
``attempt`` received.
"""

import numpy as np
import pytest

import lattice
import rve
from lattice.state import BondState
from solvers.preconditioners import REBUILD_SCHEDULE, PreconditionerCache


@pytest.fixture(scope="module")
def model():
    return lattice.discretize(rve.homogeneous(rve.Isotropic(E=70e9, nu=0.25)), "sc", cells=4)


def _masks(model, k):
    out = []
    for b in range(k):
        m = np.ones(model.n_bonds, dtype=bool)
        m[: 3 * b] = False
        m.setflags(write=False)
        out.append(m)
    return out


def _run(cache, masks, iterations, base=0):
    """Solve the states ``masks`` in turn with scripted iteration counts; returns what each solve
    used (the preconditioner objects) and the (built_on, base, rebuilt) after each."""
    fixed = np.zeros(cache.model.n_particles, dtype=bool)
    fixed[0] = True
    used, after, built = [], [], None
    counts = iter(iterations)
    for mask in masks:
        def attempt(M):
            used.append(M)
            return None, next(counts)
        _, built, base, rebuilt = cache.solve(attempt, built, base, mask, fixed, BondState(mask))
        after.append((built, base, rebuilt))
    return used, after


def test_a_solve_above_the_schedule_threshold_is_kept_and_the_next_one_builds_on_its_damage(model):
    cache = PreconditionerCache("grain-amg", model, rebuild_factor=3.0)
    masks = _masks(model, 4)
    hi = int(REBUILD_SCHEDULE * 3.0 * 10) + 1  # 16 > 1.5 x 10, below the repeat threshold 30
    used, after = _run(cache, masks, [10, 12, hi, 11])
    assert len(used) == 4  # nothing repeated
    assert used[0] is used[1] is used[2]  # built once, on the first state
    assert after[1][1] == 10 and after[2][0] is None and after[2][1] == 0  # scheduled: built_on None, base reset
    assert used[3] is not used[2] and after[3][2]  # the fourth solve got a new one
    assert np.array_equal(after[3][0], masks[3])  # built on its own damage
    assert after[3][1] == 11


def test_at_the_schedule_threshold_nothing_changes_and_above_the_repeat_threshold_the_solve_is_redone(model):
    cache = PreconditionerCache("grain-amg", model, rebuild_factor=3.0)
    masks = _masks(model, 3)
    at = int(REBUILD_SCHEDULE * 3.0 * 10)  # 15: not above 1.5 x 10
    used, after = _run(cache, masks, [10, at, 31, 9])
    assert after[1][0] is not None and after[1][1] == 10  # kept the preconditioner and its base
    assert len(used) == 4 and used[2] is used[0] and used[3] is not used[0]  # 31 > 30: redone with a new one
    assert after[2][2] and np.array_equal(after[2][0], masks[2]) and after[2][1] == 9


def test_a_damage_independent_preconditioner_is_never_rebuilt(model):
    cache = PreconditionerCache("fft", model, rebuild_factor=3.0)
    used, after = _run(cache, _masks(model, 3), [10, 40, 40])
    assert used[0] is used[1] is used[2] and len(used) == 3
    assert all(a[0] is not None for a in after)
