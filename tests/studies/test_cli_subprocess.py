"""Every CLI failure: one stderr line, non-zero exit, no traceback, no file.

The many input cases run ``studies.cli.main`` in this process with stdout and stderr captured and the
working directory changed (``vcpm``): the same code path as the entry point after interpreter start.
The entry point itself is run as a fresh interpreter (``vcpm_process``: ``python -m studies.cli``
with ``PYTHONPATH`` set to this checkout, and once the installed ``vcpm`` script) for one case of each
kind: a file error, a strength error, a convergence error (exit 1), output paths, Ctrl-C (exit 130),
and the study commands. A fresh interpreter costs 3-6 s of imports, so running all 23 cases that
way cost minutes of the suite.
"""

import contextlib
import io
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .scenefiles import dump_toml, labels_file, unwritable_dir, valid_scene

# every test starts vcpm in fresh interpreters (9-35 s per test in the full run on 2 shared cores)
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def vcpm_process(*args, cwd, timeout=300):
    return subprocess.run([sys.executable, "-m", "studies.cli", *map(str, args)], cwd=cwd, env=ENV,
                          capture_output=True, text=True, timeout=timeout)


def vcpm(*args, cwd):
    """``studies.cli.main`` in this process, in ``cwd``: a CompletedProcess with its code and output."""
    from studies.cli import main

    out, err, here = io.StringIO(), io.StringIO(), os.getcwd()
    try:
        os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main([str(a) for a in args])
    finally:
        os.chdir(here)
    return subprocess.CompletedProcess(args, code, out.getvalue(), err.getvalue())


#: the cases also run through a fresh interpreter
PROCESS_CASES = {"missing-plies", "missing-dir", "checkpoint-is-scene"}


def run_case(case, *args, cwd):
    return (vcpm_process if case in PROCESS_CASES else vcpm)(*args, cwd=cwd)


def assert_one_line_error(proc, code: int, text: str) -> None:
    assert proc.returncode == code, (proc.returncode, proc.stderr)
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert text in lines[0], lines[0]
    assert "Traceback" not in proc.stderr + proc.stdout


def _scene(tmp_path, kind, edit=None, name="scene.toml") -> Path:
    data = valid_scene(kind)
    if edit:
        edit(data)
    path = tmp_path / name
    path.write_text(dump_toml(data))
    return path


def _drop(section, key):
    return lambda d: d[section].pop(key)


def _set(section, key, value):
    return lambda d: d[section].__setitem__(key, value)


FILE_ERRORS = {
    "missing-plies": ("laminate", _drop("scene", "plies"), "needs the key(s) `plies`"),
    "empty-ply": ("laminate", _set("scene", "plies", [[]]), "`plies[0]` must be [material, thickness_fraction]"),
    "missing-labels": ("voxels", _drop("scene", "labels"), "needs the key(s) `labels`"),
    "materials-5": ("voxels", _set("scene", "materials", 5), "`materials` must be a non-empty list"),
    "missing-npy": ("voxels", _set("scene", "labels", "gone.npy"), "gone.npy' does not exist"),
    "missing-tif": ("voxels", _set("scene", "labels", "gone.tif"), "gone.tif' does not exist"),
    "section-typo": ("homogeneous", lambda d: d.__setitem__("latice", d.pop("lattice")), "Did you mean [lattice]?"),
    "no-inclusion": ("spheres", _drop("scene", "inclusion"), 'use inclusion = "void" for pores'),
}


@pytest.mark.parametrize("case", list(FILE_ERRORS))
def test_scene_file_errors(case, tmp_path):
    kind, edit, text = FILE_ERRORS[case]
    labels_file(tmp_path)
    scene = _scene(tmp_path, kind, edit)
    proc = run_case(case, "homogenize", scene, "-o", tmp_path / "r.json", cwd=tmp_path)
    assert_one_line_error(proc, 2, text)
    assert proc.stdout == "" and not (tmp_path / "r.json").exists()


def test_directory_as_scene(tmp_path):
    assert_one_line_error(vcpm("homogenize", tmp_path, cwd=tmp_path), 2, "is a directory")


def test_convergence_error_exits_1_and_writes_nothing(tmp_path):
    def cg(d):
        d["lattice"]["cells"] = 16
        d["solve"].update(method="cg", preconditioner="none", maxiter=1, rtol=1e-12)

    scene = _scene(tmp_path, "laminate", cg)
    proc = vcpm_process("homogenize", scene, "-o", tmp_path / "r.json", "--vtk", tmp_path / "m.vtp", cwd=tmp_path)
    assert_one_line_error(proc, 1, "error: ")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.toml"]


@pytest.mark.parametrize("case", ["missing-dir", "unwritable-dir", "vtk-exists", "figure-exists"])
def test_output_paths_fail_before_the_solve(case, tmp_path):
    scene = _scene(tmp_path, "polycrystal", _set("lattice", "cells", 12))
    (tmp_path / "old.vtp").write_text("keep")
    (tmp_path / "old.png").write_text("keep")
    cmd, args, text = {
        "missing-dir": ("homogenize", ["-o", tmp_path / "no" / "r.json"], "does not exist; create it first"),
        "unwritable-dir": ("homogenize", ["-o", unwritable_dir(tmp_path) / "r.json"], "is not writable"),
        "vtk-exists": ("homogenize", ["--vtk", tmp_path / "old.vtp"], "exists; pass --force"),
        "figure-exists": ("converge", ["--cells", 8, 12, "--figure", tmp_path / "old.png"], "exists; pass --force"),
    }[case]
    t0 = time.perf_counter()
    proc = run_case(case, cmd, scene, *args, cwd=tmp_path)
    elapsed = time.perf_counter() - t0
    assert_one_line_error(proc, 2, text)
    assert proc.stdout == ""  # no report: nothing was solved (elapsed is shown on failure only)
    assert (tmp_path / "old.vtp").read_text() == "keep" and (tmp_path / "old.png").read_text() == "keep", elapsed


