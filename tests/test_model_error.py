"""The model-error benchmark (task: model-error, docs/model-error.md).

- docs/model-error.md quotes the committed results file (data/model-error/summary.json): every
  number of its tables is parsed from the markdown and compared with the file, and the file's
  ratios are recomputed from its own rows;
- one task on a true robot 3.3x stiffer than the model: its softening gain and its commanded
  stiffness are the TRUE robot's, checked against a compliance found independently (central finite
  differences of the true robot's tip under small tip forces, not the solver's compliance), and a
  gain the model refuses is recorded as refused; on the exact robot the observer law achieves the
  commanded stiffness;
- a bad sweep file is one line naming the field.
"""
from __future__ import annotations

import copy
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from softcli.errors import InputError
from softcli.sweep.engine import load_sweep
from softcli.sweep.kinds import Plan, model_error

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "model-error.md"
DATA = ROOT / "data" / "model-error" / "summary.json"
SWEEP = ROOT / "experiments" / "sweeps" / "model-error.yaml"


# ------------------------------------------------------------------------ the docs and the file
def _tables(text: str) -> list[list[list[str]]]:
    """The markdown tables between the publish markers: tables -> rows -> cells (header dropped)."""
    a, b = text.index(model_error.START), text.index(model_error.END)
    out, cur = [], None
    for line in text[a:b].splitlines():
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if cur is None:
                cur = []  # the header
                continue
            if set("".join(cells)) <= set("- "):
                continue
            cur.append(cells)
        elif cur is not None:
            out.append(cur)
            cur = None
    if cur is not None:
        out.append(cur)
    return out


def _num(txt: str):
    txt = txt.replace(" R", "").strip()
    return None if txt in ("–", "") else float(txt)


def _close(doc_value, value, nd=2):
    if value is None:
        return doc_value is None
    return doc_value is not None and abs(doc_value - value) <= 0.51 * 10 ** -nd


def test_the_docs_quote_the_committed_results_file():
    rec = json.loads(DATA.read_text())
    summ = rec["summary"]
    text = DOC.read_text()
    tables = _tables(text)
    assert len(tables) == 6
    oracles, ideal, accept, per, absolute, gains = tables
    # which run is each cell's exact-model run, and the run the tables are from
    assert [row[0] for row in oracles] == summ["cells"]
    for row in oracles:
        o = summ["oracles"][row[0]]
        assert row[1] == (model_error.ORACLE_TEXT.get(o["oracle"])
                          or f"`{summ['baseline']}`'s runs (no model holds the effect)"), row
        assert row[2] == (", ".join(o["not_held"]) or "–"), row
    for row in ideal:  # the perfect spring's RMSE over the exact cell's, as the summary has it (any law's)
        hs = [summ["results"][row[0]][law]["hold"] for law in summ["laws"]]
        for txt, k in zip(row[1:3], ("10g", "20g")):
            vals = [h[k]["ideal_ratio"] for h in hs if h[k]["ideal_ratio"] is not None]
            assert (txt == "–" and not vals) or any(_close(_num(txt), v) for v in vals), row
    assert len(ideal) == len(summ["cells"]) - 1
    run = rec["sweep"]
    assert f"at commit `{run['git_commit'][:7]}`, {run['tasks']['total']} tasks, " \
           f"{run['runs'][-1]['elapsed_s']:.0f} s" in text
    assert [row[0] for row in accept] == summ["laws"]
    for row in accept:
        t = summ["totals"][row[0]]
        assert [int(x) for x in row[1:5]] == [t["runaways"], t["supervisor_stops"], t["runaways_not_stopped"],
                                              t["runs"]], row
        assert row[5:] == [f"{t['gains_within']}/{t['gains_admissible']}",
                           f"{t['hold_oracle_cells_met']}/{t['hold_oracle_cells']}",
                           f"{t['track_oracle_cells_met']}/{t['track_oracle_cells']}",
                           f"{t['hold_cells_met']}/{t['hold_cells']}", f"{t['track_cells_met']}/{t['track_cells']}"], row
        assert t["runaways"] == sum(summ["results"][c][row[0]]["runaways"] for c in summ["cells"])
        for key in ("hold", "track", "hold_oracle", "track_oracle"):  # the counts follow from the cells
            assert t[f"{key}_cells_met"] == sum(bool(summ["results"][c][row[0]]["meets"][key])
                                                for c in summ["cells"] if c != summ["baseline"]), (row, key)
    assert len(per) == len(summ["cells"]) * len(summ["laws"])
    for row in per:
        cell, law = row[0], row[1]
        r = summ["results"][cell][law]
        s = r.get("stiffness") or {}
        assert _close(_num(row[2]), s.get("worst_ratio")), row
        within = re.match(r"(\d+)/(\d+)", row[3])
        assert (int(within[1]), int(within[2])) == (s["within"], s["run"]), row
        h10, h20, tr = r["hold"]["10g"], r["hold"]["20g"], next(iter(r["track"].values()))
        want = [h10["oracle_ratio"], h20["oracle_ratio"], tr["oracle_ratio"], h10["ratio"], h20["ratio"], tr["ratio"]]
        assert all(_close(_num(d), w) for d, w in zip(row[4:10], want)), row
        assert [int(x) for x in row[10:13]] == [r["runaways"], r["supervisor_stops"], r["runs"]], row
    for row in absolute:
        r = summ["results"][row[0]][row[1]]
        h10, h20, t = r["hold"]["10g"], r["hold"]["20g"], next(iter(r["track"].values()))
        want = [h10["rmse_mm"], h10["oracle_rmse_mm"], h10["ideal_rmse_mm"], h20["rmse_mm"], h20["oracle_rmse_mm"],
                h20["ideal_rmse_mm"], t["rmse_mm"], t["oracle_rmse_mm"], t["first_lap_rmse_mm"]]
        assert all(_close(_num(d), w) for d, w in zip(row[2:], want)), row
    seen = 0
    for row in gains:
        per = {law: summ["results"][row[0]][law]["stiffness"]["gains"][row[1]] for law in summ["laws"]}
        cmd = next((per[law]["commanded_n_m"] for law in reversed(summ["laws"]) if per[law]["commanded_n_m"] is not None),
                   None)
        assert _close(_num(row[2]), cmd, nd=1), row
        for law, txt in zip(summ["laws"], row[3:]):
            g = summ["results"][row[0]][law]["stiffness"]["gains"][row[1]]
            if txt in ("refused", "inadmissible"):
                assert g["status"] == txt
            else:
                assert _close(_num(txt), g["ratio"]) and (txt.endswith(" R") == g["runaway"]), (row, law)
                seen += 1
    assert seen > 0


