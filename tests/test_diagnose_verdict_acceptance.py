"""Issue 26's acceptance for the verdict, on simulated experiments: a manual check, skipped unless
SOFTCLI_ACCEPTANCE=1 (each data set is a simulated run and a full diagnose: minutes on a loaded
machine, outside the suite's budget). Run with

    SOFTCLI_ACCEPTANCE=1 nice -n 19 python -m pytest -q tests/test_diagnose_verdict_acceptance.py -s
"""
import os
from pathlib import Path

import pandas as pd
import pytest

from softcli.analysis.diagnose import diagnose
from softcli.experiments.runner import run_experiment
from softcli.experiments.spec import experiment_from_dict

pytestmark = pytest.mark.skipif(os.environ.get("SOFTCLI_ACCEPTANCE") != "1",
                                reason="manual acceptance check (SOFTCLI_ACCEPTANCE=1)")


def test_api_example_names_modulus_offset_alone(tmp_path):
    """docs/api.md's notebook: a 24-point circle with a hidden -20 kPa modulus offset."""
    exp = experiment_from_dict({
        "kind": "tracking", "name": "notebook-circle", "dwell_s": 0.1, "average_samples": 3,
        "rig": {"effects": {"modulus_offset": {"delta_kpa": -20}}},
        "paths": [{"name": "circle", "shape": "circle", "radius_m": 0.03, "z_m": 0.12, "n": 24}]})
    res = run_experiment(exp, None, out=str(tmp_path), progress=False, report=False)
    d = diagnose(Path(res["run_dir"]) / "points.csv")
    print(d["message"])
    assert [e["name"] for e in d["effects"]] == ["modulus_offset"], d["message"]


def test_commanded_only_log_names_tip_mass_alone_and_says_lag_cannot_be_identified(tmp_path):
    """tests/test_diagnose.py's sweeps + tracking with a 3 g tip mass, measured pressures removed."""
    rig = {"effects": {"tip_mass": {"grams": 3.0}}}
    cal = experiment_from_dict({
        "kind": "calibration", "name": "sweeps", "pressure_start_bar": 0.0, "pressure_stop_bar": 2.0,
        "pressure_step_bar": 0.2, "dwell_s": 0.5, "average_samples": 5, "seed": 0, "rig": rig})
    trk = experiment_from_dict({
        "kind": "tracking", "name": "tracking", "dwell_s": 0.3, "average_samples": 5, "seed": 1, "rig": rig,
        "paths": [{"name": "circle", "shape": "circle", "radius_m": 0.03, "z_m": 0.12, "n": 40},
                  {"name": "square", "shape": "square", "half_side_m": 0.03, "z_m": 0.12, "n": 40}]})
    logs = [pd.read_csv(Path(run_experiment(e, None, out=str(tmp_path), progress=False, report=False)["run_dir"])
                        / "log.csv") for e in (cal, trk)]
    log = pd.concat(logs, ignore_index=True).drop(columns=["p1", "p2", "p3"])
    d = diagnose(log)
    print(d["message"])
    assert [e["name"] for e in d["effects"]] == ["tip_mass"], d["message"]
    assert d["effects"][0]["parameters"]["grams"] == pytest.approx(3.0, rel=0.05)
    assert "a lag of the delivered pressure cannot be identified" in d["message"]


# issue 26: "re-seeding the noise of any test set changes no verdict (a test over 5 seeds)", for the
# six families of item 1 on the data sets of tests/test_families_diagnose.py (there with seed 0)
FAMILY_SETS = {
    "group_gain": ({"group_gain": {"gains": [1.0, 0.88, 1.06]}}, False),
    "mount_tilt": ({"mount_tilt": {"about_x_deg": 4.0, "about_y_deg": -3.0}}, True),
    "sensor_scale": ({"sensor_scale": {"factor": 1.015}}, False),
    "modulus_shape": ({"modulus_shape": {"high_kpa": -30.0}}, False),
    "group_rotation": ({"group_rotation": {"angles_deg": [0.0, 6.0, 0.0]}}, False),
}


@pytest.mark.parametrize("family", sorted(FAMILY_SETS) + ["pressure_hysteresis"])
def test_each_new_family_gives_the_same_verdict_for_five_noise_seeds(family):
    from test_families_diagnose import check_alone, rig_table, updown_log

    verdicts = []
    for seed in range(5):
        if family == "pressure_hysteresis":
            res = diagnose(updown_log({"pressure_hysteresis": {"width_bar": 0.08}}, seed=seed))
        else:
            effects, hung = FAMILY_SETS[family]
            res = diagnose(rig_table(effects, seed=seed, hung=hung))
        print(family, seed, res["verdict"], [e["name"] for e in res["effects"]], res["explanation"])
        check_alone(res, family)
        verdicts.append(([e["name"] for e in res["effects"]], res["verdict"], res["explanation"]))
    assert all(v == verdicts[0] for v in verdicts), verdicts
