"""Reference data beside a run: matching a synthetic summary to evidence entries, and the report section."""
from __future__ import annotations

import pytest

from softcli.analysis.evidence import parse_evidence
from softcli.analysis.reference import model_delta_e_kpa, reference_rows
from softcli.config import default_robot_dict
from softcli.report.reference import reference_section

LAW = {"a_kpa": 246.83, "b_kpa": 44.13, "c": 1.414, "d_per_bar": 1.113}


def _entries():
    rows = [
        {"id": "cx0", "kind": "compliance_slope", "pressures_bar": [0.5, 0, 0], "axis": "x", "gain_n_m": 0,
         "loads_g": [10, 20], "value": 0.5, "unit": "mm/g", "source": "paper, Table 1"},
        {"id": "cx5", "kind": "compliance_slope", "pressures_bar": [0.5, 0, 0], "axis": "x", "gain_n_m": 5,
         "loads_g": [10, 20], "value": 0.4, "unit": "mm/g", "source": "paper, Table 1"},
        {"id": "cz0", "kind": "compliance_slope", "pressures_bar": [0.8, 0, 0], "axis": "z", "gain_n_m": 0,
         "loads_g": [25], "load": "hanging", "value": 0.1, "unit": "mm/g", "source": "paper, Table 2"},
        {"id": "cy0-other-pose", "kind": "compliance_slope", "pressures_bar": [0, 0.5, 0], "axis": "y",
         "loads_g": [10], "value": 9.0, "unit": "mm/g", "source": "paper"},
        {"id": "circ0", "kind": "tracking_rmse", "path": {"shape": "circle", "radius_m": 0.03, "z_m": 0.11, "n": 80},
         "delta_e_kpa": 0, "value": 5.0, "unit": "mm", "source": "paper, 4.2"},
        {"id": "circ30", "kind": "tracking_rmse", "path": {"shape": "circle", "radius_m": 0.03, "z_m": 0.11, "n": 80},
         "delta_e_kpa": -30, "value": 3.0, "unit": "mm", "source": "paper, 4.2"},
        {"id": "circ-high", "kind": "tracking_rmse", "path": {"shape": "circle", "radius_m": 0.03, "z_m": 0.12, "n": 80},
         "delta_e_kpa": -30, "value": 1.0, "unit": "mm", "source": "paper"},
        {"id": "hl10", "kind": "holding_rmse", "path": {"shape": "line", "half_length_m": 0.035, "z_m": 0.11, "n": 80,
                                                         "axis": "x", "back_and_forth": True},
         "load": {"kind": "pulley", "direction": [1, 0, 0]}, "load_g": 10, "gains_n_m": [5, 0, 0],
         "delta_e_kpa": -30, "value": 6.0, "unit": "mm", "source": "paper, 4.4"},
    ]
    return parse_evidence({"e_law_fit": LAW, "evidence": rows})


STIFF_EXP = {"kind": "stiffness", "configurations": [
    {"name": "x-p1", "pressures_bar": [0.5, 0, 0], "axis": "x", "gains_n_m": [0, 5, 10], "loads_g": [10, 20]},
    {"name": "z-p08", "pressures_bar": [0.8, 0, 0], "axis": "z", "gains_n_m": [0], "loads_g": [25], "load": "hanging"}]}
STIFF_SUM = {"configurations": {
    "x-p1": {"gains": {"0": {"gain_n_m": 0.0, "compliance_mm_per_g": 0.6},
                       "5": {"gain_n_m": 5.0, "compliance_mm_per_g": 0.2},
                       "10": {"gain_n_m": 10.0, "compliance_mm_per_g": 0.1}}},
    "z-p08": {"gains": {"0": {"gain_n_m": 0.0, "compliance_mm_per_g": 0.3}}}}}


def test_stiffness_rows_match_pose_axis_load_and_gain():
    rows = reference_rows(STIFF_EXP, STIFF_SUM, _entries())
    got = {r["id"]: (r["run"], r["reference"], r["ratio"]) for r in rows}
    assert set(got) == {"cx0", "cx5", "cz0"}  # k = 10 has no reference; (0, 0.5, 0) is another pose
    assert got["cx0"] == (0.6, 0.5, pytest.approx(1.2))
    assert got["cx5"][2] == pytest.approx(0.5)
    assert got["cz0"][2] == pytest.approx(3.0)
    assert all(r["unit"] == "mm/g" and r["source"].startswith("paper") for r in rows)
    # a pulley configuration does not match a hanging entry at the same pose and axis
    exp = {"kind": "stiffness", "configurations": [dict(STIFF_EXP["configurations"][1], load="pulley")]}
    assert reference_rows(exp, {"configurations": {"z-p08": STIFF_SUM["configurations"]["z-p08"]}}, _entries()) == []


def test_tracking_rows_match_path_and_the_run_models_law():
    exp = {"kind": "tracking", "paths": [{"name": "circle", "shape": "circle", "radius_m": 0.03, "z_m": 0.11, "n": 80}]}
    summ = {"metrics": {"conditions": {"circle": {"rmse_mm": 4.5}}}}
    rows = reference_rows(exp, summ, _entries())
    assert {r["id"] for r in rows} == {"circ0", "circ30"}  # no model given: both laws
    d = default_robot_dict()  # a_kpa 216.83 = the file's law - 30 kPa
    assert model_delta_e_kpa(d, LAW) == pytest.approx(-30.0)
    rows = reference_rows(exp, summ, _entries(), model_config=d, e_law=LAW)
    assert [(r["id"], r["ratio"]) for r in rows] == [("circ30", pytest.approx(1.5))]


def test_holding_rows_match_path_load_grams_and_gains():
    exp = {"kind": "holding", "paths": [{"name": "line", "shape": "line", "half_length_m": 0.035, "z_m": 0.11, "n": 80,
                                          "axis": "x", "back_and_forth": True}],
           "load": {"kind": "pulley", "direction": [1, 0, 0]}}
    summ = {"paths": {"line": {"10g": {"rmse_mm": {"k=0/0/0": 9.0, "k=5/0/0": 3.0}},
                               "20g": {"rmse_mm": {"k=5/0/0": 8.0}}}}}
    rows = reference_rows(exp, summ, _entries())
    assert [(r["id"], r["run"], r["ratio"]) for r in rows] == [("hl10", 3.0, pytest.approx(0.5))]
    assert reference_rows({"kind": "avoidance"}, {}, _entries()) == []


def test_report_section_puts_run_and_reference_side_by_side_and_flags_the_far_ones():
    rows = reference_rows(STIFF_EXP, STIFF_SUM, _entries())
    md = reference_section({"file": "data/x.yaml", "rows": rows})
    assert md.startswith("## Reference data")
    assert "data/x.yaml" in md and "3 numbers, 2 outside ×/÷1.3" in md
    line = next(l for l in md.splitlines() if "(cz0)" in l)
    assert "| 0.3 | 0.1 | mm/g | 3 | outside ×/÷1.3 |" in line
    assert "(cx0)" in md and reference_section(None) == ""
    assert "no entry" in reference_section({"file": "f", "rows": []})
