"""The runs catalog (softcli.catalog, `softcli runs`): an SQLite index of the run directories.

Runs are synthesised (run.yaml + summary.json as the run engine writes them) with known kinds,
robots, tags, dates and metrics; every filter is checked against the same selection made in the
test from the synthesised values. The index follows the directories (a changed summary, a removed
run, a damaged database file), and two writers at once lose nothing: two processes indexing
runs, and two real concurrent `softcli run`s, all end up in it.
"""
import datetime as dt
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from softcli import catalog
from softcli.cli import app
from softcli.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
KINDS = ["tracking", "stiffness", "holding", "avoidance"]
ROBOTS = ["robot", "robot-thesis", "robot-4groups"]
DAY0 = dt.datetime(2026, 11, 1, 9, 30, 0)


def synth(root: Path, i: int) -> dict:
    """Run directory i: what a run engine would have left, and the truth the filters are checked on."""
    truth = {"i": i, "kind": KINDS[i % 4], "robot": ROBOTS[i % 3], "tags": ["pilot"] if i % 5 == 0 else [],
             "status": "interrupted" if i % 7 == 0 else "complete", "start": DAY0 + dt.timedelta(hours=7 * i),
             "rmse": [0.1 + 0.01 * i, 0.2 + 0.013 * i]}
    if i % 10 == 0:
        truth["tags"].append("tuned")
    d = root / f"{truth['start']:%Y%m%d-%H%M%S}-{truth['kind']}-{i:03d}"
    d.mkdir(parents=True)
    meta = {"softcli_version": "0.1.0", "experiment_file": f"{truth['kind']}.yaml",
            "experiment": {"kind": truth["kind"], "name": f"{truth['kind']}-{i:03d}", "dwell_s": 0.1 * (1 + i % 3)},
            "robot": {"robot": {"length_m": 0.115}}, "rig": {"kind": "sim" if i % 2 else "serial"},
            "fingerprint": f"{i:064x}",
            "files": {"robot": {"path": f"/lab/configs/{truth['robot']}.yaml", "sha256": None}},
            "seed": i, "start_time": truth["start"].isoformat(), "end_time": truth["start"].isoformat(),
            "status": truth["status"], "reason": "interrupted" if truth["status"] != "complete" else None,
            "tags": truth["tags"], "overrides": [f"dwell_s={0.1 * (1 + i % 3):g}"]}
    (d / "run.yaml").write_text(json.dumps(meta, indent=1))  # JSON is YAML (and quicker to write)
    summary = {"conditions": {"circle": {"rmse_mm": truth["rmse"][0], "points": 80},
                              "square": {"rmse_mm": truth["rmse"][1], "points": 80}}, "status": truth["status"]}
    (d / "summary.json").write_text(json.dumps(summary))
    truth["run"] = d.name
    return truth


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    root = tmp_path_factory.mktemp("results")
    truths = [synth(root, i) for i in range(200)]
    (root / "not-a-run").mkdir()  # a folder without run.yaml is not a run
    return root, truths


def names(rows):
    return sorted(r["run"] for r in rows)


def test_list_and_every_filter_select_what_the_run_directories_say(results):
    root, truths = results
    everything = catalog.query(root)
    assert names(everything) == sorted(t["run"] for t in truths)
    starts = [r["start_ts"] for r in everything]
    assert starts == sorted(starts, reverse=True)  # newest first

    def expect(pred):
        return sorted(t["run"] for t in truths if pred(t))

    assert names(catalog.query(root, kind="stiffness")) == expect(lambda t: t["kind"] == "stiffness")
    assert names(catalog.query(root, robot="robot-thesis")) == expect(lambda t: t["robot"] == "robot-thesis")
    assert names(catalog.query(root, robot="robot-thesis.yaml")) == expect(lambda t: t["robot"] == "robot-thesis")
    assert names(catalog.query(root, tags=["pilot"])) == expect(lambda t: "pilot" in t["tags"])
    assert names(catalog.query(root, tags=["pilot", "tuned"])) == expect(lambda t: {"pilot", "tuned"} <= set(t["tags"]))
    assert names(catalog.query(root, status="interrupted")) == expect(lambda t: t["status"] == "interrupted")
    assert names(catalog.query(root, since="2026-12-01", until="2026-12-10")) == expect(
        lambda t: dt.datetime(2026, 12, 1) <= t["start"] < dt.datetime(2026, 12, 11))
    # a metric threshold: every metric so named (circle's and square's rmse_mm) must pass
    assert names(catalog.query(root, where=["rmse_mm<1.5"])) == expect(lambda t: max(t["rmse"]) < 1.5)
    assert names(catalog.query(root, where=["circle.rmse_mm>=1.5"])) == expect(lambda t: t["rmse"][0] >= 1.5)
    assert names(catalog.query(root, where=["conditions.square.rmse_mm>2", "rmse_mm<=2.4"], kind="tracking")) == \
        expect(lambda t: t["rmse"][1] > 2 and max(t["rmse"]) <= 2.4 and t["kind"] == "tracking")
    assert catalog.query(root, where=["no_such_metric<1"]) == []
    assert len(catalog.query(root, limit=7)) == 7


