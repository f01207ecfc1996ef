"""Calibration (issue 6): E(p) from bending tests, dE refined on the circle, cross-validated.

The simulated rig hides a true E(p) that differs from configs/robot.yaml (E(0) = 238 instead of
256 kPa, E(2 bar) = 154 instead of 187 kPa), with the tracker noise and regulator resolution on.
The whole default calibration runs once per module (a few seconds) and the numbers of the issue
are checked on its result.
"""
import copy
import json
import math

import numpy as np
import pandas as pd
import pytest
import yaml

from softcli.analysis.calibration import e_curve_kpa, identify_modulus, modulus_dict
from softcli.config import default_robot_dict, load_robot_config, robot_config_from_dict
from softcli.errors import InfeasibleError
from softcli.experiments.calibrate import TrackingRunner, calibrate, refine_offset
from softcli.experiments.kinds.calibration import calibration_tests
from softcli.experiments.runner import run_experiment
from softcli.experiments.spec import experiment_from_dict
from softcli.model import RobotModel
from pathlib import Path

EXPERIMENT = Path(__file__).resolve().parents[1] / "experiments" / "calibration.yaml"
TRUE_LAW = {"a_kpa": 200.0, "b_kpa": 50.0, "c": 1.0, "d_per_bar": 1.3}
P_GRID = np.linspace(0.0, 2.0, 201)


def experiment(rig=None, **changes):
    d = yaml.safe_load(EXPERIMENT.read_text())
    d.update(changes)
    if rig is not None:
        d["rig"] = rig
    return experiment_from_dict(d, "test calibration")


def robot_yaml(path, law=None, **group0):
    d = default_robot_dict()
    d["modulus"].update(law or {})
    d["chambers"]["groups"][0].update(group0)
    path.write_text(yaml.safe_dump(d))
    return d


def rel_err_pct(modulus, true_modulus, p=P_GRID):
    return 100.0 * (e_curve_kpa(modulus, p) / e_curve_kpa(true_modulus, p) - 1.0)


@pytest.fixture(scope="module")
def truth(tmp_path_factory):
    path = tmp_path_factory.mktemp("truth") / "robot.true.yaml"
    d = robot_yaml(path, TRUE_LAW)
    return {"path": path, "modulus": d["modulus"]}


@pytest.fixture(scope="module")
def calibrated(truth, tmp_path_factory):
    """The full default calibration (experiments/calibration.yaml) against the hidden truth."""
    out = tmp_path_factory.mktemp("results")
    written = out / "robot.calibrated.yaml"
    res = calibrate(experiment({"robot": str(truth["path"])}), out=str(out), write_config=str(written))
    return res


# ---------------------------------------------------------------------------------------------
# the numbers of the issue
# ---------------------------------------------------------------------------------------------
def test_bending_tests_recover_the_true_modulus_within_2_percent_over_0_to_2_bar(calibrated, truth):
    ident = modulus_dict(calibrated["identified"])
    err_ident = rel_err_pct(ident, truth["modulus"])
    err_final = rel_err_pct(calibrated["modulus"], truth["modulus"])
    # the whole range, p = 0 included: E(0) is the fit's extrapolation from the 0.1 bar step
    assert np.abs(err_ident).max() < 2.0
    assert np.abs(err_final).max() < 2.0
    # and much better than 2 %: the bending identification alone is within 0.2 %
    assert np.abs(err_ident).max() < 0.2
    # configs/robot.yaml is not: the test is not trivial
    nominal = load_robot_config(None).modulus.model_dump()
    assert np.abs(rel_err_pct(nominal, truth["modulus"])).max() > 10.0


def test_fit_uncertainties_are_from_the_jacobian_and_cover_the_true_parameters(calibrated):
    sig = calibrated["uncertainty"]
    ident = calibrated["identified"]
    for k, v in TRUE_LAW.items():
        assert 0 < sig[k] < 0.05 * abs(v)
        assert abs(ident[k] - v) < 5 * sig[k], k
    cov = np.array(calibrated["identified"]["covariance"])
    assert np.allclose(np.sqrt(np.diag(cov)), [sig[k] for k in TRUE_LAW])
    assert calibrated["identified"]["fit"]["converged"]


