"""Summary evidence: refusal of bad files, physics of the predictions, identification of a simulated truth."""
from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest

from softcli.analysis.evidence import (FITTABLE, KINDS, Simulator, fit, load_evidence, parse_evidence,
                                       predict, select)
from softcli.config import default_robot_dict
from softcli.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
THESIS = ROOT / "data" / "thesis" / "measurements.yaml"


def _slope(pid, P, axis, value=1.0, **kw):
    row = {"id": pid, "kind": "compliance_slope", "pressures_bar": P, "axis": axis, "loads_g": [1, 2, 3],
           "value": value, "unit": "mm/g", "source": "simulated"}
    row.update(kw)
    return row


def _track(pid, shape_args, delta=0.0, value=1.0):
    return {"id": pid, "kind": "tracking_rmse", "path": shape_args, "delta_e_kpa": delta,
            "value": value, "unit": "mm", "source": "simulated"}


# ----------------------------------------------------------------------------- the thesis file
def test_thesis_file_loads_with_sources_and_units():
    entries = load_evidence(THESIS)
    assert len(entries) > 80
    assert len({e.id for e in entries}) == len(entries)
    assert all(e.source.startswith("thesis") for e in entries)
    kinds = {e.kind for e in entries}
    assert {"compliance_slope", "tracking_rmse", "holding_rmse", "bending_angle_error", "solver_time",
            "obstacle_position"} <= kinds
    # Tables 5 and 6: 2 configurations x (4 gains on z) + 2 configurations x 2 axes x 4 gains
    assert len(select(entries, kinds={"compliance_slope"})) == 8 + 16
    # the circle's modulus offsets are the thesis's own (relative to its bending-test fit)
    circ = {e.delta_e_kpa: e.value for e in select(entries, groups={"tracking-circle"})}
    assert circ == {0.0: 5.52, -30.0: 3.09}


def test_thesis_variation_ratios_agree_with_their_compliances_but_the_noted_one():
    """The ratios in Tables 5-6 are (C_k / C_0 - 1): a check of the transcription, not of any model."""
    entries = load_evidence(THESIS)
    slopes = {(tuple(e.pressures_bar), e.axis, e.gain_n_m): e.value for e in select(entries, kinds={"compliance_slope"})}
    bad = []
    for e in select(entries, kinds={"compliance_variation"}):
        key = (tuple(e.pressures_bar), e.axis)
        ratio = 100 * (slopes[key + (e.gain_n_m,)] / slopes[key + (0.0,)] - 1)
        if abs(ratio - e.value) > 0.02:
            bad.append(e.id)
    assert bad == ["t5-c2-z-km20-ratio"]  # the misprint the file's notes describe


# ----------------------------------------------------------------------------- refusal
@pytest.mark.parametrize("row, words", [
    ({"id": "r1", "kind": "stiffnes", "value": 1, "unit": "mm/g", "source": "s"}, ["r1", "kind", "stiffnes", "allowed"]),
    ({k: v for k, v in _slope("r2", [0.5, 0, 0], "x").items() if k != "unit"}, ["r2", "no unit", "mm/g"]),
    (_slope("r3", [0.5, 0, 0], "x", unit="mm/N"), ["r3", "unit", "mm/g"]),
    (_slope("r4", [2.5, 0, 0], "x"), ["r4", "pressures_bar[0]", "2.5", "0 to 2"]),
    (_slope("r5", [-0.1, 0, 0], "x"), ["r5", "pressures_bar"]),
    (_slope("r6", [0.5, 0, 0], "w"), ["r6", "axis", "'w'"]),
    (_slope("r7", [0.5, 0], "x"), ["r7", "pressure groups"]),
    (_slope("r8", [0.5, 0, 0], "x", loads_g=[0]), ["r8", "loads_g"]),
    (_track("r9", {"shape": "circle", "z_m": 0.12}), ["r9", "radius_m"]),
    (_slope("r10", [0.5, 0, 0], "x", value="fast"), ["r10", "value"]),
])
def test_bad_evidence_is_one_line_naming_the_row(row, words):
    good = _slope("ok", [0.5, 0, 0], "y")
    with pytest.raises(InputError) as exc:
        parse_evidence({"evidence": [good, row]}, "ev.yaml")
    msg = str(exc.value)
    assert "\n" not in msg
    assert msg.startswith("ev.yaml: evidence[1]")
    for w in words:
        assert w in msg, (w, msg)