def test_list_and_filter_are_quick_once_indexed(results, capsys):
    """Acceptance: under 0.5 s over 200 runs once indexed (measured and printed; asserted only as a
    loose guard, the machine is shared)."""
    root, _ = results
    catalog.query(root)  # indexed
    t0 = time.perf_counter()
    catalog.query(root)
    t_list = time.perf_counter() - t0
    t0 = time.perf_counter()
    catalog.query(root, kind="tracking", tags=["pilot"], where=["rmse_mm<2"], since="2026-11-10")
    t_filter = time.perf_counter() - t0
    with capsys.disabled():
        print(f"\n[runs catalog, 200 runs indexed] list {t_list * 1e3:.1f} ms, filter {t_filter * 1e3:.1f} ms")
    assert t_list < 5 and t_filter < 5


def test_show_and_compare(results):
    root, truths = results
    a, b = truths[3], truths[4]
    d = catalog.show(root, a["run"][:-1] + a["run"][-1])  # a name
    assert d["metrics"]["conditions.circle.rmse_mm"] == pytest.approx(a["rmse"][0])
    assert d["overrides"] == [f"dwell_s={0.1 * (1 + 3 % 3):g}"] and d["kind"] == a["kind"]
    assert catalog.show(root, str(root / b["run"]))["run"] == b["run"]  # a path
    c = catalog.compare(root, a["run"], b["run"])
    m = {x["metric"]: x for x in c["metrics"]}
    assert m["conditions.square.rmse_mm"]["b_minus_a"] == pytest.approx(b["rmse"][1] - a["rmse"][1])
    settings = {x["setting"]: (x["a"], x["b"]) for x in c["settings"]}
    assert settings["experiment.kind"] == (a["kind"], b["kind"])
    assert settings["rig.kind"] == ("sim", "serial") and not c["same_experiment"]
    with pytest.raises(InputError, match="runs match"):
        catalog.find_run(root, "2026")
    with pytest.raises(InputError, match="no such run"):
        catalog.find_run(root, "zzz")


def test_the_index_follows_the_directories_and_survives_damage(tmp_path):
    truths = [synth(tmp_path, i) for i in range(6)]
    assert len(catalog.query(tmp_path)) == 6
    d = tmp_path / truths[2]["run"]
    summary = json.loads((d / "summary.json").read_text())
    summary["conditions"]["circle"]["rmse_mm"] = 42.0
    (d / "summary.json").write_text(json.dumps(summary))  # same moment possible: the size differs too
    assert catalog.show(tmp_path, d.name)["metrics"]["conditions.circle.rmse_mm"] == 42.0
    import shutil
    shutil.rmtree(tmp_path / truths[0]["run"])
    assert truths[0]["run"] not in names(catalog.query(tmp_path))
    catalog.db_path(tmp_path).write_bytes(b"this is not a database" * 100)
    assert len(catalog.query(tmp_path)) == 5  # rebuilt


def test_a_run_killed_while_running_is_stopped_and_one_still_driven_is_running(tmp_path):
    truths = [synth(tmp_path, i) for i in range(3)]
    for t in truths[:2]:  # both say running in run.yaml (the engine had no chance to say more)
        f = tmp_path / t["run"] / "run.yaml"
        f.write_text(f.read_text().replace(f'"status": "{t["status"]}"', '"status": "running"'))
    (tmp_path / truths[0]["run"] / "run.lock").write_text(f"{os.getpid()}\n")  # driven by a live process
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    (tmp_path / truths[1]["run"] / "run.lock").write_text(dead.stdout)  # its process is gone
    status = {r["run"]: r["status"] for r in catalog.query(tmp_path)}
    assert status == {truths[0]["run"]: "running", truths[1]["run"]: "stopped", truths[2]["run"]: truths[2]["status"]}
    assert names(catalog.query(tmp_path, status="stopped")) == [truths[1]["run"]]
    assert names(catalog.query(tmp_path, status="running")) == [truths[0]["run"]]
    assert "run.lock" in catalog.show(tmp_path, truths[1]["run"])["reason"]


