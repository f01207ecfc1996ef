"""Absolute stiffness in calibration (issue 20, item 3): the loaded stage of `softcli calibrate`.

The simulated rig hides a stiffness_scale (and an axial_stiffness_scale) on its true robot, which
otherwise is configs/robot.yaml; the bending tests cannot see stiffness_scale (it multiplies the
fluid loads too). Known weights at the tip at a few poses must give it back within 5 % of the
rig's truth, with an uncertainty; what the data cannot see is said and not written. The
calibrations here are short (coarse pressure steps, no tracking paths) to keep the tests fast.
"""
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml
from typer.testing import CliRunner

from softcli.cli import app
from softcli.config import load_robot_config, robot_config_from_dict
from softcli.errors import InputError
from softcli.experiments.calibrate import _no_load_source, calibrate
from softcli.experiments.kinds.calibration import CalibrationKind, load_direction, load_source
from softcli.experiments.spec import experiment_from_dict
from softcli.model import RobotModel
from softcli.rig.base import Load, Rig
from softcli.rig.sim import SimRig

ROOT = Path(__file__).resolve().parents[1]
RIG_SIM = ROOT / "configs" / "rig-sim.yaml"


def short_experiment(loaded="default", **changes):
    """Single-group bending tests in 0.2 bar steps (0.5 s dwell), no tracking; the given loaded stage."""
    d = {"kind": "calibration", "name": "calibration-loaded", "pressure_step_bar": 0.2, "dwell_s": 0.5,
         "average_samples": 10, "dual": False, "refine_path": None, "validate_paths": []}
    if loaded == "default":
        loaded = {"poses_bar": [[0.8, 0, 0], [1.0, 1.0, 1.0]], "loads_g": [0, 5, 10], "directions": ["x", "z"],
                  "hold_s": 1.0}
    if loaded is not None:
        d["loaded"] = loaded
    d.update(changes)
    return experiment_from_dict(d, "test calibration (loaded)")


def rig_yaml(path: Path, effects: dict) -> Path:
    """configs/rig-sim.yaml (tracker noise, regulator resolution) with hidden effects on its robot."""
    d = yaml.safe_load(RIG_SIM.read_text())
    d["effects"] = effects
    path.write_text(yaml.safe_dump(d))
    return path


TRUTHS = {
    "stiffer": {"stiffness_scale": {"factor": 2.0}, "axial_stiffness_scale": {"factor": 1.5}},
    "softer": {"stiffness_scale": {"factor": 0.5}},
}


@pytest.fixture(scope="module", params=sorted(TRUTHS))
def calibrated(request, tmp_path_factory):
    tmp = tmp_path_factory.mktemp(request.param)
    truth = TRUTHS[request.param]
    rig = rig_yaml(tmp / "rig.yaml", truth)
    written = tmp / "robot.calibrated.yaml"
    res = calibrate(short_experiment(), out=str(tmp), write_config=str(written), rig_config=str(rig))
    return {"truth": truth, "res": res, "written": written}


def true_factor(truth, name):
    return float((truth.get(name) or {}).get("factor", 1.0))


# ---------------------------------------------------------------------------------------------
# recovery against the rig's truth
# ---------------------------------------------------------------------------------------------
def test_stiffness_scale_is_recovered_within_5_percent_and_written(calibrated):
    res, truth = calibrated["res"], calibrated["truth"]
    s_true = true_factor(truth, "stiffness_scale")
    sc = res["absolute_stiffness"]["scales"]["stiffness_scale"]
    assert res["absolute_stiffness"]["calibrated"] and sc["identified"]
    assert abs(sc["factor"] / s_true - 1.0) < 0.05, sc
    # its 1 sigma is a real, small number, and the truth is within a few of it
    assert 0 < sc["sigma"] < 0.02 * sc["factor"]
    assert abs(sc["factor"] - s_true) < 6 * sc["sigma"] + 0.01 * s_true
    cfg = load_robot_config(calibrated["written"])
    assert cfg.effects["stiffness_scale"]["factor"] == pytest.approx(sc["factor"], rel=1e-4)
    head = calibrated["written"].read_text().splitlines()[:4]
    assert any("stiffness_scale: factor =" in ln and "+/-" in ln for ln in head)


