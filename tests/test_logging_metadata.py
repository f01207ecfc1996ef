"""-v / -q, run.log, run.yaml's provenance (times with their UTC offset, host, operator, versions),
and the runs catalog reading them.

The truths are outside the code under test: the machine's own name, Python's and each package's own
`__version__`, the local UTC offset from the time module, the environment variable the test sets,
and for the catalog instants written by hand in several offsets.
"""
from __future__ import annotations

import datetime as dt
import json
import platform
import socket
import time
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from softcli import catalog
from softcli.cli import app

TINY = ("kind: tracking\nname: tiny\ndwell_s: 0.02\naverage_samples: 1\n"
        "paths:\n  - {name: circle, shape: circle, radius_m: 0.03, z_m: 0.12, n: 2}\n")


def _run(tmp_path, *args, env=None, before=()):
    tmp_path.mkdir(parents=True, exist_ok=True)
    exp = tmp_path / "tiny.yaml"
    exp.write_text(TINY)
    return CliRunner().invoke(app, [*before, "run", str(exp), "--no-report", "--out", str(tmp_path / "res"), *args],
                              env={"MPLBACKEND": "Agg", **(env or {})})


def _run_dir(r) -> Path:
    return Path(r.stdout.strip().splitlines()[-1])


def _local_offset_s(when: dt.datetime) -> float:
    """The machine's UTC offset at that instant, from the time module (not datetime's astimezone)."""
    t = time.localtime(when.timestamp())
    return float(t.tm_gmtoff)


def test_run_yaml_records_times_with_offset_host_operator_and_versions(tmp_path):
    import matplotlib
    import numba
    import numpy
    import pandas
    import scipy
    import serial

    wall0 = time.time()
    r = _run(tmp_path, "--operator", "alice", "--tag", "pilot")
    wall1 = time.time()
    assert r.exit_code == 0, r.output
    meta = yaml.safe_load((_run_dir(r) / "run.yaml").read_text())
    start, end = (dt.datetime.fromisoformat(meta[k]) for k in ("start_time", "end_time"))
    for t in (start, end):
        assert t.tzinfo is not None and t.utcoffset().total_seconds() == _local_offset_s(t)
    assert wall0 - 1 <= start.timestamp() <= end.timestamp() <= wall1 + 1
    assert meta["host"] == socket.gethostname() and meta["operator"] == "alice"
    assert meta["python"] == platform.python_version()
    own = {"numpy": numpy.__version__, "scipy": scipy.__version__, "numba": numba.__version__,
           "pandas": pandas.__version__, "pyserial": serial.__version__, "matplotlib": matplotlib.__version__}
    assert {k: meta["versions"][k] for k in own} == own
    assert meta["versions"]["softcli"] == meta["softcli_version"]
    # the fields resume and the catalog read are still there
    for key in ("experiment", "robot", "rig", "fingerprint", "seed", "status", "finished_conditions", "files", "tags"):
        assert key in meta, key
    assert meta["status"] == "complete" and meta["tags"] == ["pilot"]


def test_operator_from_the_environment_and_quiet_console_full_run_log(tmp_path):
    r = _run(tmp_path, env={"SOFTCLI_OPERATOR": "bob"}, before=("-q",))
    assert r.exit_code == 0, r.output
    run_dir = _run_dir(r)
    assert yaml.safe_load((run_dir / "run.yaml").read_text())["operator"] == "bob"
    assert "softcli: starting run" not in r.stderr and "debug:" not in r.stderr  # -q: no info lines
    text = (run_dir / "run.log").read_text()
    lines = text.strip().splitlines()
    starting = next(i for i, ln in enumerate(lines) if "starting run tiny" in ln)
    condition = next(i for i, ln in enumerate(lines) if "condition 1/1" in ln)
    assert starting < condition and lines[-1].endswith(": complete")
    assert " DEBUG " in text and "condition 1/1: track circle (2 points)" in text  # run.log has debug whatever -q says
    stamp = dt.datetime.fromisoformat(lines[0].split(" ", 1)[0])
    assert stamp.tzinfo is not None


