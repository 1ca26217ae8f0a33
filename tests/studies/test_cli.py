"""Command line (in-process): records, output checks, atomic writes, errors, subcommand registration."""

import json
import os
import stat
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import studies.cli as cli
from studies.cli import DIMENSIONLESS_BOUNDS, main
from studies.scenefile import SceneFileError, load_scene_file

from .scenefiles import unwritable_dir, valid_scene, write_scene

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

TOP_KEYS = ["vcpm_version", "scene", "scene_type", "dim", "structure", "cells", "shells", "spacing_m", "particles",
            "bonds", "dof", "bc", "only", "K_Pa", "G_Pa", "E_Pa", "nu", "bounds_violation", "bounds_excess",
               "C_Pa", "bounds", "solver", "wall_time_s"]
SOLVER_KEYS = ["method", "preconditioner", "iterations", "converged", "residual_norm_N", "setup_time_s",
               "solve_time_s", "virial_mismatch", "virial_asymmetry", "min_eigenvalue_ratio"]


@pytest.fixture
def laminate(tmp_path):
    path = tmp_path / "lam.toml"
    path.write_text(LAMINATE)
    return path


def _no_nan(text):
    return json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c} in the record"))


def test_info_and_version(capsys):
    assert main(["info"]) == 0
    assert "Voigt 11,22,33,23,13,12" in capsys.readouterr().out
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("vcpm ")


def test_homogenize_writes_json_and_refuses_to_clobber(laminate, tmp_path, capsys):
    out = tmp_path / "res.json"
    assert main(["homogenize", str(laminate), "-o", str(out)]) == 0
    rec = _no_nan(out.read_text())
    C = np.array(rec["C_Pa"])
    C_exact = np.array(rec["bounds"]["C_exact_Pa"])
    assert np.max(np.abs(np.diag(C) - np.diag(C_exact)) / np.diag(C_exact)) < 0.02
    before = out.read_text()
    capsys.readouterr()
    assert main(["homogenize", str(laminate), "-o", str(out)]) == 2  # exists, no --force
    assert out.read_text() == before
    assert "exists; pass --force" in capsys.readouterr().err
    assert main(["homogenize", str(laminate), "-o", str(out), "--force", "--only", "KG"]) == 0
    assert "C_Pa" not in _no_nan(out.read_text())


def test_json_record_has_the_documented_keys_and_units(laminate, tmp_path):
    out = tmp_path / "res.json"
    assert main(["homogenize", str(laminate), "-o", str(out)]) == 0
    rec = _no_nan(out.read_text())
    assert list(rec) == TOP_KEYS
    assert list(rec["solver"]) == SOLVER_KEYS
    assert rec["scene_type"] == "laminate" and rec["cells"] == 8 and rec["particles"] == 8 and rec["dof"] == 24
    assert rec["spacing_m"] == pytest.approx(1 / 8) and rec["only"] == "full" and rec["solver"]["converged"] is True
    assert np.array(rec["C_Pa"]).shape == (6, 6)
    for key in rec["bounds"]:
        assert key.endswith("_Pa") or key in DIMENSIONLESS_BOUNDS, key
        assert not (key.endswith("_Pa") and key.split("_")[0] not in ("K", "G", "E", "C")), key
    assert rec["bounds"]["fractions"] == [0.5, 0.5]
    assert rec["nu"] == pytest.approx(rec["E_Pa"] / (2 * rec["G_Pa"]) - 1)


def test_csv_row_has_cells_particles_and_no_empty_C_for_KG(laminate, tmp_path):
    full, kg = tmp_path / "full.csv", tmp_path / "kg.csv"
    assert main(["homogenize", str(laminate), "-o", str(full)]) == 0
    assert main(["homogenize", str(laminate), "-o", str(kg), "--only", "KG"]) == 0
    row = pd.read_csv(full).iloc[0]
    assert row["cells"] == 8 and row["particles"] == 8 and row["scene_type"] == "laminate"
    assert {f"C{i}{j}_Pa" for i in range(1, 7) for j in range(i, 7)} <= set(row.index)
    assert "nu" in row.index and "nu_Pa" not in row.index and "fractions" not in row.index
    assert row["solver_method"] == "direct" and row["K_voigt_Pa"] > row["K_reuss_Pa"]
    cols = pd.read_csv(kg).columns
    assert not [c for c in cols if c.startswith("C") and c.endswith("_Pa") and c[1].isdigit()]
    assert "C_Pa" not in cols and pd.read_csv(kg).iloc[0]["only"] == "KG"
    assert all(c.endswith("_Pa") for c in cols if c.split("_")[0] in ("K", "G", "E"))


