"""Study files and the resumable runner: validation, run twice, SIGKILL and resume, extension, failures."""

import dataclasses
import inspect
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import studies
import studies.composites
from studies.runners import run_study
from studies.spec import LatticeOptions, SolverOptions, StudyError, load_study
from tests.studies import study_helpers as H

ROOT = Path(__file__).resolve().parents[2]
VALUE_COLUMNS = ["K_Pa", "G_Pa", "E_Pa", "nu", "particles", "phi_discrete", "K_hs_lower_Pa", "G_hs_upper_Pa"]


def _counts(log: Path) -> list[int]:
    return sorted(int(x) for x in log.read_text().split()) if log.exists() else []


def _with_counter(tmp_path, **kw):
    log = tmp_path / "count.log"
    compute = {c: {} for c in kw.pop("compute", ("KG", "bounds"))}
    compute["count"] = {"log": str(log)}
    return H.tiny_study(compute=compute, **kw), log


# -- study files ---------------------------------------------------------------------------------


def test_cases_are_the_product_of_the_axes_in_order():
    s = load_study(H.tiny_study(phis=(0.1, 0.2, 0.3), seeds=(0, 1), cells=(4, 6)))
    cases = s.cases()
    assert len(cases) == 12
    assert [c.value("cells") for c in cases[:2]] == [4, 6]  # resolutions innermost
    assert [c.value("volume_fraction") for c in cases[::4]] == [0.1, 0.2, 0.3]
    assert len({c.key for c in cases}) == 12
    data = cases[5].scene_data()
    assert data["scene"]["volume_fraction"] == 0.2 and data["scene"]["seed"] == 0
    assert cases[5].lattice.cells == 6
    with pytest.raises(KeyError, match="its axes are"):
        cases[0].value("phi")


def test_zip_axes_vary_together_and_keys_ignore_spelled_out_defaults():
    d = H.tiny_study(phis=(0.2,))
    d["axes"]["zip"] = {"materials.sphere.E": [140e9, 450e9], "materials.sphere.nu": [0.2, 0.17]}
    cases = load_study(d).cases()
    assert [(c.value("E"), c.value("materials.sphere.nu")) for c in cases] == [(140e9, 0.2), (450e9, 0.17)]
    d2 = json.loads(json.dumps(d))
    d2["solve"] = {"rtol": 1e-6, "bc": "periodic"}  # the defaults, spelled out
    d2["lattice"]["check_stability"] = True
    assert [c.key for c in load_study(d2).cases()] == [c.key for c in cases]
    d2["solve"]["rtol"] = 1e-8
    assert not set(c.key for c in load_study(d2).cases()) & set(c.key for c in cases)


@pytest.mark.parametrize("mutate, match", [
    (lambda d: d.update(axis={}), r"study has unknown keys \['axis'\]; valid keys are"),
    (lambda d: d["axes"].update(seed=[0]), r"\[axes\] has unknown keys \['seed'\]; valid keys are \['grid', 'resolutions', 'seeds', 'zip'\]"),
    (lambda d: d["axes"]["grid"].update({"scene.volume_fraction": []}), "axis `scene.volume_fraction` has no values"),
    (lambda d: d["axes"].update(seeds=[]), "axis `seeds` has no values"),
    (lambda d: d["axes"]["grid"].update({"scene.volume_fractoin": [0.1]}), r"unknown key `volume_fractoin`. Did you mean `volume_fraction`"),
    (lambda d: d["axes"]["grid"].update({"geometry.x": [0.1]}), "must start with one of"),
    (lambda d: d["axes"]["grid"].update({"scene.volume_fraction": [0.1, 0.1]}), "repeats a value"),
    (lambda d: d.update(solve={"rtoll": 1e-6}), r"\[solve\] has unknown keys \['rtoll'\]; valid keys are \['bc', 'method'"),
    (lambda d: d.update(solve={"only": "KG"}), "chosen by `compute`"),
    (lambda d: d.update(solve={"method": "gmres"}), "`method` must be one of"),
    (lambda d: d["lattice"].update(structure="hcp"), "`structure` must be one of"),
    (lambda d: d["lattice"].update(cell=4), r"\[lattice\] has unknown keys \['cell'\]"),
    (lambda d: d.update(compute={"KG": {}, "strenght": {}}), r"unknown computations \['strenght'\]; registered:"),
    (lambda d: d.update(compute={"KG": {}, "C": {}}), "both \\['C', 'KG'\\]"),
    (lambda d: d.update(compute={"s2": {"grids": 32}}), r"options of computation 's2' has unknown keys \['grids'\]; valid keys are \['bins', 'grid', 'phase'\]"),
    (lambda d: d.update(report={"methods": "x"}), r"\[report\] has unknown keys"),
    (lambda d: d["materials"]["sphere"].update(Young=1.0), r"\[materials\] `sphere` \(isotropic\): unknown key `Young`. Valid keys: E, nu"),
    (lambda d: d["study"].update(title="x"), r"\[study\] has unknown keys \['title'\]"),
])
def test_bad_studies_are_refused_with_the_valid_keys(mutate, match):
    d = H.tiny_study()
    mutate(d)
    with pytest.raises(StudyError, match=match):
        load_study(d)


