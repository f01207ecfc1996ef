"""`softcli thesis`: the documents quote the committed JSON, the config is what the command writes,
the model-selection rule does what docs/thesis.md says, the identification is deterministic, and the
documents' claims about the protocol files hold for the code."""
from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from softcli.analysis.evidence import choose_candidate, diagnose_evidence, gap_parts, identified_config_text
from softcli.analysis.evidence_schema import load_evidence
from softcli import thesis

ROOT = Path(__file__).resolve().parents[1]
JSON = ROOT / "data" / "thesis" / "identification.json"
EVIDENCE = ROOT / "data" / "thesis" / "measurements.yaml"


@pytest.fixture(scope="module")
def committed():
    t = json.loads(JSON.read_text())
    assert t["schema"] == thesis.SCHEMA
    return t


# ----------------------------------------------------------------------------- documents = JSON
def test_every_generated_block_equals_what_the_committed_json_renders(committed):
    B = thesis.render_blocks(committed)
    seen = set()
    for doc in thesis.DEFAULT_DOCS:
        blocks = thesis.blocks_in((ROOT / doc).read_text())
        assert blocks, f"{doc} has no generated block"
        for name, body in blocks.items():
            assert body == B[name], f"{doc}: block {name} differs from `softcli thesis --from-json`"
            seen.add(name)
    assert seen == set(B), f"rendered but not in any document: {set(B) - seen}"


def test_the_committed_config_is_exactly_what_the_command_writes(committed):
    want = identified_config_text(committed["identification"], thesis.DEFAULT_EVIDENCE)
    assert (ROOT / "configs" / "robot-thesis.yaml").read_text() == want
    cfg = yaml.safe_load(want)
    for e in committed["identification"]["effects"]:
        assert e["name"] in cfg["effects"]


def test_check_mode_finds_a_stale_block_and_the_up_to_date_tree(committed, tmp_path):
    for doc in thesis.DEFAULT_DOCS + ("data/thesis/identification.json", "configs/robot-thesis.yaml"):
        (tmp_path / doc).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / doc).write_text((ROOT / doc).read_text())
    assert thesis.run(root=tmp_path, check=True)["stale"] == []
    p = tmp_path / "docs" / "thesis.md"
    p.write_text(p.read_text().replace("<!-- END GENERATED: headline -->", "a hand edit\n<!-- END GENERATED: headline -->"))
    assert thesis.run(root=tmp_path, check=True)["stale"] == ["docs/thesis.md: block headline"]
    thesis.run(root=tmp_path, from_json=True)  # re-render: up to date again, the edit gone
    assert thesis.run(root=tmp_path, check=True)["stale"] == []
    assert "a hand edit" not in p.read_text()


def test_cli_check_exits_2_with_one_line_naming_what_is_stale(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from softcli.cli import app

    for doc in thesis.DEFAULT_DOCS + ("data/thesis/identification.json",):
        (tmp_path / doc).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / doc).write_text((ROOT / doc).read_text())
    monkeypatch.chdir(tmp_path)
    res = CliRunner().invoke(app, ["thesis", "--check"])  # no config written yet: stale
    assert res.exit_code == 2 and isinstance(res.exception, SystemExit)
    err = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("softcli: error:") and "configs/robot-thesis.yaml" in err[0]
    res = CliRunner().invoke(app, ["thesis", "--from-json"])
    assert res.exit_code == 0 and "configs/robot-thesis.yaml" in res.stdout
    assert CliRunner().invoke(app, ["thesis", "--check"]).exit_code == 0
    (tmp_path / "data/thesis/identification.json").unlink()
    res = CliRunner().invoke(app, ["thesis", "--check"])
    assert res.exit_code == 2 and "not found" in res.stderr