@pytest.mark.slow
def test_spheres_and_polycrystal_bounds_keep_dimensionless_names(tmp_path):
    for kind, dimless in (("spheres", "phi"), ("polycrystal", "n_grains")):
        path = write_scene(tmp_path, valid_scene(kind), name=kind)
        out = tmp_path / f"{kind}.csv"
        assert main(["homogenize", str(path), "-o", str(out), "--only", "KG"]) == 0
        cols = set(pd.read_csv(out).columns)
        assert dimless in cols and f"{dimless}_Pa" not in cols


def _no_solve(monkeypatch):
    import studies.scenefile

    def boom(*a, **k):
        raise AssertionError("work started although an output path was invalid")

    monkeypatch.setattr(cli, "run_scene", boom)
    monkeypatch.setattr(studies.scenefile, "load_scene_file", boom)


@pytest.mark.parametrize("case", ["missing-dir", "unwritable-dir", "bad-suffix", "vtk-exists", "vtk-suffix", "is-dir"])
def test_output_paths_are_checked_before_any_work(case, laminate, tmp_path, monkeypatch, capsys):
    _no_solve(monkeypatch)
    args = {
        "missing-dir": ["-o", str(tmp_path / "nope" / "r.json")],
        "unwritable-dir": ["-o", str(unwritable_dir(tmp_path) / "r.json")],
        "bad-suffix": ["-o", str(tmp_path / "r.txt")],
        "vtk-exists": ["--vtk", str(tmp_path / "m.vtp")],
        "vtk-suffix": ["--vtk", str(tmp_path / "m.json")],
        "is-dir": ["-o", str(tmp_path)],
    }[case]
    (tmp_path / "m.vtp").write_text("keep")
    assert main(["homogenize", str(laminate), *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error: `")
    assert (tmp_path / "m.vtp").read_text() == "keep"


def test_an_output_that_is_the_scene_file_is_refused_even_with_force(tmp_path, monkeypatch, capsys):
    _no_solve(monkeypatch)
    scene = write_scene(tmp_path, valid_scene("homogeneous"), "json")
    assert main(["homogenize", str(scene), "-o", str(scene), "--force"]) == 2
    assert "is also the input" in capsys.readouterr().err


def test_converge_figure_and_output_are_checked_before_any_work(tmp_path, monkeypatch, capsys):
    import studies.polycrystal

    monkeypatch.setattr(studies.polycrystal, "resolution", lambda *a, **k: pytest.fail("resolution ran"))
    example = Path(__file__).resolve().parents[2] / "examples" / "polycrystal.toml"
    (tmp_path / "g.png").write_text("keep")
    assert main(["converge", str(example), "--cells", "4", "6", "--figure", str(tmp_path / "g.png")]) == 2
    assert "`--figure`" in capsys.readouterr().err and (tmp_path / "g.png").read_text() == "keep"
    assert main(["converge", str(example), "--cells", "4", "6", "--figure", str(tmp_path / "g.docx")]) == 2
    assert ".png" in capsys.readouterr().err
    assert main(["converge", str(example), "--cells", "4", "6", "-o", str(tmp_path / "t.json")]) == 2
    assert "must end in one of .csv" in capsys.readouterr().err


@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_created_files_get_the_umask_mode(umask, laminate, tmp_path):
    old = os.umask(umask)
    try:
        out, vtk = tmp_path / "r.json", tmp_path / "m.vtp"
        assert main(["homogenize", str(laminate), "-o", str(out), "--vtk", str(vtk)]) == 0
        csv = tmp_path / "r.csv"
        assert main(["homogenize", str(laminate), "-o", str(csv)]) == 0
    finally:
        os.umask(old)
    for path in (out, vtk, csv):
        assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask, path.name


def test_interrupt_during_a_write_leaves_no_partial_file(laminate, tmp_path, monkeypatch, capsys):
    import lattice.io

    def partial(model, path, **kw):
        Path(path).write_text("half a file")
        raise KeyboardInterrupt

    monkeypatch.setattr(lattice.io, "save_vtk", partial)
    (tmp_path / "m.vtp").write_text("old")
    assert main(["homogenize", str(laminate), "--vtk", str(tmp_path / "m.vtp"), "--force"]) == 130
    assert capsys.readouterr().err == "error: interrupted\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lam.toml", "m.vtp"]
    assert (tmp_path / "m.vtp").read_text() == "old"


def test_convergence_error_is_one_line_with_exit_1(laminate, tmp_path, capsys):
    path = tmp_path / "cg.toml"
    path.write_text(LAMINATE.replace("cells = 8", "cells = 16") + '[solve]\nmethod = "cg"\npreconditioner = "none"\nmaxiter = 1\nrtol = 1e-12\n')
    assert main(["homogenize", str(path), "-o", str(tmp_path / "r.json")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and not (tmp_path / "r.json").exists()


def test_registered_subcommands_get_their_outputs_checked_and_errors_turned_into_one_line(tmp_path, monkeypatch, capsys):
    import warnings

    from studies.outputs import add_output_argument, write_text

    calls = []

    def run(args):
        calls.append(args.kind)
        if args.kind == "warn":
            warnings.warn("a recoverable issue\nover two lines", UserWarning, stacklevel=2)
        if args.kind == "bug":
            [][1]
        write_text(args.output, "x", force=args.force)
        return 0

    def register(sub):
        p = sub.add_parser("extra")
        p.add_argument("kind")
        add_output_argument(p, "-o", "--output", suffixes=(".txt",), help="result")
        p.set_defaults(func=run)

    monkeypatch.setattr(cli, "REGISTRARS", [*cli.REGISTRARS, register])
    (tmp_path / "a.txt").write_text("keep")
    assert main(["extra", "ok", "-o", str(tmp_path / "a.txt")]) == 2 and calls == []
    assert main(["extra", "warn", "-o", str(tmp_path / "b.txt")]) == 0
    assert capsys.readouterr().err.splitlines()[-1] == "warning: a recoverable issue over two lines"
    assert main(["extra", "bug", "-o", str(tmp_path / "c.txt")]) == 3
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "internal error (IndexError" in err and "--traceback" in err
    with pytest.raises(IndexError):
        main(["--traceback", "extra", "bug", "-o", str(tmp_path / "c.txt")])
    assert not (tmp_path / "c.txt").exists()


def test_usage_errors_are_one_line(capsys):
    assert main(["homogenize"]) == 2
    assert main(["nonsense"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 2 and all(e.startswith("error: vcpm") for e in err)


def test_scene_file_errors(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(LAMINATE.replace('"isotropic", E = 70e9', '"isotropic", Young = 70e9'))
    with pytest.raises(SceneFileError, match="unknown key `Young`"):
        load_scene_file(bad)
    bad.write_text(LAMINATE.replace('type = "laminate"', 'type = "foam"'))
    with pytest.raises(SceneFileError, match="must be one of"):
        load_scene_file(bad)
    assert main(["homogenize", str(tmp_path / "missing.toml")]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_vtk_export_refuses_to_clobber(laminate, tmp_path, capsys):
    vtk = tmp_path / "model.vtp"
    assert main(["homogenize", str(laminate), "--vtk", str(vtk)]) == 0
    import pyvista as pv

    mesh = pv.read(str(vtk))
    assert mesh.n_points == 8 and "phase" in mesh.point_data
    before = vtk.read_bytes()
    assert main(["homogenize", str(laminate), "--vtk", str(vtk)]) == 2  # was overwritten without --force
    assert vtk.read_bytes() == before


@pytest.mark.slow
def test_demo_runs_all_three_scenes_and_a_strength_run(capsys):
    assert main(["demo", "--cells", "8"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n== ") + out.startswith("== ") == 4
    assert "HS low" in out and "exact C_ii" in out and "K exact for any cubic polycrystal" in out
    assert "strength (peak stress) =" in out and "stopped: complete failure" in out


@pytest.mark.slow
def test_converge_prints_limits_writes_csv_and_refuses_bad_input(tmp_path, capsys):
    from solvers.convergence import richardson

    example = Path(__file__).resolve().parents[2] / "examples" / "polycrystal.toml"
    out = tmp_path / "conv.csv"
    fig = tmp_path / "conv.png"
    assert main(["converge", str(example), "--cells", "8", "6", "-o", str(out), "--figure", str(fig)]) == 0
    assert fig.stat().st_size > 1000
    text = capsys.readouterr().out
    assert "Richardson" in text and "G_hill 159.958" in text
    df = pd.read_csv(out)
    assert df.cells.tolist() == [6, 8] and (df.gb_compensation == "affine").all()
    assert df.G_limit_Pa.iloc[1] == pytest.approx(richardson(df.G_Pa.iloc[0], df.G_Pa.iloc[1], 6, 8)[0])
    before = out.read_text()
    assert main(["converge", str(example), "--cells", "6", "8", "-o", str(out)]) == 2  # no --force
    assert out.read_text() == before
    assert main(["converge", str(example), "--cells", "8"]) == 2
    assert "at least two distinct resolutions" in capsys.readouterr().err
    scene = tmp_path / "lam.toml"
    scene.write_text(LAMINATE + '[solve]\nbc = "kubc"\n')
    assert main(["converge", str(scene), "--cells", "4", "8"]) == 2
    assert "not supported here" in capsys.readouterr().err
