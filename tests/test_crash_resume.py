"""Acceptance (issue 21): SIGKILL the host mid-run, then `--resume` against the same emulators
completes, without a power cycle.

Everything runs as a lab runs it: `softcli emulate both` in its own process (it outlives the host,
as the devices do), `softcli track` over its ptys, SIGKILL once some rows are logged, then
`softcli run --resume`. The kill leaves the Aurora at 115200 baud in tracking mode (checked here: it
no longer hears 9600), which is what made every later session fail before the client learnt to
look for the tracker at the rate it was left at.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import serial
import yaml

from softcli.rig import ndi
from softcli.rig.emulate import stop_process

REPO = Path(__file__).resolve().parents[1]
N_POINTS = 6


def softcli(*args, cwd: Path, **kw) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    return subprocess.Popen([sys.executable, "-m", "softcli", *map(str, args)], cwd=cwd, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


@pytest.fixture
def emulators(tmp_path):
    """`softcli emulate both`: its two pty paths (Aurora, Teensy)."""
    proc = softcli("emulate", "both", "--seed", 3, cwd=REPO)
    try:
        ports = [proc.stdout.readline().strip() for _ in range(2)]
        assert all(p.startswith("/dev/") for p in ports), f"no ports printed: {proc.stderr.read()[-2000:]}"
        yield ports
    finally:
        stop_process(proc)


def deaf_at_9600(port: str) -> bool:
    """True if the Aurora does not answer INIT at 9600 (it was left at another rate). Harmless to
    it: bytes at the wrong rate are noise it drops."""
    with serial.Serial(port, 9600, timeout=2.0) as s:  # long: a loaded machine answers late, not never
        s.reset_input_buffer()
        s.write(ndi.frame_command("INIT:"))
        return s.read(9) == b""


@pytest.mark.slow
def test_sigkill_mid_run_then_resume_completes(tmp_path, emulators):
    aurora_port, teensy_port = emulators
    cfg = yaml.safe_load((REPO / "configs" / "rig-serial.yaml").read_text())
    cfg["aurora"]["port"], cfg["teensy"]["port"] = aurora_port, teensy_port
    cfg["operator_prompts"] = False
    rig = tmp_path / "rig-serial.yaml"
    rig.write_text(yaml.safe_dump(cfg))
    exp = tmp_path / "track.yaml"
    exp.write_text(yaml.safe_dump({
        "kind": "tracking", "name": "crash", "dwell_s": 0.1, "average_samples": 3,
        "paths": [{"name": "circle", "shape": "circle", "radius_m": 0.03, "z_m": 0.12, "n": N_POINTS}]}))
    out = tmp_path / "results"

    host = softcli("track", exp, "--rig", "serial", "--rig-config", rig, "--out", out, "--no-report",
                   cwd=tmp_path)
    deadline, log = time.monotonic() + 60, None
    try:
        while time.monotonic() < deadline and host.poll() is None:
            logs = list(out.glob("*/log.csv"))
            if logs and len(logs[0].read_text().splitlines()) > 10:  # header + 10 rows
                log = logs[0]
                break
            time.sleep(0.05)
        assert log is not None, f"no rows logged (exit {host.poll()}): {host.stderr.read()[-2000:]}"
        os.kill(host.pid, signal.SIGKILL)  # no TSTOP, no COMM back to 9600, no vent message
    finally:
        host.kill()
        host.wait()
    run_dir = log.parent
    assert yaml.safe_load((run_dir / "run.yaml").read_text())["status"] == "running"
    assert deaf_at_9600(aurora_port)  # the tracker is where the dead session left it

    resumed = softcli("run", exp, "--rig", "serial", "--rig-config", rig, "--resume", run_dir,
                      "--no-report", "--json", cwd=tmp_path)
    stdout, stderr = resumed.communicate(timeout=120)
    assert resumed.returncode == 0, stderr[-3000:]
    meta = yaml.safe_load((run_dir / "run.yaml").read_text())
    assert meta["status"] == "complete" and meta.get("vented") is True
    points = pd.read_csv(run_dir / "points.csv")
    assert len(points) == N_POINTS and sorted(points["point"]) == list(range(N_POINTS))
    assert not deaf_at_9600(aurora_port)  # the resumed session closed cleanly: back at 9600
