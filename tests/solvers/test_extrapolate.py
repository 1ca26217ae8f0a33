"""Two-resolution extrapolation (``solvers.homogenize_extrapolated``, ``vcpm homogenize --extrapolate``)."""

import json
import warnings

import numpy as np
import pytest

import lattice
import rve.tensors
import solvers
from rve.errors import InputError
from tests.conftest import METALS
from tests.solvers import continuum_fe10

GLOBAL = {"shells": 4, "boundaries": {"lattice": "global"}}


def _scene():
    return continuum_fe10.scene()


@pytest.mark.slow
def test_the_limit_is_the_richardson_limit_of_the_two_runs():
    scene = _scene()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        x = solvers.homogenize_extrapolated(scene, cells=8, coarse=6, discretize=GLOBAL, method="cg", rtol=1e-10)
        runs = [solvers.homogenize(lattice.discretize(scene, "bcc", c, **GLOBAL), method="cg", rtol=1e-10)
                for c in (6, 8)]
    # the lattice's own values are extrapolated, not the boundary-corrected ones
    assert all(not np.allclose(r.C, r.C_lattice) for r in runs)
    C = runs[1].C_lattice + (runs[1].C_lattice - runs[0].C_lattice) * (1 / 8) / (1 / 6 - 1 / 8)
    assert np.allclose(x.C, C, rtol=0, atol=1e-9 * np.abs(C).max())
    assert np.allclose([x.K, x.G], rve.tensors.bulk_shear_from_stiffness(C), rtol=1e-12)
    assert x.G_err == pytest.approx(abs(x.G - runs[1].info["G_lattice"]), rel=1e-9)
    assert x.cells == (6, 8) and x.fine.G == pytest.approx(runs[1].G, rel=1e-12)
    assert x.cost_ratio > 1.0


@pytest.mark.slow
def test_extrapolated_g_is_closer_to_the_continuum_than_either_run():
    """Fe, 10 grains, global lattice at 8 and 16 cells against the continuum limit of the same grains
    (FFT-Galerkin at 48^3 and 64^3, Richardson; stored by tests/solvers/continuum_fe10.py, whose
    scene fingerprint is checked here). Measured: 16 cells +0.82 % (the lattice's own energy),
    8 -> 16 limit of those +0.063 %; the boundary-corrected 16-cell run +0.065 %."""
    scene = _scene()
    stored = continuum_fe10.load()
    fp = continuum_fe10.fingerprint(scene)
    assert np.allclose(fp["seeds"], stored["seeds"], rtol=0, atol=1e-15), "the scene changed: rerun continuum_fe10 save"
    assert np.allclose(fp["angles"], stored["angles"], rtol=0, atol=1e-15), "the scene changed: rerun continuum_fe10 save"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        x = solvers.homogenize_extrapolated(scene, cells=16, discretize=GLOBAL, rtol=1e-8)
    G48, G64 = (stored["G"][str(n)] for n in (48, 64))
    Gc = solvers.richardson(G48, G64, 48, 64)[0]
    e_fine, e_lim, e_corr = x.fine.info["G_lattice"] / Gc - 1, x.G / Gc - 1, x.fine.G / Gc - 1
    print(f"16 cells {100 * e_fine:+.3f} %, 8 -> 16 limit {100 * e_lim:+.3f} %, corrected {100 * e_corr:+.3f} %")
    assert abs(e_lim) < abs(e_fine) / 3 and abs(e_corr) < abs(e_fine) / 3
    assert abs(x.K / ((METALS["Fe"].stiffness[0, 0] + 2 * METALS["Fe"].stiffness[0, 1]) / 3) - 1) < 1e-5


def test_bad_resolutions_are_refused_before_any_work():
    scene = _scene()
    with pytest.raises(InputError, match="coarse < cells"):
        solvers.homogenize_extrapolated(scene, cells=8, coarse=8)
    with pytest.raises(InputError, match="coarse < cells"):
        solvers.homogenize_extrapolated(scene, cells=3)
    with pytest.raises(TypeError, match="integer"):
        solvers.homogenize_extrapolated(scene, cells=16, coarse=8.0)
    with pytest.raises(InputError, match="must not hold 'cells'"):
        solvers.homogenize_extrapolated(scene, cells=16, discretize={"cells": 8})


@pytest.mark.slow
def test_cli_extrapolate_writes_the_limit_and_refuses_what_does_not_fit(tmp_path, capsys):
    from studies.cli import main

    example = "examples/polycrystal_global.toml"
    out = tmp_path / "r.json"
    assert main(["homogenize", example, "--cells", "8", "--extrapolate", "--coarse", "6", "-o", str(out)]) == 0
    assert "first-order limit from 6 and 8 cells" in capsys.readouterr().out
    ex = json.loads(out.read_text())["extrapolation"]
    rec = json.loads(out.read_text())
    assert ex["cells_coarse"] == 6
    assert ex["G_fine_Pa"] != rec["G_Pa"]  # the record's G has the boundary correction, the limit does not
    G = ex["G_fine_Pa"] + (ex["G_fine_Pa"] - ex["G_coarse_Pa"]) * (1 / 8) / (1 / 6 - 1 / 8)
    assert ex["G_limit_Pa"] == pytest.approx(G, rel=1e-12)
    assert np.array(ex["C_limit_Pa"]).shape == (6, 6)
    assert ex["limit_inside_bounds"] is True and ex["limit_bounds_check"] == ""  # the limit checked, and inside
    csv = tmp_path / "r.csv"
    assert main(["homogenize", example, "--cells", "8", "--extrapolate", "--coarse", "6", "-o", str(csv)]) == 0
    import pandas as pd

    row = pd.read_csv(csv).iloc[0]
    assert row["extrapolation_G_limit_Pa"] == pytest.approx(G, rel=1e-9)
    assert main(["homogenize", example, "--cells", "8", "--coarse", "6"]) != 0
    assert main(["homogenize", example, "--cells", "8", "--extrapolate", "--coarse", "8"]) != 0
    assert main(["homogenize", example, "--cells", "8", "--extrapolate", "--vtk", str(tmp_path / "m.vtu")]) != 0
    assert not (tmp_path / "m.vtu").exists()
    err = capsys.readouterr().err
    assert "--extrapolate" in err and "--coarse" in err
