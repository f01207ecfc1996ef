"""Every way out of a run records its end (issue 21, item 4): one SIGINT, two in a row, SIGINT in
the last condition, in the summary, in the report. run.yaml always ends `interrupted` or
`complete`, with `vented`, a reason and an end time; the rig is vented however many signals come.

The signals are real (SIGINT to the process). To land one exactly in a phase that lasts a few
milliseconds (the summary, the vent, the end record), a driver process wraps that phase's function
so that the process signals itself on entry; the handler runs there, as a Ctrl-C typed at that
moment would. One test sends a burst from outside to a --realtime run, as a user's double Ctrl-C.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
CONDITIONS = ("circle", "square", "line")

EXP = {"kind": "tracking", "name": "exits", "dwell_s": 0.1, "average_samples": 2,
       "paths": [{"name": "circle", "shape": "circle", "radius_m": 0.03, "z_m": 0.12, "n": 4},
                 {"name": "square", "shape": "square", "half_side_m": 0.03, "z_m": 0.12, "n": 4},
                 {"name": "line", "shape": "line", "half_length_m": 0.03, "z_m": 0.12, "n": 4}]}

# The driver: softcli's own entry point, with the phase named by EXIT_MODE wrapped to SIGINT itself.
DRIVER = r'''
import os, signal, sys, time
mode = os.environ["EXIT_MODE"]
me = os.getpid()
log = open(os.environ["EXIT_LOG"], "a")

def ctrl_c(where):
    log.write(where + "\n"); log.flush()
    os.kill(me, signal.SIGINT)
    time.sleep(0.05)  # the handler has run by now: whatever it raised comes out of this frame

from softcli.experiments import plans, runner
from softcli.rig import sim
state = {"cond": None, "sets": 0}
orig_execute, orig_set, orig_vent = plans.execute, sim.SimRig.set_pressures, sim.SimRig.vent

def execute(cond, ctx):
    state["cond"], state["sets"] = cond.id, 0
    return orig_execute(cond, ctx)

def set_pressures(self, p):
    state["sets"] += 1
    if state["sets"] == 3 and state["cond"] == {"double": "square", "last": "line"}.get(mode):
        ctrl_c("condition " + state["cond"])
    return orig_set(self, p)

def vent(self):
    if mode == "double" and state["cond"] is not None:
        ctrl_c("vent")  # the second Ctrl-C, while the rig vents
        self.vents = getattr(self, "vents", 0) + 1
        log.write("vent done\n"); log.flush()
    return orig_vent(self)

plans.execute, sim.SimRig.set_pressures, sim.SimRig.vent = execute, set_pressures, vent
orig_record = runner._write_record
def write_record(run_dir, meta):
    if mode == "double" and meta.get("status") == "interrupted":
        ctrl_c("record")  # and a third, while run.yaml is written
    return orig_record(run_dir, meta)
runner._write_record = write_record
if mode == "summary":
    orig_summarize = plans.summarize
    def summarize(exp, run_dir):
        ctrl_c("summary")
        return orig_summarize(exp, run_dir)
    plans.summarize = summarize
if mode == "report":
    orig_report = runner.report_subscriber
    def report_subscriber(result):
        ctrl_c("report")
        return orig_report(result)
    runner.report_subscriber = report_subscriber
sys.argv = ["softcli", *sys.argv[1:]]
from softcli.cli import main
main()
'''


def _exp(tmp_path: Path) -> Path:
    f = tmp_path / "exp.yaml"
    f.write_text(yaml.safe_dump(EXP, sort_keys=False))
    return f


def _driven(tmp_path: Path, mode: str, *args: str) -> tuple[subprocess.CompletedProcess, Path, list[str]]:
    driver = tmp_path / "driver.py"
    driver.write_text(DRIVER)
    logf = tmp_path / "phases.log"
    out = tmp_path / "out"
    env = dict(ENV, EXIT_MODE=mode, EXIT_LOG=str(logf))
    args = args or ("--no-report",)
    r = subprocess.run([sys.executable, str(driver), "run", str(_exp(tmp_path)), "--out", str(out), "--json", *args],
                       capture_output=True, text=True, cwd=REPO, env=env, timeout=120)
    runs = [d for d in out.iterdir() if d.is_dir()] if out.exists() else []
    assert len(runs) == 1, (runs, r.stderr)
    return r, runs[0], logf.read_text().splitlines() if logf.exists() else []


def _meta(rd: Path) -> dict:
    return yaml.safe_load((rd / "run.yaml").read_text())


def _assert_ended(m: dict, status: str):
    assert m["status"] == status, m
    assert m["vented"] is True, m
    assert m["end_time"], m
    if status == "interrupted":
        assert m["reason"] and "Ctrl-C" in m["reason"], m


def test_two_ctrl_c_in_a_row_vent_and_record_the_run(tmp_path):
    """The first Ctrl-C in the second condition, the second while the rig vents, a third while run.yaml
    is written: the vent and the record both go through, and each later signal is said to be ignored."""
    r, rd, phases = _driven(tmp_path, "double")
    assert phases[:4] == ["condition square", "vent", "vent done", "record"], phases
    assert r.returncode == 130, r.stderr
    m = _meta(rd)
    _assert_ended(m, "interrupted")
    assert m["finished_conditions"] == ["circle"]
    assert r.stderr.count("ignored: already stopping") == 2, r.stderr
    assert "Traceback" not in r.stderr


def test_ctrl_c_in_the_last_condition_is_recorded(tmp_path):
    r, rd, phases = _driven(tmp_path, "last")
    assert phases == ["condition line"], phases
    assert r.returncode == 130, r.stderr
    m = _meta(rd)
    _assert_ended(m, "interrupted")
    assert m["finished_conditions"] == ["circle", "square"]


def test_ctrl_c_in_the_summary_is_recorded_and_a_resume_completes_it(tmp_path):
    r, rd, phases = _driven(tmp_path, "summary")
    assert phases == ["summary"], phases
    assert r.returncode == 130, r.stderr
    m = _meta(rd)
    _assert_ended(m, "interrupted")
    assert m["finished_conditions"] == list(CONDITIONS)
    assert "summary" in m["reason"]
    assert json.loads((rd / "summary.json").read_text())["status"] == "interrupted"
    assert "Traceback" not in r.stderr and "Fatal Python error" not in r.stderr
    # nothing is left to measure: the resume writes the summary and the run is complete
    r2 = subprocess.run([sys.executable, "-m", "softcli", "run", str(tmp_path / "exp.yaml"), "--resume", str(rd),
                         "--json", "--no-report"], capture_output=True, text=True, cwd=REPO, env=ENV, timeout=120)
    assert r2.returncode == 0, r2.stderr
    m2 = _meta(rd)
    assert m2["status"] == "complete" and m2["vented"] is True
    summary = json.loads((rd / "summary.json").read_text())
    assert summary["status"] == "complete" and summary["conditions"]["line"]["points"] == 4


def test_ctrl_c_in_the_report_leaves_a_complete_run(tmp_path):
    r, rd, phases = _driven(tmp_path, "report", "--seed", "1")  # with the report
    assert phases == ["report"], phases
    assert r.returncode == 130, r.stderr
    _assert_ended(_meta(rd), "complete")
    assert json.loads((rd / "summary.json").read_text())["status"] == "complete"
    assert f"softcli report {rd}" in r.stderr


def test_a_real_double_ctrl_c_to_a_realtime_run_records_its_end(tmp_path, count=2):
    """The issue's reproduction: SIGINT twice, 1 ms apart, to `softcli run --realtime` while it
    measures. Before the fix two left `status: running` with no vented, reason or end time."""
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "softcli", "run", str(_exp(tmp_path)), "--out", str(out),
                             "--realtime", "--json", "--no-report"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=REPO, env=ENV)
    try:
        end = time.monotonic() + 60
        rd = None
        while time.monotonic() < end:  # wait for rows of the first condition
            runs = [d for d in out.iterdir() if d.is_dir()] if out.exists() else []
            if runs and (runs[0] / "log.csv").is_file() and (runs[0] / "log.csv").stat().st_size > 0:
                rd = runs[0]
                break
            time.sleep(0.02)
        assert rd is not None, "the run never started measuring"
        for _ in range(count):
            proc.send_signal(signal.SIGINT)
            time.sleep(0.001)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    _assert_ended(_meta(rd), "interrupted")
    assert "Traceback" not in err