def test_steps_at_zero_pressure_are_skipped_and_said(calibrated):
    steps = pd.DataFrame(calibrated["steps"])
    zero = steps[steps["pressure_bar"] == 0]
    assert len(zero) == 6 and not zero["used"].any()
    assert all("unidentifiable" in n for n in zero["note"])
    assert any("unidentifiable" in n for n in calibrated["notes"])
    # every other step identifies E*, past 180 deg too (the folded angle is unfolded)
    rest = steps[steps["pressure_bar"] > 0]
    assert rest["used"].all()
    assert rest["theta_unfolded_deg"].max() > 300 and rest["theta_deg"].max() <= 180
    assert calibrated["warnings"] == []


def test_circle_rmse_drops_at_least_40_percent_and_reaches_the_noise_floor(calibrated):
    before, after = calibrated["rmse_before_mm"]["circle"], calibrated["rmse_after_mm"]["circle"]
    floor = calibrated["noise_floor_mm"]["total_mm"]
    assert calibrated["reduction_pct"]["circle"] >= 40.0
    assert after <= 0.6 * before
    assert after - floor <= 0.5
    # the floor is the tracker scatter (0.3 mm/axis over 5 samples) and the 0.01 bar resolution
    assert 0.2 < calibrated["noise_floor_mm"]["measurement_mm"] < 0.3
    assert calibrated["noise_floor_mm"]["quantisation_mm"] > 0


def test_square_and_heart_after_calibration_are_within_20_percent_of_the_circle(calibrated):
    ra = calibrated["rmse_after_mm"]
    for path in ("square", "heart"):
        assert abs(ra[path] / ra["circle"] - 1.0) <= 0.2, (path, ra)
        assert ra[path] < calibrated["rmse_before_mm"][path]


def test_refinement_runs_the_seed_grid_then_a_bounded_search(calibrated):
    ref = calibrated["refine"]
    assert [g["delta_kpa"] for g in ref["grid"]] == [0.0, -15.0, -30.0, -45.0]
    assert ref["grid"][0]["rmse_mm"] == min(g["rmse_mm"] for g in ref["grid"])  # no hidden offset here
    assert 1 <= len(ref["search"]) <= 8
    assert abs(calibrated["modulus"]["delta_kpa"]) < 3.0


def test_calibrated_config_written_and_the_run_directory_keeps_the_result(calibrated):
    cfg = load_robot_config(calibrated["config_written"])
    for k in ("a_kpa", "b_kpa", "c", "d_per_bar", "delta_kpa"):
        assert getattr(cfg.modulus, k) == pytest.approx(calibrated["modulus"][k])
    run_dir = Path(calibrated["run_dir"])
    saved = json.loads((run_dir / "calibration.json").read_text())
    assert saved["modulus"] == calibrated["modulus"]
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["calibration"]["rmse_after_mm"] == calibrated["rmse_after_mm"]
    assert "conditions" in summary  # the runner's bending summary is kept
    for d in [calibrated["runs"]["before"], calibrated["runs"]["after"], *calibrated["runs"]["tracking"]]:
        assert (Path(d) / "points.csv").is_file()


def test_the_whole_default_calibration_takes_under_3_minutes(calibrated):
    assert calibrated["timing_s"]["total"] < 180.0


# ---------------------------------------------------------------------------------------------
# a hidden dE
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("hidden", [-20.0, -35.0, 10.0])
def test_a_stiffness_offset_only_tracking_sees_is_recovered_within_3_kpa(calibrated, truth, tmp_path, hidden):
    """The seed's situation: bending tests give E(p), tracking under combined actuation sees a
    softer robot. The rig hides dE from the tracking runs only; the model is the identified E(p)."""
    exp = experiment({"robot": str(truth["path"]), "effects": {"modulus_offset": {"delta_kpa": hidden}}})
    model = default_robot_dict()
    model["modulus"] = modulus_dict(calibrated["identified"])
    runner = TrackingRunner(exp, tmp_path, None, "sim", None)
    ref = refine_offset(exp, robot_config_from_dict(model).to_dict(), runner)
    assert abs(ref["best_delta_kpa"] - hidden) < 3.0, ref
    assert ref["evaluations"] <= 12


