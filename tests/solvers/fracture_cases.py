"""Long fracture runs whose break sequences are compared bond by bond across solver paths.

``CASES`` maps a name to a builder ``() -> (model, criteria, path, max_events)``: small 2D and 3D
models, Weibull disorder and a particle composite, each run for at least 500 events (or to complete
failure). ``python -m tests.solvers.fracture_cases save DIR`` writes the break sequence and curve of
every case, run with the default settings, to ``DIR/<case>.npz``; the reference files in
``tests/data/fracture_reference/`` were written so by the solver before the speed work of the
strength solver (commit 3dd0bd5, PYTHONPATH pointing at a checkout of it), and
``tests/solvers/test_fracture_equivalence.py`` compares today's solver paths with them.
"""

from __future__ import annotations

import dataclasses
import sys
import warnings
from pathlib import Path

import numpy as np

import lattice
import rve
from lattice.failure import CriticalStretch, FailureCriteria, Weibull
from solvers import fracture, loading

REFERENCE = Path(__file__).resolve().parents[1] / "data" / "fracture_reference"
AL = rve.Isotropic(E=70e9, nu=0.3)
INCL = rve.Isotropic(E=450e9, nu=0.17)


def _weibull_2d():
    m = lattice.discretize(rve.homogeneous(rve.Isotropic(E=70e9, nu=0.25), dim=2, box=1e-3), "hex", cells=24)
    return m, FailureCriteria((CriticalStretch(4e-4),), disorder=Weibull(0.2, seed=1)), \
        loading.uniaxial_stress([1, 0], 2), 520


def _weibull_3d():
    m = lattice.discretize(rve.homogeneous(rve.Isotropic(E=70e9, nu=0.25), dim=3, box=1e-3), "bcc", cells=6)
    return m, FailureCriteria((CriticalStretch(4e-4),), disorder=Weibull(0.5, seed=1)), \
        loading.uniaxial_stress([1, 0, 0]), 520


def _composite_3d():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        s = rve.spheres(0.3, n=5, matrix=AL, inclusion=INCL, seed=0, box=1e-3)
        m = lattice.discretize(s, "bcc", cells=6)
    crit = FailureCriteria((CriticalStretch(4e-4), CriticalStretch(8e-4)), interface="arithmetic",
                           disorder=Weibull(2.0, seed=2))
    return m, crit, loading.uniaxial_stress([1, 1, 0]), 520


CASES = {"weibull-2d": _weibull_2d, "weibull-3d": _weibull_3d, "composite-3d": _composite_3d}


def run_case(name: str, settings: fracture.FractureSettings | None = None):
    model, crit, path, max_events = CASES[name]()
    """Run case ``name`` with ``settings`` (default settings; the case's event limit unless they set one)."""
    st = settings or fracture.FractureSettings()
    if st.max_events is None:
        st = dataclasses.replace(st, max_events=max_events)
    return fracture.run(model, crit, path, settings=st)


def record(result) -> dict:
    """The arrays compared: break sequence (bond, event), curve stress and strain, status."""
    return {"sequence": result.broken[["bond", "event"]].to_numpy(), "stress": result.curve.stress.to_numpy(),
            "strain": result.curve.strain.to_numpy(), "status": np.array(result.status)}


def main(argv) -> None:
    if len(argv) != 2 or argv[0] != "save":
        raise SystemExit("usage: python -m tests.solvers.fracture_cases save DIR")
    out = Path(argv[1])
    out.mkdir(parents=True, exist_ok=True)
    for name in CASES:
        r = run_case(name)
        np.savez(out / f"{name}.npz", **record(r))
        print(f"{name}: {r.info['events']} events, {len(r.broken)} broken, {r.info['solves']} solves, "
              f"{r.info['method']} / {r.info['preconditioner']}, status {r.status}")


if __name__ == "__main__":
    main(sys.argv[1:])
