"""softcli diagnose (issue 7): name the effect hidden in the simulated rig, fit it, show the gap shrink.

Data come from the experiment runner on the simulated rig (what a user's log.csv is): bending sweeps
(calibration, 0.2 bar steps, 0.5 s dwells) followed by tracking (circle and square, 40 points,
0.3 s dwells), concatenated into one table, tracker noise on (0.3 mm RMS per axis). Each data set
is made once per module. The slowest tests are marked `slow` (deselect with -m "not slow").
"""
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from softcli.analysis.diagnose import diagnose, report_text
from softcli.effects import EFFECTS, NAMES
from softcli.config import load_robot_config
from softcli.errors import InputError
from softcli.experiments.runner import run_experiment
from softcli.experiments.spec import experiment_from_dict

# every effect of docs/interfaces.md at a realistic size
REALISTIC = {
    "sensor_offset": {"offset_mm": [1.5, -1.0, 0.5]},
    "frame_rotation": {"yaw_deg": 2.0},
    "modulus_offset": {"delta_kpa": -25.0},
    "chamber_rotation": {"angle_deg": 5.0},
    "regulator_gain": {"gain": 0.93},
    "tip_mass": {"grams": 4.0},
    "actuation_lag": {"tau_s": 0.15},
    "viscoelastic_creep": {"tau_s": 2.0, "fraction": 0.08},
}
SLOW = {"actuation_lag", "viscoelastic_creep"}
JSON_KEYS = ("verdict", "effects", "rmse_before_mm", "rmse_after_mm", "heldout_rmse_before_mm",
             "heldout_rmse_after_mm", "candidates", "config_written")


def run_pair(out: Path, effects: dict, seed: int = 0, cal_step=0.2, cal_dwell=0.5, trk_dwell=0.3, n=40):
    """(log, points) of a bending-sweep run and a tracking run on the simulated rig, concatenated."""
    rig = {"effects": effects}
    cal = experiment_from_dict({
        "kind": "calibration", "name": "sweeps", "pressure_start_bar": 0.0, "pressure_stop_bar": 2.0,
        "pressure_step_bar": cal_step, "dwell_s": cal_dwell, "average_samples": 5, "seed": seed, "rig": rig})
    trk = experiment_from_dict({
        "kind": "tracking", "name": "tracking", "dwell_s": trk_dwell, "average_samples": 5, "seed": seed + 1,
        "rig": rig, "paths": [{"name": "circle", "shape": "circle", "radius_m": 0.03, "z_m": 0.12, "n": n},
                              {"name": "square", "shape": "square", "half_side_m": 0.03, "z_m": 0.12, "n": n}]})
    logs, pts = [], []
    for exp in (cal, trk):
        res = run_experiment(exp, None, out=str(out), progress=False, report=False)
        logs.append(pd.read_csv(Path(res["run_dir"]) / "log.csv"))
        pts.append(pd.read_csv(Path(res["run_dir"]) / "points.csv"))
    return pd.concat(logs, ignore_index=True), pd.concat(pts, ignore_index=True)


class Bench:
    """Data sets made on first use and kept for the module; log.csv files written beside them."""

    def __init__(self, root: Path):
        self.root = root
        self._data = {}

    def get(self, key: str, effects: dict, **kw):
        if key not in self._data:
            out = self.root / key
            log, pts = run_pair(out, effects, **kw)
            log.to_csv(out / "log.csv", index=False)
            pts.to_csv(out / "points.csv", index=False)
            self._data[key] = (out / "log.csv", out / "points.csv")
        return self._data[key]


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    return Bench(tmp_path_factory.mktemp("diagnose"))


def rel_error(name: str, fitted: dict, truth: dict) -> float:
    """Relative error of the fitted parameters (a gain relative to its deviation from 1)."""
    if name == "sensor_offset":
        f, t = np.array(fitted["offset_mm"]), np.array(truth["offset_mm"])
        return float(np.linalg.norm(f - t) / np.linalg.norm(t))
    if name == "regulator_gain":
        return abs(fitted["gain"] - truth["gain"]) / abs(truth["gain"] - 1.0)
    return max(abs(fitted[k] - v) / abs(v) for k, v in truth.items())


