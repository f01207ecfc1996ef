"""diagnose's verdict (issue 26, items 2-5): a residual that points somewhere, a noise floor from
noise, parsimony with ties broken by a rule rather than by the noise, and a lag that data without
measured pressures cannot identify.

The data are small synthetic tables made with the statics model itself (so the truth is exact):
bending sweeps of each group and a ring of pressure sets, one sample a point, tracker noise
0.3 mm RMS per axis. No simulated experiment is run (the suite's time budget)."""
import copy
import math
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from softcli import effects as fx
from softcli.analysis import diagnose as dg
from softcli.config import load_robot_config, robot_config_from_dict
from softcli.model import RobotModel

SIGMA_MM = 0.3  # per axis


def design(ring: int = 12):
    """(condition, pressures) of each point: a sweep 0.2..1.2 bar of each group, a ring of mixed sets."""
    rows = []
    for g in range(3):
        for p in np.linspace(0.2, 1.2, 6):
            P = [0.0] * 3
            P[g] = float(p)
            rows.append((f"g{g + 1}", P))
    for k in range(ring):
        a = 2 * np.pi * k / ring
        rows.append(("ring", [0.5 + 0.4 * math.cos(a - 2 * np.pi * j / 3) for j in range(3)]))
    return rows


def model_with(effects: dict) -> RobotModel:
    d = copy.deepcopy(load_robot_config(None).to_dict())
    d["effects"] = effects
    return RobotModel(robot_config_from_dict(d, "test truth"))


