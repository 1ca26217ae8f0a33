"""Scene files and studies of microstructure files: ``[scene] type = "file"`` (``rve.read_microstructure``).

The files are written in each test by the writers of ``rve.io``. Physics: a file scene of a Cu
polycrystal homogenized through ``vcpm homogenize`` gives the exact K of a cubic aggregate (any
orientations, K = (C11 + 2 C12) / 3), and a study swept over the lattice cells of a file scene
reads the file's grains; an edited file is a new case of the study (its content is in the key).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import rve
from studies.cli import main
from studies.runners import run_study
from studies.scenefile import SceneFileError, input_files, read_scene_file
from studies.spec import StudyError, load_study

from .scenefiles import write_scene

CU, AL = rve.material("Cu"), rve.material("Al")
K_CU = (CU.C11 + 2 * CU.C12) / 3


def three_grains(angles=None):
    """Three slab grains of Cu on a 6 x 6 x 6 image of 1 um voxels."""
    img = np.zeros((6, 6, 6), dtype=int)
    img[2:4], img[4:] = 1, 2
    ang = np.array([[0.1, 0.2, 0.3], [1.0, 0.5, 2.0], [2.5, 1.2, 0.4]]) if angles is None else angles
    return rve.polycrystal_from_labels(img, ang, CU, voxel_size=1e-6)


def scene_data(scene: dict, cells: int = 5) -> dict:
    return {"materials": {"cu": "Cu", "al": "Al"}, "scene": {"type": "file", **scene},
            "lattice": {"structure": "bcc", "cells": cells}, "solve": {"only": "KG"}}


@pytest.mark.parametrize("fmt", ["toml", "json"])
def test_a_dream3d_file_scene_reads_the_file_relative_to_the_scene_file(tmp_path, monkeypatch, fmt):
    p = three_grains()
    (tmp_path / "data").mkdir()
    rve.write_dream3d(p, tmp_path / "data" / "cu.dream3d")
    path = write_scene(tmp_path, scene_data({"path": "data/cu.dream3d", "crystal": "cu"}), fmt=fmt)
    monkeypatch.chdir(tmp_path / "data")  # not the scene file's directory
    f = read_scene_file(path)
    assert np.array_equal(f.scene.labels, p.labels) and np.abs(f.scene.rotations - p.rotations).max() <= 1e-12
    assert f.scene.crystal is f.materials["cu"] and f.lattice == {"structure": "bcc", "cells": 5}
    assert input_files(path) == (tmp_path / "data" / "cu.dream3d",)


def test_format_overrides_the_suffix_and_reader_options_pass_through(tmp_path):
    p = three_grains()
    rve.write_dream3d(p, tmp_path / "cu.h5")  # .h5 would be read as an EBSD map
    f = read_scene_file(write_scene(tmp_path, scene_data({"path": "cu.h5", "format": "dream3d", "crystal": "cu",
                                                         "length_scale": 1e-3, "disconnected": "raise"})))
    assert np.allclose(f.scene.box, 1e-3 * p.box, rtol=1e-12, atol=0)


def test_crystals_per_phase_and_damask_files_with_their_own_constants(tmp_path):
    img = np.zeros((4, 2, 2), dtype=int)
    img[2:] = 1
    two = rve.polycrystal_from_labels(img, [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]], [CU, AL], phases=[0, 1])
    rve.write_dream3d(two, tmp_path / "two.dream3d")
    f = read_scene_file(write_scene(tmp_path, scene_data({"path": "two.dream3d", "crystal": {"1": "cu", "2": "al"}})))
    assert f.scene.crystal is None and [ph.material for ph in f.scene.phases] == [f.materials["cu"], f.materials["al"]]
    rve.write_damask(three_grains(), tmp_path / "dmk")
    g = read_scene_file(write_scene(tmp_path, scene_data({"path": "dmk/geometry.vti"}), name="damask"))
    assert g.scene.crystal.stiffness_for(3) == pytest.approx(CU.stiffness_for(3), rel=1e-15)  # from material.yaml
    assert {p.name for p in input_files(tmp_path / "damask.toml")} == {"geometry.vti", "material.yaml"}


@pytest.mark.parametrize(("scene", "match"), [
    ({"path": "cu.dream3d", "crystal": "cu", "lenght_scale": 1.0},
     r"\[scene\] \(file, dream3d\): unknown key `lenght_scale`\. Did you mean `length_scale`\?"),
    ({"path": "cu.dream3d", "crystal": "cu", "layers": 2}, r"unknown key `layers`"),  # an EBSD option
    ({"path": "cu.dream3d"}, r"needs the key `crystal`"),
    ({"crystal": "cu"}, r"needs the key `path`"),
    ({"path": "cu.xyz", "crystal": "cu"}, r"the suffix of `path` 'cu.xyz' names no format; give `format`"),
    ({"path": "cu.dream3d", "format": "dream3", "crystal": "cu"}, r"Did you mean 'dream3d'\?"),
    ({"path": "cu.dream3d", "crystal": "iron"}, r"`crystal` names material 'iron'"),
    ({"path": "cu.dream3d", "crystal": {"one": "cu"}}, r"`crystal` keys are the file's integer phase ids"),
    ({"path": "cu.dream3d", "crystal": "cu", "dim": 4}, r"\[scene\] \(file, dream3d\): `dim` must be 2 or 3"),
    ({"path": "cu.dream3d", "crystal": "cu", "length_scale": -1.0}, r"`length_scale` must be > 0; got -1.0"),
    ({"path": "cu.dream3d", "crystal": "cu", "disconnected": "merge"}, r"`disconnected` must be one of 'split'"),
    ({"path": "cu.dream3d", "crystal": "cu", "angle_unit": "grad"}, r"`angle_unit` must be one of 'rad', 'deg'"),
])
def test_bad_file_scenes_are_one_line_naming_the_key(tmp_path, scene, match):
    rve.write_dream3d(three_grains(), tmp_path / "cu.dream3d")
    with pytest.raises(SceneFileError, match=match) as exc:
        read_scene_file(write_scene(tmp_path, scene_data(scene)))
    assert "\n" not in str(exc.value) and "scene.toml" in str(exc.value)


def test_a_missing_file_is_one_line_naming_it_before_any_reading(tmp_path):
    with pytest.raises(SceneFileError) as exc:
        read_scene_file(write_scene(tmp_path, scene_data({"path": "gone.dream3d", "crystal": "cu"})))
    msg = str(exc.value)
    assert "\n" not in msg and "`path` file" in msg and str(tmp_path / "gone.dream3d") in msg
    rve.write_damask(three_grains(), tmp_path / "dmk")
    (tmp_path / "dmk" / "material.yaml").unlink()
    with pytest.raises(SceneFileError, match=r"DAMASK material configuration .*dmk/material.yaml' does not exist"):
        read_scene_file(write_scene(tmp_path, scene_data({"path": "dmk/geometry.vti"})))
    study = {"compute": ["KG"], **scene_data({"path": "gone.dream3d", "crystal": "cu"}), "axes": {}}
    study["solve"] = {}
    with pytest.raises(StudyError, match=r"case 0 \(\): \[scene\] \(file\): `path` file .*gone.dream3d' does not "
                                         r"exist"):
        load_study(study)


@pytest.mark.slow
def test_vcpm_homogenize_on_a_file_scene_gives_the_exact_cubic_K(tmp_path, capsys):
    rve.write_dream3d(three_grains(), tmp_path / "cu.dream3d")
    path = write_scene(tmp_path, scene_data({"path": "cu.dream3d", "crystal": "cu"}))
    assert main(["homogenize", str(path), "-o", str(tmp_path / "out.json")]) == 0
    rec = json.loads((tmp_path / "out.json").read_text())
    assert rec["scene_type"] == "labelpolycrystal"
    # the global lattice's hydrostatic balance makes K exact to its Newton tolerance (1e-4)
    assert abs(rec["K_Pa"] - K_CU) <= 1e-4 * K_CU, rec["K_Pa"]


def _study(tmp_path, cells=(5,)):
    data = {"compute": ["KG"], "study": {"name": "file_scene"}, **scene_data({"path": "cu.dream3d", "crystal": "cu"}),
            "axes": {"resolutions": list(cells)}}
    data["solve"], data["lattice"] = {}, {"structure": "bcc"}
    (tmp_path / "study.json").write_text(json.dumps(data))
    return tmp_path / "study.json"


def test_the_case_key_holds_the_content_of_the_file(tmp_path):
    rve.write_dream3d(three_grains(), tmp_path / "cu.dream3d")
    keys = [c.key for c in load_study(_study(tmp_path, cells=(5, 6))).cases()]
    assert len(set(keys)) == 2 and keys == [c.key for c in load_study(_study(tmp_path, cells=(5, 6))).cases()]
    assert load_study(_study(tmp_path)).cases()[0].params()["inputs"]["cu.dream3d"]  # a SHA-256
    rve.write_dream3d(three_grains(np.zeros((3, 3))), tmp_path / "cu.dream3d", overwrite=True)
    assert [c.key for c in load_study(_study(tmp_path, cells=(5, 6))).cases()][0] not in keys


def test_a_scene_file_template_elsewhere_reads_its_file_relative_to_itself(tmp_path):
    (tmp_path / "scenes").mkdir()
    rve.write_dream3d(three_grains(), tmp_path / "scenes" / "cu.dream3d")
    write_scene(tmp_path / "scenes", scene_data({"path": "cu.dream3d", "crystal": "cu"}))
    study = {"compute": ["KG"], "study": {"scene_file": "scenes/scene.toml"}, "solve": {},
             "axes": {"resolutions": [5]}}
    (tmp_path / "study.json").write_text(json.dumps(study))
    s = load_study(tmp_path / "study.json")
    assert s.cases()[0].scene_data()["scene"]["path"] == "scenes/cu.dream3d"


@pytest.mark.slow
def test_a_study_sweeps_the_cells_of_a_file_scene_and_recomputes_an_edited_file(tmp_path):
    rve.write_dream3d(three_grains(), tmp_path / "cu.dream3d")
    store = tmp_path / "store"
    df = run_study(_study(tmp_path, cells=(5, 6)), store, progress=False)
    assert list(df["cells"]) == [5, 6] and np.allclose(df["K_Pa"], K_CU, rtol=1e-4, atol=0)
    rve.write_dream3d(three_grains(np.zeros((3, 3))), tmp_path / "cu.dream3d", overwrite=True)  # one orientation
    again = run_study(_study(tmp_path, cells=(5,)), store, progress=False)
    assert not np.allclose(again["G_Pa"], df["G_Pa"][:1], rtol=1e-6, atol=0)  # not served from the old result
    assert np.allclose(again["K_Pa"], K_CU, rtol=1e-4, atol=0)


def test_a_file_scene_is_a_polycrystal_for_the_strength_section(tmp_path):
    rve.write_dream3d(three_grains(), tmp_path / "cu.dream3d")
    data = scene_data({"path": "cu.dream3d", "crystal": "cu"})
    data["strength"] = {"grain_boundary": 1e-4, "materials": {"cu": {"alpha": 5e-4}}}
    f = read_scene_file(write_scene(tmp_path, data))
    assert f.strength is not None and f.scene.n_grains == 3


def test_a_study_checks_the_reader_options_of_every_case_before_reading_the_file(tmp_path):
    rve.write_dream3d(three_grains(), tmp_path / "cu.dream3d")
    data = json.loads(_study(tmp_path).read_text())
    data["axes"]["grid"] = {"scene.length_scale": [1e-6, 0.0]}
    (tmp_path / "study.json").write_text(json.dumps(data))
    with pytest.raises(StudyError, match=r"axis `scene.length_scale` value 0.0 in case 1 .*`length_scale` must be > 0"):
        load_study(tmp_path / "study.json")


def test_a_study_sweeps_microstructure_files(tmp_path):
    rve.write_dream3d(three_grains(), tmp_path / "cu.dream3d")
    rve.write_dream3d(three_grains(np.zeros((3, 3))), tmp_path / "flat.dream3d")
    data = json.loads(_study(tmp_path).read_text())
    data["axes"]["grid"] = {"scene.path": ["cu.dream3d", "flat.dream3d"]}
    (tmp_path / "study.json").write_text(json.dumps(data))
    cases = load_study(tmp_path / "study.json").cases()
    assert [c.value("path") for c in cases] == ["cu.dream3d", "flat.dream3d"]
    assert [list(dict(c.inputs)) for c in cases] == [["cu.dream3d"], ["flat.dream3d"]]