def test_the_committed_ratios_follow_from_the_committed_rows():
    """hold and track ratios under both readings, from the rows: the cell's RMSE over the exact cell's
    with the same law, and over the same cell's oracle run (the model made exact)."""
    rec = json.loads(DATA.read_text())
    summ, every = rec["summary"], pd.DataFrame(rec["rows"])
    base = summ["baseline"]
    rows, orc = every[every.model == "given"], every[every.model == "oracle"]
    n = n_oracle = 0
    for cell in summ["cells"]:
        kind = summ["oracles"][cell]["oracle"]
        for law in summ["laws"]:
            for role, key in (("hold", "hold_rmse_mm"), ("track", "track_rmse_mm")):
                for cond, v in summ["results"][cell][law][role].items():
                    def pick(c, frame=rows):
                        m = (frame.cell == c) & (frame.law == law) & (frame.protocol == role) & (frame.condition == cond)
                        return frame[m][key].iloc[0]

                    if v["ratio"] is not None:
                        assert v["ratio"] == pytest.approx(pick(cell) / pick(base), rel=1e-9)
                        n += 1
                    else:  # no ratio: a number missing, or a condition cut short in this cell or the baseline's
                        full = every[(every.protocol == role) & (every.condition == cond)].points.max()
                        both = rows[(rows.law == law) & (rows.protocol == role) & (rows.condition == cond)
                                    & rows.cell.isin([cell, base])]
                        assert len(both) < 2 or both[key].isna().any() or (both.points < full).any()
                    if kind == "run" and v["oracle_ratio"] is not None:
                        assert v["oracle_ratio"] == pytest.approx(pick(cell) / pick(cell, orc), rel=1e-9)
                        n_oracle += 1
                    elif kind == "same" and v["oracle_ratio"] is not None:
                        assert v["oracle_ratio"] == 1.0
                    elif kind == "impossible":  # no model holds the effect: the exact cell's run
                        assert v["oracle_ratio"] == v["ratio"] and v["oracle_baseline"] == base
                    if kind == "run" and v["oracle_ratio"] is None:  # cut short, here or in the oracle run
                        full = every[(every.protocol == role) & (every.condition == cond)].points.max()
                        both = every[(every.cell == cell) & (every.law == law) & (every.protocol == role)
                                     & (every.condition == cond)]
                        assert len(both) < 2 or both[key].isna().any() or (both.points < full).any()
            st = rows[(rows.cell == cell) & (rows.law == law) & (rows.protocol == "stiffness")]
            done = st[st.status == "complete"]
            ratio = (done.commanded_mm_per_g / done.achieved_mm_per_g).to_numpy()
            assert np.allclose(ratio, done.stiffness_ratio.to_numpy(), equal_nan=True)
    assert n > 0 and n_oracle > 0


