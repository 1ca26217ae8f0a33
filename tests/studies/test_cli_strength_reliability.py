"""``vcpm strength`` (in-process, through ``studies.cli.main``): checkpoints, options and the
[strength] section checked before any work, one-line errors with exit code 2, limited runs resumable.

The scenes are tiny (a 2D composite of two disks on a 4-cell hex lattice, a 3D homogeneous bcc
lattice of 2 cells), so the runs that do happen take a fraction of a second.
"""

from __future__ import annotations

import copy
import functools
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import lattice
from studies.cli import main

from .scenefiles import unwritable_dir, write_scene

TINY_2D = {
    "materials": {"a": {"type": "isotropic", "E": 70e9, "nu": 0.3}, "b": {"type": "isotropic", "E": 450e9, "nu": 0.17}},
    "scene": {"type": "spheres", "dim": 2, "centers": [[0.5, 0.5]], "radii": [0.25], "matrix": "a", "inclusion": "b"},
    "lattice": {"structure": "hex", "cells": 4},
    "strength": {"materials": {"a": {"alpha": 4e-4}, "b": {"alpha": 8e-4}}},
}
HOMOGENEOUS_3D = {
    "materials": {"a": {"type": "isotropic", "E": 70e9, "nu": 0.3}},
    "scene": {"type": "homogeneous", "material": "a"},
    "lattice": {"structure": "bcc", "cells": 2},
    "strength": {"materials": {"a": {"sigma_t": 50e6}}},
}


def _scene(tmp_path, base=TINY_2D, fmt="toml", **strength) -> Path:
    data = copy.deepcopy(base)
    data["strength"].update(strength)
    return write_scene(tmp_path, data, fmt)


def _no_work(monkeypatch):
    """Fail the test if the model is built (the checks must come before any heavy work)."""
    @functools.wraps(lattice.discretize)  # the scene-file reader reads its signature
    def boom(*a, **k):
        pytest.fail("the model was built although the input is invalid")

    monkeypatch.setattr(lattice, "discretize", boom)


def _error(capsys, code_got: int, text: str) -> str:
    out, err = capsys.readouterr()
    assert code_got == 2, err
    assert err.count("\n") == 1 and err.startswith("error: "), err
    assert text in err, err
    return err


def _strength(*args) -> int:
    return main(["strength", *map(str, args)])


# ----------------------------------------------------------------------------------------------
# checkpoints


@pytest.mark.parametrize("link", ["same", "symlink", "hardlink"])
def test_the_scene_file_is_never_the_checkpoint_even_with_force(link, tmp_path, monkeypatch, capsys):
    _no_work(monkeypatch)
    scene = _scene(tmp_path)
    text = scene.read_text()
    ck = {"same": scene, "symlink": tmp_path / "s.npz", "hardlink": tmp_path / "h.npz"}[link]
    if link == "symlink":
        ck.symlink_to(scene)
    elif link == "hardlink":
        os.link(scene, ck)
    _error(capsys, _strength(scene, "-o", tmp_path / "c.csv", "--checkpoint", ck, "--force"), "is also the input")
    assert scene.read_text() == text and ck.exists()


@pytest.mark.parametrize("content", ["text", "npy", "npz-without-meta", "npz-other-meta", "npz-meta-not-json",
                                     "zip-garbage"])
@pytest.mark.parametrize("flags", [[], ["--force"], ["--resume"], ["--resume", "--force"]])
def test_a_file_that_is_not_a_vcpm_checkpoint_is_never_used_or_replaced(content, flags, tmp_path, monkeypatch, capsys):
    _no_work(monkeypatch)
    scene = _scene(tmp_path)
    ck = tmp_path / "data.npz"
    if content == "text":
        ck.write_text("my notes")
    elif content == "npy":  # one array under the .npz name
        with open(ck, "wb") as fh:
            np.save(fh, np.arange(3))
    elif content == "npz-without-meta":
        np.savez(ck, x=np.arange(3))
    elif content == "npz-meta-not-json":
        np.savez(ck, meta=np.arange(4.0), intact=np.ones(2, bool), broken_at=np.zeros(2), responses=np.zeros(2))
    elif content == "npz-other-meta":
        np.savez(ck, meta=np.frombuffer(b'{"a": 1}', dtype=np.uint8), intact=np.ones(2, bool), broken_at=np.zeros(2),
                 responses=np.zeros(2))
    else:
        ck.write_bytes(b"PK\x03\x04" + b"\x00" * 40)
    before = ck.read_bytes()
    err = _error(capsys, _strength(scene, "-o", tmp_path / "c.csv", "--checkpoint", ck, *flags),
                 "is not a vcpm checkpoint")
    assert "never replaced" in err and ck.read_bytes() == before


