"""Strength studies, the [strength] scene-file section, the CLI, VTK export and renderings."""

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import rve
from lattice.failure import CriticalStretch, TensileStrength
from studies.strength import demo, plot_curve, run_strength_case, summarize
from studies.strengthfile import StrengthFileError, strength_from_dict

ROOT = Path(__file__).resolve().parents[2]
MATS = {"matrix": rve.Isotropic(E=70e9, nu=0.3), "sphere": rve.Isotropic(E=450e9, nu=0.17)}

SCENE = """
[materials]  # Table 4.5.1 from the library (the same as MATS)
matrix = "composite_matrix"
sphere = "composite_particle"

[scene]
type = "spheres"
volume_fraction = 0.3
n = 5
dim = 2
box = 1e-3
matrix = "matrix"
inclusion = "sphere"
seed = 0

[lattice]
structure = "hex"
cells = 12

[strength]
interface = "harmonic"
direction = [1, 0]

[strength.materials]
matrix = { alpha = 4e-4 }
sphere = { sigma_t = 400e6 }
"""


def test_strength_section_parses_and_maps_materials_to_phases():
    data = {"strength": {"interface": 5e-4, "load": "shear", "plane": [3, 1], "rtol": 1e-9,
                         "materials": {"matrix": {"alpha": 4e-4}, "sphere": {"sigma_t": 4e8, "direction": [0, 1, 0]}},
                         "disorder": {"weibull": 5.0, "seed": 2}}}
    spec = strength_from_dict(data, MATS)
    assert spec.settings.rtol == 1e-9 and spec.load == "shear" and spec.plane == (1, 3)
    assert spec.path(3).describe() == "shear gamma_13"
    scene = rve.spheres(0.2, n=8, matrix=MATS["matrix"], inclusion=MATS["sphere"], seed=0)
    c = spec.criteria_for(scene)
    assert c.phases[0] == CriticalStretch(4e-4)
    assert isinstance(c.phases[1], TensileStrength) and c.phases[1].direction == (0.0, 1.0, 0.0)
    assert c.interface == CriticalStretch(5e-4) and c.grain_boundary is None
    assert c.disorder.seed == 2


def test_grain_boundary_criterion_of_a_polycrystal():
    W = rve.Cubic(C11=522.4e9, C12=204.4e9, C44=160.6e9)
    spec = strength_from_dict({"strength": {"grain_boundary": 1e-4, "materials": {"w": {"alpha": 5e-4}}}}, {"w": W})
    c = spec.criteria_for(rve.polycrystal(3, W, seed=1, dim=2))
    assert c.grain_boundary == CriticalStretch(1e-4) and c.phases[0] == CriticalStretch(5e-4)


@pytest.mark.parametrize("bad,match", [
    ({"materials": {"matrix": {"alpha": 4e-4}}, "colour": 1}, "unknown key"),
    ({"materials": {"matrix": {"alpha": 4e-4, "beta": 1}}}, "Valid keys"),
    ({"materials": {"matrix": {"alpha": 4e-4, "force": 1.0}}}, "exactly one"),
    ({"materials": {"rubber": {"alpha": 4e-4}}}, "not in"),
    ({"materials": {"matrix": {"force": 1.0}}}, "measure"),
    ({"materials": {"matrix": {"alpha": 4e-4}}, "interface": "geometric"}, "interface"),
    ({"materials": {"matrix": {"alpha": 4e-4}}, "disorder": {"weibull": 3.0}}, "seed"),
    ({"materials": {"matrix": {"alpha": 4e-4}}, "load": "torsion"}, "load"),
    ({"materials": {"matrix": {"alpha": 4e-4}}, "rtol": 2.0}, "rtol"),
    ({"materials": {}}, "one entry"),
    # strict types: a string is not a bool, a bool is not a number, null is refused
    ({"materials": {"matrix": {"alpha": 4e-4}}, "compression": "false"}, "`compression` must be true or false"),
    ({"materials": {"matrix": {"alpha": 4e-4}}, "max_load": True}, "`max_load` must be a positive finite number"),
    ({"materials": {"matrix": {"alpha": 4e-4}}, "rtol": "1e-8"}, "`rtol` must be a finite number"),
    ({"materials": {"matrix": {"alpha": 4e-4}}, "grain_boundary": None}, "`grain_boundary` is null"),
    ({"materials": {"matrix": {"alpha": [4e-4, True]}}}, "`alpha` must be a list"),
    ({"materials": {"matrix": {"sigma_t": 4e8, "direction": ["1", 0, 0]}}}, "`direction` must be a list of 2 or 3"),
    ({"materials": {"matrix": {"alpha": 4e-4}}, "disorder": {"weibull": 3.0, "seed": -1}}, "`seed` must be"),
    # keys that the load would ignore
    ({"materials": {"matrix": {"alpha": 4e-4}}, "load": "shear", "direction": [0, 1, 0]}, "`direction` applies only"),
    ({"materials": {"matrix": {"alpha": 4e-4}}, "load": "hydrostatic", "direction": [1, 0, 0]}, "not to 'hydrostatic'"),
    ({"materials": {"matrix": {"alpha": 4e-4}}, "plane": [1, 3]}, "`plane` applies only to the 'shear'"),
    ({"materials": {"matrix": {"alpha": 4e-4}}, "load": "shear", "compression": True}, "`compression` applies only"),
    ({"materials": {"matrix": {"alpha": 4e-4}}, "load": "shear", "plane": [2, 2]}, "`plane` must be two different"),
    ({"materials": {"matrix": {"alpha": 4e-4, "direction": [1, 0, 0]}}}, "goes with `sigma_t` only"),
    ({"materials": {"matrix": {"alpha": 4e-4}}, "method": "direct", "rtol": 1e-9}, "`rtol` sets the CG solver"),
])
def test_strength_section_refuses_bad_input(bad, match):
    with pytest.raises(StrengthFileError, match=match):
        strength_from_dict({"strength": bad}, MATS)


