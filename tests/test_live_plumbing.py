"""`--live`: the run engine's plumbing for softcli.live.LiveView, checked with a fake view.

The fake stands in for softcli.live (another module builds the real page): the runner must make
LiveView(run_dir), start it before the rig opens and say its URL on stderr, push every log.csv row
as the run writes it (the rows on disk are the truth the pushes are compared with), and close it on
every way out (a complete run, a Ctrl-C in the middle of a condition, a view that breaks, a view
that cannot start). Without --live softcli.live is never imported.
"""
from __future__ import annotations

import csv
import math
import sys
import types
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from softcli.cli import app

TINY = ("kind: tracking\nname: tiny\ndwell_s: 0.02\naverage_samples: 1\n"
        "paths:\n  - {name: circle, shape: circle, radius_m: 0.03, z_m: 0.12, n: 2}\n")


class FakeView:
    """Records what the runner does with it; `fail` says what breaks (push: an exception to raise
    at the k-th row; start: an exception)."""

    made: list["FakeView"] = []

    def __init__(self, run_dir):
        self.run_dir = Path(run_dir)
        self.events: list[str] = []
        self.rows: list[dict] = []
        self.closed = 0
        self.rig_open_at_start = None
        FakeView.made.append(self)

    push_error: tuple[int, BaseException] | None = None
    start_error: BaseException | None = None

    def start(self):
        self.events.append("start")
        # started before the rig opens: log.csv has no row yet
        self.rig_open_at_start = (self.run_dir / "log.csv").exists() and (self.run_dir / "log.csv").stat().st_size > 0
        if FakeView.start_error is not None:
            raise FakeView.start_error
        return f"http://127.0.0.1:9/{self.run_dir.name}"

    def push(self, row):
        self.events.append("push")
        self.rows.append(dict(row))
        if FakeView.push_error is not None and len(self.rows) == FakeView.push_error[0]:
            raise FakeView.push_error[1]

    def close(self):
        self.events.append("close")
        self.closed += 1


@pytest.fixture
def fake_live(monkeypatch):
    mod = types.ModuleType("softcli.live")
    mod.LiveView = FakeView
    monkeypatch.setitem(sys.modules, "softcli.live", mod)
    FakeView.made, FakeView.push_error, FakeView.start_error = [], None, None
    yield FakeView
    FakeView.made, FakeView.push_error, FakeView.start_error = [], None, None


def _run(tmp_path, *extra):
    exp = tmp_path / "tiny.yaml"
    exp.write_text(TINY)
    return CliRunner().invoke(app, ["run", str(exp), "--no-report", "--out", str(tmp_path / "res"), "--json", *extra],
                              env={"MPLBACKEND": "Agg"})


def _log_rows(run_dir: Path) -> list[dict]:
    with (run_dir / "log.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def _same(pushed: dict, written: dict) -> bool:
    """A pushed row against log.csv's row: same columns, same numbers (the file holds 9 digits)."""
    if set(pushed) != set(written):
        return False
    for k, v in written.items():
        p = pushed[k]
        if isinstance(p, str) or v == "" or not isinstance(p, (int, float)):
            if str(p) != v and not (v == "" and isinstance(p, float) and not math.isfinite(p)):
                return False
        elif not math.isclose(float(p), float(v), rel_tol=1e-8, abs_tol=1e-12):
            return False
    return True


def test_live_view_gets_every_log_row_and_is_closed(tmp_path, fake_live):
    r = _run(tmp_path, "--live")
    assert r.exit_code == 0, r.output
    [view] = fake_live.made
    run_dir = Path(yaml.safe_load(r.stdout)["run_dir"])
    assert view.run_dir == run_dir
    assert f"live view: http://127.0.0.1:9/{run_dir.name}" in r.stderr
    assert view.events[0] == "start" and view.events[-1] == "close" and view.closed == 1
    assert view.rig_open_at_start is False  # started before any sample was written
    written = _log_rows(run_dir)
    assert len(written) > 0 and len(view.rows) == len(written)
    assert all(_same(p, w) for p, w in zip(view.rows, written))


def test_without_live_softcli_live_is_not_imported(tmp_path, monkeypatch):
    monkeypatch.delitem(sys.modules, "softcli.live", raising=False)
    r = _run(tmp_path)
    assert r.exit_code == 0, r.output
    assert "softcli.live" not in sys.modules and "live view" not in r.stderr


def test_ctrl_c_mid_run_still_closes_the_view_and_keeps_the_data(tmp_path, fake_live):
    fake_live.push_error = (1, KeyboardInterrupt())  # Ctrl-C while the first sample is handed over
    r = _run(tmp_path, "--live")
    assert r.exit_code == 130, r.output
    [view] = fake_live.made
    assert view.closed == 1 and view.events[-1] == "close"
    meta = yaml.safe_load((view.run_dir / "run.yaml").read_text())
    assert meta["status"] == "interrupted" and "Ctrl-C" in meta["reason"] and meta["vented"] is True
    assert len(view.rows) == 1 and len(_log_rows(view.run_dir)) == 1  # the sample written before the stop is kept


def test_a_broken_view_is_said_once_and_the_run_goes_on(tmp_path, fake_live):
    fake_live.push_error = (1, RuntimeError("socket gone"))
    r = _run(tmp_path, "--live")
    assert r.exit_code == 0, r.output
    [view] = fake_live.made
    assert r.stderr.count("live view: stopped updating (RuntimeError: socket gone)") == 1
    assert len(view.rows) == 1 and view.closed == 1  # no push after the failure
    assert len(_log_rows(view.run_dir)) > 1  # the run went on
    assert yaml.safe_load((view.run_dir / "run.yaml").read_text())["status"] == "complete"


def test_a_view_that_cannot_start_refuses_the_run_and_leaves_no_directory(tmp_path, fake_live):
    fake_live.start_error = OSError("address in use")
    r = _run(tmp_path, "--live")
    assert r.exit_code == 2, r.output
    assert "--live: the live view could not start (OSError: address in use)" in r.stderr
    assert "Traceback" not in r.output
    [view] = fake_live.made
    assert view.closed == 1
    assert not any(p.is_dir() for p in (tmp_path / "res").glob("*"))


def test_no_live_module_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "softcli.live", None)  # import softcli.live raises ImportError
    r = _run(tmp_path, "--live")
    assert r.exit_code == 2 and "--live: the live view is not available" in r.stderr, r.output
    assert "Traceback" not in r.output