@pytest.mark.parametrize("option,name", [("-o", "c.csv"), ("--figure", "f.png"), ("--vtk", "v.vtp"), ("--png", "p.png")])
def test_the_checkpoint_is_not_another_output(option, name, tmp_path, monkeypatch, capsys):
    _no_work(monkeypatch)
    scene = _scene(tmp_path)
    extra = [] if option == "-o" else ["-o", tmp_path / "c.csv"]
    target = tmp_path / name
    code = _strength(scene, option, target, *extra, "--checkpoint", target)
    _error(capsys, code, f"is also `{option if option != '-o' else '-o/--output'}`")
    assert not target.exists()


@pytest.mark.parametrize("case", ["missing-dir", "unwritable-dir", "is-dir", "suffix", "default-suffix-ok"])
def test_the_checkpoint_location_is_checked_before_any_work(case, tmp_path, monkeypatch, capsys):
    _no_work(monkeypatch)
    scene = _scene(tmp_path)
    ck, text = {
        "missing-dir": (tmp_path / "no" / "c.npz", "does not exist; create it first"),
        "unwritable-dir": (unwritable_dir(tmp_path) / "c.npz", "is not writable"),
        "is-dir": (tmp_path / "d.npz", "is a directory"),
        "suffix": (tmp_path / "c.ckpt", "must be a file name ending in .npz"),
        "default-suffix-ok": (None, "the model was built"),
    }[case]
    if case == "is-dir":
        ck.mkdir()
    args = [] if ck is None else ["--checkpoint", ck]
    if case == "default-suffix-ok":  # the default <output>.ckpt.npz passes: the run reaches the model
        with pytest.raises(pytest.fail.Exception, match=text):
            _strength(scene, "-o", tmp_path / "c.csv", *args)
        return
    _error(capsys, _strength(scene, "-o", tmp_path / "c.csv", *args), text)
    assert capsys.readouterr().out == ""


def test_a_fifo_as_checkpoint_is_refused_without_reading_it(tmp_path, monkeypatch, capsys):
    _no_work(monkeypatch)
    scene = _scene(tmp_path)
    os.mkfifo(tmp_path / "c.npz")  # reading it would block until someone writes
    code = _strength(scene, "-o", tmp_path / "c.csv", "--checkpoint", tmp_path / "c.npz", "--force")
    _error(capsys, code, "is not a regular file")


def test_resume_without_a_checkpoint_says_so_before_any_work(tmp_path, monkeypatch, capsys):
    _no_work(monkeypatch)
    scene = _scene(tmp_path)
    _error(capsys, _strength(scene, "-o", tmp_path / "c.csv", "--resume"), "there is no checkpoint")


def _limited_run(tmp_path, capsys, events=1, ck_name="c.csv.ckpt.npz"):
    scene = _scene(tmp_path)
    out = tmp_path / "c.csv"
    assert _strength(scene, "-o", out, "--max-events", events) == 0
    stdout = capsys.readouterr().out
    ck = tmp_path / ck_name
    return scene, out, ck, stdout


def test_a_run_stopped_at_max_events_keeps_its_checkpoint(tmp_path, capsys):
    scene, out, ck, stdout = _limited_run(tmp_path, capsys)
    assert ck.exists() and "the checkpoint" in stdout and "is kept" in stdout and "--resume" in stdout
    assert len(pd.read_csv(out)) >= 1
    from studies.cli_strength import checkpoint_meta

    assert checkpoint_meta(ck)["status"] == "limit" and checkpoint_meta(ck)["event"] == 1


def test_an_existing_checkpoint_gets_an_accurate_message(tmp_path, capsys):
    scene, out, ck, _ = _limited_run(tmp_path, capsys)
    err = _error(capsys, _strength(scene, "-o", tmp_path / "other.csv", "--checkpoint", ck),
                 "holds a run stopped at its limit (event 1")
    assert "--resume" in err and "--force" in err


@pytest.mark.slow
def test_resume_with_a_larger_max_events_continues_the_limited_run(tmp_path, capsys):
    scene, out, ck, _ = _limited_run(tmp_path, capsys)
    first = pd.read_csv(out)
    assert _strength(scene, "-o", out, "--resume", "--force", "--max-events", 3) == 0
    capsys.readouterr()
    second = pd.read_csv(out)
    assert second["event"].max() == 3 and ck.exists()  # stopped at the new limit: kept again
    pd.testing.assert_frame_equal(second.iloc[:len(first)], first)  # the same beginning
    assert _strength(scene, "-o", out, "--resume", "--force") == 0  # no limit: to complete failure
    assert not ck.exists() and pd.read_csv(out)["event"].max() > 3


