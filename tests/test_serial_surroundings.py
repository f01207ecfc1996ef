"""Around the serial path (issue 21): what a run records of its devices and what a resume compares,
kernels ready before the first pressure, and the list of item 9 (sweep parts, scheduler addresses,
diagnose's unit check, report and run.lock, plain numbers in messages, binary CSVs, device-open
failures)."""
from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from softcli.errors import InputError

REPO = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")

TRACK = {"kind": "tracking", "name": "devices", "dwell_s": 0.1, "average_samples": 2,
         "paths": [{"name": "circle", "shape": "circle", "radius_m": 0.03, "z_m": 0.12, "n": 4},
                   {"name": "line", "shape": "line", "half_length_m": 0.03, "z_m": 0.12, "n": 4}]}


def cli(*args, cwd=REPO, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "softcli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, env=ENV, timeout=timeout)


def error_lines(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if ln.startswith("softcli: error:")]


# ---- resume: devices by identity, not by port (item 7) -----------------------------------------
def _serial_as_run(**aurora):
    from softcli.config import RigSerialConfig

    cfg = RigSerialConfig(aurora={"port": "/dev/ttyUSB0", **aurora}, teensy={"port": "/dev/ttyACM0"})
    return {"experiment": {"kind": "tracking", "name": "x"}, "robot": {"robot": {"length_m": 0.15}},
            "rig": {"kind": "serial", **cfg.model_dump()}}


def test_the_fingerprint_holds_no_port_path_and_a_resume_accepts_a_changed_port():
    from softcli.experiments.integrity import check_same_experiment, comparable, fingerprint

    was = _serial_as_run()
    meta = {**copy.deepcopy(was), "fingerprint": fingerprint(*comparable(was).values())}
    moved = copy.deepcopy(was)
    moved["rig"]["aurora"]["port"], moved["rig"]["teensy"]["port"] = "/dev/ttyUSB1", "/dev/ttyACM3"
    assert fingerprint(*comparable(moved).values()) == meta["fingerprint"]
    check_same_experiment(meta, moved, "results/r")  # a re-enumerated port: the same rig
    # a run recorded before this rule (its fingerprint over the ports) resumes on another port too
    old = {**copy.deepcopy(was), "fingerprint": fingerprint(*was.values())}
    check_same_experiment(old, moved, "results/r")
    # what the devices do is still compared
    with pytest.raises(InputError, match=r"rig\.aurora\.baud = 9600 differs from the run's 115200"):
        check_same_experiment(meta, _serial_as_run(baud=9600), "results/r")


class _Stop(KeyboardInterrupt):
    pass


def _run(tmp_path, identity, resume=None, stop_in=None, io=None):
    """A run on the simulated rig given a device identity (and io counters) as SerialRig has them."""
    from softcli.experiments import runner
    from softcli.experiments.spec import experiment_from_dict

    real_make = runner.make_rig

    def make_rig(*a, **k):
        rig = real_make(*a, **k)
        rig.device_identity = lambda: dict(identity)
        if io is not None:
            rig.io_stats = lambda: dict(io)
        if stop_in:
            orig, state = rig.set_pressures, {"n": 0}

            def set_pressures(p):
                state["n"] += 1
                if state["n"] == 6:  # inside the second condition (four points each)
                    raise _Stop()
                return orig(p)
            rig.set_pressures = set_pressures
        return rig

    runner.make_rig = make_rig
    try:
        return runner.run_experiment(experiment_from_dict(copy.deepcopy(TRACK)), None, out=str(tmp_path / "out"),
                                     progress=False, report=False, resume=resume)
    finally:
        runner.make_rig = real_make


def test_devices_are_recorded_and_a_resume_on_another_device_is_refused_naming_it(tmp_path):
    ident = {"teensy": "TEENSY-0042", "aurora": "P9-01234"}
    res = _run(tmp_path, ident, stop_in=True)
    rd = Path(res["run_dir"])
    meta = yaml.safe_load((rd / "run.yaml").read_text())
    assert res["status"] == "interrupted" and meta["devices"] == ident
    with pytest.raises(InputError) as e:
        _run(tmp_path, {**ident, "aurora": "P9-09999"}, resume=str(rd))
    msg = str(e.value)
    assert "aurora" in msg and "P9-09999" in msg and "P9-01234" in msg, msg
    meta = yaml.safe_load((rd / "run.yaml").read_text())
    assert meta["status"] == "interrupted" and meta["devices"] == ident and meta["vented"] is True
    # the same devices (wherever they are plugged in) resume and complete the run
    res = _run(tmp_path, ident, resume=str(rd))
    assert res["status"] == "complete"
    assert yaml.safe_load((rd / "run.yaml").read_text())["finished_conditions"] == ["circle", "line"]


def test_device_identity_as_serialrig_gives_it_the_serial_number_decides():
    from softcli.experiments.integrity import check_devices

    was = {"teensy": {"firmware": "1.0.0", "serial": "T-7"}, "aurora": "P9-01234"}
    check_devices(was, {"teensy": {"firmware": "1.1.0", "serial": "T-7"}, "aurora": "P9-01234"}, "r")  # updated
    check_devices(was, {"teensy": None, "aurora": "P9-01234"}, "r")  # a device that does not say: not refused
    with pytest.raises(InputError, match=r"the teensy is \{firmware: 1.0.0, serial: T-8\}, but the run was measured "
                                         r"with \{firmware: 1.0.0, serial: T-7\}"):
        check_devices(was, {"teensy": {"firmware": "1.0.0", "serial": "T-8"}, "aurora": "P9-01234"}, "r")


def test_the_rigs_io_counters_are_in_summary_json_and_run_yaml(tmp_path):
    io = {"aurora": {"frames": 120, "crc_retries": 1}, "teensy": {"commands": 64, "timeouts": 0}}
    res = _run(tmp_path, {"teensy": "T-1"}, io=io)
    rd = Path(res["run_dir"])
    assert json.loads((rd / "summary.json").read_text())["io"] == io
    assert yaml.safe_load((rd / "run.yaml").read_text())["io"] == io


# ---- kernels compiled and the first solves done before the first pressure (item 2) --------------
WARM_CHECK = r'''
import json, sys
from softcli.experiments import preflight, runner
from softcli.experiments.spec import experiment_from_dict
from softcli.rig import sim
seen = {}
orig = sim.SimRig.set_pressures
def set_pressures(self, p):
    seen.setdefault("first", preflight.kernel_signatures())
    return orig(self, p)
sim.SimRig.set_pressures = set_pressures
exp = experiment_from_dict({"kind": "stiffness", "name": "warm", "law": "observer", "repeats": 1, "hold_s": 0.3,
    "configurations": [{"name": "x", "pressures_bar": [0.5, 0, 0], "axis": "x", "gains_n_m": [0, 5], "loads_g": [1]}]})
res = runner.run_experiment(exp, None, out=sys.argv[1], progress=False, report=False)
end = preflight.kernel_signatures()
print(json.dumps({"status": res["status"], "first": seen["first"], "end": end}))
'''


def test_no_kernel_is_compiled_or_loaded_after_the_first_pressure(tmp_path):
    """A closed-loop run (the observer's forward with compliance, inverse with a metric and a tip force)
    in a fresh process: every kernel signature the run uses exists before the rig is first commanded."""
    r = subprocess.run([sys.executable, "-c", WARM_CHECK, str(tmp_path / "out")], capture_output=True, text=True,
                       cwd=tmp_path, env=ENV, timeout=120)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got["status"] == "complete"
    grown = {k: (got["first"].get(k, 0), n) for k, n in got["end"].items() if n > got["first"].get(k, 0)}
    assert not grown, f"kernels compiled or loaded while pressurised: {grown}"
    assert got["first"]["forward"] >= 1 and got["first"]["inverse"] >= 1


# ---- item 9: diagnose's unit check uses the robot's length --------------------------------------
def _tips(n=14):
    """Tips of the packaged robot at n pressure sets (forward statics): data in metres."""
    import numpy as np

    from softcli import defaults
    from softcli.model import RobotModel

    m = RobotModel.from_file(defaults.robot_config(None))
    P = [[0.1 + 0.05 * i, 0.02 * (i % 3), 0.0] for i in range(n)]
    return P, np.array([m.forward(p).tip for p in P]), m.cfg.robot.length_m


def _csv(path: Path, P, tips, scale=1.0) -> Path:
    lines = ["p1_cmd,p2_cmd,p3_cmd,x,y,z"] + [f"{p[0]},{p[1]},{p[2]},{t[0] * scale},{t[1] * scale},{t[2] * scale}"
                                              for p, t in zip(P, tips)]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_diagnose_refuses_positions_ten_times_off_naming_column_and_value(tmp_path):
    from softcli.analysis.diagnose import diagnose, load_measurements

    P, tips, L = _tips()
    ok = load_measurements(_csv(tmp_path / "m.csv", P, tips), 3, 2.0, L)  # metres: accepted
    assert ok is not None
    with pytest.raises(InputError) as e:
        diagnose(_csv(tmp_path / "dm.csv", P, tips, scale=10.0))  # 10x off: about 1.1 m from the base
    msg = str(e.value)
    worst = max(range(len(tips)), key=lambda i: (tips[i] ** 2).sum())
    col = "xyz"[int(abs(tips[worst]).argmax())]
    assert f"column {col!r}" in msg and f"{tips[worst][abs(tips[worst]).argmax()] * 10:g}" in msg, msg
    assert "robot's length" in msg and f"{L:g} m" in msg, msg


# ---- item 9: report respects run.lock -----------------------------------------------------------
def test_report_refuses_a_run_in_progress_naming_its_pid(tmp_path):
    from softcli.report import build_report

    res = _run(tmp_path, {"teensy": "T-1"})
    rd = Path(res["run_dir"])
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (rd / "run.lock").write_text(f"{live.pid}\n")
        with pytest.raises(InputError, match=rf"run in progress \(pid {live.pid}\)"):
            build_report(rd)
        assert not (rd / "report.md").exists()
    finally:
        live.kill()
        live.wait()
    from softcli.report import _refuse_live_runs

    (rd / "run.lock").write_text(f"{live.pid}\n")  # its process is gone: a stale lock does not stop a report
    _refuse_live_runs([rd])


# ---- item 9: plain numbers and no binary junk in messages ---------------------------------------
def test_messages_show_plain_numbers_and_never_echo_nul_bytes(tmp_path):
    from typer.testing import CliRunner

    from softcli.cli import app

    P, tips, _ = _tips()
    rows = _csv(tmp_path / "inf.csv", P, tips).read_text().splitlines()
    rows[5] = "0.1,0,0,inf,0,0.1"
    (tmp_path / "inf.csv").write_text("\n".join(rows) + "\n")
    res = CliRunner().invoke(app, ["diagnose", str(tmp_path / "inf.csv")])
    assert res.exit_code == 2, res.output
    assert "column 'x', line 6: inf is not finite" in res.stderr and "np." not in res.stderr, res.stderr
    # a binary file, and a CSV whose header holds a NUL byte: refused without echoing what they hold
    (tmp_path / "bin.csv").write_bytes(b"p1_cmd,p2\x00_cmd,p3_cmd,x,y,z\n" + b"0,0,0,0.01,0,0.1\n" * 12)
    (tmp_path / "blob.csv").write_bytes(bytes(range(256)) * 8)
    for name in ("bin.csv", "blob.csv"):
        res = CliRunner().invoke(app, ["diagnose", str(tmp_path / name)])
        assert res.exit_code == 2, res.output
        assert "\x00" not in res.stderr and "\\x00" not in res.stderr and "binary data" in res.stderr, res.stderr
        assert len([ln for ln in res.stderr.splitlines() if ln.startswith("softcli: error:")]) == 1


def test_the_message_helper_turns_numpy_reprs_into_numbers_and_hides_control_bytes():
    import numpy as np

    from softcli.experiments.integrity import plain_message

    raw = f"value {np.float64('inf')!r}, k {np.int64(3)!r}, v {np.array([1.5, 2.0])!r}, junk a\x00b\x1bc\nd"
    assert plain_message(raw) == "value inf, k 3, v [1.5, 2. ], junk a?b?c?d"


# ---- item 9: a device that cannot be opened leaves no empty run directory -----------------------
def test_a_device_open_failure_leaves_no_run_directory_and_a_resumed_one_stays(tmp_path):
    from softcli.errors import HardwareError

    cfg = tmp_path / "rig-serial.yaml"
    cfg.write_text(yaml.safe_dump({"aurora": {"port": str(tmp_path / "no-aurora")},
                                   "teensy": {"port": str(tmp_path / "no-teensy"), "timeout_s": 0.05}}))
    exp = tmp_path / "exp.yaml"
    exp.write_text(yaml.safe_dump(TRACK, sort_keys=False))
    out = tmp_path / "out"
    from softcli.experiments import runner
    from softcli.experiments.spec import load_experiment

    with pytest.raises(HardwareError) as e:
        runner.run_experiment(load_experiment(exp), str(exp), rig_kind="serial", rig_config=cfg, out=str(out),
                              progress=False, report=False)
    assert "no-teensy" in str(e.value) or "no-aurora" in str(e.value), e.value
    assert not out.exists() or not any(out.iterdir()), list(out.iterdir())
    # a resumed run's directory is never removed, and records why this attempt stopped
    res = _run(tmp_path, {}, stop_in=True)
    rd = Path(res["run_dir"])
    meta = yaml.safe_load((rd / "run.yaml").read_text())  # made a serial run's record (its rig as run)
    from softcli.config import load_robot_config
    from softcli.rig.registry import make_rig

    meta["rig"] = runner._as_run(load_experiment(exp), load_robot_config(None), "serial",
                                 make_rig("serial", None, None, False, cfg))["rig"]
    meta.pop("fingerprint")
    (rd / "run.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    with pytest.raises(HardwareError):
        runner.run_experiment(load_experiment(exp), str(exp), rig_kind="serial", rig_config=cfg, out=str(out),
                              progress=False, report=False, resume=str(rd))
    assert rd.is_dir() and (rd / "log.csv").stat().st_size > 0
    assert yaml.safe_load((rd / "run.yaml").read_text())["status"] == "interrupted"