def test_toml_study_file_and_its_errors(tmp_path):
    text = (ROOT / "examples" / "composite_validation_study.toml").read_text()
    f = tmp_path / "s.toml"
    f.write_text(text)
    s = load_study(f)
    assert s.name == "composite_validation" and len(s.cases()) == 30
    f.write_text(text.replace("[axes]", "[axes]\nresolution = [12]"))
    with pytest.raises(StudyError, match=r"\[axes\] has unknown keys \['resolution'\]"):
        load_study(f)
    f.write_text("compute = [")
    with pytest.raises(StudyError, match="not valid TOML"):
        load_study(f)
    with pytest.raises(StudyError, match="does not exist"):
        load_study(tmp_path / "missing.toml")


def test_template_from_a_scene_file():
    d = {"compute": ["KG"], "study": {"scene_file": str(ROOT / "examples" / "composite.toml")},
         "axes": {"seeds": [0, 1]}}
    with pytest.raises(StudyError, match="`only` is chosen by `compute`"):  # the file asks for the full C
        load_study(d)
    d["solve"] = {"rtol": 1e-8}
    cases = load_study(d).cases()
    assert [c.value("seed") for c in cases] == [0, 1] and cases[0].lattice.cells == 24
    assert cases[0].solve.rtol == 1e-8 and cases[0].scene_data()["scene"]["n"] == 30
    d["materials"] = d.pop("solve")
    with pytest.raises(StudyError, match="give the scene template once"):
        load_study(d)


def test_typed_options_match_the_functions_they_feed():
    import lattice
    import solvers

    disc = [p for p in inspect.signature(lattice.discretize).parameters if p != "scene"]
    assert sorted(f.name for f in dataclasses.fields(LatticeOptions)) == sorted(disc)
    hom = [p for p in inspect.signature(solvers.homogenize).parameters if p not in ("model", "only", "progress", "bonds")]
    assert sorted(f.name for f in dataclasses.fields(SolverOptions)) == sorted(hom)
    with pytest.raises(dataclasses.FrozenInstanceError):
        SolverOptions().rtol = 1.0
    gb = LatticeOptions(boundaries={"rule": "min"})
    assert gb.canonical()["boundaries"] == {"threshold": 1.2, "rule": "min", "compensation": "auto", "fill_gaps": None,
                                            "lattice": "auto"}
    assert LatticeOptions(boundaries={"lattice": "rotated"}).canonical()["boundaries"].get("lattice") is None
    # a field added later is in the key only away from its former implicit default (old stores resume)
    assert LatticeOptions(boundaries={"lattice": "global"}).canonical()["boundaries"]["lattice"] == "global"
    # global-lattice keys carry the boundary-line correction (their moduli changed with it); others do not
    assert LatticeOptions(boundaries={"lattice": "global"}).canonical()["boundaries"]["boundary_lines"] == 1
    assert "boundary_lines" not in gb.canonical()["boundaries"]
    assert "boundary_correction" not in SolverOptions().canonical()
    assert SolverOptions(boundary_correction=False).canonical()["boundary_correction"] is False
    with pytest.raises(StudyError, match="`boundary_correction` must be true or false"):
        SolverOptions(boundary_correction="yes")
    assert gb.kwargs()["boundaries"].rule == "min"
    with pytest.raises(StudyError, match=r"\[lattice.boundaries\] has unknown keys \['rules'\]"):
        LatticeOptions(boundaries={"rules": "min"})