def gap_shrinks(res: dict) -> bool:
    """Held-out RMSE falls by >= 50 % or to within 20 % of the noise floor."""
    before, after, floor = res["heldout_rmse_before_mm"], res["heldout_rmse_after_mm"], res["noise_floor_mm"]
    return after <= 0.5 * before or after <= 1.2 * floor


def check_shape(res: dict):
    for k in JSON_KEYS:
        assert k in res
    assert res["verdict"] in ("effect", "none")
    json.dumps(res, allow_nan=False)  # strict JSON
    for c in res["candidates"]:
        assert set(c) >= {"name", "rmse_mm", "score"}
    assert {c["name"] for c in res["candidates"]} == set(NAMES) or not res["time_effects_tried"]
    for e in res["effects"]:
        assert set(e) == {"name", "parameters"} and e["name"] in NAMES


# ---------------------------------------------------------------------------------------------
# every effect of the vocabulary, hidden at a realistic size
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in SLOW else n for n in REALISTIC])
def test_names_the_hidden_effect_fits_it_and_shrinks_the_gap(bench, name):
    log, _ = bench.get(name, {name: REALISTIC[name]})
    res = diagnose(log)
    check_shape(res)
    assert res["verdict"] == "effect", res["message"]
    assert [e["name"] for e in res["effects"]] == [name], res["message"]
    err = rel_error(name, res["effects"][0]["parameters"], REALISTIC[name])
    assert err < 0.15, (res["effects"], err)
    assert gap_shrinks(res), res
    assert res["heldout"]["by"] == "condition" and res["heldout"]["folds"] >= 2
    assert res["time_effects_tried"]


def test_chamber_and_frame_rotation_are_told_apart_by_the_orientation(bench):
    """In tip positions alone the two are the same rotation about the base axis: the verdict says so,
    and the measured orientation (log.csv has it) decides."""
    log, pts = bench.get("chamber_rotation", {"chamber_rotation": REALISTIC["chamber_rotation"]})
    res = diagnose(log)
    tie = [a for a in res["ambiguous"] if set(a["effects"]) == {"chamber_rotation", "frame_rotation"}]
    assert tie and tie[0]["resolved_by"] == "measured tip orientation" and tie[0]["chosen"] == "chamber_rotation"
    # points.csv has no orientation: the tie stays open and is reported, not hidden
    res = diagnose(pts)
    assert res["verdict"] == "effect" and res["effects"][0]["name"] in ("chamber_rotation", "frame_rotation")
    tie = [a for a in res["ambiguous"] if set(a["effects"]) == {"chamber_rotation", "frame_rotation"}]
    assert tie and tie[0]["resolved_by"] is None
    assert "about equally well" in res["message"]


def test_two_hidden_effects_are_both_found(bench):
    truth = {"sensor_offset": REALISTIC["sensor_offset"], "tip_mass": REALISTIC["tip_mass"]}
    log, _ = bench.get("two", truth)
    res = diagnose(log)
    assert sorted(e["name"] for e in res["effects"]) == sorted(truth), res["message"]
    for e in res["effects"]:
        assert rel_error(e["name"], e["parameters"], truth[e["name"]]) < 0.15, res["effects"]
    assert gap_shrinks(res)
    assert len(res["steps"]) >= 2 and res["steps"][1]["added"] in truth


@pytest.mark.slow
def test_a_static_and_a_time_dependent_effect_together(bench):
    truth = {"modulus_offset": REALISTIC["modulus_offset"], "actuation_lag": REALISTIC["actuation_lag"]}
    log, _ = bench.get("static+lag", truth, seed=7)
    res = diagnose(log)
    assert sorted(e["name"] for e in res["effects"]) == sorted(truth), res["message"]
    for e in res["effects"]:
        assert rel_error(e["name"], e["parameters"], truth[e["name"]]) < 0.15, res["effects"]
    assert gap_shrinks(res)


# ---------------------------------------------------------------------------------------------
# no false alarms
# ---------------------------------------------------------------------------------------------
def test_nominal_model_plus_noise_says_none_and_changes_nothing(bench, tmp_path):
    log, pts = bench.get("nominal", {})
    out = tmp_path / "refined.yaml"
    for data in (log, pts):
        res = diagnose(data, write_config=out)
        check_shape(res)
        assert res["verdict"] == "none", res["message"]
        assert res["effects"] == []
        assert res["config_written"] is None and not out.exists()
        assert res["heldout_rmse_after_mm"] == res["heldout_rmse_before_mm"]
        assert res["rmse_before_mm"] < 1.2 * res["noise_floor_mm"]
        assert all(not c["significant"] for c in res["candidates"])
        assert res["message"].startswith("the model agrees")


