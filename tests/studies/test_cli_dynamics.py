"""``vcpm dynamics``: the dynamics file, the outputs, refused input and checkpoints (tiny specimens)."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from studies.cli import main
from studies.dynamicsfile import DynamicsFileError, dynamics_from_dict, read_dynamics_file

ROOT = Path(__file__).resolve().parents[2]

PLATE = """
[materials]
al = { type = "isotropic", E = 69e9, nu = 0.3, density = 2700.0 }

[specimen]
material = "al"
structure = "hex"
shells = 2
size = [0.004, 0.002]
spacing = 0.2e-3
plane = "stress"
cracks = [{ origin = [0.0, 0.001], edges = [[0.001, 0.0]] }]

[failure]
alpha = 1.5e-3

[[loads]]
name = "top"
region = { lo = [-inf, 0.0018], hi = [inf, inf] }
kind = "velocity"
component = "y"
value = 2.0
ramp = 0.2e-6

[[loads]]
name = "bottom"
region = { lo = [-inf, -inf], hi = [inf, 0.0002] }
kind = "velocity"
component = "y"
value = -2.0
ramp = 0.2e-6

[run]
duration = 4e-6
records = 12
crack_direction = [1.0, 0.0]
crack_origin = [0.001, 0.001]
"""

BLOCK = """
[materials]
al = { type = "isotropic", E = 69e9, nu = 0.3, density = 2700.0 }

[specimen]
material = "al"
structure = "sc"
shells = 2
size = [0.002, 0.001, 0.001]
spacing = 0.2e-3

[[loads]]
name = "pull"
region = { lo = [0.0018, -inf, -inf], hi = [inf, inf, inf] }
kind = "velocity"
component = "x"
value = 1.0