def test_study_case_equals_run_composite_case(tmp_path):
    """The registry's KG of a sphere scene is the same computation as run_composite_case."""
    df = run_study(H.tiny_study(phis=(0.2,), compute=("KG", "bounds", "estimates")), tmp_path / "s", progress=False)
    r = df.iloc[0]
    ref = studies.composites.run_composite_case({"phi": 0.2, "n": 8, "seed": 0, "cells": 4, "mc_sweeps": 50})
    for k in ("K_Pa", "G_Pa", "phi_discrete", "particles", "K_hs_lower_Pa", "G_mt_Pa", "K_sc_Pa"):
        assert r[k] == pytest.approx(ref[k], rel=1e-12, abs=0), k
    with pytest.raises(studies.composites.CompositeCaseError, match=r"unknown keys \['sead'\]; valid keys are"):
        studies.composites.run_composite_case({"phi": 0.2, "n": 8, "sead": 0, "cells": 4})


# -- the runner ------------------------------------------------------------------------------------


@pytest.mark.slow
def test_run_twice_computes_each_case_once_and_rows_carry_provenance(tmp_path):
    study, log = _with_counter(tmp_path, seeds=(0, 1))
    df1 = run_study(study, tmp_path / "store", progress=False)
    assert _counts(log) == [0, 1, 2, 3]
    df2 = run_study(study, tmp_path / "store", progress=False)
    assert _counts(log) == [0, 1, 2, 3]  # nothing recomputed
    pd.testing.assert_frame_equal(df1, df2)
    assert (df1.status == "ok").all() and len(df1) == 4
    r = df1.iloc[0]
    assert r.K_reuss_Pa <= r.K_Pa <= r.K_voigt_Pa  # 4 cells: the discrete fraction is off, HS too tight
    for col in ("vcpm_version", "numpy_version", "scipy_version", "numba_version", "numba_threads", "host",
                "wall_s", "peak_rss_MiB", "solver_method", "solver_preconditioner", "solver_iterations",
                "solver_residual", "git_commit"):
        assert col in df1 and df1[col].notna().all(), col
    assert (df1.peak_rss_MiB > 10).all() and (df1.solver_iterations >= 1).all()
    loaded = studies.load(tmp_path / "store")
    assert sorted(loaded.key) == sorted(df1.key)


@pytest.mark.slow
def test_extending_an_axis_runs_only_the_new_cases(tmp_path):
    study, log = _with_counter(tmp_path, phis=(0.1, 0.2))
    run_study(study, tmp_path / "store", progress=False)
    assert _counts(log) == [0, 1]
    study["axes"]["grid"]["scene.volume_fraction"] = [0.1, 0.2, 0.3]
    study["axes"]["seeds"] = [0, 1]
    df = run_study(study, tmp_path / "store", progress=False)
    # new indices: (phi, seed) = (0.1,0)=0 (0.1,1)=1 (0.2,0)=2 (0.2,1)=3 (0.3,0)=4 (0.3,1)=5; 0 and 2 were stored
    assert _counts(log) == [0, 1, 1, 3, 4, 5]
    assert len(df) == 6 and (df.status == "ok").all()
    assert len(studies.load(tmp_path / "store")) == 6