def test_a_completed_run_removes_its_checkpoint(tmp_path, capsys):
    scene = _scene(tmp_path)
    out = tmp_path / "c.csv"
    assert _strength(scene, "-o", out) == 0
    assert "stopped: complete failure" in capsys.readouterr().out
    assert out.exists() and not (tmp_path / "c.csv.ckpt.npz").exists()


def test_force_keeps_the_old_checkpoint_until_the_new_run_replaces_it(tmp_path, capsys, monkeypatch):
    """--force starts over, but the old checkpoint is not deleted up front: a new run that fails
    early leaves it intact."""
    scene, out, ck, _ = _limited_run(tmp_path, capsys)
    before = ck.read_bytes()

    @functools.wraps(lattice.discretize)
    def fails(*a, **k):
        raise MemoryError("no memory for the model")

    monkeypatch.setattr(lattice, "discretize", fails)
    assert _strength(scene, "-o", out, "--force") == 1
    capsys.readouterr()
    assert ck.read_bytes() == before


def test_a_voxels_label_image_is_never_an_output(tmp_path, monkeypatch, capsys):
    from skimage import io as skio

    _no_work(monkeypatch)
    img = np.zeros((8, 8), dtype=np.uint8)
    img[:4] = 1
    skio.imsave(tmp_path / "labels.png", img, check_contrast=False)
    data = {"materials": TINY_2D["materials"], "scene": {"type": "voxels", "labels": "labels.png", "materials": ["a", "b"]},
            "lattice": {"structure": "hex", "cells": 4}, "strength": copy.deepcopy(TINY_2D["strength"])}
    scene = write_scene(tmp_path, data)
    before = (tmp_path / "labels.png").read_bytes()
    code = _strength(scene, "-o", tmp_path / "c.csv", "--png", tmp_path / "labels.png", "--force")
    _error(capsys, code, "is also the input")
    assert (tmp_path / "labels.png").read_bytes() == before


# ----------------------------------------------------------------------------------------------
# options and the [strength] section


@pytest.mark.parametrize("args,text", [
    (["--load", "shear", "--direction", "0", "1"], "`--direction` applies only to the 'uniaxial-stress' and"),
    (["--load", "hydrostatic", "--direction", "0", "1"], "not to 'hydrostatic'"),
    (["--plane", "1", "2"], "`--plane` applies only to the 'shear' load,"),
    (["--load", "uniaxial-strain", "--plane", "1", "2"], "not to 'uniaxial-strain'"),
    (["--load", "shear", "--plane", "1", "3"], "`--plane` must be [1, 2] for a 2D scene"),
    (["--direction", "1", "0", "0"], "`--direction` must have 2 entries for this 2D scene"),
    (["--direction", "0", "0"], "`--direction` must be a nonzero vector"),
])
def test_options_that_the_load_does_not_use_are_refused(args, text, tmp_path, monkeypatch, capsys):
    _no_work(monkeypatch)
    _error(capsys, _strength(_scene(tmp_path), "-o", tmp_path / "c.csv", *args), text)


@pytest.mark.parametrize("key,value,load,text", [
    ("direction", [1, 0], "shear", "[strength] `direction` applies only to"),
    ("compression", False, "shear", "[strength] `compression` applies only to"),
    ("plane", [1, 2], "uniaxial-stress", "[strength] `plane` applies only to"),
])
def test_file_keys_that_an_overriding_load_does_not_use_are_refused(key, value, load, text, tmp_path, monkeypatch,
                                                                     capsys):
    _no_work(monkeypatch)
    file_load = "shear" if key == "plane" else "uniaxial-stress"
    scene = _scene(tmp_path, load=file_load, **{key: value})
    err = _error(capsys, _strength(scene, "-o", tmp_path / "c.csv", "--load", load), text)
    assert "(from `--load`)" in err


@pytest.mark.parametrize("strength,text", [
    ({"compression": "false"}, "`compression` must be true or false"),
    ({"compression": 0}, "`compression` must be true or false"),
    ({"grain_boundary": 1e-4}, "`grain_boundary` applies to polycrystals only"),
    ({"load": "hydrostatic", "direction": [1, 0]}, "`direction` applies only to"),
    ({"load": "shear", "compression": True}, "`compression` applies only to"),
    ({"method": "direct", "preconditioner": "jacobi"}, "`preconditioner` sets the CG solver"),
    ({"method": "direct", "rtol": 1e-8}, "`rtol` sets the CG solver"),
    ({"max_events": 10.0}, "`max_events` must be an integer >= 1"),
    ({"max_load": True}, "`max_load` must be a positive finite number"),
    ({"direction": [1, 0, 0]}, "`direction` must have 2 entries for this 2D scene"),
    ({"materials": {"a": {"alpha": [4e-4, "5e-4"]}, "b": {"alpha": 8e-4}}}, "`alpha` must be a list"),
    ({"disorder": {"weibull": 6.0, "seed": True}}, "`seed` must be an integer"),
])
def test_the_strength_section_is_checked_before_any_work(strength, text, tmp_path, monkeypatch, capsys):
    _no_work(monkeypatch)
    err = _error(capsys, _strength(_scene(tmp_path, **strength), "-o", tmp_path / "c.csv"), text)
    assert "scene.toml" in err


