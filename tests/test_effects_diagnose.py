"""diagnose names and recovers the effects that bending-only calibration cannot see, on simulated data
with tracker noise (0.3 mm RMS per axis), alone and next to one other effect, and says "none" on
nominal data. stiffness_scale shows only where loads are known, so the data carry known tip loads
(fx, fy, fz): a stiffness-test-like table made on the simulated rig, pressures held, loads hung.
The pairs are marked `slow` (deselect with -m "not slow")."""
import copy

import numpy as np
import pandas as pd
import pytest

from softcli.analysis.diagnose import diagnose
from softcli.config import RigSimConfig, load_rig_sim_config, model_from_dict
from softcli.geometry import rot_to_quat
from softcli.rig.base import Load
from softcli.rig.sim import SimRig

SWEEPS = {f"g{g + 1}": [tuple(p if k == g else 0.0 for k in range(3)) for p in (0.2, 0.4, 0.6, 0.8, 1.0, 1.2)]
          for g in range(3)}
SWEEPS["pairs"] = [(0.6, 0.3, 0.0), (0.0, 0.6, 0.3), (0.3, 0.0, 0.6), (0.8, 0.8, 0.0), (0.0, 0.8, 0.8)]
SWEEPS["equal"] = [(0.0, 0.0, 0.0), (0.4, 0.4, 0.4), (0.8, 0.8, 0.8), (1.2, 1.2, 1.2)]
LOADS = {"free": Load(), "x10g": Load("pulley", grams=10, direction=(1, 0, 0)),
         "y10g": Load("pulley", grams=10, direction=(0, 1, 0)), "hang20g": Load("hanging", grams=20)}


def loaded_table(effects: dict, seed: int = 0, loads=LOADS, settle_s=0.4, samples=4) -> pd.DataFrame:
    """Pressures held and loads hung on the simulated rig with hidden `effects`: the measurement
    columns of docs/interfaces.md, one condition per sweep and load; no time column (the static effects
    are what these tests are about, and without t the time effects are not tried)."""
    d = copy.deepcopy(load_rig_sim_config(None).to_dict())
    d["effects"] = effects
    rig = SimRig(model_from_dict(RigSimConfig, d, "test"), seed=seed)
    rows = []
    for family, configs in SWEEPS.items():
        for load_name, load in loads.items():
            for P in configs:
                rig.set_pressures(P)
                rig.set_load(load)
                rig.wait(settle_s)
                for _ in range(samples):
                    s = rig.read()
                    F = load.force(s.position, s.t)
                    rows.append({"condition": f"{family}-{load_name}",
                                 **{f"p{k + 1}_cmd": P[k] for k in range(3)},
                                 **{f"p{k + 1}": s.pressures_bar[k] for k in range(3)},
                                 "x": s.position[0], "y": s.position[1], "z": s.position[2],
                                 **dict(zip(("qw", "qx", "qy", "qz"), s.quaternion)),
                                 "fx": F[0], "fy": F[1], "fz": F[2]})
    return pd.DataFrame(rows)


_cache = {}


def table(key, effects, **kw):
    if key not in _cache:
        _cache[key] = loaded_table(effects, **kw)
    return _cache[key]


def rel_error(name, fitted, truth):
    """Relative error of a fitted effect: a factor relative to its deviation from 1, an offset vector
    relative to its length, anything else relative to its value."""
    if "factor" in truth:
        return abs(fitted["factor"] - truth["factor"]) / abs(truth["factor"] - 1.0)
    if "offset_mm" in truth:
        f, t = np.array(fitted["offset_mm"]), np.array(truth["offset_mm"])
        return float(np.linalg.norm(f - t) / np.linalg.norm(t))
    if "gain" in truth:
        return abs(fitted["gain"] - truth["gain"]) / abs(truth["gain"] - 1.0)
    return max(abs(fitted[k] - v) / abs(v) for k, v in truth.items())


NEW = {"stiffness_scale": {"factor": 1.6}, "axial_stiffness_scale": {"factor": 2.0},
       "tip_offset": {"offset_mm": [3.0, -2.0, 8.0]}}
PARTNER = {"stiffness_scale": ("sensor_offset", {"offset_mm": [1.5, -1.0, 0.5]}),
           "axial_stiffness_scale": ("modulus_offset", {"delta_kpa": -25.0}),
           "tip_offset": ("tip_mass", {"grams": 4.0})}