def test_duplicate_ids_and_context_kinds():
    rows = [_slope("a", [0.5, 0, 0], "x"), _slope("a", [0, 0.5, 0], "x")]
    with pytest.raises(InputError, match="already used"):
        parse_evidence({"evidence": rows})
    ctx = {"id": "t", "kind": "solver_time", "solver": "forward", "value": 0.1, "unit": "ms", "source": "s"}
    (e,) = parse_evidence({"evidence": [ctx]})
    assert e.kind == "solver_time" and "solver_time" in KINDS and "solver_time" not in FITTABLE
    with pytest.raises(InputError, match="context only"):
        predict(e, default_robot_dict())


# ----------------------------------------------------------------------------- unknown conditions
def _pose_unknown(**kw):
    u = {"issue": "pose", "field": "pressures_bar", "stated_source": "table",
         "readings": [{"name": "text", "value": [0, 0.5, 0], "source": "text"}]}
    u.update(kw)
    return u


def test_unknowns_give_every_reading_with_its_source_the_stated_first():
    from softcli.analysis.evidence_schema import readings

    z = {"issue": "height", "field": "path.z_m", "stated_source": "assumed", "range": [0.10, 0.12], "source": "range"}
    row = _track("t", {"shape": "circle", "radius_m": 0.02, "z_m": 0.11, "n": 8})
    row["unknowns"] = [z]
    s = _slope("s", [0.5, 0, 0], "y", unknowns=[_pose_unknown()])
    es, et = parse_evidence({"evidence": [s, row]})
    rs = readings(es, with_choice=True)
    assert [r[0] for r in rs] == ["stated", "text"] and rs[0][2] is es
    assert rs[1][2].pressures_bar == [0, 0.5, 0] and rs[1][2].id == "s[text]" and rs[1][1] == ("text",)
    assert rs[1][3] == {"pose": "text"}
    rt = readings(et)  # a range: its ends and middle, the stated value (the middle here) not repeated
    assert [r[2].path.z_m for r in rt] == [0.11, 0.10, 0.12]
    assert all(r[2].path.radius_m == 0.02 for r in rt)


@pytest.mark.parametrize("unknown, words", [
    (_pose_unknown(field="pressure"), ["unknowns", "'pressure'", "not a condition"]),
    (_pose_unknown(readings=[]), ["needs readings or a range"]),
    (_pose_unknown(readings=[{"value": [2.5, 0, 0], "source": "x"}]), ["reading", "pressures_bar[0]", "0 to 2"]),
    (_pose_unknown(readings=[{"value": [0.5, 0, 0]}]), ["source"]),
])
def test_bad_unknowns_are_one_line_naming_the_row(unknown, words):
    with pytest.raises(InputError) as exc:
        parse_evidence({"evidence": [_slope("u1", [0.5, 0, 0], "x", unknowns=[unknown])]}, "ev.yaml")
    msg = str(exc.value)
    assert "\n" not in msg and "u1" in msg
    for w in words:
        assert w in msg, (w, msg)