def test_committed_json_is_the_evidence_file_with_its_default_split(committed):
    d = committed["identification"]
    by_id = {e.id: e for e in load_evidence(EVIDENCE)}
    assert len(d["fit_ids"]) == 4 and d["n_heldout"] == len(d["heldout_ids"]) == 38
    for r in d["rows"]:
        assert r["measured"] == pytest.approx(float(by_id[r["id"]].value), rel=0, abs=0)
        if r["after"] is None:  # no steady state (NaN is null in the JSON)
            assert r["ratio_after"] is None
        else:
            assert r["ratio_after"] == pytest.approx(r["after"] / r["measured"], rel=1e-12)
    held = [r for r in d["rows"] if r["role"] == "heldout"]
    lim = math.log(d["unexplained_factor"])
    within = sum(1 for r in held if r["ratio_after"] is not None and r["ratio_after"] > 0
                 and abs(math.log(r["ratio_after"])) <= lim)
    assert within == d["within_heldout"] == committed["counts"]["stated"]
    assert thesis.counts(d) == committed["counts"]


def test_committed_choice_follows_the_stated_rule(committed):
    """Recompute, from the per-row ratios in the JSON, each candidate's gap on the common rows and
    the choice: tied within the excess's sd, fewest parameters among the tied."""
    d = committed["identification"]
    cands, sel = d["candidates"], d["selection"]
    common = sel["common_ids"]
    for c in cands:
        lr = np.log([c["ratios"][i] for i in common])
        assert c["gap_common"] == pytest.approx(math.exp(math.sqrt(np.mean(lr ** 2))), rel=1e-12)
        assert c["tied_with_best"] == (c["excess_over_best"] < c["excess_sd"] or c["excess_over_best"] == 0)
    tied = [i for i, c in enumerate(cands) if c["tied_with_best"]]
    assert sel["chosen_index"] == min(tied, key=lambda i: (cands[i]["n_parameters"], cands[i]["gap_common"]))
    assert cands[sel["chosen_index"]]["effects"] == d["chosen"]


# ----------------------------------------------------------------------------- the rule itself
def _rows(vals, meas):
    return [{"id": f"r{i}", "measured": m, "after": v} for i, (v, m) in enumerate(zip(vals, meas))]


def test_gap_parts_keeps_rows_without_steady_state_apart():
    g = gap_parts([2.0, 0.5, math.nan, 0.0], [1.0, 1.0, 1.0, 3.0])
    assert g["gap"] == pytest.approx(2.0) and g["n_finite"] == 2
    assert g["n_no_steady_state"] == 1 and g["n_zero"] == 1


def test_tied_sets_go_to_the_fewest_parameters_and_clear_differences_do_not():
    rng = np.random.default_rng(1)
    meas = np.ones(30)
    noise = rng.normal(0, 0.3, 30)
    a = np.exp(noise)                   # "one parameter"
    b = np.exp(noise + rng.normal(0, 0.05, 30)) * 0.995  # as good, row by row only noise apart
    c = np.exp(noise * 0.2)             # clearly better
    sel = choose_candidate([(["a"], _rows(a, meas)), (["b1", "b2"], _rows(b, meas))])
    assert all(x["tied_with_best"] for x in sel["candidates"])
    assert sel["chosen_index"] == 0  # the tie goes to the fewest parameters
    assert abs(sel["candidates"][0]["excess_over_best"] + sel["candidates"][1]["excess_over_best"]) < \
        max(x["excess_sd"] for x in sel["candidates"])
    sel2 = choose_candidate([(["a"], _rows(a, meas)), (["c1", "c2"], _rows(c, meas))])
    assert not sel2["candidates"][0]["tied_with_best"] and sel2["chosen_index"] == 1
    # a set's rows without a steady state leave the common rows, never add a penalty to its gap
    a2 = a.copy()
    a2[:5] = np.nan
    sel3 = choose_candidate([(["a"], _rows(a2, meas)), (["b1", "b2"], _rows(b, meas))])
    assert sel3["n_common"] == 25 and sel3["candidates"][0]["n_no_steady_state"] == 5
    lr = np.log(a2[5:])
    assert sel3["candidates"][0]["gap_finite"] == pytest.approx(math.exp(math.sqrt(np.mean(lr ** 2))))


