"""The continuum limit test_extrapolate compares with, stored so the suite need not recompute it.

``python -m tests.solvers.continuum_fe10 save`` writes ``tests/data/continuum_fe10_seed3.json``:
G of the 10-grain Fe polycrystal of ``tests/solvers/test_extrapolate.py`` from the FFT-Galerkin
solver of the same grains at 48^3 and 64^3 voxels, with the scene's seed points and orientations,
which the test checks so a changed generator is caught instead of compared with a stale limit.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from rve.polycrystal import polycrystal
from tests.conftest import METALS

PATH = Path(__file__).resolve().parents[1] / "data" / "continuum_fe10_seed3.json"
GRIDS = (48, 64)


def scene():
    return polycrystal(10, METALS["Fe"], seed=3, hard_core=0.3)


def fingerprint(s) -> dict:
    return {"seeds": np.asarray(s.seeds.points).tolist(), "angles": np.asarray(s.angles).tolist()}


def load() -> dict:
    """The stored limits ``{"G": {n: G}, "seeds": ..., "angles": ...}``."""
    return json.loads(PATH.read_text())


def main(argv) -> None:
    if argv != ["save"]:
        raise SystemExit("usage: python -m tests.solvers.continuum_fe10 save")
    import solvers

    s = scene()
    G = {str(n): solvers.spectral_homogenize_scene(s, n, rtol=1e-8).G for n in GRIDS}
    PATH.write_text(json.dumps({"about": __doc__.split("\n\n")[1].replace("\n", " "), "G": G,
                                **fingerprint(s)}, indent=1))
    print(G)


if __name__ == "__main__":
    main(sys.argv[1:])
