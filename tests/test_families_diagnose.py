"""diagnose names and recovers each effect family of issue 26 item 1 (group_gain, mount_tilt,
sensor_scale) hidden in the simulated rig, at 0.5 mm tracker noise (RMS per axis): the family alone,
its parameters within 10 % (or the absolute tolerance stated), the held-out error within 1.2x the
noise floor; and item 6: the config `--write-config` writes, given back with the same data, says
"none".

The tables are small on purpose (the suite's time budget): pressures held on the simulated rig
(single-group sweeps of each group, pairs, equal pressures; 3 samples a dwell, no time column, so
the time effects are not tried), a 20 g load hung from the tip at four poses where the family is one
that a hung load separates."""
import copy

import numpy as np
import pandas as pd
import pytest
import yaml

from softcli.analysis.diagnose import diagnose
from softcli.config import RigSimConfig, load_rig_sim_config, model_from_dict
from softcli.rig.base import Load
from softcli.rig.sim import SimRig

NOISE_MM = 0.5
SWEEPS = {f"g{g + 1}": [tuple(p if k == g else 0.0 for k in range(3)) for p in (0.3, 0.6, 0.9, 1.2, 1.5)]
          for g in range(3)}
SWEEPS["pairs"] = [(0.6, 0.3, 0.0), (0.0, 0.6, 0.3), (0.3, 0.0, 0.6), (0.8, 0.8, 0.0), (0.0, 0.8, 0.8)]
SWEEPS["equal"] = [(0.0, 0.0, 0.0), (0.5, 0.5, 0.5), (1.0, 1.0, 1.0)]
HUNG = [(0.0, 0.0, 0.0), (0.8, 0.0, 0.0), (0.0, 0.8, 0.0), (0.0, 0.0, 0.8)]


def rig_table(effects: dict, seed: int = 0, hung: bool = False, samples: int = 3) -> pd.DataFrame:
    d = copy.deepcopy(load_rig_sim_config(None).to_dict())
    d["effects"] = effects
    d["tracker"]["noise_mm"] = NOISE_MM
    rig = SimRig(model_from_dict(RigSimConfig, d, "test"), seed=seed)
    plan = [(name, P, Load()) for name, sets in SWEEPS.items() for P in sets]
    if hung:
        plan += [("hang20g", P, Load("hanging", grams=20)) for P in HUNG]
    rows = []
    for cond, P, load in plan:
        rig.set_pressures(P)
        rig.set_load(load)
        rig.wait(0.4)
        for _ in range(samples):
            s = rig.read()
            F = load.force(s.position, s.t)  # what the bench knows: the weight along the configured gravity
            rows.append({"condition": cond, **{f"p{k + 1}_cmd": P[k] for k in range(3)},
                         **{f"p{k + 1}": s.pressures_bar[k] for k in range(3)},
                         "x": s.position[0], "y": s.position[1], "z": s.position[2],
                         "fx": F[0], "fy": F[1], "fz": F[2]})
    return pd.DataFrame(rows)


def check_alone(res, name):
    assert res["verdict"] == "effect", res["message"]
    assert [e["name"] for e in res["effects"]] == [name], res["message"]
    assert res["heldout_rmse_after_mm"] <= 1.2 * res["noise_floor_mm"], res["message"]
    return res["effects"][0]["parameters"]


def test_group_gain_is_named_alone_and_its_config_then_says_none(tmp_path):
    """One weak group (0.88) and one strong (1.06): regulator_gain's common gain cannot explain it;
    each gain within 10 % of its deviation from 1 (or 0.005). Then item 6: the written config,
    given back with the same data, leaves nothing to add."""
    truth = [1.0, 0.88, 1.06]
    df = rig_table({"group_gain": {"gains": truth}})
    out = tmp_path / "refined.yaml"
    res = diagnose(df, write_config=out)
    gains = check_alone(res, "group_gain")["gains"]
    for g, t in zip(gains, truth):
        assert abs(g - t) <= max(0.1 * abs(t - 1.0), 0.005), (gains, truth)
    assert res["config_written"] == str(out)
    written = yaml.safe_load(out.read_text())
    assert written["effects"]["group_gain"]["gains"] == pytest.approx(gains, abs=1e-4)
    again = diagnose(df, out)
    assert again["verdict"] == "none" and again["explanation"] == "agrees", again["message"]
    assert again["heldout_rmse_before_mm"] <= 1.2 * again["noise_floor_mm"]


