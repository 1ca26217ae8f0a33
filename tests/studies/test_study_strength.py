"""Strength in studies: the [strength] section of a study template, the 'strength' computation,
the store's curves and the report's strength section."""

import html.parser

import numpy as np
import pytest

import studies
from studies.runners import run_study
from studies.spec import Study, StudyError

TEMPLATE = {
    "compute": ["strength"],
    "study": {"name": "strength_small"},
    "materials": {"matrix": {"type": "isotropic", "E": 70e9, "nu": 0.3},
                  "sphere": {"type": "isotropic", "E": 450e9, "nu": 0.17}},
    "scene": {"type": "spheres", "dim": 2, "volume_fraction": 0.3, "n": 5, "matrix": "matrix",
              "inclusion": "sphere"},
    "lattice": {"structure": "hex", "cells": 12},
    "strength": {"interface": "arithmetic", "direction": [1, 0],
                 "materials": {"matrix": {"alpha": 4e-4}, "sphere": {"alpha": 8e-4}}},
    "axes": {"grid": {"strength.materials.matrix.alpha": [3e-4, 4e-4]}, "seeds": [0, 1]},
}


@pytest.mark.slow
def test_strength_study_runs_stores_curves_and_reports(tmp_path):
    df = run_study(TEMPLATE, tmp_path / "st", progress=False)
    ok = df[df.status == "ok"]
    assert len(ok) == 4 and (ok.strength_Pa > 0).all()
    assert all(isinstance(c, np.ndarray) and c.size > 2 for c in ok.curve_stress_Pa)
    # a weaker matrix gives a weaker composite, seed by seed
    piv = ok.pivot_table(index="seed", columns="alpha", values="strength_Pa")  # axis column: the last path key
    assert (piv[3e-4] < piv[4e-4]).all()
    # what the strength section reads equals the direct run of the same case
    again = run_study(TEMPLATE, tmp_path / "st", progress=False)
    assert (again.strength_Pa.to_numpy() == df.strength_Pa.to_numpy()).all()
    out = studies.write_report(tmp_path / "st", tmp_path / "rep")
    text = out.read_text()
    html.parser.HTMLParser().feed(text)
    assert "<h2" in text and "Strength" in text and "strength_curves.png" in text
    assert (tmp_path / "rep" / "strength_curves.png").stat().st_size > 1000
    assert (tmp_path / "rep" / "strength.csv").exists()


def test_strength_without_a_strength_section_is_a_recorded_failure(tmp_path):
    data = {k: v for k, v in TEMPLATE.items() if k != "strength"}
    data["axes"] = {"seeds": [0]}
    df = run_study(data, tmp_path / "st", progress=False)
    assert (df.status == "failed").all() and "[strength] section" in df.error_message.iloc[0]


def test_bad_strength_keys_are_refused_before_any_case_runs():
    data = {**TEMPLATE, "strength": {**TEMPLATE["strength"], "interfce": "harmonic"}}
    with pytest.raises(StudyError, match="interfce"):
        Study.from_dict(data)