@pytest.mark.slow
def test_a_failing_case_is_recorded_and_the_rest_complete_then_retry(tmp_path):
    marker = tmp_path / "fixed"
    study = H.tiny_study(phis=(0.1, 0.15, 0.2), compute={"KG": {}, "flaky": {"marker": str(marker)},
                                                         "fail_case": {"index": 1}})
    df = run_study(study, tmp_path / "store", progress=False)
    assert list(df.status) == ["failed", "failed", "failed"]  # flaky fails everywhere without the marker
    assert df.error_type[0] == df.error_type[2] == "RuntimeError" and "marker" in df.error_message[0]
    marker.touch()
    df = run_study(study, tmp_path / "store", progress=False)
    assert list(df.status) == ["failed"] * 3  # failures are kept unless retried
    df = run_study(study, tmp_path / "store", retry_failed=True, progress=False)
    assert list(df.status) == ["ok", "failed", "ok"]  # case 1 fails for good
    bad = df.iloc[1]
    assert bad.error_type == "ValueError" and "case 1 cannot be generated" in bad.error_message
    assert bad.error_traceback and "Traceback" in bad.error_traceback
    files = list((tmp_path / "store" / "cases").iterdir())
    assert len(files) == 3  # the retried cases replaced their failure records
    assert df.iloc[0].K_Pa > 0 and df.iloc[0].flaky_ok


@pytest.mark.slow
def test_sigkill_mid_case_then_rerun_equals_an_uninterrupted_run(tmp_path):
    marks = tmp_path / "marks"
    marks.mkdir()
    log = tmp_path / "count.log"
    study = H.tiny_study(phis=(0.1, 0.2), seeds=(0, 1),
                         compute={"KG": {}, "bounds": {}, "count": {"log": str(log)},
                                  "hang": {"marker_dir": str(marks)}})
    sfile = tmp_path / "study.json"
    sfile.write_text(json.dumps(study))
    (marks / "hang").touch()
    code = ("import sys; import tests.studies.study_helpers; from studies.runners import run_study; "
            "run_study(sys.argv[1], sys.argv[2], progress=False)")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", code, str(sfile), str(tmp_path / "store")], cwd=ROOT, env=env)
    t0 = time.time()
    while not (marks / "started").exists():
        assert proc.poll() is None, "the sweep ended before reaching the hanging case"
        assert time.time() - t0 < 120, "the hanging case never started"
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert _counts(log) == [0, 1, 2]  # case 2 was running when killed
    assert len(list((tmp_path / "store" / "cases").glob("*.parquet"))) == 2
    (marks / "hang").unlink()
    df = run_study(sfile, tmp_path / "store", progress=False)
    assert _counts(log) == [0, 1, 2, 2, 3]  # only the killed case and the one after it ran again
    ref = run_study(sfile, tmp_path / "ref", progress=False)
    assert list(df.key) == list(ref.key) and len(set(df.key)) == 4
    pd.testing.assert_frame_equal(df[VALUE_COLUMNS], ref[VALUE_COLUMNS])
    assert len(studies.load(tmp_path / "store")) == 4


# -- every case checked before any case runs (issue 18) ----------------------------------------------

import hypothesis.strategies as hst  # noqa: E402 - grouped with the tests that use them
from hypothesis import given, settings  # noqa: E402

