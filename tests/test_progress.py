"""Progress where a phase was silent: the report stage, diagnose and sweeps; the warning before a
run most of whose path is out of reach; and -q / a non-terminal stderr keeping all of it quiet.

No timing is asserted and nothing sleeps: the spinner's text is read from what rich wrote to a
stream that says it is a terminal, and the phases' wiring from a recording stand-in.
"""
from __future__ import annotations

import io
import math
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from softcli.cli import app


class _TTY(io.StringIO):
    def isatty(self):
        return True


def test_the_spinner_draws_on_a_terminal_only_and_never_when_disabled(monkeypatch):
    from softcli.experiments.runtypes import status

    for stream, enabled, drawn in ((_TTY(), True, True), (_TTY(), False, False), (io.StringIO(), True, False)):
        monkeypatch.setattr(sys, "stderr", stream)
        with status(enabled, "report: figures and report.md") as s:
            s.update("report: figures and report.md, tables")
        out = stream.getvalue()
        assert ("report: figures and report.md, tables" in out) is drawn, (enabled, out)
        if not drawn:
            assert out == ""


class _Recorder:
    """Stands in for runtypes.status: records each phase's text and whether it may draw."""

    def __init__(self):
        self.calls, self.active = [], None

    def __call__(self, enabled, text):
        rec = self

        class _Ctx:
            def __enter__(self):
                rec.calls.append((bool(enabled), text))
                rec.active = text
                return self

            def update(self, t):
                pass

            def __exit__(self, *exc):
                rec.active = None
                return False

        return _Ctx()


TINY = ("kind: tracking\nname: tiny\ndwell_s: 0.02\naverage_samples: 1\n"
        "paths:\n  - {name: circle, shape: circle, radius_m: 0.03, z_m: 0.12, n: 2}\n")


def test_the_report_stage_runs_under_a_spinner_and_is_timed_in_run_log(tmp_path, monkeypatch):
    from softcli.experiments import runner
    from softcli.experiments.spec import load_experiment

    rec = _Recorder()
    seen = []
    monkeypatch.setattr(runner, "status", rec)
    monkeypatch.setattr(runner, "report_subscriber", lambda result: seen.append((rec.active, result["run_dir"])))
    (tmp_path / "tiny.yaml").write_text(TINY)
    res = runner.run_experiment(load_experiment(tmp_path / "tiny.yaml"), str(tmp_path / "tiny.yaml"),
                                out=str(tmp_path / "res"), progress=True, report=True)
    assert res["status"] == "complete"
    assert seen == [("report: figures and report.md", res["run_dir"])]  # the report ran inside the spinner
    assert rec.calls == [(True, "report: figures and report.md")]
    log = (Path(res["run_dir"]) / "run.log").read_text().strip().splitlines()
    assert any(" INFO " in ln and "report.md (" in ln for ln in log)


def test_quiet_and_json_switch_progress_and_spinners_off():
    from softcli import cli

    try:
        cli._configure_logging(-1)
        assert cli._spinner(False) is False and cli._progress(False) is False
        cli._configure_logging(0)
        assert cli._spinner(False) is True and cli._spinner(True) is False
    finally:
        cli._configure_logging(0)


def test_diagnose_runs_under_a_spinner_and_not_with_json(tmp_path, monkeypatch):
    from softcli.analysis import diagnose as diagnose_mod
    from softcli.errors import InputError
    from softcli.experiments import runtypes

    rec = _Recorder()
    monkeypatch.setattr(runtypes, "status", rec)

    def fake(*args, **kwargs):
        assert rec.active is not None and "diagnose" in rec.active  # called inside the spinner
        raise InputError("stopped by the test")

    monkeypatch.setattr(diagnose_mod, "diagnose", fake)
    data = tmp_path / "log.csv"
    data.write_text("t,p1,p2,p3,x,y,z\n0,0,0,0,0,0,0.115\n")
    for extra, enabled in (([], True), (["--json"], False)):
        rec.calls.clear()
        r = CliRunner().invoke(app, ["diagnose", str(data), *extra])
        assert r.exit_code == 2 and "stopped by the test" in r.stderr, r.output
        assert [c[0] for c in rec.calls] == [enabled] and "log.csv" in rec.calls[0][1]