def test_thesis_file_records_every_contradicted_condition_as_an_unknown():
    entries = {e.id: e for e in load_evidence(THESIS)}
    issues = {}
    for e in entries.values():
        for u in getattr(e, "unknowns", None) or []:
            issues.setdefault(u.issue, set()).add(e.id)
            assert u.stated_source.startswith(("thesis", "assumed"))
            assert all(r.source for r in u.readings)
    assert issues["table5-configuration-pressure"] == {i for i in entries if i.startswith("t5-") and not i.endswith("ratio")}
    assert issues["table5-gains-text-vs-table"] == {"t5-c1-z-km20", "t5-c1-z-k40", "t5-c2-z-km20", "t5-c2-z-k40"}
    assert issues["table6-config1-y-pose"] == {"t6-c1-y-km5", "t6-c1-y-k0", "t6-c1-y-k5", "t6-c1-y-k10"}
    assert issues["holding-height"] == {i for i, e in entries.items() if e.kind == "holding_rmse"}
    assert issues["holding-pulley-point"] == {i for i, e in entries.items() if e.kind == "holding_rmse"
                                              and e.load.kind == "pulley_point"}
    # the text's gains: -5 for the table's -20, 10 for its 40 (Section 4.3.2)
    g = {i: [r.value for u in entries[i].unknowns if u.field == "gain_n_m" for r in u.readings][0]
         for i in issues["table5-gains-text-vs-table"]}
    assert g == {"t5-c1-z-km20": -5, "t5-c2-z-km20": -5, "t5-c1-z-k40": 10, "t5-c2-z-k40": 10}


# ----------------------------------------------------------------------------- physics of the predictions
@pytest.fixture(scope="module")
def sim():
    return Simulator(None)


def test_compliance_slope_is_the_exact_compliance_for_small_loads(sim):
    """k = 0, loads of 0.1-0.3 g: the slope is the exact tip compliance C[a, a] (mm/g) to < 1 %."""
    from softcli.model import RobotModel

    rows = [_slope(f"s{a}", [0.5, 0, 0], a, loads_g=[0.1, 0.2, 0.3]) for a in "xyz"]
    entries = parse_evidence({"evidence": rows})
    C = RobotModel().forward([0.5, 0, 0], compliance=True).compliance
    for i, e in enumerate(entries):
        want = C[i, i] * 1e3 * 9.81e-3
        assert sim.predict(e, default_robot_dict()) == pytest.approx(want, rel=1e-2)


def test_seed_law_steady_state_matches_the_linear_closed_form(sim):
    """Nominal robot, small loads, every group inside its bounds (so re-targeting the IK moves the tip
    exactly: S = I): delta = (I + C K)^-1 C F."""
    from softcli.model import RobotModel

    k, P = 2.0, [0.7, 0.2, 0.2]
    (e,) = parse_evidence({"evidence": [_slope("k", P, "y", gain_n_m=k, loads_g=[0.1, 0.2])]})
    C = RobotModel().forward(P, compliance=True).compliance[:3, :3]
    K = np.diag([0.0, k, 0.0])
    want = (np.linalg.solve(np.eye(3) + C @ K, C) @ np.array([0, 9.81e-3, 0]))[1] * 1e3
    assert sim.predict(e, default_robot_dict()) == pytest.approx(want, rel=1e-2)


def test_seed_law_that_would_need_negative_stiffness_has_no_steady_state(sim):
    (e,) = parse_evidence({"evidence": [_slope("neg", [0.5, 0, 0], "x", gain_n_m=-8)]})
    assert math.isnan(sim.predict(e, default_robot_dict()))


def test_tracking_on_the_commanding_model_itself_is_exact_where_reachable(sim):
    (e,) = parse_evidence({"evidence": [_track("t", {"shape": "circle", "radius_m": 0.03, "z_m": 0.12, "n": 16})]})
    assert sim.predict(e, default_robot_dict()) < 1e-3  # mm
    # a hidden tip mass makes it sag: RMSE > 0 and growing with the mass
    r = []
    for g in (2.0, 4.0):
        d = default_robot_dict()
        d["effects"] = {"tip_mass": {"grams": g}}
        r.append(sim.predict(e, d))
    assert 0.5 < r[0] < r[1]


