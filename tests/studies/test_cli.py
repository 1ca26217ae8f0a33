"""Command line and scene files."""

import json

import numpy as np
import pytest

from studies.cli import main
from studies.scenefile import SceneFileError, load_scene_file

LAMINATE = """
[materials]
a = { type = "isotropic", E = 70e9, nu = 0.3 }
b = { type = "isotropic", E = 210e9, nu = 0.25 }
[scene]
type = "laminate"
plies = [["a", 0.5, 0.0], ["b", 0.5, 0.0]]
[lattice]
structure = "sc"
cells = 8
"""


def test_info(capsys):
    assert main(["info"]) == 0
    assert "Voigt 11,22,33,23,13,12" in capsys.readouterr().out


def test_homogenize_writes_json_and_refuses_to_clobber(tmp_path, capsys):
    scene = tmp_path / "lam.toml"
    scene.write_text(LAMINATE)
    out = tmp_path / "res.json"
    assert main(["homogenize", str(scene), "-o", str(out)]) == 0
    rec = json.loads(out.read_text())
    C = np.array(rec["C_Pa"])
    C_exact = np.array(rec["bounds"]["C_exact_Pa"])
    assert np.max(np.abs(np.diag(C) - np.diag(C_exact)) / np.diag(C_exact)) < 0.02
    before = out.read_text()
    assert main(["homogenize", str(scene), "-o", str(out)]) == 2  # exists, no --force
    assert out.read_text() == before
    assert "exists" in capsys.readouterr().err
    csv = tmp_path / "res.csv"
    assert main(["homogenize", str(scene), "-o", str(csv), "--only", "KG"]) == 0
    import pandas as pd

    row = pd.read_csv(csv).iloc[0]
    assert row["K_Pa"] == pytest.approx(rec["K_Pa"], rel=0.05)


def test_scene_file_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(LAMINATE.replace('"isotropic", E = 70e9', '"isotropic", Young = 70e9'))
    with pytest.raises(SceneFileError, match="unknown key `Young`"):
        load_scene_file(bad)
    bad.write_text(LAMINATE.replace('type = "laminate"', 'type = "foam"'))
    with pytest.raises(SceneFileError, match="must be one of"):
        load_scene_file(bad)
    assert main(["homogenize", str(tmp_path / "missing.toml")]) == 2


def test_vtk_export(tmp_path):
    scene = tmp_path / "lam.toml"
    scene.write_text(LAMINATE)
    vtk = tmp_path / "model.vtp"
    assert main(["homogenize", str(scene), "--vtk", str(vtk)]) == 0
    import pyvista as pv

    mesh = pv.read(str(vtk))
    assert mesh.n_points == 8 and "phase" in mesh.point_data


def test_demo_runs_all_three_scenes(capsys):
    assert main(["demo", "--cells", "8"]) == 0
    out = capsys.readouterr().out
    assert out.count("== ") == 3
    assert "HS low" in out and "exact C_ii" in out and "K exact for any cubic polycrystal" in out


def test_converge_prints_limits_writes_csv_and_refuses_bad_input(tmp_path, capsys):
    import pandas as pd
    from pathlib import Path

    from studies.convergence import richardson

    example = Path(__file__).resolve().parents[2] / "examples" / "polycrystal.toml"
    out = tmp_path / "conv.csv"
    fig = tmp_path / "conv.png"
    assert main(["converge", str(example), "--cells", "8", "6", "-o", str(out), "--figure", str(fig)]) == 0
    assert fig.stat().st_size > 1000
    text = capsys.readouterr().out
    assert "Richardson" in text and "G_hill 159.958" in text
    df = pd.read_csv(out)
    assert df.cells.tolist() == [6, 8] and (df.gb_compensation == "affine").all()
    assert df.G_rich_GPa.iloc[1] == pytest.approx(richardson(df.G_GPa.iloc[0], df.G_GPa.iloc[1], 6, 8)[0])
    before = out.read_text()
    assert main(["converge", str(example), "--cells", "6", "8", "-o", str(out)]) == 2  # no --force
    assert out.read_text() == before
    assert main(["converge", str(example), "--cells", "8"]) == 2
    assert "at least two distinct resolutions" in capsys.readouterr().err
    scene = tmp_path / "lam.toml"
    scene.write_text(LAMINATE + '[solve]\nbc = "kubc"\n')
    assert main(["converge", str(scene), "--cells", "4", "8"]) == 2
    assert "not supported here" in capsys.readouterr().err