def test_quiet_hides_the_packaged_file_note_and_verbose_shows_it(tmp_path, monkeypatch):
    """The note that a packaged config is used (no ./configs here) is an info line: -q hides it."""
    from softcli import defaults

    monkeypatch.chdir(tmp_path)
    seen = {}
    for flag in ("-q", None):
        monkeypatch.setattr(defaults, "_noted", set())  # the note is said once per process
        r = _run(tmp_path / (flag or "plain"), before=(flag,) if flag else ())
        assert r.exit_code == 0, r.output
        seen[flag] = "using the packaged" in r.stderr
    assert seen == {"-q": False, None: True}


def test_verbose_adds_debug_lines_and_the_flags_are_hoisted_from_after_the_command(tmp_path, monkeypatch):
    import sys

    from softcli.cli import _hoist_verbosity

    assert _hoist_verbosity(["run", "x.yaml", "-v", "dwell_s=1", "--", "-q"]) == ["-v", "run", "x.yaml", "dwell_s=1",
                                                                                   "--", "-q"]
    r = _run(tmp_path, before=("-v",))
    assert r.exit_code == 0, r.output
    assert "softcli: debug: condition 1/1: track circle" in r.stderr and "softcli: starting run tiny" in r.stderr
    both = CliRunner().invoke(app, ["-v", "-q", "list"])
    assert both.exit_code == 2 and "-v and -q" in both.stderr


def test_run_log_kept_on_ctrl_c_and_on_an_error_with_its_traceback(tmp_path, monkeypatch):
    from softcli.experiments import plans

    real = plans.execute

    def ctrl_c(cond, ctx):
        raise KeyboardInterrupt

    monkeypatch.setattr(plans, "execute", ctrl_c)
    r = _run(tmp_path, "--operator", "carol")
    assert r.exit_code == 130, r.output
    [run_dir] = [d for d in (tmp_path / "res").iterdir() if d.is_dir()]
    log = (run_dir / "run.log").read_text()
    assert "condition 1/1" in log and "rig closed (vented: True)" in log and "interrupted" in log.splitlines()[-1]
    first = yaml.safe_load((run_dir / "run.yaml").read_text())
    assert first["status"] == "interrupted" and first["end_time"]

    # the resume (another operator) completes it: the first start's record stays, the resume is added
    monkeypatch.setattr(plans, "execute", real)
    r = _run(tmp_path, "--resume", str(run_dir), "--operator", "dave")
    assert r.exit_code == 0, r.output
    meta = yaml.safe_load((run_dir / "run.yaml").read_text())
    assert meta["status"] == "complete" and meta["start_time"] == first["start_time"] and meta["operator"] == "carol"
    [again] = meta["resumed_by"]
    assert again["operator"] == "dave" and again["host"] == socket.gethostname()
    assert meta["resumed"] == [again["time"]]
    log = (run_dir / "run.log").read_text()
    assert log.count("starting run tiny") == 1 and log.count("resuming run tiny") == 1  # appended, not replaced

    def boom(cond, ctx):
        raise RuntimeError("boom in the plan")

    monkeypatch.setattr(plans, "execute", boom)
    out2 = tmp_path / "res2"
    with pytest.raises(RuntimeError):
        from softcli.experiments.runner import run_experiment
        from softcli.experiments.spec import load_experiment

        run_experiment(load_experiment(tmp_path / "tiny.yaml"), str(tmp_path / "tiny.yaml"), out=str(out2),
                       progress=False, report=False)
    [run_dir] = list(out2.iterdir())
    log = (run_dir / "run.log").read_text()
    assert "Traceback" in log and "RuntimeError: boom in the plan" in log
    assert yaml.safe_load((run_dir / "run.yaml").read_text())["status"] == "interrupted"


def _synth(root: Path, name: str, start) -> None:
    d = root / name
    d.mkdir(parents=True)
    text = yaml.safe_dump({"experiment": {"kind": "tracking", "name": name}, "status": "complete",
                           "operator": "erin", "host": "rig-pc", "start_time": start})
    if isinstance(start, str) and start.startswith("raw:"):  # as a hand-edited file: an unquoted timestamp
        text = text.replace(f"'{start}'", start[4:]).replace(start, start[4:])
    (d / "run.yaml").write_text(text)
    (d / "summary.json").write_text(json.dumps({"status": "complete"}))


