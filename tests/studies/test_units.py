"""SI columns in the data, GPa / MPa at the presentation edge, and stores written before SI columns."""

import json
import warnings

import numpy as np
import pandas as pd
import pytest

import studies
from studies.migrations import migrate_record
from studies.spec import StudyError, load_study
from studies.store import Store
from studies.units import display_frame, display_name, si_name
from tests.studies import study_helpers as H


def test_display_names_and_values():
    assert display_name("K_Pa") == "K_GPa" and display_name("C_voigt_Pa") == "C_voigt_GPa"
    assert display_name("strength_Pa") == "strength_MPa" and display_name("curve_stress_Pa") == "curve_stress_MPa"
    assert display_name("nu") == "nu" and display_name("dissipated_energy_J_m3") == "dissipated_energy_J_m3"
    assert si_name("K_GPa") == ("K_Pa", 1e9) and si_name("strength_MPa") == ("strength_Pa", 1e6)
    assert si_name("K_err_pct") == ("K_err_pct", 1.0)
    df = pd.DataFrame({"K_Pa": [81.7e9], "strength_Pa": [2.5e7], "C_Pa": [np.eye(2) * 1e9], "nu": [0.3]})
    shown = display_frame(df)
    assert list(shown.columns) == ["K_GPa", "strength_MPa", "C_GPa", "nu"]
    assert shown.K_GPa[0] == 81.7 and shown.strength_MPa[0] == 25.0 and shown.nu[0] == 0.3
    np.testing.assert_array_equal(shown.C_GPa[0], np.eye(2))
    assert df.K_Pa[0] == 81.7e9  # a copy


def _old_record(compute):
    """A record as the computations of version 1 stored it (GPa and MPa columns)."""
    params = {"compute": [[n, 1, "{}"] for n in compute]}
    return {"case_index": 0, "status": "ok", "params_json": json.dumps(params), "K_GPa": 81.5, "G_GPa": 40.25,
            "C_GPa": np.full((6, 6), 2.0), "C11_GPa": 150.0, "K_hs_lower_GPa": 80.0, "nu": 0.3, "phi_GPa": 7.0,
            "strength_MPa": 25.0, "first_break_MPa": 20.0, "E_path_GPa": 90.0, "dissipated_J_m3": 3.5,
            "curve_stress_MPa": np.array([0.0, 25.0])}


def test_records_of_old_computation_versions_load_in_si(tmp_path):
    new = migrate_record(_old_record(["C", "bounds", "strength"]))
    assert new["K_Pa"] == 81.5e9 and new["C11_Pa"] == 150e9 and new["K_hs_lower_Pa"] == 80e9 and new["nu"] == 0.3
    np.testing.assert_array_equal(new["C_Pa"], np.full((6, 6), 2e9))
    assert new["strength_Pa"] == 25e6 and new["first_break_Pa"] == 20e6 and new["initial_stiffness_Pa"] == 90e9
    assert new["dissipated_energy_J_m3"] == 3.5 and new["curve_stress_Pa"][1] == 25e6
    assert "phi_GPa" in new  # not a modulus of the built-in computations: left alone
    assert not any(k.endswith(("_GPa", "_MPa")) for k in new if k != "phi_GPa")
    # records of the current versions, and records without parameters, are left alone
    current = {**_old_record(["KG"]), "params_json": json.dumps({"compute": [["KG", 2, "{}"]]})}
    assert migrate_record(current) == current
    bare = {"K_GPa": 1.0}
    assert migrate_record(bare) is bare
    st = Store(tmp_path / "s", create=True)
    with st.writing():
        st.write_case("ab" * 10, _old_record(["KG"]))
    df = st.load()
    assert df.K_Pa[0] == 81.5e9 and "K_GPa" not in df
    assert Store(tmp_path / "s").read_case("ab" * 10)["K_GPa"] == 81.5  # the file itself is as written


def test_report_gpa_names_read_as_si_with_a_deprecation_warning():
    d = H.tiny_study(phis=(0.1,), cells=(4, 6))
    d["report"] = {"reference": [{"label": "x", "wall_time_s": 1.0, "K_GPa": 70.0}], "quantities": ["K_GPa"]}
    with pytest.warns(FutureWarning, match="'K_GPa' is the name of a column before SI columns; it reads as 'K_Pa'"):
        s = load_study(d)
    assert s.report["reference"][0]["K_Pa"] == 70e9 and "K_GPa" not in s.report["reference"][0]
    assert s.report["quantities"] == ["K_Pa"]
    d["report"] = {"reference": [{"label": "x", "wall_time_s": 1.0, "K_Pa": 70e9}], "quantities": ["K_Pa", "G_Pa"]}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert load_study(d).report["quantities"] == ["K_Pa", "G_Pa"]
    d["report"] = {"reference": [{"label": "x", "wall_time_s": 1.0, "K_Pa": 70e9, "K_GPa": 70.0}]}
    with pytest.warns(FutureWarning), pytest.raises(StudyError, match="gives 'K_Pa' twice"):
        load_study(d)


@pytest.mark.slow
def test_study_columns_are_si_and_the_report_shows_gpa(tmp_path):
    df = studies.run_study(H.tiny_study(phis=(0.1,), compute=("C", "bounds")), tmp_path / "s", progress=False)
    r = df.iloc[0]
    assert r.K_Pa > 1e10 and r.C_Pa.shape == (6, 6) and r.C11_Pa == r.C_Pa[0, 0] and r.K_voigt_Pa > r.K_Pa
    assert not [c for c in df.columns if c.endswith(("_GPa", "_MPa"))]
    out = studies.write_report(tmp_path / "s", tmp_path / "rep")
    cases = pd.read_csv(out.parent / "cases.csv")
    assert cases.K_GPa[0] == pytest.approx(r.K_Pa / 1e9, rel=1e-15) and "K_Pa" not in cases
