"""diagnose_evidence: identification of a simulated truth from summary numbers, choice among effect sets."""
from __future__ import annotations

import math

import pytest
import yaml

from softcli.analysis.evidence import Simulator, diagnose_evidence, is_evidence_file, parse_evidence, text_report
from softcli.config import default_robot_dict, load_robot_config
from softcli.errors import InputError


def _rows():
    rows = []
    for P, grp in (([0.5, 0, 0], "fit"), ([0, 0.5, 0], "held")):
        for a in "xy":
            rows.append({"id": f"c-{grp}-{a}", "group": grp, "kind": "compliance_slope", "pressures_bar": P, "axis": a,
                         "loads_g": [2, 4], "value": 1.0, "unit": "mm/g", "source": "simulated"})
    rows.append({"id": "c-held-z", "group": "held", "kind": "compliance_slope", "pressures_bar": [0.8, 0, 0],
                 "axis": "z", "loads_g": [5, 10], "load": "hanging", "value": 1.0, "unit": "mm/g", "source": "simulated"})
    for d in (0, -20):  # the circle sees the elongation: the axial stiffness
        rows.append({"id": f"circ{d}", "group": "fit", "kind": "tracking_rmse", "delta_e_kpa": d,
                     "path": {"shape": "circle", "radius_m": 0.03, "z_m": 0.113, "n": 12},
                     "value": 1.0, "unit": "mm", "source": "simulated"})
    rows.append({"id": "square", "group": "held", "kind": "tracking_rmse",
                 "path": {"shape": "square", "half_side_m": 0.025, "z_m": 0.113, "n": 12},
                 "value": 1.0, "unit": "mm", "source": "simulated"})
    return rows


@pytest.fixture(scope="module")
def truth_file(tmp_path_factory):
    truth = default_robot_dict()
    truth["effects"] = {"stiffness_scale": {"factor": 2.5}, "axial_stiffness_scale": {"factor": 3.0}}
    rows = _rows()
    sim = Simulator(None)
    for row, e in zip(rows, parse_evidence({"evidence": rows})):
        v = sim.predict(e, truth)
        assert math.isfinite(v) and v > 0, e.id
        row["value"] = float(v)
    p = tmp_path_factory.mktemp("ev") / "truth.yaml"
    p.write_text(yaml.safe_dump({"schema": "softcli-evidence/1", "evidence": rows}))
    return p


def test_identifies_stiffness_and_axial_scale_and_chooses_that_set(truth_file, tmp_path):
    out = tmp_path / "robot-identified.yaml"
    d = diagnose_evidence(truth_file, None, write_config=out,
                          effects=["stiffness_scale", "stiffness_scale,axial_stiffness_scale"],
                          fit_groups="fit", heldout_groups=["held"])
    assert d["chosen"] == ["stiffness_scale", "axial_stiffness_scale"]
    p = {e["name"]: e["parameters"] for e in d["effects"]}
    assert p["stiffness_scale"]["factor"] == pytest.approx(2.5, rel=0.03)
    assert p["axial_stiffness_scale"]["factor"] == pytest.approx(3.0, rel=0.03)
    held = [r for r in d["rows"] if r["role"] == "heldout"]
    assert len(held) == 4 and all(r["ratio_after"] == pytest.approx(1.0, abs=0.03) for r in held)
    assert d["unexplained"] == [] and d["gap_before"]["heldout"] > 1.5 > 1.03 > d["gap_after"]["heldout"]
    # the stiffness factor alone cannot make the circle: its held-out gap is larger
    alone = next(c for c in d["candidates"] if c["effects"] == ["stiffness_scale"])
    assert alone["gap_heldout"] > d["gap_after"]["heldout"]
    cfg = load_robot_config(out)  # the written config is a valid robot config with the identified effects
    assert cfg.effects["stiffness_scale"]["factor"] == pytest.approx(2.5, rel=0.03)
    assert "stiffness_scale" in text_report(d) and d["written"] == str(out)


def test_refusals_and_detection(truth_file, tmp_path):
    assert is_evidence_file(truth_file)
    csv = tmp_path / "log.csv"
    csv.write_text("t,x\n0,1\n")
    assert not is_evidence_file(csv)
    with pytest.raises(InputError, match="group 'nope'"):
        diagnose_evidence(truth_file, fit_groups="nope", heldout_groups="held")
    with pytest.raises(InputError, match="also in --fit-groups"):
        diagnose_evidence(truth_file, fit_groups="fit", heldout_groups="fit,held")
    with pytest.raises(InputError, match="time filter"):
        diagnose_evidence(truth_file, fit_groups="fit", heldout_groups="held", effects=["actuation_lag"])