# ---------------------------------------------------------------------------------------------
# how small an effect it still finds
# ---------------------------------------------------------------------------------------------
def test_an_effect_about_twice_the_noise_is_found(bench):
    """tip_mass 0.7 g: its signature is ~1.9x the noise floor of one sample (0.52 mm)."""
    truth = {"grams": 0.7}
    log, _ = bench.get("small", {"tip_mass": truth}, seed=3)
    res = diagnose(log)
    excess = math.sqrt(res["heldout_rmse_before_mm"] ** 2 - res["noise_floor_mm"] ** 2)
    assert 1.5 < excess / res["noise_floor_mm"] < 2.5
    assert [e["name"] for e in res["effects"]] == ["tip_mass"], res["message"]
    assert rel_error("tip_mass", res["effects"][0]["parameters"], truth) < 0.15
    assert res["heldout_rmse_after_mm"] <= 1.2 * res["noise_floor_mm"]


def test_below_the_detection_limit_nothing_is_claimed(bench):
    """A 0.07 mm tracker offset (0.2x the noise floor) is below the significance threshold."""
    log, _ = bench.get("tiny", {"sensor_offset": {"offset_mm": [0.05, -0.05, 0.0]}}, seed=3)
    res = diagnose(log)
    assert res["verdict"] == "none", res["message"]


def test_small_gain_and_modulus_errors_are_reported_as_a_trade_off(bench):
    """At 2 kPa a modulus offset and a regulator gain fit the tip positions equally well: the verdict
    says so (and lets the measured orientation decide when it can)."""
    log, _ = bench.get("small-modulus", {"modulus_offset": {"delta_kpa": -2.0}}, seed=3)
    res = diagnose(log)
    assert res["verdict"] == "effect"
    tie = [a for a in res["ambiguous"] if set(a["effects"]) == {"modulus_offset", "regulator_gain"}]
    assert tie, res["ambiguous"]
    assert "modulus_offset and regulator_gain" in res["message"]
    if tie[0]["resolved_by"]:
        assert res["effects"][0]["name"] == tie[0]["chosen"] == "modulus_offset"
    else:
        assert "about equally well" in res["message"]
    # without the orientation (points.csv) the tie cannot be settled
    _, pts = bench.get("small-modulus", {})
    res = diagnose(pts)
    tie = [a for a in res["ambiguous"] if set(a["effects"]) == {"modulus_offset", "regulator_gain"}]
    assert res["verdict"] == "effect" and tie and tie[0]["resolved_by"] is None


# ---------------------------------------------------------------------------------------------
# input forms, outputs
# ---------------------------------------------------------------------------------------------
def test_points_csv_without_time_finds_static_effects_only(bench):
    _, pts = bench.get("modulus_offset", {"modulus_offset": REALISTIC["modulus_offset"]})
    res = diagnose(pts)
    assert not res["time_effects_tried"]
    assert {c["name"] for c in res["candidates"]} == {n for n in NAMES if EFFECTS[n].kind != "time"}
    assert [e["name"] for e in res["effects"]] == ["modulus_offset"]
    assert rel_error("modulus_offset", res["effects"][0]["parameters"], REALISTIC["modulus_offset"]) < 0.15


def test_lag_without_time_is_not_misnamed(bench):
    """points.csv of a lagged rig: no static effect explains it and lag needs t, so: none, and why."""
    _, pts = bench.get("actuation_lag", {"actuation_lag": REALISTIC["actuation_lag"]})
    res = diagnose(pts)
    assert res["verdict"] == "none"
    assert "disagree" in res["message"] and "need a t column" in res["message"]