def static_table(effects: dict, seed: int) -> pd.DataFrame:
    rows = design()
    P = np.array([r[1] for r in rows])
    tips = model_with(effects).forward_batch(P).tips
    pos = tips + np.random.default_rng(seed).normal(0.0, SIGMA_MM * 1e-3, tips.shape)
    return pd.DataFrame({"condition": [r[0] for r in rows], **{f"p{k + 1}_cmd": P[:, k] for k in range(3)},
                         "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2]})


# ---------------------------------------------------------------------------------------------
# item 3/4: the verdict does not depend on the noise seed
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("effects, names", [({}, []), ({"modulus_offset": {"delta_kpa": -20.0}}, ["modulus_offset"])])
def test_the_verdict_is_the_same_for_five_noise_seeds(effects, names):
    """Before: on these tables the nominal model "disagreed" on 2 of 5 seeds (a floor estimated low
    from 24 differences), and the modulus offset came out as regulator_gain on 1 of 5 (a tie the
    noise broke)."""
    verdicts = []
    for seed in range(5):
        res = dg.diagnose(static_table(effects, seed))
        verdicts.append(([e["name"] for e in res["effects"]], res["explanation"], res["verdict"]))
        if names:
            assert res["effects"][0]["parameters"]["delta_kpa"] == pytest.approx(-20.0, rel=0.15), res["effects"]
        # the right model leaves nothing for another family to take (item 2's test on a clean residual):
        # no family both sizeable and significant
        assert all(c["share"] < 0.2 or c["z"] < dg.Z_MIN for c in res["residual_scores"]), res["residual_scores"][:3]
        assert not set(names) & {c["family"] for c in res["residual_scores"]}
        assert 0.5 * math.sqrt(3) * SIGMA_MM < res["noise_floor_mm"] < 1.5 * math.sqrt(3) * SIGMA_MM
        assert "equally spaced" in res["noise_source"]
    assert all(v == verdicts[0] for v in verdicts), verdicts
    assert verdicts[0][0] == names
    assert verdicts[0][1] == ("full" if names else "agrees")


# ---------------------------------------------------------------------------------------------
# item 2: the residual is tested against every family, and the ranking is reported
# ---------------------------------------------------------------------------------------------
def test_the_residual_points_to_the_hidden_family_even_when_nothing_is_chosen():
    res = dg.diagnose(static_table({"tip_mass": {"grams": 2.0}}, seed=1), max_effects=0)
    assert res["verdict"] == "none" and res["explanation"] == "unexplained"
    sc = res["residual_scores"]
    fams = [c["family"] for c in sc]
    assert set(fams) >= set(n for n in fx.NAMES if fx.EFFECTS[n].kind != "time")
    shares = [c["share"] for c in sc]
    assert shares == sorted(shares, reverse=True)
    # to first order tip_mass removes nearly all of it (its sensitivity is the signature); the score
    # statistic is chi-square with 1 dof under "no tip mass": far above
    assert fams[0] == "tip_mass" and sc[0]["share"] > 0.8 and sc[0]["z"] > 10, sc[:3]
    assert "tip_mass" in res["message"]


# ---------------------------------------------------------------------------------------------
# item 3: a noise floor that a smooth model error cannot enter
# ---------------------------------------------------------------------------------------------
def test_noise_floor_without_repeats_leaves_out_the_jumps():
    """Sweeps interleaved with jumps to random sets (as a load triplet or random rows do): the
    residual is noise plus a model error smooth in pressure (3 mm x p^2 along x). Second differences
    over every neighbour take the error in; over equally spaced triplets only its curvature enters."""
    rng = np.random.default_rng(4)
    P = []
    for g in range(3):
        for i, p in enumerate(np.linspace(0.05, 2.0, 40)):
            q = [0.0] * 3
            q[g] = p
            P.append(q)
            if i % 8 == 7:
                P.append(list(rng.uniform(0, 2.0, 3)))   # a jump between the sweep's points
    P = np.array(P)
    n = len(P)
    df = pd.DataFrame({"condition": "all", **{f"p{k + 1}_cmd": P[:, k] for k in range(3)},
                       "x": 0.0, "y": 0.0, "z": 0.115})
    data = dg.load_measurements(df, 3, 2.0, 0.115)
    err = np.zeros((n, 3))
    err[:, 0] = 3.0 * np.sum(P, axis=1) ** 2
    resid = err + rng.normal(0.0, SIGMA_MM, (n, 3))
    sigma, source, count = dg.noise_floor(data, resid)
    assert "equally spaced" in source and count >= 80
    # about 90 overlapping triplets: 10 % standard error per axis
    assert np.all(np.abs(sigma - SIGMA_MM) < 0.25 * SIGMA_MM), sigma
    # the estimate over every neighbour (what the floor was) is inflated by the model error in x
    d2 = resid[2:] - 2 * resid[1:-1] + resid[:-2]
    naive = dg._mad_sigma(d2) / math.sqrt(6.0)
    assert naive[0] > 1.5 * SIGMA_MM


# ---------------------------------------------------------------------------------------------
# item 5: a lag that commanded pressures cannot identify
# ---------------------------------------------------------------------------------------------
def test_commanded_pressures_only_do_not_name_a_lag():
    """Dwells of 0.3 s sampled at 50 Hz, the regulators lagging (0.03 s) and a hidden 3 g tip mass;
    only the commanded pressures are in the table: lag is not named, and the message says why."""
    rows = design()
    dt, per = 0.02, 15
    Pc = np.repeat(np.array([r[1] for r in rows]), per, axis=0)
    cond = np.repeat([r[0] for r in rows], per)
    t = np.arange(len(Pc)) * dt
    start = np.zeros(len(Pc), bool)
    start[0] = True
    Pd = fx.lag_filter(Pc, t, start, start.copy(), 0.03)
    Pq = np.round(Pd, 3)   # a 1 mbar grid: a few hundred distinct solves
    u, inv = np.unique(Pq, axis=0, return_inverse=True)
    tips = model_with({"tip_mass": {"grams": 3.0}}).forward_batch(u).tips[inv.ravel()]
    pos = tips + np.random.default_rng(0).normal(0.0, SIGMA_MM * 1e-3, tips.shape)
    df = pd.DataFrame({"t": t, "condition": cond, **{f"p{k + 1}_cmd": Pc[:, k] for k in range(3)},
                       "x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2]})
    res = dg.diagnose(df)
    assert not res["lag_identifiable"] and res["pressure_input"] == "commanded"
    assert "actuation_lag" not in [c["name"] for c in res["candidates"]]
    assert [e["name"] for e in res["effects"]] == ["tip_mass"], res["message"]
    assert res["effects"][0]["parameters"]["grams"] == pytest.approx(3.0, rel=0.1)
    assert "a lag of the delivered pressure cannot be identified" in res["message"]


def _circle_fit(pred):
    return dg.Fit(names=(), x=np.zeros(0), effects={}, pred=pred, rmse_mm=0.0, rss=0.0, nres=pred.size)


def test_an_effect_that_moves_the_tips_along_the_motion_is_confounded_with_lag():
    """On a circle a rotation about the base axis moves every tip along the path, as a lag does; a
    change of the radius moves it across. Closed form: shares 1 and 0 (up to the chord's angle)."""
    n = 24
    a = 2 * np.pi * np.arange(n) / n
    tips = np.column_stack([0.03 * np.cos(a), 0.03 * np.sin(a), np.full(n, 0.12)])
    df = pd.DataFrame({"p1_cmd": 0.5 + 0.3 * np.cos(a), "p2_cmd": 0.5 + 0.3 * np.sin(a), "p3_cmd": 0.5,
                       "x": tips[:, 0], "y": tips[:, 1], "z": tips[:, 2]})
    data = dg.load_measurements(df, 3, 2.0, 0.115)
    run = dg.Diagnosis(data, load_robot_config(None).to_dict(), "condition")
    current = _circle_fit(tips)
    th = math.radians(1.4)
    rot = np.array([[math.cos(th), -math.sin(th), 0], [math.sin(th), math.cos(th), 0], [0, 0, 1]])
    rotated = _circle_fit(tips @ rot.T)
    wider = _circle_fit(tips * np.array([1.05, 1.05, 1.0]))
    share_rot = run.confounded_with_lag(current, rotated)
    share_rad = run.confounded_with_lag(current, wider)
    # the step from the previous point is the chord, at half a step's angle from the tangent
    assert share_rot > 0.9 and share_rot == pytest.approx(1.0, abs=0.1)
    assert share_rad < 0.1
    run.lag_identifiable = True   # measured pressures: nothing is confounded
    assert run.confounded_with_lag(current, rotated) == 0.0


# ---------------------------------------------------------------------------------------------
# item 4: each sentence once, ties reported as ties
# ---------------------------------------------------------------------------------------------
def test_each_sentence_of_the_verdict_once():
    note = fx.trade_off_note("modulus_offset", "regulator_gain")
    tie = {"effects": ["modulus_offset", "regulator_gain"], "heldout_rmse_mm": [0.6, 0.61], "resolved_by": None,
           "chosen": "modulus_offset", "note": note, "by_rule": True}
    ties = dg._unique_ties([dict(tie), dict(tie), dict(tie, effects=["regulator_gain", "modulus_offset"]),
                            dict(tie, effects=["modulus_offset", "stiffness_scale"], heldout_rmse_mm=[0.6, 0.62])])
    assert len(ties) == 2
    fit = SimpleNamespace(heldout_rmse_mm=0.6)
    D = SimpleNamespace(dynamic_ok=False, pressure_input="commanded", G=3)
    loc = {"summary": "mostly in z"}
    msg = dg._message("effect", [{"name": "modulus_offset", "parameters": {"delta_kpa": -20.0}}], SimpleNamespace(heldout_rmse_mm=2.0),
                      fit, 0.27, ties, loc, D, None, None, [], 0.1, explanation="full")
    assert msg.count("about equally well") == 2
    assert msg.count(note) == 1
    assert "tie rule" in msg
    sentences = [s.strip() for s in msg.split(". ") if s.strip()]
    assert len(sentences) == len(set(sentences))


# ---------------------------------------------------------------------------------------------
# item 2: where the residual lives (group, load direction, along the data)
# ---------------------------------------------------------------------------------------------
def test_the_summary_says_where_the_residual_lives():
    """A 2 mm error under the +x loads alone, in the rows where group 2 dominates, in the last third
    of the rows: the summary names the group, the load direction and the part of the data."""
    n = 90
    rng = np.random.default_rng(0)
    P = np.zeros((n, 3))
    P[:30, 0], P[30:60, 2], P[60:, 1] = 0.8, 0.8, 0.8
    F = np.zeros((n, 3))
    F[0::3, 2], F[1::3, 1], F[2::3, 0] = -0.1, -0.1, 0.1
    df = pd.DataFrame({**{f"p{k + 1}_cmd": P[:, k] for k in range(3)}, "x": 0.0, "y": 0.0, "z": 0.115,
                       "fx": F[:, 0], "fy": F[:, 1], "fz": F[:, 2]})
    data = dg.load_measurements(df, 3, 2.0, 0.115)
    R = rng.normal(0.0, SIGMA_MM, (n, 3))
    sel = np.zeros(n, bool)
    sel[62::3] = True   # rows 60.. are group 2's, every third of them loaded along +x
    R[sel] += 2.0
    pred = data.pos - R * 1e-3
    loc = dg.localise(data, pred, np.full(3, SIGMA_MM), np.ones(n, bool))
    s = loc["summary"]
    assert "group 2 dominates" in s, s
    assert "under loads along +x" in s, s
    assert "last third" in s, s
    # and noise alone says none of it
    loc = dg.localise(data, data.pos - rng.normal(0.0, SIGMA_MM, (n, 3)) * 1e-3, np.full(3, SIGMA_MM), np.ones(n, bool))
    assert loc["summary"] == "the residual is at the noise floor on every axis"