BAD_AXIS_VALUES = [  # (axis path or alias, good value, bad value, what the message says)
    ("scene.volume_fraction", 0.2, 2.0, "`volume_fraction` must be < 0.64"),
    ("scene.volume_fraction", 0.2, 0.0, "`volume_fraction` must be > 0"),
    ("scene.volume_fraction", 0.2, "0.3", "`volume_fraction` must be a number"),
    ("scene.volume_fraction", 0.2, True, "`volume_fraction` must be a number"),
    ("seeds", 0, 0.5, "`seed` must be an integer"),
    ("seeds", 0, -1, "`seed` must be >= 0"),
    ("scene.n", 8, 0, "`n` must be >= 1"),
    ("scene.n", 8, 2.5, "`n` must be an integer"),
    ("scene.mc_sweeps", 50, -1, "`mc_sweeps` must be >= 0"),
    ("scene.dim", 3, 4, "`dim` must be 2 or 3"),
    ("scene.box", 1.0, -1.0, "`box` edges must be finite and > 0"),
    ("scene.polydispersity", 0.1, 1.5, "`polydispersity` (relative std of the radii) must be in [0, 1]"),
    ("materials.sphere.E", 450e9, -1.0, "`E` must be > 0 Pa"),
    ("materials.sphere.nu", 0.17, 0.7, "`nu` must satisfy -1 < nu < 0.5"),
    ("resolutions", 4, 0, "`cells` must be a positive integer"),
    ("lattice.shells", 1, 9, "`shells` must be between 1 and 4 for 'bcc'"),
    ("lattice.check_stability", True, 1, "`check_stability` must be"),
    ("solve.rtol", 1e-6, -1.0, "`rtol` must be a positive number"),
]


def _with_axis(path, values):
    d = H.tiny_study(phis=(0.2,))
    if path in ("seeds", "resolutions"):
        d["axes"][path] = values
    else:
        d["axes"]["grid"][path] = values
    return d


@pytest.mark.parametrize("path, good, bad, text", BAD_AXIS_VALUES, ids=[f"{p}={b!r}" for p, _, b, _ in BAD_AXIS_VALUES])
def test_invalid_axis_values_are_refused_before_any_case_runs_naming_axis_value_and_case(path, good, bad, text,
                                                                                         tmp_path):
    study = _with_axis(path, [good, bad])
    load_study(_with_axis(path, [good]))  # the good value alone is a valid study
    with pytest.raises(StudyError) as info:
        run_study(study, tmp_path / "store", progress=False)
    msg = str(info.value)
    assert msg.startswith(f"axis `{path}`"), msg
    assert f"value {bad!r} in case 1 (" in msg and text in msg, msg
    assert not (tmp_path / "store").exists()  # refused before the store was touched, no case ran


_NOT_NUMBER = hst.one_of(hst.text(max_size=5), hst.booleans(), hst.lists(hst.integers(), max_size=2))
_BAD = {  # axis -> (a valid value, strategy of invalid values)
    "scene.volume_fraction": (0.2, hst.one_of(hst.floats(min_value=0.64), hst.floats(max_value=0.0),
                                               hst.just(float("nan")), hst.text(max_size=5), hst.booleans())),
    "seeds": (0, hst.one_of(hst.integers(max_value=-1), hst.floats().filter(lambda x: not float(x).is_integer()),
                            _NOT_NUMBER)),
    "scene.n": (8, hst.one_of(hst.integers(max_value=0), hst.integers(min_value=100_001), hst.floats(), _NOT_NUMBER)),
    "materials.sphere.E": (450e9, hst.one_of(hst.floats(max_value=0.0), hst.text(max_size=5), hst.booleans())),
    "resolutions": (4, hst.one_of(hst.integers(max_value=0), hst.floats(), _NOT_NUMBER)),
    "solve.rtol": (1e-6, hst.one_of(hst.floats(max_value=0.0), hst.text(max_size=5), hst.booleans())),
}


@pytest.mark.slow
@settings(derandomize=True, max_examples=60, deadline=None)
@given(data=hst.data())
def test_random_corrupt_axis_values_are_refused_up_front_naming_the_axis(data):
    """A random invalid value at a random place of a random axis: one StudyError naming that axis,
    the value and its case; the axis without it is a valid study."""
    path = data.draw(hst.sampled_from(sorted(_BAD)))
    good, bad_values = _BAD[path]
    bad = data.draw(bad_values)
    load_study(_with_axis(path, [good]))
    pos = data.draw(hst.integers(0, 1))
    values = [good]
    values.insert(pos, bad)
    with pytest.raises(StudyError, match=r"^axis `" + path.replace(".", r"\.") + "`") as info:
        load_study(_with_axis(path, values))
    assert f"value {bad!r} in case {pos} (" in str(info.value)