def test_the_catalog_filters_on_instants_whatever_the_offset(tmp_path):
    root = tmp_path / "results"
    # the same instant, 2026-12-18 04:30 UTC, written three ways; one an hour later in UTC
    _synth(root, "a-new-york", "2026-12-17T23:30:00-05:00")
    _synth(root, "b-tokyo", "2026-12-18T13:30:00+09:00")
    _synth(root, "c-zulu", "2026-12-18T04:30:00Z")
    _synth(root, "d-later", "raw:2026-12-18T05:30:00+00:00")
    names = lambda rows: sorted(r["run"] for r in rows)  # noqa: E731
    assert names(catalog.query(root, since="2026-12-18T04:00:00+00:00")) == ["a-new-york", "b-tokyo", "c-zulu",
                                                                             "d-later"]
    assert names(catalog.query(root, since="2026-12-18T05:00:00Z")) == ["d-later"]
    assert names(catalog.query(root, until="2026-12-18T04:30:00+00:00")) == ["a-new-york", "b-tokyo", "c-zulu"]
    assert names(catalog.query(root, until="2026-12-18T13:29:59+09:00")) == []
    shown = catalog.show(root, "d-later")
    assert shown["operator"] == "erin" and shown["host"] == "rig-pc"
    assert dt.datetime.fromisoformat(shown["start_time"]).timestamp() == dt.datetime(
        2026, 12, 18, 5, 30, tzinfo=dt.timezone.utc).timestamp()


def test_a_real_run_is_found_by_todays_date_and_shows_its_operator(tmp_path):
    before = dt.date.today().isoformat()
    r = _run(tmp_path, "--operator", "frank")
    after = dt.date.today().isoformat()
    assert r.exit_code == 0, r.output
    run_dir = _run_dir(r)
    rows = catalog.query(tmp_path / "res", since=before, until=after)
    assert [x["run"] for x in rows] == [run_dir.name] and rows[0]["operator"] == "frank"
    shown = CliRunner().invoke(app, ["runs", "show", run_dir.name, "--out", str(tmp_path / "res")])
    assert shown.exit_code == 0 and "frank" in shown.stdout and socket.gethostname() in shown.stdout


def test_calibrate_takes_overrides_tags_operator_and_live_like_the_run_commands(tmp_path, monkeypatch):
    """`softcli calibrate FILE key=value --tag T`: the experiment as overridden, and the bending run's
    record (overrides, tags), operator and live handed to the run engine; a bad value is refused in
    one line naming the dotted key before anything runs."""
    from softcli.experiments import calibrate as cal

    seen = {}

    def fake_run(exp, exp_path, **kw):
        seen.update(exp=exp, exp_path=exp_path, **kw)
        return {"run_dir": str(tmp_path / "r"), "status": "interrupted", "summary": {"reason": "stopped by the test"},
                "exit_code": 130, "reason": "stopped by the test"}

    monkeypatch.setattr(cal, "run_experiment", fake_run)
    root = Path(__file__).resolve().parents[1]
    r = CliRunner().invoke(app, ["calibrate", str(root / "experiments" / "calibration.yaml"), "refine_delta_kpa=[0,-10]",
                                 "--set", "pressure_step_bar=0.5", "--tag", "cal-pilot", "--operator", "gina",
                                 "--live", "--out", str(tmp_path), "--json"])
    assert r.exit_code == 130, r.output
    assert seen["exp"].refine_delta_kpa == [0.0, -10.0] and seen["exp"].pressure_step_bar == 0.5
    assert seen["record"] == {"overrides": ["refine_delta_kpa=[0,-10]", "pressure_step_bar=0.5"], "tags": ["cal-pilot"]}
    assert seen["operator"] == "gina" and seen["live"] is True

    bad = CliRunner().invoke(app, ["calibrate", str(root / "experiments" / "calibration.yaml"), "pressure_step_bar=0"])
    assert bad.exit_code == 2 and "override pressure_step_bar" in bad.stderr and "Traceback" not in bad.output