def test_cli_runs_lists_filters_shows_compares_and_refuses_in_one_line(results):
    root, truths = results
    r = CliRunner().invoke(app, ["runs", "--out", str(root), "--kind", "holding", "--tag", "pilot", "--json"])
    assert r.exit_code == 0, r.output
    got = json.loads(r.output)
    assert sorted(x["run"] for x in got["runs"]) == sorted(
        t["run"] for t in truths if t["kind"] == "holding" and "pilot" in t["tags"])
    r = CliRunner().invoke(app, ["runs", "--out", str(root), "--where", "rmse_mm<0.215"])  # runs 0 and 1 only
    assert r.exit_code == 0 and "\n2 runs " in r.output and truths[0]["run"] in r.output and truths[1]["run"] in r.output
    r = CliRunner().invoke(app, ["runs", "compare", truths[1]["run"], truths[2]["run"], "--out", str(root)])
    assert r.exit_code == 0 and "conditions.circle.rmse_mm" in r.output and "experiment.dwell_s" in r.output
    for args, words in [(["--where", "rmse_mm~1"], "--where 'rmse_mm~1': allowed METRIC<VALUE"),
                        (["--since", "last week"], "--since 'last week': allowed a date"),
                        (["show"], "give one RUN"), (["frobnicate"], "allowed nothing (list), show RUN")]:
        r = CliRunner().invoke(app, ["runs", "--out", str(root), *args])
        assert r.exit_code == 2 and r.output.strip().count("\n") == 0 and words in r.output, r.output


_WRITER = """
import sys
from pathlib import Path
from softcli import catalog
root = Path(sys.argv[1])
for name in sys.argv[2:]:
    catalog.index_run(root / name, root)
"""


def test_two_processes_indexing_at_once_lose_nothing(tmp_path):
    truths = [synth(tmp_path, i) for i in range(120)]
    half = len(truths) // 2
    procs = [subprocess.Popen([sys.executable, "-c", _WRITER, str(tmp_path), *[t["run"] for t in part]])
             for part in (truths[:half], truths[half:])]
    assert [p.wait(timeout=120) for p in procs] == [0, 0]
    rows = catalog.query(tmp_path, refresh_first=False)  # what the writers put there, not a rescan
    assert names(rows) == sorted(t["run"] for t in truths)


def test_two_concurrent_runs_both_end_up_in_the_index(tmp_path):
    """Two real `softcli run`s at once (overrides and tags on each): both are indexed as they finish,
    and each run.yaml records its overrides and tags and the overridden experiment as run."""
    exp = tmp_path / "tiny.yaml"
    exp.write_text("kind: tracking\nname: tiny\ndwell_s: 0.05\naverage_samples: 1\n"
                   "paths:\n  - {name: circle, shape: circle, radius_m: 0.03, z_m: 0.12, n: 3}\n")
    out = tmp_path / "results"
    env = {**os.environ, "MPLBACKEND": "Agg"}
    procs = [subprocess.Popen([sys.executable, "-m", "softcli", "run", str(exp), f"seed={seed}", f"name=tiny{seed}",
                               "paths.circle.n=2", "--set", "dwell_s=0.02", "--tag", f"p{seed}", "--tag", "pair",
                               "--no-report", "--out", str(out), "--json"], cwd=ROOT, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for seed in (1, 2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [e for _, e in outs]
    run_dirs = [Path(json.loads(o)["run_dir"]) for o, _ in outs]  # of seed 1, then seed 2
    rows = catalog.query(out, refresh_first=False)  # indexed by the runs themselves as they finished
    assert names(rows) == sorted(d.name for d in run_dirs) and len(set(run_dirs)) == 2
    assert sorted(r["tags"][0] for r in rows) == ["p1", "p2"] and sorted(r["seed"] for r in rows) == [1, 2]
    assert names(catalog.query(out, tags=["pair"], where=["points=2"])) == names(rows)

    from softcli.experiments.integrity import comparable, fingerprint
    from softcli.overrides import load_with_overrides
    from softcli.serialize import plain

    for seed, run_dir in zip((1, 2), run_dirs):
        meta = yaml.safe_load((run_dir / "run.yaml").read_text())
        assert meta["overrides"] == [f"seed={seed}", f"name=tiny{seed}", "paths.circle.n=2", "dwell_s=0.02"]
        assert meta["tags"] == [f"p{seed}", "pair"]
        assert meta["experiment"]["paths"][0]["n"] == 2 and meta["experiment"]["dwell_s"] == 0.02
        assert len((run_dir / "points.csv").read_text().strip().splitlines()) == 1 + 2  # the file says 3 points
        as_file = {"experiment": plain(load_with_overrides(exp).model_dump()), "robot": meta["robot"],
                   "rig": meta["rig"]}
        as_run = {**as_file, "experiment": meta["experiment"]}
        assert fingerprint(*comparable(as_run).values()) == meta["fingerprint"]  # the recipe is the engine's
        assert fingerprint(*comparable(as_file).values()) != meta["fingerprint"]  # and the override changed it

    # a resume compares the experiment as run: given no overrides it re-applies the recorded ones; given
    # others, it is refused naming the setting that differs (softcli.experiments.integrity)
    base = ["run", str(exp), "--resume", str(run_dirs[0]), "--no-report", "--out", str(out), "--json"]
    r = CliRunner().invoke(app, base, env={"MPLBACKEND": "Agg"})
    assert r.exit_code == 0 and "resuming with the overrides" in r.output, r.output
    r = CliRunner().invoke(app, base + ["seed=1", "name=tiny1", "paths.circle.n=2", "dwell_s=0.03"])
    assert r.exit_code == 2 and "dwell_s" in r.output.splitlines()[-1], r.output