def test_ctrl_c_exits_130_with_one_line_and_no_partial_file(tmp_path):
    """SIGINT while the model is solved. The scene file is a FIFO: the CLI blocks reading it, so the
    signal is sent only once the CLI runs (never during interpreter start-up)."""
    fifo = tmp_path / "scene.toml"
    os.mkfifo(fifo)
    data = valid_scene("spheres")
    data["lattice"]["cells"] = 40
    data["solve"].update(method="cg", preconditioner="jacobi", rtol=1e-14, maxiter=10**6)
    out = tmp_path / "r.json"
    # A shell without job control starts background jobs with SIGINT ignored, and Python then (rightly)
    # installs no KeyboardInterrupt handler; give the child the disposition of an interactive Ctrl-C.
    proc = subprocess.Popen([sys.executable, "-m", "studies.cli", "homogenize", str(fifo), "-o", str(out)],
                            cwd=tmp_path, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        with open(fifo, "w") as fh:  # returns when the CLI has opened the scene file
            fh.write(dump_toml(data))
        time.sleep(2.0)  # into the discretization or the solve (CG at rtol 1e-14 runs for minutes)
        assert proc.poll() is None, proc.stderr.read()
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130
    assert stderr == "error: interrupted\n" and "Traceback" not in stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.toml"]  # no output, no temporary file


@pytest.mark.skipif(shutil.which("vcpm") is None, reason="the vcpm script is not installed")
def test_the_installed_vcpm_script_gives_the_same_one_line_errors(tmp_path):
    proc = subprocess.run(["vcpm", "homogenize", str(tmp_path)], env=ENV, capture_output=True, text=True, timeout=300)
    assert_one_line_error(proc, 2, "is a directory")
    # the script reached main() above; --version is main()'s (in this process: one interpreter start less)
    proc = vcpm("--version", cwd=tmp_path)
    assert proc.returncode == 0 and proc.stdout.startswith("vcpm ")


def test_voxels_labels_file_loads_through_the_cli(tmp_path):
    """The happy path of the label-image branch (the error cases above all refuse before it)."""
    labels_file(tmp_path)
    scene = _scene(tmp_path, "voxels")
    proc = vcpm("homogenize", scene, "-o", tmp_path / "r.csv", "--only", "KG", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "r.csv").exists() and "Traceback" not in proc.stderr


def test_study_commands_are_part_of_vcpm(tmp_path):
    """`vcpm sweep` and `vcpm report` go through the same entry point: one-line errors, exit 2."""
    proc = vcpm_process("sweep", tmp_path / "missing.toml", "--store", tmp_path / "st", cwd=tmp_path)
    assert_one_line_error(proc, 2, "missing.toml")
    proc = vcpm("report", tmp_path / "no-store", "-o", tmp_path / "nowhere" / "deeper", cwd=tmp_path)
    assert_one_line_error(proc, 2, "does not exist")
    help_text = vcpm("--help", cwd=tmp_path).stdout
    assert "sweep" in help_text and "report" in help_text


def _strength_scene(tmp_path, **strength) -> Path:
    data = {"materials": {"a": {"type": "isotropic", "E": 70e9, "nu": 0.3}},
            "scene": {"type": "homogeneous", "material": "a", "dim": 2},
            "lattice": {"structure": "hex", "cells": 4},
            "strength": {"materials": {"a": {"sigma_t": 50e6}}, **strength}}
    path = tmp_path / "scene.toml"
    path.write_text(dump_toml(data))
    return path


STRENGTH_ERRORS = {
    "compression-string": ({"compression": "false"}, [], "`compression` must be true or false"),
    "checkpoint-is-scene": ({}, ["--checkpoint", "scene.toml", "--force"], "is also the input"),
    "shear-direction": ({}, ["--load", "shear", "--direction", "0", "1"], "`--direction` applies only to"),
    "grain-boundary-homogeneous": ({"grain_boundary": 1e-4}, [], "`grain_boundary` applies to polycrystals only"),
    "cells-negative": ({}, ["--cells", "-1"], "argument --cells: must be an integer >= 1"),
}


@pytest.mark.parametrize("case", list(STRENGTH_ERRORS))
def test_strength_input_errors_are_one_line_exit_2_and_touch_nothing(case, tmp_path):
    strength, args, text = STRENGTH_ERRORS[case]
    scene = _strength_scene(tmp_path, **strength)
    before = scene.read_text()
    proc = run_case(case, "strength", scene, "-o", tmp_path / "c.csv", *args, cwd=tmp_path)
    assert_one_line_error(proc, 2, text)
    assert proc.stdout == "" and scene.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene.toml"]