def test_a_hidden_offset_the_bending_tests_see_goes_into_the_curve(tmp_path):
    """A modulus_offset on the rig shifts the robot everywhere: the bending tests absorb it in E(p),
    and the calibrated curve is the nominal one shifted by it (coarse steps keep this test short)."""
    hidden = -25.0
    exp = experiment({"effects": {"modulus_offset": {"delta_kpa": hidden}}}, pressure_step_bar=0.2,
                     dwell_s=0.5, refine_delta_kpa=[0.0, -15.0], validate_paths=[])
    res = calibrate(exp, out=str(tmp_path), write_config=None)
    nominal = load_robot_config(None).modulus.model_dump()
    shift = e_curve_kpa(res["modulus"], P_GRID) - e_curve_kpa(nominal, P_GRID)
    assert np.abs(shift - hidden).max() < 3.0
    assert res["reduction_pct"]["circle"] >= 40.0
    assert res["config_written"] is None


# ---------------------------------------------------------------------------------------------
# diagnostics: say what goes wrong
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def bending_points(calibrated):
    return pd.read_csv(Path(calibrated["run_dir"]) / "points.csv")


def test_a_saturating_angle_is_named_excluded_and_the_rest_still_identifies_e(bending_points, truth):
    pts = bending_points.copy()
    m = pts["condition"] == "single-2"
    pts.loc[m, "theta_deg"] = np.minimum(pts.loc[m, "theta_deg"], 60.0)  # the angle stops at 60 deg
    res = identify_modulus(pts, None)
    sat = [w for w in res["warnings"] if w.startswith("single-2") and "saturates" in w]
    assert len(sat) == 1 and "excluded" in sat[0]
    steps = pd.DataFrame(res["steps"])
    s2 = steps[steps["condition"] == "single-2"]
    assert (s2["note"] == "saturated").sum() >= 10
    assert np.abs(rel_err_pct(res, truth["modulus"])).max() < 0.5


def synthetic_points(e_of_p, pressures, robot=None):
    """Noise-free bending steps of a robot whose E at each step is e_of_p(p) (constant-E solves)."""
    rows = []
    for name, groups in calibration_tests(3):
        for p in pressures:
            d = copy.deepcopy(robot or default_robot_dict())
            d["modulus"].update(law="constant", constant_kpa=float(e_of_p(p)), delta_kpa=0.0)
            m = RobotModel(robot_config_from_dict(d))
            P = np.zeros(3)
            P[list(groups)] = p
            rows.append({"condition": name, "test": "single" if len(groups) == 1 else "dual",
                         "groups": "".join(str(g + 1) for g in groups), "pressure_bar": p,
                         **{f"p{i + 1}_cmd": P[i] for i in range(3)},
                         "theta_deg": m.forward(P, warm=False).bending_angle_deg})
    return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def nominal_points():
    law = load_robot_config(None).modulus
    return synthetic_points(law.e_kpa, np.round(np.arange(0.0, 2.01, 0.1), 2)), law.model_dump()


def test_a_non_monotonic_series_given_directly_is_named_and_excluded(nominal_points):
    pts, law = nominal_points
    pts = pts.copy()  # no tip positions: past 180 deg the branch follows E(p) from step to step
    m = (pts["condition"] == "dual-23") & pts["pressure_bar"].between(0.75, 1.05)
    pts.loc[m, "theta_deg"] *= 0.5  # the sensor slipped for four steps
    res = identify_modulus(pts, None)
    bad = [w for w in res["warnings"] if "non-monotonic" in w]
    assert len(bad) == 1 and bad[0].startswith("dual-23") and "excluded" in bad[0]
    steps = pd.DataFrame(res["steps"])
    assert set(steps.loc[steps["note"] == "non-monotonic", "pressure_bar"]) == {0.8, 0.9, 1.0}
    assert np.abs(rel_err_pct(res, law)).max() < 0.05