def test_json_null_in_the_strength_section_is_refused(tmp_path, monkeypatch, capsys):
    _no_work(monkeypatch)
    scene = _scene(tmp_path, fmt="json", grain_boundary=None)
    _error(capsys, _strength(scene, "-o", tmp_path / "c.csv"), "`grain_boundary` is null")
    scene = _scene(tmp_path, fmt="json", materials={"a": {"alpha": [4e-4, None]}, "b": {"alpha": 8e-4}})
    _error(capsys, _strength(scene, "-o", tmp_path / "c.csv"), "`alpha` holds a null")


def test_interface_is_refused_for_a_homogeneous_scene(tmp_path, monkeypatch, capsys):
    _no_work(monkeypatch)
    scene = _scene(tmp_path, HOMOGENEOUS_3D, interface="harmonic")
    _error(capsys, _strength(scene, "-o", tmp_path / "c.csv"), "a homogeneous scene has none")


@pytest.mark.parametrize("plane,expected", [(None, "gamma_12"), (["1", "3"], "gamma_13"), (["3", "2"], "gamma_23")])
def test_shear_plane_is_chosen_with_plane(plane, expected, tmp_path, capsys):
    scene = _scene(tmp_path, HOMOGENEOUS_3D)
    args = [] if plane is None else ["--plane", *plane]
    assert _strength(scene, "-o", tmp_path / "c.csv", "--load", "shear", *args, "--max-events", 1) == 0
    assert f"path: shear {expected}" in capsys.readouterr().out


def test_shear_plane_from_the_file(tmp_path, capsys):
    scene = _scene(tmp_path, HOMOGENEOUS_3D, load="shear", plane=[1, 3])
    assert _strength(scene, "-o", tmp_path / "c.csv", "--max-events", 1) == 0
    assert "path: shear gamma_13" in capsys.readouterr().out


@pytest.mark.parametrize("args,text", [
    (["--cells", "-1"], "argument --cells: must be an integer >= 1; got '-1'"),
    (["--cells", "2.5"], "argument --cells: must be an integer >= 1; got '2.5'"),
    (["--max-events", "0"], "argument --max-events: must be an integer >= 1; got '0'"),
    (["--max-events", "many"], "argument --max-events: must be an integer >= 1; got 'many'"),
    (["--direction", "nan", "1"], "argument --direction: must be a finite number; got 'nan'"),
    (["--direction", "x"], "argument --direction: must be a finite number; got 'x'"),
    (["--plane", "1", "4"], "argument --plane: must be an axis 1, 2 or 3; got '4'"),
    (["--plane", "1"], "argument --plane: expected 2 arguments"),
    (["--load", "torsion"], "argument --load: invalid choice"),
])
def test_number_options_say_what_they_expect(args, text, tmp_path, monkeypatch, capsys):
    _no_work(monkeypatch)
    _error(capsys, _strength(_scene(tmp_path), "-o", tmp_path / "c.csv", *args), text)


def test_help_documents_plane_and_direction(capsys):
    assert main(["strength", "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "--plane I J" in out and "gamma_IJ" in out and "not for shear or hydrostatic" in out


def test_no_command_replaces_the_label_image_of_a_voxels_scene(tmp_path, capsys):
    """Issue 18 (found by the strength fix): `converge --figure labels.png --force` could overwrite the
    label image the scene reads; every command now counts it among the inputs."""
    from skimage import io as skio

    from studies.cli import main

    img = np.zeros((8, 8), dtype=np.uint8)
    img[:4] = 1
    skio.imsave(tmp_path / "labels.png", img, check_contrast=False)
    data = {"materials": TINY_2D["materials"], "scene": {"type": "voxels", "labels": "labels.png", "materials": ["a", "b"]},
            "lattice": {"structure": "hex", "cells": 4}}
    scene = write_scene(tmp_path, data)
    before = (tmp_path / "labels.png").read_bytes()
    code = main(["converge", str(scene), "--cells", "4", "8", "--figure", str(tmp_path / "labels.png"), "--force"])
    assert code == 2 and "is also the input" in capsys.readouterr().err
    assert (tmp_path / "labels.png").read_bytes() == before