[run]
duration = 0.5e-6
records = 4
"""


def _write(tmp_path, text=PLATE, name="plate.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _cli(*argv) -> int:
    return main(["dynamics", *map(str, argv)])


def _tomllib_data(text=PLATE) -> dict:
    import tomllib

    return tomllib.loads(text)


def test_history_is_that_of_solvers_dynamics_run(tmp_path, capsys):
    """The command's time series and crack table equal solvers.dynamics.run on the same specimen (the
    run split into checkpoint segments and joined changes nothing), and the crack table lists the
    bonds the final state has broken."""
    from solvers.dynamics import run, specimen_masses
    from solvers.explicit import stable_time_step
    from studies.dynamicsfile import run_plan

    spec = _write(tmp_path)
    out, crack = tmp_path / "h.csv", tmp_path / "c.csv"
    assert _cli(spec, "-o", out, "--crack", crack, "--figure", tmp_path / "c.png", "--checkpoint-every", 5) == 0
    assert "broken bonds" in capsys.readouterr().out
    s = read_dynamics_file(spec)
    sp = s.build()
    dt, steps, every = run_plan(s, stable_time_step(sp.model, specimen_masses(sp)))
    r = run(sp, dt, steps, every=every, loads=s.loads(), criteria=s.criteria(), crack_direction=(1.0, 0.0),
            crack_origin=(0.001, 0.001), threads=1)
    got = pd.read_csv(out)
    want = pd.read_csv(pd.io.common.StringIO(r.history.to_csv(index=False)))
    pd.testing.assert_frame_equal(got, want, check_exact=True)
    table = pd.read_csv(crack)
    assert len(table) == r.state.n_broken == got["broken_bonds"].iloc[-1] > 0
    assert sorted(table["bond"]) == sorted(np.flatnonzero(r.state.broken_at >= 0))
    assert np.all(np.diff(table["step"]) >= 0)
    mid = sp.model.positions[sp.model.bonds[table["bond"], 0]] + 0.5 * sp.model.vectors[table["bond"]]
    np.testing.assert_allclose(table[["x_m", "y_m"]].to_numpy(), mid, rtol=1e-12)
    assert (tmp_path / "c.png").stat().st_size > 0
    assert not (tmp_path / "h.csv.ckpt.npz").exists()  # a completed run removes its checkpoint


@pytest.mark.slow  # pyvista and the 3D kernels (about 4 s on the loaded machine)
def test_3d_block_writes_vtk_with_damage(tmp_path):
    import pyvista as pv

    spec = _write(tmp_path, BLOCK, "block.toml")
    assert _cli(spec, "-o", tmp_path / "h.csv", "--vtk", tmp_path / "d.vtp", "--figure", tmp_path / "d.png") == 0
    mesh = pv.read(tmp_path / "d.vtp")
    assert {"u", "v", "damage"} <= set(mesh.point_data.keys())
    assert mesh.n_points == read_dynamics_file(spec).build().model.n_particles
    h = pd.read_csv(tmp_path / "h.csv")
    assert "crack_tip_m" not in h and h["broken_bonds"].eq(0).all()  # no [failure]: nothing breaks


@pytest.mark.parametrize("edit, words", [
    (lambda d: d["run"].update(duratoin=1e-6), ["[run]", "unknown key `duratoin`", "duration"]),
    (lambda d: d.update(solve={}), ["unknown section [solve]"]),
    (lambda d: d["loads"][1].update(componnet="y"), ["[[loads]] #2", "`componnet`", "component"]),
    (lambda d: d["specimen"].update(structure="hexx"), ["[specimen]", "`structure`", "'hex'"]),
    (lambda d: d["failure"].update(sigma_t=1e6), ["[failure]", "exactly one of"]),
    (lambda d: d["loads"][0].update(component="z"), ["`component`", "'x', 'y'"]),
    (lambda d: d["loads"][0].update(value="2"), ["`value`", "finite number", "str"]),
    (lambda d: d["loads"][0].update(region={"lo": [0, 0]}), ["`region`", "`hi`"]),
    (lambda d: d["run"].update(dt=1e-9, dt_fraction=0.5), ["[run]", "`dt`", "not both"]),
    (lambda d: d["run"].update(records=True), ["`records`", "integer"]),
    (lambda d: d["specimen"].update(size=[0.004]), ["`size`", "2 finite numbers"]),
    (lambda d: d["loads"][1].update(name="top"), ["'top'", "twice"]),
    (lambda d: d["materials"]["al"].pop("density"), ["`density`"]),
])
def test_bad_keys_and_values_are_refused_naming_them(edit, words):
    data = _tomllib_data()
    edit(data)
    with pytest.raises(DynamicsFileError) as err:
        dynamics_from_dict(data)
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg


def test_a_2d_key_in_3d_is_refused():
    data = _tomllib_data(BLOCK)
    data["specimen"]["plane"] = "stress"
    with pytest.raises(DynamicsFileError, match=r"`plane` applies to 2D specimens only"):
        dynamics_from_dict(data)


def test_cli_error_is_one_line_with_exit_code_2(tmp_path, capsys):
    spec = _write(tmp_path, PLATE.replace("records = 12", "records = 12\nrecrods = 3"))
    assert _cli(spec, "-o", tmp_path / "h.csv") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown key `recrods`" in err and "plate.toml" in err
    assert not (tmp_path / "h.csv").exists()


@pytest.mark.parametrize("args, words", [
    (["-o", "missing/h.csv"], ["does not exist"]),
    (["-o", "h.txt"], [".csv"]),
    (["-o", "h.csv", "--figure", "c.xyz"], ["--figure"]),
    (["-o", "h.csv", "--crack", "h.csv"], ["distinct"]),
    (["-o", "h.csv", "--checkpoint", "plate.toml"], ["also the input"]),
    (["-o", "h.csv", "--checkpoint", "ck.dat"], [".npz"]),
    (["-o", "h.csv", "--resume"], ["no checkpoint"]),
])
def test_bad_output_paths_are_refused_before_any_work(tmp_path, monkeypatch, capsys, args, words):
    monkeypatch.chdir(tmp_path)
    _write(tmp_path)
    import studies.cli_dynamics as cd

    monkeypatch.setattr(cd, "_simulate", lambda *a: pytest.fail("work started"))
    assert _cli("plate.toml", *args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    for w in words:
        assert w in err, err


def test_an_existing_output_or_foreign_checkpoint_is_never_replaced(tmp_path, capsys):
    spec = _write(tmp_path)
    (tmp_path / "h.csv").write_text("mine")
    assert _cli(spec, "-o", tmp_path / "h.csv") == 2
    assert "--force" in capsys.readouterr().err and (tmp_path / "h.csv").read_text() == "mine"
    foreign = tmp_path / "other.npz"
    np.savez(foreign, a=np.ones(3))
    assert _cli(spec, "-o", tmp_path / "h2.csv", "--checkpoint", foreign, "--force") == 2
    assert "not a vcpm dynamics checkpoint" in capsys.readouterr().err
    assert np.load(foreign)["a"].sum() == 3


def _killer(monkeypatch, after: int):
    """Make the checkpoint writer raise KeyboardInterrupt (a Ctrl-C) right after its ``after``-th write."""
    import studies.cli_dynamics as cd

    real, calls = cd._save_checkpoint, []

    def save(*a, **k):
        real(*a, **k)
        calls.append(1)
        if len(calls) == after:
            raise KeyboardInterrupt

    monkeypatch.setattr(cd, "_save_checkpoint", save)


def test_resume_after_an_interruption_gives_the_same_result(tmp_path, monkeypatch, capsys):
    spec = _write(tmp_path)
    assert _cli(spec, "-o", tmp_path / "ref.csv", "--crack", tmp_path / "ref_c.csv", "--checkpoint-every", 3) == 0
    with monkeypatch.context() as m:
        _killer(m, after=2)
        assert _cli(spec, "-o", tmp_path / "h.csv", "--crack", tmp_path / "c.csv", "--checkpoint-every", 3) == 130
    ck = tmp_path / "h.csv.ckpt.npz"
    assert ck.exists() and not (tmp_path / "h.csv").exists()
    from studies.cli_dynamics import dynamics_checkpoint_meta

    meta = dynamics_checkpoint_meta(ck)
    assert 0 < meta["step"] < meta["steps"]
    assert _cli(spec, "-o", tmp_path / "h.csv", "--crack", tmp_path / "c.csv", "--checkpoint-every", 3) == 2
    assert "--resume" in capsys.readouterr().err  # neither resumed nor replaced silently
    assert _cli(spec, "-o", tmp_path / "h.csv", "--crack", tmp_path / "c.csv", "--resume") == 0
    assert "resuming at step" in capsys.readouterr().out
    assert (tmp_path / "h.csv").read_text() == (tmp_path / "ref.csv").read_text()
    assert (tmp_path / "c.csv").read_text() == (tmp_path / "ref_c.csv").read_text()
    assert not ck.exists()


def test_max_steps_keeps_the_checkpoint_and_resume_finishes_the_run(tmp_path, capsys):
    spec = _write(tmp_path)
    assert _cli(spec, "-o", tmp_path / "ref.csv") == 0
    assert _cli(spec, "-o", tmp_path / "h.csv", "--max-steps", 10) == 0
    out = capsys.readouterr().out
    assert "stopped at step" in out
    part = pd.read_csv(tmp_path / "h.csv")
    assert part["step"].iloc[-1] < pd.read_csv(tmp_path / "ref.csv")["step"].iloc[-1]
    assert _cli(spec, "-o", tmp_path / "h.csv", "--resume", "--force") == 0
    assert (tmp_path / "h.csv").read_text() == (tmp_path / "ref.csv").read_text()


def test_resume_refuses_a_checkpoint_of_other_file_content(tmp_path, capsys):
    spec = _write(tmp_path)
    assert _cli(spec, "-o", tmp_path / "h.csv", "--max-steps", 10) == 0
    spec.write_text(PLATE.replace("value = 2.0", "value = 3.0"))
    assert _cli(spec, "-o", tmp_path / "h.csv", "--resume", "--force") == 2
    assert "another content" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["dynamics_notched_plate", "dynamics_kalthoff", "dynamics_branching"])
def test_example_files_are_valid(name):
    s = read_dynamics_file(ROOT / "examples" / f"{name}.toml")
    assert s.dim == 2 and s.criterion is not None and s.run["crack_direction"] is not None
    mat = s.specimen_args["material"]
    assert (mat.E, mat.nu, mat.density) == {"dynamics_notched_plate": (69e9, 0.3, 2700.0),
                                             "dynamics_kalthoff": (190e9, 0.3, 8000.0),
                                             "dynamics_branching": (32e9, 0.2, 2450.0)}[name]


@pytest.mark.slow  # a fresh interpreter killed with SIGKILL mid-run (about 10 s)
def test_resume_after_sigkill(tmp_path):
    from studies.cli_dynamics import dynamics_checkpoint_meta

    spec = _write(tmp_path, PLATE.replace("records = 12", "records = 60"))
    assert _cli(spec, "-o", tmp_path / "ref.csv", "--checkpoint-every", 1) == 0
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "studies.cli", "dynamics", str(spec), "--checkpoint-every", "1", "-o",
           str(tmp_path / "h.csv")]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ck = tmp_path / "h.csv.ckpt.npz"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and proc.poll() is None:
        if ck.exists() and (dynamics_checkpoint_meta(ck) or {}).get("step", 0) > 0:
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    if not ck.exists() or (tmp_path / "h.csv").exists():
        pytest.skip("the run finished before it could be killed")
    assert _cli(spec, "-o", tmp_path / "h.csv", "--resume", "--checkpoint-every", 1) == 0
    assert (tmp_path / "h.csv").read_text() == (tmp_path / "ref.csv").read_text()