# ------------------------------------------------------------------------ one task, checked
def _fd_compliance(model, P, h=2e-3):
    """Tip compliance [m/N] by central differences of the tip under +-h N along each axis."""
    C = np.zeros((3, 3))
    for j in range(3):
        f = np.zeros(3)
        f[j] = h
        C[:, j] = (model.forward(P, tip_force=f, warm=False).tip - model.forward(P, tip_force=-f, warm=False).tip) / (2 * h)
    return 0.5 * (C + C.T)


def _sweep(tmp_path, cells):
    proto = tmp_path / "stiffness.yaml"
    proto.write_text(
        "kind: stiffness\nname: me-test\nrepeats: 1\nhold_s: 0.8\nsettle_fraction: 0.5\n"
        "configurations:\n  - {name: x, pressures_bar: [0.6, 0.2, 0.2], axis: x, gains_n_m: [0], loads_g: [2]}\n")
    lines = ["task: model-error", "name: me-test", "cells:"]
    lines += [f"  {name}: {ROOT / 'configs' / 'model-error' / f'{name}.yaml'}" for name in cells]
    lines += [f"baseline: {cells[0]}", f"protocols: {{stiffness: {proto}}}", "laws: [observer]",
              "softening_fractions: [0.5]"]
    f = tmp_path / "me.yaml"
    f.write_text("\n".join(lines) + "\n")
    return load_sweep(f)


def test_one_task_commands_the_true_robots_stiffness_not_the_models(tmp_path):
    from softcli.config import load_robot_config, robot_config_from_dict
    from softcli.model import RobotModel

    plan = _sweep(tmp_path, ["stiffness-x3.3", "exact"])
    stiff, exact = plan.tasks
    rows = model_error.run(stiff).rows.set_index("gain_n_m")

    d = load_robot_config(None).to_dict()
    model = RobotModel(robot_config_from_dict(copy.deepcopy(d)))
    d["effects"] = {"stiffness_scale": {"factor": 3.3}}
    true = RobotModel(robot_config_from_dict(d))
    p_ref = model.forward([0.6, 0.2, 0.2], warm=False).tip
    C_true = _fd_compliance(true, true.inverse(p_ref, warm=False).pressures_bar)
    C_model = _fd_compliance(model, [0.6, 0.2, 0.2])
    k_min_true, k_min_model = -1 / C_true[0, 0], -1 / C_model[0, 0]
    assert k_min_true < 2.5 * k_min_model  # the x3.3 robot admits far softer gains than the model

    soft = rows.drop(index=0.0).iloc[0]
    assert soft.name == pytest.approx(0.5 * k_min_true, abs=0.02)
    assert soft["status"] == "refused" and "not positive definite" in soft["reason"]  # the model refuses it

    r0 = rows.loc[0.0]
    assert r0["status"] == "complete"
    held = np.array([r0["held_x_mm"], r0["held_y_mm"], r0["held_z_mm"]]) * 1e-3
    C_held = _fd_compliance(true, true.inverse(held, warm=False).pressures_bar)
    assert r0["commanded_n_m"] == pytest.approx(1 / C_held[0, 0], rel=0.02)  # K_d = 0: 1 / C_true,xx
    assert r0["commanded_mm_per_g"] == pytest.approx(C_held[0, 0] * 9.81, rel=0.02)
    assert r0["stiffness_ratio"] == pytest.approx(r0["commanded_mm_per_g"] / r0["achieved_mm_per_g"])

    # the exact robot under the observer law: achieved within 15 % of K_nat + K_d at both gains
    ex = model_error.run(exact).rows
    assert set(ex["status"]) == {"complete"} and len(ex) == 2
    assert np.all(np.abs(ex["stiffness_ratio"] - 1) < 0.15), ex["stiffness_ratio"].tolist()
    assert not ex["runaway"].any()


