"""Every shipped example runs through ``vcpm homogenize`` (JSON and CSV) and ``vcpm converge``.

Small resolutions (8 cells; 8 and 12 for the limit) keep this quick; the outputs are read back
with json / pandas and checked against the documented keys and units (``studies.cli``).
"""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from studies.cli import DIMENSIONLESS_BOUNDS, main
from studies.scenefile import load_scene_file

ROOT = Path(__file__).resolve().parents[2]
ALL_EXAMPLES = sorted((ROOT / "examples").glob("*.toml")) + sorted((ROOT / "examples").glob("*.json"))


def _is_study(path) -> bool:
    import tomllib

    data = tomllib.loads(path.read_text()) if path.suffix == ".toml" else json.loads(path.read_text())
    return bool({"study", "axes", "compute"} & set(data))


def _is_dynamics(path) -> bool:  # dynamics files (vcpm dynamics): tests/studies/test_cli_dynamics.py
    import tomllib

    return path.suffix == ".toml" and "specimen" in tomllib.loads(path.read_text())


#: scene files (run through homogenize and converge); study files are checked by test_study_examples_load
EXAMPLES = [p for p in ALL_EXAMPLES if not _is_study(p) and not _is_dynamics(p)]
STUDIES = [p for p in ALL_EXAMPLES if _is_study(p)]
RECORD_KEYS = ["vcpm_version", "scene", "scene_type", "dim", "structure", "cells", "shells", "spacing_m",
               "particles", "bonds", "dof", "bc", "only", "K_Pa", "G_Pa", "E_Pa", "nu", "bounds_violation", "bounds_excess",
               "C_Pa", "bounds", "solver",
               "wall_time_s"]
CONVERGE_COLUMNS = ["cells", "structure", "only", "rtol", "particles", "gb_fraction", "gb_compensation", "K_Pa",
                    "G_Pa", "K_lattice_Pa", "G_lattice_Pa", "wall_time_s", "vcpm_version", "K_limit_Pa", "K_err_Pa",
                    "K_limit_change_Pa", "G_limit_Pa", "G_err_Pa", "G_limit_change_Pa", "G_order"]
ids = [p.stem for p in EXAMPLES]
#: the examples that build and solve thousands of particles: 2-10 s each in the full run on 2 shared cores
TIMED = [pytest.param(p, marks=pytest.mark.slow) if p.stem in ("polycrystal", "polycrystal_global", "composite") else p
         for p in EXAMPLES]


def test_there_are_examples():
    assert {"composite", "laminate", "polycrystal", "strength"} <= set(ids)
    assert {"composite_validation_study", "strength_study"} <= {p.stem for p in STUDIES}


@pytest.mark.parametrize("study", STUDIES, ids=[p.stem for p in STUDIES])
def test_study_examples_load(study):
    """Every study file in examples/ resolves all its cases (scene, lattice, solver, computations)."""
    from studies.spec import load_study

    s = load_study(study)
    assert len(s.cases()) >= 2


def _unit_ok(key: str) -> bool:
    """``_Pa`` exactly on moduli and stiffness entries; no unit on dimensionless keys."""
    if key in DIMENSIONLESS_BOUNDS or key in ("nu", "dim", "cells", "particles", "bonds", "dof", "shells"):
        return True
    if key.endswith("_Pa"):
        return key[0] in "KGEC"
    return key[0] not in "KGE" or not key[1] == "_"


@pytest.mark.parametrize("example", TIMED, ids=ids)
def test_example_homogenize_json(example, tmp_path):
    out = tmp_path / "r.json"
    assert main(["homogenize", str(example), "--cells", "8", "-o", str(out)]) == 0
    rec = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"{c} is not JSON"))
    assert list(rec) == RECORD_KEYS
    scene, _, _ = load_scene_file(example)
    assert rec["scene_type"] == scene.kind and rec["cells"] == 8 and rec["particles"] > 0
    C = np.array(rec["C_Pa"])
    nv = 6 if rec["dim"] == 3 else 3
    assert C.shape == (nv, nv) and np.allclose(C, C.T, rtol=0, atol=1e-9 * np.abs(C).max())
    b = rec["bounds"]
    assert all(_unit_ok(k) for k in b), sorted(b)
    assert np.linalg.eigvalsh(C).min() > 0 and b["K_reuss_Pa"] <= b["K_voigt_Pa"] * (1 + 1e-12)
    assert rec["solver"]["converged"] is True


@pytest.mark.parametrize("example", TIMED, ids=ids)
def test_example_homogenize_csv(example, tmp_path):
    out = tmp_path / "r.csv"
    assert main(["homogenize", str(example), "--cells", "8", "-o", str(out)]) == 0
    df = pd.read_csv(out)
    assert len(df) == 1
    row = df.iloc[0]
    for key in ("cells", "particles", "structure", "K_Pa", "G_Pa", "E_Pa", "nu", "C11_Pa", "C66_Pa",
                "solver_iterations", "wall_time_s", "vcpm_version"):
        assert key in row.index, key
    assert row["cells"] == 8
    assert all(_unit_ok(c) for c in df.columns), list(df.columns)
    assert not any(c.endswith("_Pa") and c.split("_")[0] in DIMENSIONLESS_BOUNDS for c in df.columns)


@pytest.mark.slow
@pytest.mark.parametrize("example", EXAMPLES, ids=ids)
def test_example_converge(example, tmp_path, capsys):
    out = tmp_path / "c.csv"
    assert main(["converge", str(example), "--cells", "8", "12", "-o", str(out)]) == 0
    df = pd.read_csv(out)
    assert list(df.columns) == CONVERGE_COLUMNS
    assert df.cells.tolist() == [8, 12] and df.particles.iloc[1] > df.particles.iloc[0]
    assert np.isnan(df.G_limit_Pa.iloc[0]) and np.isfinite(df.G_limit_Pa.iloc[1])
    # the limit extrapolates the lattice's own values (the boundary correction removes the first-order term)
    G = df.G_lattice_Pa
    assert df.G_limit_Pa.iloc[1] == pytest.approx(G[1] + (G[1] - G[0]) * (1 / 12) / (1 / 8 - 1 / 12), rel=1e-6)
    assert (example.stem == "polycrystal_global") != np.allclose(df.G_Pa, G, rtol=1e-12, atol=0)
    assert "Richardson" in capsys.readouterr().out