def test_values_only_generation_can_refuse_still_fail_the_case_not_the_study(tmp_path):
    """A polycrystal's hard core below the densest packing but unreachable is found by generating it:
    the study is valid, the case is recorded as failed. (Above the densest packing it is refused.)"""
    poly = {"compute": ["bounds"], "study": {"name": "p"},
            "materials": {"cu": {"type": "cubic", "C11": 168.4e9, "C12": 121.4e9, "C44": 75.4e9}},
            "scene": {"type": "polycrystal", "n_grains": 4, "crystal": "cu"},
            "lattice": {"cells": 4}, "axes": {"grid": {"scene.hard_core": [0.3, 0.8]}}}
    with pytest.raises(StudyError, match=r"axis `scene.hard_core` value 0.8 in case 1 .*`hard_core` must be < 0.74"):
        load_study(poly)
    s = load_study({**poly, "axes": {"grid": {"scene.hard_core": [0.2]}}})
    assert len(s.cases()) == 1


def test_a_scene_file_given_as_a_study_says_so(tmp_path, capsys):
    from studies.cli import main

    for name in ("composite.toml", "laminate.toml", "strength.toml"):
        with pytest.raises(StudyError, match=r"is a scene file .*`vcpm homogenize FILE` and `vcpm strength FILE` "
                                             r"run scene files; `vcpm sweep` needs a study file"):
            load_study(ROOT / "examples" / name)
    code = main(["sweep", str(ROOT / "examples" / "composite.toml"), "--store", str(tmp_path / "st")])
    proc = subprocess.CompletedProcess([], code, *capsys.readouterr())
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "is a scene file" in proc.stderr, proc.stderr
    assert "[solve] only" not in proc.stderr and "`only`" not in proc.stderr
    assert not (tmp_path / "st").exists()


@pytest.mark.parametrize("kw, match", [
    ({"connect_timeout": -1}, "`connect_timeout` must be a positive number of seconds; got -1"),
    ({"connect_timeout": float("nan")}, "`connect_timeout` must be a positive number of seconds; got nan"),
    ({"connect_timeout": "10"}, "`connect_timeout` must be a positive number of seconds; got '10'"),
    ({"workers": 0}, "`workers` must be a positive integer; got 0"),
    ({"workers": True}, "`workers` must be a positive integer; got True"),
    ({"workers": 2, "scheduler": "tcp://x:1"}, "give at most one of"),
    ({"scheduler": 8786}, "`scheduler` must be an address"),
])
def test_runner_options_are_refused_before_the_store_is_touched(kw, match, tmp_path):
    with pytest.raises(StudyError, match=match):
        run_study(H.tiny_study(phis=(0.1,)), tmp_path / "st", progress=False, **kw)
    assert not (tmp_path / "st").exists()


