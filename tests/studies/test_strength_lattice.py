"""The lattice a strength run takes when its scene names no shells (lattice.structures.strength_shells).

A 3D strength run on one lattice gets bcc with three shells, the least direction-biased lattice
that costs about what the elastic default does; given shells, another structure, a 2D scene and a
polycrystal keep their own. Checked where the choice is made: ``vcpm strength``, the strength
computation of a study (the case's lattice, hence its key) and ``run_strength_case``.
"""

import pytest

from lattice.structures import DEFAULT_SHELLS, STRENGTH_SHELLS, get_structure, strength_shells
from studies.cli import main
from studies.spec import load_study
from studies.strength import run_strength_case

BLOCK = """
[materials]
matrix = {{ type = "isotropic", E = 70e9, nu = 0.25 }}
[scene]
type = "homogeneous"
material = "matrix"
dim = 3
[lattice]
cells = 2
{lattice}
[strength]
direction = [1, 0, 0]
max_events = 1
[strength.materials]
matrix = {{ sigma_t = 100e6 }}
"""


def test_rule():
    assert STRENGTH_SHELLS == {"bcc": 3} and get_structure("bcc", STRENGTH_SHELLS["bcc"]).n_shells == 3
    assert strength_shells("bcc", None, dim=3) == 3
    assert strength_shells("bcc", 2, dim=3) == 2  # given shells win
    assert strength_shells("bcc", None, dim=3, polycrystal=True) is None
    assert strength_shells("sc", None, dim=3) is None and strength_shells("hex", None, dim=2) is None
    assert DEFAULT_SHELLS["bcc"] == 2  # the elastic default is unchanged


@pytest.mark.parametrize("lattice_lines, shells", [("", 3), ('structure = "bcc"', 3), ("shells = 2", 2),
                                                   ('structure = "sc"', 2)])
def test_cli_strength_lattice(tmp_path, capsys, lattice_lines, shells):
    f = tmp_path / "block.toml"
    f.write_text(BLOCK.format(lattice=lattice_lines))
    assert main(["strength", str(f), "-o", str(tmp_path / "curve.csv")]) == 0
    assert f" {shells} shells)" in capsys.readouterr().out


def _study(structure: str, compute: str) -> dict:
    return {"compute": [compute], "study": {"name": "s"},
            "materials": {"matrix": {"type": "isotropic", "E": 70e9, "nu": 0.25}},
            "scene": {"type": "homogeneous", "material": "matrix", "dim": 3},
            "lattice": {"structure": structure, "cells": 2},
            "strength": {"direction": [1, 0, 0], "materials": {"matrix": {"sigma_t": 100e6}}},
            "axes": {"grid": {"lattice.cells": [2, 3]}}}


def test_study_cases_take_the_strength_lattice():
    strength = load_study(_study("bcc", "strength")).cases()
    assert {c.lattice.shells for c in strength} == {3}
    assert {c.lattice.shells for c in load_study(_study("sc", "strength")).cases()} == {None}
    elastic = load_study(_study("bcc", "KG")).cases()
    assert {c.lattice.shells for c in elastic} == {None}
    assert strength[0].key != load_study({**_study("bcc", "strength"), "lattice": {"cells": 2, "shells": 2}, "axes": {"grid": {"lattice.cells": [2, 3]}}}).cases()[0].key


def test_run_strength_case_lattice():
    row = run_strength_case({"scene": "homogeneous", "dim": 3, "cells": 2, "max_events": 1})
    assert row["bonds"] == 16 * 13  # bcc 3: 4 + 3 + 6 bonds per particle, 16 particles at 2 cells