def test_a_path_mostly_out_of_reach_is_one_warning_line_and_the_run_goes_on(tmp_path):
    # `far`: a circle of five points at z = 0.12 m whose first point is the tracking circle's first
    # (0.03, 0, 0.12) m, which the robot reaches; the other four lie more than 0.2 m from the clamp,
    # beyond any tip of a 0.115 m rod. `circle`: the tracking circle's points.
    far = {"shape": "circle", "radius_m": 0.3, "z_m": 0.12, "n": 5, "centre_xy": [0.33, 0.0], "start_deg": 180.0}
    exp = tmp_path / "mixed.yaml"
    exp.write_text(TINY + f"  - {{name: far, {', '.join(f'{k}: {v}' for k, v in far.items())}}}\n")
    from softcli.experiments.paths import make_path

    pts = make_path(far)
    assert np.allclose(pts[0], [0.03, 0.0, 0.12])
    out_of_reach = int(sum(np.linalg.norm(p) > 0.2 for p in pts))
    assert out_of_reach == 4
    r = CliRunner().invoke(app, ["-q", "run", str(exp), "--no-report", "--out", str(tmp_path / "res"), "--json"],
                           env={"MPLBACKEND": "Agg"})
    assert r.exit_code == 0, r.output
    warnings = [ln for ln in r.stderr.splitlines() if "warning:" in ln]
    assert len(warnings) == 1, r.stderr
    assert warnings[0].startswith(f"softcli: warning: path far: {out_of_reach} of 5 waypoints are out of the robot's "
                                  f"reach (it reaches {5 - out_of_reach}, {100 * (5 - out_of_reach) / 5:.0f} %")
    res = yaml.safe_load(r.stdout)
    assert res["status"] == "complete"
    assert warnings[0].split("warning: ", 1)[1] in (Path(res["run_dir"]) / "run.log").read_text()  # run.log has it
    assert res["summary"]["conditions"]["far"]["unreachable_points"] == out_of_reach  # the run agrees


SWEEP = """
task: atlas
name: tiny-atlas
pressures:
  p1_bar: {grid: [0, 1.2, 3]}
  p2_bar: {list: [0, 0.6]}
  p3_bar: {list: [0]}
axes:
  chambers.distance_m: {list: [0.0078, 0.0088]}
  load.fx_n: {list: [0.0, 0.01]}
chunk_size: 5
figures: false
"""


def test_a_sweep_says_its_chunks_done_and_skipped_rows_and_time(tmp_path):
    f = tmp_path / "tiny.yaml"
    f.write_text(textwrap.dedent(SWEEP))
    rows = 3 * 2 * 1 * 2 * 2  # pressure sets x designs x loads: one row each
    args = ["sweep", str(f), "--scheduler", "none", "--out", str(tmp_path / "out")]
    first = CliRunner().invoke(app, args)
    assert first.exit_code == 0, first.output
    meta = yaml.safe_load((tmp_path / "out" / "tiny-atlas" / "sweep.yaml").read_text())
    chunks = meta["tasks"]["total"]
    assert chunks >= math.ceil(rows / 5)
    assert f"sweep tiny-atlas: {chunks} chunks, 0 already done (skipped), {chunks} to run" in first.stderr
    assert f"sweep tiny-atlas: {rows} rows" in first.stderr and "chunks run in" in first.stderr
    again = CliRunner().invoke(app, args)
    assert again.exit_code == 0, again.output
    assert f"{chunks} chunks, {chunks} already done (skipped), 0 to run" in again.stderr
    assert f"{rows} rows" in again.stderr
    quiet = CliRunner().invoke(app, ["-q", *args])
    assert quiet.exit_code == 0 and quiet.stderr == "", quiet.stderr
