"""`softcli thesis`'s row-by-row account (issue 22): every held-out row with what it would need and
which tested alternative reaches it. The committed JSON's `explained` is what the rest of the JSON
gives; the scans and the implied controller compliances are checked against closed forms, a fresh
prediction and the thesis's own numbers, not against themselves."""
from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import pytest
import yaml

from softcli import thesis

ROOT = Path(__file__).resolve().parents[1]
JSON = ROOT / "data" / "thesis" / "identification.json"
EVIDENCE = ROOT / "data" / "thesis" / "measurements.yaml"


@pytest.fixture(scope="module")
def committed():
    return json.loads(JSON.read_text())


@pytest.fixture(scope="module")
def values():
    return {e["id"]: e for e in yaml.safe_load(EVIDENCE.read_text())["evidence"]}


def _lr(r):
    return abs(math.log(r)) if isinstance(r, float) and math.isfinite(r) and r > 0 else math.inf


def test_explained_is_a_function_of_the_rest_of_the_json(committed):
    assert "explained" in committed
    rest = {k: v for k, v in committed.items() if k != "explained"}
    assert json.loads(json.dumps(thesis.explain(rest))) == committed["explained"]


def test_explained_agrees_with_the_identification_row_by_row(committed):
    """Recomputed here from the identification's own rows, candidates and readings: the held-out
    count, the decided-readings count, and that no tested reading or candidate comes closer to the
    thesis than the row's 'closest'."""
    d, x = committed["identification"], committed["explained"]
    lim = math.log(d["unexplained_factor"])
    held = [r for r in d["rows"] if r["role"] == "heldout"]
    assert x["n"] == len(held) == 38 and [r["id"] for r in x["rows"]] == [r["id"] for r in held]
    assert x["within"] == d["within_heldout"] == sum(_lr(r["ratio_after"]) <= lim for r in held)
    assert x["within_decided_identified"] == committed["counts"]["supported_readings_identified_controller"]
    readings = {row["id"]: row["readings"] for row in d["unknowns"]["rows"]}
    for r, e in zip(held, x["rows"]):
        others = [c["ratios"].get(r["id"]) for c in d["candidates"] if c["effects"] != d["chosen"]]
        others += [q.get(k) for q in readings.get(r["id"], [])[1:] for k in ("ratio", "ratio_identified_controller")]
        others.append(r.get("ratio_after_identified_controller"))
        best = min(_lr(o) for o in others if o is not None) if others else math.inf
        if e["closest"] is None:
            assert best == math.inf
        else:
            assert _lr(e["closest"]["ratio"]) <= best + 1e-12
        assert e["within"] == (_lr(r["ratio_after"]) <= lim)
        if e["within"] or e["within_under"]:
            assert r["id"] not in x["outside_every_tested"]
        else:
            assert r["id"] in x["outside_every_tested"]
    assert x["within_some_tested"] == x["n"] - len(x["outside_every_tested"])


def test_implied_controller_compliance_is_the_closed_form_of_the_thesis_numbers(committed, values):
    ic = committed["implied_controller"]["rows"]
    assert {r["id"] for r in ic} == {i for i in committed["identification"]["heldout_ids"]
                                     if values[i]["kind"] == "compliance_slope" and values[i]["gain_n_m"] != 0}
    for r in ic:
        C0, Ck, k = values[r["k0_id"]]["value"], values[r["id"]]["value"], values[r["id"]]["gain_n_m"]
        assert r["implied_m_per_n"] == pytest.approx((C0 / Ck - 1.0) / k, rel=1e-12)
        for name, c in r["model_m_per_n"].items():
            assert r["stable"][name] == (1.0 + c * k > 0)
    # configs/robot.yaml's compliance makes some of the thesis's k = -5 rows unstable, which it measured
    assert any(not r["stable"]["configs/robot.yaml"] for r in ic if r["gain_n_m"] < 0)


def test_identified_controller_rows_follow_the_closed_form(committed):
    """The simulated rows with the identified controller against C / (1 + c k) with C the simulated
    k = 0 slope and c the identified model's compliance: the fixed-point solver and the formula agree
    to about 10 % (the loads make the response nonlinear, and S is not exactly I)."""
    d = committed["identification"]
    rows = {r["id"]: r for r in d["rows"]}
    for ic in committed["implied_controller"]["rows"]:
        if not ic["id"].startswith("t6-"):  # lateral rows: Table 5's bent poses couple the axes
            continue
        C = rows[ic["k0_id"]]["after"]
        c = ic["model_m_per_n"]["identified"]
        want = C / (1.0 + c * ic["gain_n_m"])
        got = rows[ic["id"]]["after_identified_controller"]
        assert got == pytest.approx(want, rel=0.12), ic["id"]