def test_axial_stiffness_scale_is_recovered_where_the_poses_see_it(calibrated):
    """Every group at 1 bar elongates the robot by f_P / (a E A): the unloaded tips see a."""
    res, truth = calibrated["res"], calibrated["truth"]
    a_true = true_factor(truth, "axial_stiffness_scale")
    ax = res["absolute_stiffness"]["scales"]["axial_stiffness_scale"]
    assert ax["identified"], ax
    assert abs(ax["factor"] / a_true - 1.0) < 0.05, ax
    assert load_robot_config(calibrated["written"]).effects["axial_stiffness_scale"]["factor"] == pytest.approx(
        ax["factor"], rel=1e-4)


def test_the_calibrated_model_predicts_the_true_robots_loaded_tips(calibrated):
    """Independent of the fit's own residuals: the written config against the rig's true robot
    (configs/robot.yaml with the hidden effects), at a pose and a load the stage did not use."""
    true = RobotModel(robot_config_from_dict({**load_robot_config(None).to_dict(), "effects": calibrated["truth"]}))
    model = RobotModel(load_robot_config(calibrated["written"]))
    nominal = RobotModel(load_robot_config(None))
    P, F = [0.0, 0.6, 0.3], [0.0, -0.06, 0.0]
    d_true = true.forward(P, tip_force=F).tip - true.forward(P).tip
    d_cal = model.forward(P, tip_force=F).tip - model.forward(P).tip
    d_nom = nominal.forward(P, tip_force=F).tip - nominal.forward(P).tip
    err = np.linalg.norm(d_cal - d_true) / np.linalg.norm(d_true)
    assert err < 0.05
    assert np.linalg.norm(d_nom - d_true) / np.linalg.norm(d_true) > 0.3  # the nominal model is far off


def test_the_summary_and_calibration_json_record_the_scales(calibrated):
    res = calibrated["res"]
    run_dir = Path(res["run_dir"])
    summary = json.loads((run_dir / "summary.json").read_text())["calibration"]["absolute_stiffness"]
    saved = json.loads((run_dir / "calibration.json").read_text())["absolute_stiffness"]
    sc = res["absolute_stiffness"]["scales"]["stiffness_scale"]
    assert summary["calibrated"] and summary["stiffness_scale"]["written"]
    assert summary["stiffness_scale"]["factor"] == pytest.approx(sc["factor"])
    assert summary["stiffness_scale"]["sigma"] == pytest.approx(sc["sigma"])
    assert saved["iterations"] and len(saved["iterations"]) <= 6
    assert any("absolute stiffness from the loaded stage" in n for n in res["notes"])
    # the loaded rows stay out of the bending identification and its per-test summary
    assert all(not c.startswith("loaded") for c in json.loads((run_dir / "summary.json").read_text())["conditions"])


# ---------------------------------------------------------------------------------------------
# identifiability: axial not seen -> said, not written
# ---------------------------------------------------------------------------------------------
def test_lateral_loads_at_the_straight_pose_do_not_see_axial_stiffness(tmp_path):
    """Only the unpressurised pose, pulled sideways: nothing elongates (but for the rod's own
    weight, which a stiffened robot hardly feels), so a is not seen. The calibration says so, does
    not write it, and still recovers stiffness_scale."""
    truth = TRUTHS["stiffer"]
    rig = rig_yaml(tmp_path / "rig.yaml", truth)
    exp = short_experiment({"poses_bar": [[0, 0, 0]], "loads_g": [0, 10, 20], "directions": ["x", "y"],
                            "hold_s": 1.0}, pressure_step_bar=0.4, dwell_s=0.3)
    written = tmp_path / "robot.calibrated.yaml"
    res = calibrate(exp, out=str(tmp_path), write_config=str(written), rig_config=str(rig))
    ax = res["absolute_stiffness"]["scales"]["axial_stiffness_scale"]
    assert not ax["identified"] and "1-sigma" in ax["why"]
    assert any("axial_stiffness_scale is not seen" in n for n in res["notes"])
    assert res["absolute_stiffness"]["fit"]["free"] == ["stiffness_scale"]
    sc = res["absolute_stiffness"]["scales"]["stiffness_scale"]
    assert sc["identified"] and abs(sc["factor"] / true_factor(truth, "stiffness_scale") - 1.0) < 0.05
    cfg = load_robot_config(written)
    assert "axial_stiffness_scale" not in cfg.effects and "stiffness_scale" in cfg.effects
    assert any("axial_stiffness_scale: not identified" in ln for ln in written.read_text().splitlines()[:4])
    summary = json.loads((Path(res["run_dir"]) / "summary.json").read_text())["calibration"]["absolute_stiffness"]
    assert summary["axial_stiffness_scale"]["written"] is False and summary["stiffness_scale"]["written"]


