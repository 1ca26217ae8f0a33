"""Ellipsoid scenes from scene files and studies: aspect ratio and orientation tensor as keys and axes."""

from __future__ import annotations

import numpy as np
import pytest

from rve.ellipsoids import Ellipsoids
from studies.runners import run_study
from studies.scenefile import SceneFileError, read_scene_data
from studies.spec import load_study

MATERIALS = {"matrix": {"type": "isotropic", "E": 70e9, "nu": 0.3}, "fibre": {"type": "isotropic", "E": 450e9,
                                                                             "nu": 0.17}}
SCENE = {"type": "ellipsoids", "volume_fraction": 0.1, "n": 30, "aspect_ratio": 3.0, "matrix": "matrix",
         "inclusion": "fibre", "orientation": [[0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.0]], "seed": 1}


def test_scene_file_builds_the_ellipsoid_scene():
    sf = read_scene_data({"materials": MATERIALS, "scene": SCENE})
    s = sf.scene
    assert isinstance(s, Ellipsoids)
    assert s.aspect_ratio == pytest.approx(3.0, rel=1e-12)
    assert np.abs(s.orientation_tensor - np.diag([0.5, 0.5, 0.0])).max() < 1e-11
    assert s.volume_fraction == pytest.approx(0.1, rel=1e-12)


@pytest.mark.parametrize("change, match", [
    ({"aspect": 3.0}, "unknown key `aspect`. Did you mean `aspect_ratio`"),
    ({"orientation": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}, "trace 1"),
    ({"inclusion": "fiber"}, "Did you mean 'fibre'"),
    ({"shape": "rod"}, "shape"),
])
def test_scene_file_refusals_name_the_key(change, match):
    with pytest.raises(SceneFileError, match=match):
        read_scene_data({"materials": MATERIALS, "scene": SCENE | change})


@pytest.mark.slow
def test_study_sweeps_the_aspect_ratio(tmp_path):
    study = {"study": {"name": "fibres"}, "compute": ["bounds"], "materials": MATERIALS,
             "scene": SCENE | {"orientation": "aligned"}, "lattice": {"structure": "bcc", "cells": 4},
             "axes": {"grid": {"scene.aspect_ratio": [1.0, 4.0]}}}
    cases = load_study(study).cases()
    assert [c.scene_data()["scene"]["aspect_ratio"] for c in cases] == [1.0, 4.0]
    df = run_study(study, tmp_path / "store", progress=False)
    assert len(df) == 2