def test_sensor_offset_adds_to_rmse_and_not_to_slopes(sim):
    rows = [_track("t", {"shape": "circle", "radius_m": 0.03, "z_m": 0.12, "n": 16}),
            _slope("s", [0.5, 0, 0], "x")]
    t, s = parse_evidence({"evidence": rows})
    d = default_robot_dict()
    d["effects"] = {"sensor_offset": {"offset_mm": [3.0, 4.0, 0.0]}}
    assert sim.predict(t, d) == pytest.approx(5.0, rel=1e-3)
    assert sim.predict(s, d) == pytest.approx(sim.predict(s, default_robot_dict()), rel=1e-9)


# ----------------------------------------------------------------------------- identification
def _truth_rows():
    rows = []
    for P in ([0.5, 0, 0], [0, 0.5, 0], [0.8, 0, 0]):
        for a in "xyz":
            rows.append(_slope(f"c-{P}-{a}", P, a, loads_g=[1, 2, 3] if a != "z" else [5, 10]))
    rows.append(_slope("c-k3", [0.5, 0, 0], "y", gain_n_m=3.0))
    for d in (0, -20, 20):
        rows.append(_track(f"circ{d}", {"shape": "circle", "radius_m": 0.03, "z_m": 0.12, "n": 20}, d))
    rows.append(_track("square", {"shape": "square", "half_side_m": 0.025, "z_m": 0.12, "n": 20}))
    rows.append(_track("heart", {"shape": "heart", "width_m": 0.05, "height_m": 0.045, "z_m": 0.12, "n": 20}))
    return rows


def test_identification_recovers_a_simulated_truth():
    truth = default_robot_dict()
    truth["effects"] = {"modulus_offset": {"delta_kpa": -20.0}, "tip_mass": {"grams": 5.0}}
    entries = parse_evidence({"evidence": _truth_rows()})
    sim = Simulator(None)
    rng = np.random.default_rng(3)
    measured = []
    for e in entries:
        v = sim.predict(e, truth)
        assert math.isfinite(v) and v > 0, e.id
        measured.append(e.model_copy(update={"value": v * (1 + 0.003 * rng.standard_normal())}))
    held_ids = {"square", "heart", "c-[0.8, 0, 0]-x", "c-k3"}
    fit_set = [e for e in measured if e.id not in held_ids]
    held = [e for e in measured if e.id in held_ids]
    res = fit(fit_set, held, effects=["modulus_offset", "tip_mass"], simulator=sim)
    p = {e["name"]: e["parameters"] for e in res.effects}
    u = {e["name"]: e["uncertainty"] for e in res.effects}
    assert p["modulus_offset"]["delta_kpa"] == pytest.approx(-20.0, rel=0.05)
    assert p["tip_mass"]["grams"] == pytest.approx(5.0, rel=0.05)
    assert 0 < u["tip_mass"]["grams"] < 0.5 and 0 < u["modulus_offset"]["delta_kpa"] < 2.0
    assert res.gap_after["fit"] < 1.01 < res.gap_before["fit"]
    assert res.gap_after["heldout"] < 1.02 < res.gap_before["heldout"]
    for r in res.rows:
        if r["role"] == "heldout":
            assert r["ratio_after"] == pytest.approx(1.0, abs=0.02), r
    assert res.unexplained == []
    assert res.config["effects"]["tip_mass"]["grams"] == p["tip_mass"]["grams"]


def test_nominal_evidence_needs_no_effect_and_unknown_effects_are_refused():
    entries = parse_evidence({"evidence": _truth_rows()[:4]})
    sim = Simulator(None)
    measured = [e.model_copy(update={"value": sim.predict(e, default_robot_dict())}) for e in entries]
    res = fit(measured, effects=["regulator_gain"], simulator=sim)
    assert res.effects[0]["parameters"]["gain"] == pytest.approx(1.0, abs=1e-3)
    assert res.gap_before["fit"] == pytest.approx(1.0, abs=1e-6)
    with pytest.raises(InputError, match="not an effect"):
        fit(measured, effects=["stiffnesss"], simulator=sim)