# ---------------------------------------------------------------------------------------------
# no load source: said plainly
# ---------------------------------------------------------------------------------------------
def test_without_a_loaded_stage_it_says_absolute_stiffness_was_not_calibrated(tmp_path):
    exp = tmp_path / "calibration.yaml"
    d = {"kind": "calibration", "name": "no-loads", "pressure_step_bar": 0.4, "dwell_s": 0.3, "single": True,
         "dual": False, "validate_paths": []}
    exp.write_text(yaml.safe_dump(d))
    out = tmp_path / "robot.calibrated.yaml"
    r = CliRunner().invoke(app, ["calibrate", str(exp), "--out", str(tmp_path), "--write-config", str(out),
                                 "--no-report", "--json"])
    assert r.exit_code == 0, r.output
    assert "absolute stiffness was not calibrated" in r.stderr
    assert "no loaded stage" in r.stderr
    res = json.loads(r.stdout)
    assert res["absolute_stiffness"]["calibrated"] is False
    assert any(w.startswith("absolute stiffness was not calibrated") for w in res["warnings"])
    summary = json.loads((Path(res["run_dir"]) / "summary.json").read_text())
    assert summary["calibration"]["absolute_stiffness"]["calibrated"] is False
    assert "not calibrated" in summary["calibration"]["absolute_stiffness"]["reason"]
    cfg = load_robot_config(out)
    assert "stiffness_scale" not in (cfg.effects or {})
    assert "absolute stiffness was not calibrated" in out.read_text().splitlines()[1]


class _NoLoads(Rig):
    """A rig that keeps the base set_load: it cannot apply a load."""

    def close(self): ...
    def vent(self): ...
    def set_pressures(self, p): ...
    def read(self): ...
    def wait(self, s): ...
    def time(self): return 0.0


class _Operator(_NoLoads):
    class cfg:
        operator_prompts = False
        load_link = None

    def set_load(self, load):
        self.load = load or Load()


def test_a_rig_that_cannot_apply_loads_and_has_no_operator_is_no_load_source():
    assert load_source(SimRig()) == (True, "applied by the rig")
    ok, why = load_source(_NoLoads())
    assert not ok and "cannot apply loads" in why
    ok, why = load_source(_Operator())
    assert not ok and "operator" in why
    # its rows say so, and the calibration turns that into its reason
    pts = pd.DataFrame([{"condition": "loaded-x-pose1-r1", "test": "loaded", "load_source": 0,
                         "note": f"no load source: {why}", "x": np.nan, "y": np.nan, "z": np.nan}])
    reason = _no_load_source(short_experiment(), pts)
    assert reason is not None and "no load source" in reason and "operator" in reason