def test_the_summary_counts_runs_runaways_and_ratios_to_the_exact_model():
    spec = {"cells": {"exact": "", "soft": ""}, "laws": ["seed"], "baseline": "exact", "protocols": {"hold": ""},
            "runaway_mm": 20, "softening_fractions": [0.5]}
    plan = Plan(kind="model-error", name="t", unit="runs", spec=spec, tasks=[], fingerprint_inputs={})
    row = dict(protocol="hold", law="seed", status="complete", supervisor_stop=False, ideal_rmse_mm=5.0)
    df = pd.DataFrame([
        {**row, "cell": "exact", "condition": "10g", "run_dir": "a", "hold_rmse_mm": 4.0, "runaway": False},
        {**row, "cell": "exact", "condition": "20g", "run_dir": "a", "hold_rmse_mm": 8.0, "runaway": False},
        {**row, "cell": "soft", "condition": "10g", "run_dir": "b", "hold_rmse_mm": 6.0, "runaway": False},
        {**row, "cell": "soft", "condition": "20g", "run_dir": "b", "hold_rmse_mm": 30.0, "runaway": True,
         "supervisor_stop": True, "status": "interrupted"}])
    s = model_error.summary(df, plan)["results"]
    assert s["soft"]["seed"]["hold"]["10g"]["ratio"] == pytest.approx(1.5)
    assert s["soft"]["seed"]["hold"]["20g"]["ratio"] == pytest.approx(3.75)
    assert s["soft"]["seed"]["runs"] == 1 and s["soft"]["seed"]["runaways"] == 1  # one run, two rows
    assert s["soft"]["seed"]["supervisor_stops"] == 1 and s["soft"]["seed"]["runaways_not_stopped"] == 0
    assert s["soft"]["seed"]["meets"] == {"no_runaways": False, "stiffness": None, "hold": False, "track": None,
                                          "hold_oracle": False, "track_oracle": None}  # (no oracles: no ratio)
    assert s["exact"]["seed"]["runaways"] == 0 and s["exact"]["seed"]["meets"]["hold"] is True


def test_the_summary_takes_both_readings_of_an_exact_model_run():
    """ratio: over the exact cell's run; oracle_ratio: over the same cell's oracle run, the cell's own
    run where the model is exact already, the exact cell's where no model holds the effect."""
    spec = {"cells": {"exact": "", "soft": "", "lag": ""}, "laws": ["adaptive"], "baseline": "exact",
            "protocols": {"track": ""}, "runaway_mm": 20, "softening_fractions": [0.5],
            "oracles": {"exact": {"oracle": "same", "not_held": []}, "soft": {"oracle": "run", "not_held": []},
                        "lag": {"oracle": "impossible", "not_held": ["actuation_lag"]}}}
    plan = Plan(kind="model-error", name="t", unit="runs", spec=spec, tasks=[], fingerprint_inputs={})
    row = dict(protocol="track", law="adaptive", status="complete", supervisor_stop=False, runaway=False,
               condition="circle", points=36, first_lap_rmse_mm=1.0)
    df = pd.DataFrame([
        {**row, "cell": "exact", "model": "given", "run_dir": "a", "track_rmse_mm": 0.4},
        {**row, "cell": "soft", "model": "given", "run_dir": "b", "track_rmse_mm": 0.9},
        {**row, "cell": "soft", "model": "oracle", "run_dir": "c", "track_rmse_mm": 0.75},
        {**row, "cell": "lag", "model": "given", "run_dir": "d", "track_rmse_mm": 0.8}])
    s = model_error.summary(df, plan)
    soft, lag, exact = (s["results"][c]["adaptive"] for c in ("soft", "lag", "exact"))
    assert soft["track"]["circle"]["ratio"] == pytest.approx(2.25)           # 0.9 / 0.4: fails 1.5x
    assert soft["track"]["circle"]["oracle_ratio"] == pytest.approx(1.2)     # 0.9 / 0.75: meets it
    assert soft["meets"]["track"] is False and soft["meets"]["track_oracle"] is True
    assert soft["runs"] == 1 and soft["oracle_runs"] == 1  # the oracle run is not one of the grid's runs
    assert lag["track"]["circle"]["oracle_ratio"] == pytest.approx(2.0) and lag["meets"]["track_oracle"] is False
    assert exact["track"]["circle"]["oracle_ratio"] == 1.0
    t = s["totals"]["adaptive"]
    assert (t["track_cells_met"], t["track_oracle_cells_met"], t["track_cells"]) == (0, 1, 2)
    md = model_error.markdown_tables(s)
    assert "| lag | `exact`'s runs (no model holds the effect) | actuation_lag |" in md