@pytest.mark.parametrize("args, text", [
    (["--connect-timeout", "-1"], "argument --connect-timeout: must be a positive number of seconds; got '-1'"),
    (["--connect-timeout", "nan"], "argument --connect-timeout: must be a positive number of seconds; got 'nan'"),
    (["--connect-timeout", "soon"], "argument --connect-timeout: must be a positive number of seconds; got 'soon'"),
    (["--workers", "0"], "argument --workers: must be a positive integer; got '0'"),
    (["--workers", "1.5"], "argument --workers: must be a positive integer; got '1.5'"),
])
def test_number_options_of_sweep_get_accurate_messages(args, text, tmp_path, capsys):
    from studies.cli import main

    f = tmp_path / "study.json"
    f.write_text(json.dumps(H.tiny_study(phis=(0.1,))))
    assert main(["sweep", str(f), "--store", str(tmp_path / "st"), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and text in err[0] and "could not convert" not in err[0], err
    assert not (tmp_path / "st").exists()


# -- unstorable results are failed cases (issue 18) -------------------------------------------------


@pytest.mark.parametrize("kind, text", [
    ("dict", "store column `bad_value` must be a number, bool, str, None or a numpy array; got dict"),
    ("list", "got list"),
    ("complex", "must be a real scalar; got complex (1+2j)"),
    ("object", "got an array of dtype object"),
])
def test_an_unstorable_result_is_a_failed_case_and_the_sweep_goes_on(kind, text, tmp_path):
    study = H.tiny_study(phis=(0.1, 0.2), compute={"KG": {}, "unstorable": {"index": 0, "kind": kind}})
    df = run_study(study, tmp_path / "store", progress=False)
    assert list(df.status) == ["failed", "ok"] and df.bad_value[1] == 1.0
    assert df.error_type[0] == "TypeError"
    assert df.error_message[0].startswith("computation 'unstorable' returned an unstorable value: ")
    assert text in df.error_message[0]
    assert len(list((tmp_path / "store" / "cases").glob("*.parquet"))) == 2


def test_a_result_named_like_a_runner_column_is_a_failed_case(tmp_path):
    from studies.computations import register_computation

    register_computation("shadows_wall", lambda ctx: {"wall_s": 0.0}, replace=True)
    df = run_study(H.tiny_study(phis=(0.1,), compute=("shadows_wall",)), tmp_path / "store", progress=False)
    assert df.status[0] == "failed" and "returns ['wall_s'], column(s) the runner writes itself" in df.error_message[0]
    assert df.wall_s[0] > 0  # the runner's own value


@pytest.mark.slow
def test_kg_and_c_records_carry_the_bounds_check_columns_of_homogenization_info(tmp_path, monkeypatch):
    """`bounds_violation` / `bounds_excess` come from `Homogenization.info` ('' and 0.0 when absent)."""
    import solvers

    df = run_study(H.tiny_study(phis=(0.1,), compute=("KG",)), tmp_path / "a", progress=False)
    # 8 spheres at 4 cells: G below its HS lower bound (the resolution's error), reported with the amount
    assert "below HS lower" in df.bounds_violation[0] and df.bounds_excess[0] > 0.01
    real = solvers.homogenize

    def flagged(model, **kw):
        h = real(model, **kw)
        h.info.update(bounds_violation="G_hs_upper", bounds_excess=0.012)
        return h

    monkeypatch.setattr(solvers, "homogenize", flagged)
    for comp in ("KG", "C"):
        df = run_study(H.tiny_study(phis=(0.1,), compute=(comp,)), tmp_path / comp, progress=False)
        assert df.bounds_violation[0] == "G_hs_upper" and df.bounds_excess[0] == 0.012, comp


@pytest.mark.slow
def test_an_axis_named_like_a_result_keeps_its_values(tmp_path):
    """Issue 18 (left by the store fix): an axis on `materials.sphere.nu` was the column `nu`, which
    KG's computed Poisson's ratio then replaced. Such an axis is named by its path; a custom result
    that still changes an axis column fails its case."""
    from studies.computations import register_computation

    study = H.tiny_study(phis=(0.2,), compute=("KG",))
    study["axes"]["grid"] = {"materials.sphere.nu": [0.17, 0.25]}
    df = run_study(study, tmp_path / "a", progress=False)
    assert list(df["materials.sphere.nu"]) == [0.17, 0.25] and (df.status == "ok").all()
    assert np.all(np.abs(df["nu"] - 0.25) < 0.1) and df["nu"].nunique() == 2  # the effective ratio, per case
    register_computation("moves_axis", lambda ctx: {"volume_fraction": 0.5}, replace=True)
    register_computation("repeats_axis", lambda ctx: {"volume_fraction": ctx.case.value("volume_fraction")},
                         replace=True)
    df = run_study(H.tiny_study(phis=(0.2,), compute=("moves_axis",)), tmp_path / "b", progress=False)
    assert df.status[0] == "failed" and "the column(s) of an axis, with another value" in df.error_message[0]
    df = run_study(H.tiny_study(phis=(0.2,), compute=("repeats_axis",)), tmp_path / "c", progress=False)
    assert df.status[0] == "ok" and df.volume_fraction[0] == 0.2