def test_stiffness_scan_against_a_fresh_prediction_and_the_inverse_law(committed):
    from softcli.analysis.evidence import Simulator, load_evidence
    from softcli.config import load_robot_config

    s = committed["stiffness_scan"]
    assert s["chosen_factor"] == committed["identification"]["effects"][0]["parameters"]["factor"]
    row = next(r for r in s["rows"] if r["id"] == "t6-c2-x-k0" and r["reading"] == "stated")
    j = s["factors"].index(2.0)
    e = next(x for x in load_evidence(EVIDENCE) if x.id == "t6-c2-x-k0")
    sim = Simulator(load_robot_config(ROOT / "configs" / "robot.yaml"))
    got = sim.predict(e, thesis._with_factor(committed["identification"]["identified_config"], 2.0)) / e.value
    assert got == pytest.approx(row["ratios"][j], rel=1e-6)
    # a lateral tip load's compliance goes about as 1 / stiffness factor once the sag under gravity is
    # small (from factor 4 on; at 1 the sag changes the pose itself)
    for r in s["rows"]:
        if r["id"].startswith("t6-") and r["reading"] == "stated":
            f, q = s["factors"], r["ratios"]
            a, b = f.index(4.0), len(f) - 1
            assert q[a] / q[b] == pytest.approx(f[b] / f[a], rel=0.12), r["id"]
            if r["needed_factor"] is not None:  # between the two grid points whose ratios straddle 1
                k = max(i for i, v in enumerate(f) if v <= r["needed_factor"])
                assert (q[k] - 1.0) * (q[min(k + 1, len(f) - 1)] - 1.0) <= 0, r["id"]


def test_refresh_rewrites_a_section_byte_for_byte(tmp_path):
    for p in ("data/thesis/identification.json", "data/thesis/measurements.yaml", "configs/robot.yaml"):
        (tmp_path / p).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / p, tmp_path / p)
    before = (tmp_path / "data/thesis/identification.json").read_text()
    thesis.refresh(["implied_controller"], root=tmp_path)
    assert (tmp_path / "data/thesis/identification.json").read_text() == before


def test_module_command_refuses_an_unknown_section_in_one_line(capsys):
    assert thesis.main(["--sections", "nonsense"]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "nonsense" in err[0] and "allowed" in err[0]


def test_the_open_conditions_are_each_tabled_with_both_controllers(committed):
    B = thesis.render_blocks(committed)["open-conditions"]
    und = [it["issue"] for it in committed["identification"]["unknowns"]["issues"] if not it["decided"]]
    assert und and all(f"**{i}**" in B for i in und)
    assert "controller = identified" in B


def test_the_scans_at_factor_1_are_the_identifications_own_rows(committed):
    """Stiffness factor 1 is configs/robot.yaml itself (the rows' "before"); a controller stiffness factor
    of 1 is the stated controller (the rows' "after"): the scans reproduce them."""
    rows = {r["id"]: r for r in committed["identification"]["rows"]}
    s, c = committed["stiffness_scan"], committed["controller_scan"]
    assert s["factors"][0] == 1.0 and c["factors"][0] == 1.0
    n = 0
    for r in s["rows"]:
        if r["reading"] == "stated" and rows[r["id"]]["ratio_before"] > 1e-6:
            assert r["ratios"][0] == pytest.approx(rows[r["id"]]["ratio_before"], rel=1e-4), r["id"]
            n += 1
    for r in c["rows"]:
        if r["reading"] == "stated":
            want = rows[r["id"]]["ratio_after"]
            assert (r["ratios"][0] is None) == (want is None), r["id"]
            if want is not None:
                assert r["ratios"][0] == pytest.approx(want, rel=1e-4), r["id"]
            n += 1
    assert n >= 20


def test_the_fitted_controller_factor_is_chosen_by_configuration_1s_gain_rows_only(committed):
    """Recomputed from the controller scan: the factor minimising the sum of squared log-ratios (a row
    without a steady state counting 3, as in the fit) over Table 6 configuration 1's gain rows; the
    compliance rows' ratios are the scan's at that factor; the counts follow."""
    c, s = committed["controller_fitted"], committed["controller_scan"]
    d = committed["identification"]
    c1 = [r for r in s["rows"] if r["id"].startswith("t6-c1-") and r["reading"] == "stated"]
    assert len(c1) == 6
    cost = [sum(min(_lr(r["ratios"][j]), 3.0) ** 2 for r in c1) for j in range(len(s["factors"]))]
    j = cost.index(min(cost))
    assert c["factor"] == s["factors"][j]
    want = {i: x["reading"] for i, x in committed["counts"]["ids"].items()}
    for r in s["rows"]:
        if r["reading"] == want[r["id"]]:
            assert c["ratios"][r["id"]] == r["ratios"][j]
    lim = math.log(d["unexplained_factor"])
    assert c["within"] == sum(_lr(v) <= lim for v in c["ratios"].values())
    assert sorted(c["used_to_fit"]) == sorted(r["id"] for r in c1)
    assert c["within_not_used"] == sum(_lr(v) <= lim for i, v in c["ratios"].items() if i not in c["used_to_fit"])


def test_family_scan_without_the_shape_is_the_stiffness_scan(committed):
    """At modulus_shape 0 the family scan is configs/robot.yaml with a stiffness factor: the stiffness
    scan's rows at the same factors (built the other way: the identified robot's factor replaced)."""
    f, s = committed["family_scan"], committed["stiffness_scan"]
    by = {(r["id"], r["reading"]): r for r in s["rows"]}
    n = 0
    for p in f["points"]:
        if p["modulus_shape"] == 0 and p["stiffness_scale"] in s["factors"]:
            j = s["factors"].index(p["stiffness_scale"])
            for i, q in p["ratios"].items():
                want = by[(i, f["readings"][i])]["ratios"][j]
                assert q == pytest.approx(want, rel=1e-4, abs=1e-9), (i, p["stiffness_scale"])
                n += 1
    assert n >= 3 * len(f["readings"])