def test_noise_free_steps_give_back_the_law_exactly(nominal_points):
    pts, law = nominal_points
    res = identify_modulus(pts, None)
    assert res["warnings"] == []
    assert np.abs(rel_err_pct(res, law)).max() < 0.01
    assert max(abs(res[k] - law[k]) for k in ("a_kpa", "b_kpa")) < 0.05


def test_a_leaking_group_is_named_and_its_tests_put_aside(tmp_path):
    """Group 1 delivers less bending (its chambers are narrower: 64 % of the fluid force)."""
    robot_yaml(tmp_path / "leaky.yaml", radius_m=0.0018)
    exp = experiment({"robot": str(tmp_path / "leaky.yaml")}, pressure_step_bar=0.2, dwell_s=0.5)
    run = run_experiment(exp, None, out=str(tmp_path), progress=False, report=False)
    res = identify_modulus(pd.read_csv(Path(run["run_dir"]) / "points.csv"), None)
    text = "\n".join(res["warnings"])
    assert "single-1: its E* is" in text and "above the other single tests" in text
    for c in ("dual-12", "dual-31"):
        assert c in text
    steps = pd.DataFrame(res["steps"])
    assert set(steps.loc[steps["used"], "condition"]) == {"single-2", "single-3", "dual-23"}


def test_missing_readings_are_said_and_nothing_identifiable_raises(nominal_points):
    pts, law = nominal_points
    pts = pts.copy()
    pts.loc[(pts["condition"] == "single-3") & (pts["pressure_bar"] > 1.45), "theta_deg"] = np.nan
    res = identify_modulus(pts, None)
    assert any(w.startswith("single-3: no tracker reading") for w in res["warnings"])
    assert np.abs(rel_err_pct(res, law)).max() < 0.05
    pts["theta_deg"] = np.nan
    with pytest.raises(InfeasibleError, match="no bending step"):
        identify_modulus(pts, None)
    with pytest.raises(InfeasibleError):
        identify_modulus(pts.assign(theta_deg=0.0), None)  # nothing bends


def test_an_e_that_goes_non_positive_in_range_is_reported():
    """Steps up to 1 bar of a modulus that falls steeply: the fitted law crosses zero before 2 bar."""
    law = {"a_kpa": 50.0, "b_kpa": 200.0, "c": 1.5, "d_per_bar": 1.0}
    pts = synthetic_points(lambda p: e_curve_kpa(law, p), np.round(np.arange(0.0, 1.01, 0.1), 2))
    res = identify_modulus(pts, None)
    assert any("goes non-positive" in w for w in res["warnings"])
    assert res["e_min_kpa"] < 0


def test_a_constant_modulus_is_fitted_as_a_constant_not_a_failed_fit():
    pts = synthetic_points(lambda p: 180.0, np.round(np.arange(0.0, 2.01, 0.2), 2))
    res = identify_modulus(pts, None)
    assert res["warnings"] == []
    assert res["fit"]["law"] == "constant" and res["b_kpa"] == 0.0
    assert res["a_kpa"] == pytest.approx(180.0, rel=1e-4)
    assert res["uncertainty"]["c"] is None


def test_a_rotated_tracker_frame_is_said_and_does_not_bias_e(tmp_path):
    """The bending angle does not depend on the azimuth: a registration error (frame_rotation)
    leaves E* alone, and the rotated bending planes are reported, not taken for faults."""
    exp = experiment({"effects": {"frame_rotation": {"yaw_deg": 8.0}}}, pressure_step_bar=0.2, dwell_s=0.5)
    run = run_experiment(exp, None, out=str(tmp_path), progress=False, report=False)
    res = identify_modulus(pd.read_csv(Path(run["run_dir"]) / "points.csv"), None)
    assert len(res["warnings"]) == 1 and "every test bends about +8 deg" in res["warnings"][0]
    assert np.abs(rel_err_pct(res, load_robot_config(None).modulus.model_dump())).max() < 0.2