def test_the_oracle_runs_model_is_the_true_robot_and_the_rig_is_unchanged(tmp_path):
    """Each oracle task's controller model answers as the rig's true robot does (same tip at any
    pressures), where the task as given does not; the rig's true robot is the same in both tasks (the
    oracle's effects are not applied twice); cells whose model is exact already or whose effect no
    model holds get no oracle task."""
    import yaml

    from softcli.config import robot_config_from_dict
    from softcli.model import RobotModel
    from softcli.rig.registry import make_rig

    cells = ["exact", "stiffness-x0.33", "regulator-gain-0.8", "thesis", "actuation-lag"]
    lines = ["task: model-error", "name: me-oracle", "cells:"]
    lines += [f"  {c}: {ROOT / 'configs' / 'model-error' / f'{c}.yaml'}" for c in cells]
    lines += ["baseline: exact", f"protocols: {{track: {SWEEP.parent / 'model-error' / 'track.yaml'}}}",
              "laws: [adaptive]", "oracle: true"]
    (tmp_path / "me.yaml").write_text("\n".join(lines) + "\n")
    plan = load_sweep(tmp_path / "me.yaml")
    oracle = {t.params["cell"]: t for t in plan.tasks if t.params["model"] == "oracle"}
    given = {t.params["cell"]: t for t in plan.tasks if t.params["model"] == "given"}
    assert sorted(oracle) == ["regulator-gain-0.8", "stiffness-x0.33", "thesis"]
    assert plan.spec["oracles"]["exact"]["oracle"] == "same"
    assert plan.spec["oracles"]["actuation-lag"] == {"oracle": "impossible", "not_held": ["actuation_lag"]}

    def rig_and_model(task, name):
        pl = task.payload
        rig = dict(pl["experiment"]["rig"])
        if pl["own_robot"] is not None:  # as model_error.run does
            path = tmp_path / f"{name}-true.yaml"
            path.write_text(yaml.safe_dump(pl["own_robot"], sort_keys=False))
            rig["robot"] = str(path)
        cfg = robot_config_from_dict(copy.deepcopy(pl["robot"]))
        return make_rig("sim", rig, seed=0, robot_cfg=cfg).model, RobotModel(cfg)

    for cell in oracle:
        true_o, ctl_o = rig_and_model(oracle[cell], f"{cell}-o")
        true_g, ctl_g = rig_and_model(given[cell], f"{cell}-g")
        for P in ([0.6, 0.2, 0.2], [0.2, 0.9, 0.1]):
            tip = true_g.forward(P, warm=False).tip
            np.testing.assert_allclose(true_o.forward(P, warm=False).tip, tip, atol=1e-9)  # the same rig
            np.testing.assert_allclose(ctl_o.forward(P, warm=False).tip, tip, atol=1e-9)   # an exact model
        assert np.linalg.norm(ctl_g.forward([0.2, 0.9, 0.1], warm=False).tip - tip) > 1e-3, cell  # the given one is not


BAD = [
    ("laws: [seed, adaptiv]", "law"),
    ("baseline: nope", "baseline = 'nope'"),
    ("softening_fractions: [1.5]", "softening_fractions"),
    ("protocols: {track: model-error/hold.yaml}", "tracking is unloaded"),
    ("protocols: {hold: model-error/stiffness.yaml}", "protocols.hold"),
    ("cells: {exact: ../../configs/model-error/nothing.yaml}", "cells.exact"),
]


@pytest.mark.parametrize("change,needle", BAD, ids=[b[1] for b in BAD])
def test_a_bad_model_error_file_is_one_line_naming_the_field(tmp_path, change, needle):
    text = SWEEP.read_text()
    key = change.split(":")[0]
    lines = [ln for ln in text.splitlines()]
    out, skip = [], False
    for ln in lines:  # replace the key's block (its line and any indented lines under it)
        if ln.startswith(key + ":"):
            out.append(change)
            skip = True
            continue
        if skip and (ln.startswith(" ") or not ln.strip()):
            continue
        skip = False
        out.append(ln)
    text = "\n".join(out) + "\n"  # the relative paths made absolute, so the copy can live in tmp_path
    text = text.replace("../../configs/", f"{ROOT}/configs/").replace(": model-error/", f": {SWEEP.parent}/model-error/")
    f = tmp_path / "model-error.yaml"
    f.write_text(text)
    with pytest.raises(InputError) as ei:
        load_sweep(f)
    msg = str(ei.value)
    assert "\n" not in msg and needle in msg, msg