def check_found(res, truth: dict, tol=0.03):
    assert res["verdict"] == "effect", res["message"]
    assert sorted(e["name"] for e in res["effects"]) == sorted(truth), res["message"]
    for e in res["effects"]:
        err = rel_error(e["name"], e["parameters"], truth[e["name"]])
        assert err < tol, (e, truth[e["name"]], err)
    assert res["heldout_rmse_after_mm"] <= 1.2 * res["noise_floor_mm"], res["message"]


@pytest.mark.parametrize("name", list(NEW))
def test_each_new_effect_alone_is_named_and_recovered_within_3_percent(name):
    res = diagnose(table(name, {name: NEW[name]}))
    check_found(res, {name: NEW[name]})


@pytest.mark.slow
@pytest.mark.parametrize("name", list(NEW))
def test_each_new_effect_next_to_another_is_named_and_recovered(name):
    other, params = PARTNER[name]
    truth = {name: NEW[name], other: params}
    res = diagnose(table(f"{name}+{other}", truth, seed=5))
    check_found(res, truth)


def test_nominal_loaded_data_says_none():
    res = diagnose(table("nominal", {}))
    assert res["verdict"] == "none", res["message"]
    assert all(not c["significant"] for c in res["candidates"])


# ---------------------------------------------------------------------------------------------
# loaded data: where the disagreement lives, the noise floor, effects that pull the same way
# ---------------------------------------------------------------------------------------------
RIG_NOISE_MM = 0.3 * 3**0.5  # the rig's tracker: 0.3 mm RMS per axis, per row


def test_localisation_says_whether_the_disagreement_grows_with_load():
    res = diagnose(table("stiffness_scale", {"stiffness_scale": NEW["stiffness_scale"]}))
    assert "grows with the known load" in res["localisation"]["before"]["summary"]
    assert len(res["localisation"]["before"]["load"]) == 3
    res = diagnose(table("offset-loaded", {"sensor_offset": {"offset_mm": [2.0, -1.0, 1.0]}}))
    assert "does not grow with the known load" in res["localisation"]["before"]["summary"]


def test_noise_floor_is_the_rigs_noise_and_never_above_a_clean_fit():
    for key, effects in (("nominal", {}), ("tip_offset", {"tip_offset": NEW["tip_offset"]})):
        res = diagnose(table(key, effects))
        assert res["noise_floor_mm"] == pytest.approx(RIG_NOISE_MM, rel=0.1), res["noise_source"]
        assert res["noise_floor_mm"] <= 1.02 * res["rmse_after_mm"]


def test_noise_floor_without_repeats_is_capped_by_the_clean_fit():
    """One row per dwell: the estimate from neighbouring points also counts how the model's error
    changes from point to point; the residual of the fitted model caps it."""
    df = table("stiffness_scale", {"stiffness_scale": NEW["stiffness_scale"]}).iloc[3::4]
    res = diagnose(df)
    assert [e["name"] for e in res["effects"]] == ["stiffness_scale"], res["message"]
    assert "neighbouring points" in res["noise_source"]
    assert res["noise_floor_mm"] <= 1.02 * res["rmse_after_mm"]
    assert res["noise_floor_mm"] == pytest.approx(RIG_NOISE_MM, rel=0.2)


def test_modulus_offset_and_sensor_offset_are_named_as_such_without_loads():
    truth = {"modulus_offset": {"delta_kpa": -25.0}, "sensor_offset": {"offset_mm": [1.5, -1.0, 0.5]}}
    res = diagnose(table("modulus+sensor-free", truth, loads={"free": Load()}, seed=2))
    check_found(res, truth, tol=0.1)  # names first; the 1.9 mm offset comes back within 0.1 mm


def test_stiffness_scale_without_loads_is_not_quietly_picked():
    """Without known loads stiffness_scale shows only as the sag under the robot's own weight, as a
    modulus offset or a gain partly do: the verdict names what it kept, what it could not tell
    apart, and the measurement that would separate them."""
    res = diagnose(table("stiffness-free", {"stiffness_scale": {"factor": 1.6}}, loads={"free": Load()}))
    names = [e["name"] for e in res["effects"]]
    if names != ["stiffness_scale"]:
        open_ties = [a for a in res["ambiguous"] if "stiffness_scale" in a["effects"] and not a["resolved_by"]]
        assert open_ties and "lateral load" in res["message"], res["message"]