def test_refined_config_is_written_loads_and_leaves_nothing_to_find(bench, tmp_path):
    log, _ = bench.get("modulus_offset", {"modulus_offset": REALISTIC["modulus_offset"]})
    out = tmp_path / "cfg" / "robot-refined.yaml"
    res = diagnose(log, write_config=out, figures_dir=tmp_path / "figs")
    assert res["config_written"] == str(out)
    d = yaml.safe_load(out.read_text())
    assert set(d) >= {"robot", "chambers", "modulus", "solver", "effects"}
    cfg = load_robot_config(out)
    assert cfg.effects["modulus_offset"]["delta_kpa"] == pytest.approx(-25.0, rel=0.15)
    again = diagnose(log, robot_config_path=cfg)
    assert again["verdict"] == "none", again["message"]
    assert again["rmse_before_mm"] == pytest.approx(res["rmse_after_mm"], rel=0.02)
    # the figures: residuals before/after against pressure and time, and the candidates
    for f in res["figures"]:
        assert Path(f).suffix == ".png" and Path(f).stat().st_size > 10_000
    assert {Path(f).name for f in res["figures"]} == {"residuals.png", "candidates.png"}
    text = report_text(res)
    assert "modulus_offset" in text and "held-out" in text


def test_a_bare_table_from_anywhere(bench):
    """Only the required columns (no t, no condition): static candidates, contiguous hold-out folds."""
    log, _ = bench.get("two", {"sensor_offset": REALISTIC["sensor_offset"], "tip_mass": REALISTIC["tip_mass"]})
    df = pd.read_csv(log)[["p1_cmd", "p2_cmd", "p3_cmd", "x", "y", "z"]]
    res = diagnose(df, heldout="contiguous")
    assert res["heldout"]["by"].startswith("contiguous")
    assert sorted(e["name"] for e in res["effects"]) == ["sensor_offset", "tip_mass"], res["message"]


@pytest.mark.parametrize("content, needle", [
    ("", "empty file"),
    ("p1_cmd,p2_cmd,p3_cmd,x,y,z\n", "no data rows"),
    ("p1_cmd,p2_cmd,x,y,z\n0,0,0,0,0.1\n", "'p3_cmd'"),
    ("p1_cmd,p2_cmd,p3_cmd,x,y\n0,0,0,0,0\n", "'z'"),
    ("p1_cmd,p2_cmd,p3_cmd,x,y,z\n0,0,0,0,0,0.115\n0.1,abc,0,0,0,0.115\n", "'p2_cmd', line 3: 'abc'"),
    ("p1_cmd,p2_cmd,p3_cmd,x,y,z\n0,0,0,0,0,0.115\n0.1,0,0,0,oops,0.115\n", "'y', line 3: 'oops'"),
    ("p1_cmd,p2_cmd,p3_cmd,x,y,z\n0,0,0,0,0,0.115\n3.5,0,0,0,0,0.115\n", "'p1_cmd', line 3: 3.5 bar"),
    ("p1_cmd,p2_cmd,p3_cmd,x,y,z\n" + "0,0,0,0,0,0.115\n" * 3, "need at least 10"),
])
def test_bad_input_is_one_clear_line(tmp_path, content, needle):
    p = tmp_path / "data.csv"
    p.write_text(content)
    with pytest.raises(InputError) as e:
        diagnose(p)
    msg = str(e.value)
    assert needle in msg and "\n" not in msg and str(p) in msg


def test_bad_paths_and_options(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        diagnose(tmp_path / "missing.csv")
    with pytest.raises(InputError, match="is a directory"):
        diagnose(tmp_path)
    with pytest.raises(InputError, match="heldout"):
        diagnose(tmp_path / "missing.csv", heldout="random")


@pytest.mark.slow
def test_500_samples_all_candidates(tmp_path):
    """Every candidate tried on 500 samples, the two hidden effects named. Its time (under a
    minute on an idle 2-core machine) is not asserted here: a loaded CI machine is no clock."""
    log, _ = run_pair(tmp_path, {"modulus_offset": {"delta_kpa": -25.0}, "sensor_offset": {"offset_mm": [1.5, -1, 0.5]}},
                      cal_step=0.4, cal_dwell=0.25, trk_dwell=0.25, n=14)
    log = log.iloc[:500]
    assert len(log) == 500
    res = diagnose(log)
    assert res["time_effects_tried"] and len(res["candidates"]) == len(NAMES)
    assert sorted(e["name"] for e in res["effects"]) == ["modulus_offset", "sensor_offset"]