@pytest.mark.parametrize("scene,strength,match", [
    ({"type": "spheres"}, {"grain_boundary": 1e-4}, "`grain_boundary` applies to polycrystals only"),
    ({"type": "laminate"}, {"grain_boundary": 1e-4}, "a laminate scene has no grain boundaries"),
    ({"type": "homogeneous"}, {"interface": "harmonic"}, "a homogeneous scene has none"),
    ({"type": "polycrystal"}, {"interface": 2e-4, "grain_boundary": 1e-4}, "`interface` would be ignored"),
    ({"type": "spheres", "dim": 2}, {"direction": [1, 0, 0]}, "must have 2 entries for this 2D scene"),
    ({"type": "spheres", "dim": 2}, {"load": "shear", "plane": [1, 3]}, "must be [1, 2] for a 2D scene"),
])
def test_keys_that_the_scene_would_ignore_are_refused(scene, strength, match):
    data = {"scene": scene, "strength": {"materials": {"matrix": {"alpha": 4e-4}}, **strength}}
    with pytest.raises(StrengthFileError, match=re.escape(match)):
        strength_from_dict(data, MATS)


def test_scenes_built_elsewhere_are_checked_by_criteria_for():
    spec = strength_from_dict({"strength": {"grain_boundary": 1e-4, "materials": {"matrix": {"alpha": 4e-4}}}}, MATS)
    with pytest.raises(StrengthFileError, match="applies to polycrystals only"):
        spec.criteria_for(rve.homogeneous(MATS["matrix"]))


def test_command_line_overrides_follow_the_same_rules():
    spec = strength_from_dict({"strength": {"direction": [0, 1, 0], "materials": {"matrix": {"alpha": 4e-4}}}}, MATS)
    assert spec.override(direction=[0, 0, 1]).path(3).info["direction"] == [0.0, 0.0, 1.0]
    with pytest.raises(StrengthFileError, match=re.escape("[strength] `direction` applies only to the 'uniaxial-stress' "
                                                          "and 'uniaxial-strain' loads, not to 'shear' (from `--load`)")):
        spec.override(load="shear")
    with pytest.raises(StrengthFileError, match="`--plane` applies only"):
        spec.override(plane=(1, 3))
    plain = strength_from_dict({"strength": {"materials": {"matrix": {"alpha": 4e-4}}}}, MATS)
    assert plain.override(load="shear", plane=[3, 2]).path(3).describe() == "shear gamma_23"
    assert plain.override(max_events=7).settings.max_events == 7
    with pytest.raises(StrengthFileError, match="`--max-events`"):
        plain.override(max_events=0)


def test_missing_material_entry_is_reported():
    spec = strength_from_dict({"strength": {"materials": {"matrix": {"alpha": 4e-4}}}}, MATS)
    scene = rve.spheres(0.2, n=8, matrix=MATS["matrix"], inclusion=MATS["sphere"], seed=0)
    with pytest.raises(StrengthFileError, match="no entry"):
        spec.criteria_for(scene)


def _main(argv, capsys) -> subprocess.CompletedProcess:
    from studies.cli import main

    capsys.readouterr()
    code = main(argv)
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(argv, code, out, err)


