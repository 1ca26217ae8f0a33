"""The break sequence does not depend on the solver path: bond by bond over at least 500 events.

The references (``tests/data/fracture_reference``, written by ``tests/solvers/fracture_cases.py``
with the solver as it was before the speed work on the strength solver) hold the sequence of small
2D and 3D models with Weibull disorder and of a particle composite. Today's default path must
reproduce each one bond by bond and event by event over the whole run; every other path the
default can fall back to (the six unit responses instead of the one path right-hand side, the
Gauss-Seidel smoother instead of Chebyshev, the exact direct solver, the other preconditioners)
must reproduce the first events.
"""

import numpy as np
import pytest

from solvers import fracture
from solvers.fracture import problem as fracture_problem
from tests.solvers.fracture_cases import CASES, REFERENCE, record, run_case

pytestmark = pytest.mark.slow


def _reference(name):
    with np.load(REFERENCE / f"{name}.npz") as z:
        return {k: z[k] for k in z.files}


def _assert_same(got: dict, ref: dict, events: int | None = None):
    seq, rseq = got["sequence"], ref["sequence"]
    if events is not None:  # a prefix of the reference run
        seq, rseq = seq[seq[:, 1] <= events], rseq[rseq[:, 1] <= events]
    assert len(rseq) > 0
    np.testing.assert_array_equal(seq, rseq)
    n = min(len(got["stress"]), len(ref["stress"])) if events is not None else len(ref["stress"])
    assert len(got["stress"]) >= n
    peak = float(np.max(np.abs(ref["stress"])))
    np.testing.assert_allclose(got["stress"][:n], ref["stress"][:n], rtol=0, atol=1e-6 * peak)


@pytest.mark.parametrize("name", list(CASES))
def test_default_path_reproduces_the_reference_sequence_over_500_events(name):
    ref = _reference(name)
    # the reference covers 500 events, or runs to complete failure
    assert ref["sequence"][:, 1].max() >= 500 or str(ref["status"]) == "failed"
    r = run_case(name)
    _assert_same(record(r), ref)
    assert r.status == str(ref["status"])


FALLBACKS = {
    "unit-rhs": dict(method="cg", rhs="unit"),
    "direct": dict(method="direct"),
    "amg": dict(method="cg", preconditioner="amg"),
}
#: events of the prefix compared (the direct solver refactors at every solve: fewer events in 2D)
PREFIX = {"weibull-3d": 40, "weibull-2d": 15}


@pytest.mark.parametrize("path", list(FALLBACKS))
@pytest.mark.parametrize("name", list(PREFIX))
def test_every_solver_path_reproduces_the_first_events(name, path):
    events = PREFIX[name]
    r = run_case(name, fracture.FractureSettings(**FALLBACKS[path], max_events=events))
    assert r.info["events"] == events
    _assert_same(record(r), _reference(name), events)


def test_gauss_seidel_smoother_fallback_reproduces_the_first_events(monkeypatch):
    """The smoother a damaged hierarchy without a usable diagonal falls back to."""
    monkeypatch.setattr(fracture_problem, "AMG_SMOOTHER", "gauss_seidel_fb")
    events = PREFIX["weibull-3d"]
    r = run_case("weibull-3d", fracture.FractureSettings(max_events=events))
    assert r.info["events"] == events
    _assert_same(record(r), _reference("weibull-3d"), events)