def test_mount_tilt_is_named_alone_with_both_angles():
    """A 5 degree tilt (4 about x, -3 about y): the sag sideways under the rod's own weight (0.3-0.5 mm
    per degree) and the hung load's swing; each angle within 10 % of the tilt (0.5 degrees)."""
    truth = {"about_x_deg": 4.0, "about_y_deg": -3.0}
    res = diagnose(rig_table({"mount_tilt": truth}, hung=True))
    p = check_alone(res, "mount_tilt")
    assert abs(p["about_x_deg"] - 4.0) <= 0.5 and abs(p["about_y_deg"] + 3.0) <= 0.5, p


def test_sensor_scale_is_named_alone():
    """A 1.5 % registration scale: 1.7 mm along the axis at rest; within 10 % of its deviation from 1."""
    res = diagnose(rig_table({"sensor_scale": {"factor": 1.015}}))
    p = check_alone(res, "sensor_scale")
    assert abs(p["factor"] - 1.015) <= 0.1 * 0.015, p


def test_modulus_shape_is_named_alone():
    """E 30 kPa lower at p_max (2 bar), 11 kPa at 1 bar, unchanged at 0: within 10 % (3 kPa)."""
    res = diagnose(rig_table({"modulus_shape": {"high_kpa": -30.0}}))
    p = check_alone(res, "modulus_shape")
    assert abs(p["high_kpa"] + 30.0) <= 3.0, p


def test_group_rotation_is_named_alone():
    """Group 2 cast 6 degrees off its place (the others where laid out): each angle within 0.6 degrees."""
    truth = [0.0, 6.0, 0.0]
    res = diagnose(rig_table({"group_rotation": {"angles_deg": truth}}))
    p = check_alone(res, "group_rotation")
    assert np.max(np.abs(np.subtract(p["angles_deg"], truth))) <= 0.6, p


UPDOWN = (0.2, 0.5, 0.9, 1.4, 1.0, 0.6, 0.3, 0.0)  # steps of 0.2 to 0.5 bar, up then down


def updown_log(effects: dict, seed: int = 0, dwell_s: float = 0.6, samples: int = 5) -> pd.DataFrame:
    """A log with time and measured pressures: each group swept up and down from rest, the last
    `samples` tracker frames of each dwell (a log.csv thinned to its settled rows)."""
    d = copy.deepcopy(load_rig_sim_config(None).to_dict())
    d["effects"] = effects
    d["tracker"]["noise_mm"] = NOISE_MM
    rig = SimRig(model_from_dict(RigSimConfig, d, "test"), seed=seed)
    rate = float(d["tracker"]["rate_hz"])
    rows = []
    plan = [("rest", (0.0, 0.0, 0.0))] + [(f"g{g + 1}", tuple(p if k == g else 0.0 for k in range(3)))
                                          for g in range(3) for p in UPDOWN]
    for cond, P in plan:
        rig.set_pressures(P)
        rig.wait(dwell_s - samples / rate)
        for _ in range(samples):
            s = rig.read()
            rows.append({"t": s.t, "condition": cond, **{f"p{k + 1}_cmd": P[k] for k in range(3)},
                         **{f"p{k + 1}": s.pressures_bar[k] for k in range(3)},
                         "x": s.position[0], "y": s.position[1], "z": s.position[2]})
    return pd.DataFrame(rows)


def test_pressure_hysteresis_is_named_alone_where_the_dwells_are_approached_from_both_sides():
    """A 0.08 bar dead band: each dwell delivered 0.04 bar behind the motion, for good (a lag would
    have settled); within 10 % (0.008 bar)."""
    res = diagnose(updown_log({"pressure_hysteresis": {"width_bar": 0.08}}))
    assert res["time_effects_tried"] and res["pressure_input"] == "measured", res["notes"]
    p = check_alone(res, "pressure_hysteresis")
    assert abs(p["width_bar"] - 0.08) <= 0.008, p