@pytest.mark.slow
def test_cli_writes_curve_figure_vtk_and_png(tmp_path, capsys):
    scene = tmp_path / "comp.toml"
    scene.write_text(SCENE)
    out = tmp_path / "curve.csv"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "studies.cli", "strength", str(scene), "-o", str(out), "--figure",
           str(tmp_path / "curve.png"), "--vtk", str(tmp_path / "crack.vtp"), "--png", str(tmp_path / "crack.png")]
    p = subprocess.run(cmd, env=env, cwd=ROOT, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert "strength (peak stress)" in p.stdout
    curve = pd.read_csv(out)
    assert {"strain", "stress", "stage", "broken_total", "dissipated_energy"} <= set(curve.columns)
    for f in ("curve.png", "crack.vtp", "crack.png"):
        assert (tmp_path / f).stat().st_size > 1000
    import pyvista as pv

    mesh = pv.read(str(tmp_path / "crack.vtp"))
    assert mesh.n_lines == int(curve.broken_total.iloc[-1])
    assert mesh.point_data["damage"].max() > 0
    # the finished run removed its checkpoint; outputs are not overwritten without --force
    assert not (tmp_path / "curve.csv.ckpt.npz").exists()
    # the refusals, through `main` in this process (the entry point above, a fresh interpreter, is the same code)
    p2 = _main(cmd[3:7] + ["--resume"], capsys)
    assert p2.returncode == 2 and p2.stderr.count("\n") == 1 and "exists" in p2.stderr, p2.stderr
    p3 = _main(cmd[3:7] + ["--resume", "--force"], capsys)
    assert p3.returncode == 2 and "no checkpoint" in p3.stderr, p3.stderr
    bad = _main(["strength", str(scene), "-o", str(tmp_path / "x.txt")], capsys)
    assert bad.returncode == 2 and ".csv" in bad.stderr and bad.stderr.count("\n") == 1, bad.stderr


@pytest.mark.slow
def test_run_strength_case_and_summary():
    rows = [run_strength_case({"scene": "composite", "dim": 2, "cells": 12, "phi": 0.3, "n": 5, "seed": s,
                               "rule": "arithmetic"}) for s in (0, 1)]
    df = pd.DataFrame([{**r, "seed": s} for s, r in zip((0, 1), rows)])
    assert np.all(df.strength_Pa > 0) and np.all(df.broken > 0)
    assert np.all(df.first_break_Pa <= df.strength_Pa)
    s = summarize(df.assign(phi=0.3), "phi")
    assert s.strength_Pa_count.iloc[0] == 2


@pytest.mark.slow
def test_demo_and_plot(tmp_path):
    text = demo(cells=10)
    assert "strength (peak stress)" in text
    import lattice
    from solvers import fracture, loading

    scene = rve.homogeneous(MATS["matrix"], dim=2)
    m = lattice.discretize(scene, "square", cells=2)
    r = fracture.run(m, lattice.FailureCriteria(TensileStrength(50e6)), loading.uniaxial_stress([1, 0], 2),
                     materials=scene)
    plot_curve(r, tmp_path / "c.png")
    assert (tmp_path / "c.png").stat().st_size > 1000


def test_crack_arrays_draw_periodic_bonds_to_the_image():
    import lattice
    from solvers import fracture, loading
    from solvers.io import crack_arrays

    scene = rve.homogeneous(MATS["matrix"], dim=2, box=1e-3)
    m = lattice.discretize(scene, "hex", cells=3)
    r = fracture.run(m, lattice.FailureCriteria(TensileStrength(50e6)), loading.uniaxial_stress([1, 0], 2),
                     materials=scene, settings=fracture.FractureSettings(max_events=1))
    a = crack_arrays(m, r)
    b = r.broken.bond.to_numpy()
    assert len(a["lines"]) == len(b)
    seg = a["points"][a["lines"][:, 1], :2] - a["points"][a["lines"][:, 0], :2]
    assert np.allclose(seg, m.vectors[b])  # every segment is the bond vector, across the box too
    assert np.any(np.any(m.shifts[b] != 0, axis=1)) and a["image"].sum() > 0
    assert np.allclose(a["damage"][: m.n_particles], r.damage) and r.damage.max() > 0


def test_strength_case_parameters_are_typed_and_typos_refused():
    from studies.strength import StrengthCase, StrengthCaseError

    with pytest.raises(StrengthCaseError, match=r"unknown keys \['alpha_matrx'\]"):
        run_strength_case({"scene": "composite", "alpha_matrx": 3e-4})
    with pytest.raises(StrengthCaseError, match="`scene` must be one of"):
        StrengthCase(scene="laminate")
    assert StrengthCase.from_dict({"phi": 0.2}).phi == 0.2