def test_a_loaded_stage_on_a_rig_without_a_load_source_moves_nothing_and_says_so(tmp_path, monkeypatch):
    """The stage's rows say why (load_source 0, a note), and the calibration does not invent a scale."""
    import softcli.experiments.kinds.calibration as kind

    monkeypatch.setattr(kind, "load_source", lambda rig: (False, "the test rig cannot apply loads"))
    exp = short_experiment({"poses_bar": [[0.8, 0, 0]], "loads_g": [10], "directions": ["x"]},
                           pressure_step_bar=0.4, dwell_s=0.3)
    written = tmp_path / "robot.calibrated.yaml"
    res = calibrate(exp, out=str(tmp_path), write_config=str(written), rig_config=str(RIG_SIM))
    pts = pd.read_csv(Path(res["run_dir"]) / "points.csv")
    stage = pts[pts["test"] == "loaded"]
    assert len(stage) == 2 and (stage["load_source"] == 0).all() and stage["x"].isna().all()
    assert stage["note"].str.contains("the test rig cannot apply loads").all()
    a = res["absolute_stiffness"]
    assert a["calibrated"] is False and "the test rig cannot apply loads" in a["reason"]
    assert any(w.startswith("absolute stiffness was not calibrated: no load source") for w in res["warnings"])
    assert "stiffness_scale" not in (load_robot_config(written).effects or {})


# ---------------------------------------------------------------------------------------------
# the schema: one clear line per bad field
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("loaded, match", [
    ({"poses_bar": [[0.5, 0.0]]}, r"loaded: poses_bar\[0\]"),
    ({"poses_bar": [[0.5, 0, 3.0]]}, r"loaded: poses_bar\[0\].*allowed 0 to 2"),
    ({"poses_bar": [[0.5, 0, 0]], "loads_g": [0, 0]}, r"loaded: loads_g = \[0.0, 0.0\]: give at least one load"),
    ({"poses_bar": [[0.5, 0, 0]], "directions": ["x", "x"]}, r"loaded: directions"),
    ({"poses_bar": []}, r"loaded: poses_bar = \[\]"),
])
def test_bad_loaded_stages_are_refused_with_the_field_named(loaded, match):
    with pytest.raises(InputError, match=match):
        CalibrationKind().build(short_experiment(loaded), RobotModel(load_robot_config(None)))


def test_bad_types_in_the_loaded_stage_are_refused_by_the_schema():
    with pytest.raises(Exception, match="directions"):
        short_experiment({"poses_bar": [[0.5, 0, 0]], "directions": ["up"]})
    with pytest.raises(Exception, match="loads_g"):
        short_experiment({"poses_bar": [[0.5, 0, 0]], "loads_g": [-5]})


def test_docs_quote_the_committed_thesis_rig_calibration():
    """docs/calibration.md's thesis-rig table is data/calibration/thesis-rig.json (the command's
    own output), and its errors are against the rig's true robot as configs/robot-thesis.yaml has it."""
    import json
    import re
    from pathlib import Path

    import yaml

    root = Path(__file__).resolve().parents[1]
    d = json.loads((root / "data" / "calibration" / "thesis-rig.json").read_text())
    md = (root / "docs" / "calibration.md").read_text()
    block = md.split("<!-- thesis-rig", 1)[1].split("\n\n", 1)[0]
    truth = (yaml.safe_load((root / "configs" / "robot-thesis.yaml").read_text())["effects"])
    true_s = truth["stiffness_scale"]["factor"]
    true_a = (truth.get("axial_stiffness_scale") or {}).get("factor", 1.0)
    for name, true in (("stiffness_scale", true_s), ("axial_stiffness_scale", true_a)):
        sc = d["absolute_stiffness"]["scales"][name]
        row = next(line for line in block.splitlines() if line.startswith(f"| {name} |"))
        cells = [c.strip() for c in row.strip("|").split("|")]
        assert float(cells[1]) == pytest.approx(sc["factor"], abs=5e-5)
        assert float(cells[2]) == pytest.approx(true)
        err = 100 * (sc["factor"] - true) / true
        assert cells[3].replace("−", "-") == f"{err:+.2f} %"
        assert abs(err) < 5.0  # the acceptance: within 5 % of the rig's truth
        assert re.match(rf"{sc['sigma']:.4f} \({sc['rel_sigma_pct']:.2f} %\)", cells[4])
