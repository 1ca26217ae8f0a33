"""Typed cases of the polycrystal studies: typos and missing keys refused, every study runs."""

import pytest

from studies import polycrystal as sp


@pytest.mark.parametrize("run, params, match", [
    (sp._run_validation, {"crystal": "Cu", "grains": 2, "seed": 0, "cells": 4, "hardcore": 0.3},
     r"validation case has unknown keys \['hardcore'\]; valid keys are \['crystal', 'grains', 'seed', 'cells', 'hard_core'\]"),
    (sp._run_validation, {"crystal": "Cu", "grains": 2, "seed": 0}, r"validation case needs `cells`"),
    (sp._run_validation, {"crystal": "Ni", "grains": 2, "seed": 0, "cells": 4}, r"`crystal` must be one of 'Cu', 'Al'"),
    (sp._run_validation, {"crystal": "Cu", "grains": 0, "seed": 0, "cells": 4}, r"`grains` must be a positive integer"),
    (sp._run_gb_2d, {"gb_rule": "median", "cells": 8, "grains": 3, "seed": 0}, r"`gb_rule` must be one of 'mean'"),
    (sp._run_texture, {"fraction": 0.5, "crystal": "Cu", "grains": 2, "cells": True, "seed": 0}, r"`cells` must be a positive"),
    (sp._run_seam, {"cells": 6, "crystal": "Cu", "angle": (0.1, 0.2, 0.3)}, r"seam case has unknown keys \['angle'\]"),
])
def test_bad_case_parameters_are_refused_before_any_work(run, params, match):
    with pytest.raises(sp.PolycrystalCaseError, match=match):
        run(params)


@pytest.mark.slow
def test_gb_rules_2d_runs_one_row_per_rule():
    # the sweep axis is the rule name; boundaries={"rule": ...} is built per case
    df = sp.gb_rules_2d(cells=(8,), grains=(3,), seeds=(0,), rules=("mean", "min", "max"))
    assert list(df.gb_rule) == ["mean", "min", "max"]
    assert df.K_over_exact.between(0.99, 1.01).all()  # K of a cubic (square-symmetric) aggregate is exact
    g = dict(zip(df.gb_rule, df.G_Pa))
    assert g["min"] < g["mean"] < g["max"]  # the weaker boundary spring gives the softer aggregate