# ----------------------------------------------------------------------------- determinism (cheap subset)
def test_identification_is_identical_twice_on_a_cheap_subset(tmp_path):
    data = yaml.safe_load(EVIDENCE.read_text())
    keep = {"t6-c1-x-k0", "t6-c1-y-k0", "t6-c2-x-k0", "t5-c1-z-k0"}
    data["evidence"] = [e for e in data["evidence"] if e["id"] in keep]
    p = tmp_path / "subset.yaml"
    p.write_text(yaml.safe_dump(data))
    runs = [json.dumps(diagnose_evidence(p, None, effects=["stiffness_scale"], fit_groups="table6-config1",
                                         heldout_groups="table6-config2,table5"), sort_keys=True)
            for _ in range(2)]
    assert runs[0] == runs[1]
    d = json.loads(runs[0])
    assert d["unknowns"]["fit_readings"][0]["id"] == "t6-c1-y-k0"  # the fit row's other reading was refitted
    assert {i["issue"] for i in d["unknowns"]["issues"]} == {"table6-config1-y-pose", "table5-configuration-pressure"}


# ----------------------------------------------------------------------------- the documents' claims
def test_checks_in_the_committed_json_are_what_the_code_computes_now(committed):
    now = thesis.checks(committed["identification"], root=ROOT)
    assert json.loads(json.dumps(now)) == committed["checks"]
    # the avoidance run (not repeated here: minutes) covers the planar paths and all three strategies
    a = committed["avoidance_run"]
    assert a["status"] == "complete" and set(a["displacement_mm"]) == {
        f"{p}-{s}" for p in ("circle", "square") for s in ("none", "region", "full")}


def test_claims_about_the_reconstruction():
    from softcli.config import load_robot_config
    from softcli.model import RobotModel

    cfg = load_robot_config(ROOT / "configs" / "robot.yaml")
    # nine chambers evenly spaced, 40 degrees apart
    angles = sorted((g.angle_deg + o) % 360 for g in cfg.chambers.groups for o in g.offsets_deg)
    assert np.allclose(np.diff(angles + [angles[0] + 360]), 40.0)
    # the model elongates under pressure (equal pressures: no bending, the tip below the unpressurised one)
    m = RobotModel(cfg)
    z0 = m.forward([0, 0, 0]).tip[2]
    z1 = m.forward([0.5, 0.5, 0.5]).tip[2]
    assert z1 > z0 + 1e-3


def test_claims_about_the_unstated_values_ranges():
    from softcli.config import ConfigError, default_robot_dict, robot_config_from_dict
    from softcli.errors import InputError
    from softcli.model import RobotModel

    def with_offsets(o):
        d = default_robot_dict()
        for g in d["chambers"]["groups"]:
            g["offsets_deg"] = [-o, 0.0, o]
        return d

    robot_config_from_dict(with_offsets(32.0))  # chambers just apart
    with pytest.raises((ConfigError, InputError), match="overlap"):
        robot_config_from_dict(with_offsets(31.0))
    # density moves only the sag under gravity: without gravity it changes nothing
    tips = []
    for rho in (1070.0, 1150.0):
        d = default_robot_dict()
        d["robot"].update(density_kg_m3=rho, gravity_m_s2=[0.0, 0.0, 0.0])
        tips.append(RobotModel(robot_config_from_dict(d)).forward([0.8, 0.2, 0.0]).tip)
    assert np.allclose(tips[0], tips[1], atol=1e-12)


def test_claims_about_the_rule_and_the_candidates(committed):
    from softcli.analysis import evidence
    from softcli.config import default_robot_dict, robot_config_from_dict
    from softcli.model import RobotModel

    sel = committed["identification"]["selection"]
    assert sel["bootstrap"] == evidence.TIE_BOOTSTRAP == 2000 and sel["seed"] == 0
    # inside the fit only, a row without a steady state counts as a log-ratio of 3
    assert evidence._log_ratios(np.array([math.nan, 2.0]), np.array([1.0, 1.0])).tolist() == [3.0, math.log(2.0)]
    # bending under pressure alone cannot see stiffness_scale (without gravity: the same tip)
    tips = []
    for eff in ({}, {"stiffness_scale": {"factor": 3.0}}):
        d = default_robot_dict()
        d["robot"]["gravity_m_s2"] = [0.0, 0.0, 0.0]
        d["effects"] = eff
        tips.append(RobotModel(robot_config_from_dict(d)).forward([0.8, 0.0, 0.0]).tip)
    assert np.allclose(tips[0], tips[1], atol=1e-9)
