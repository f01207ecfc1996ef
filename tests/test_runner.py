"""The run engine: run directories, validation before anything moves, interruption, resume,
flushing, hardware faults; the serial rig end to end against the emulators."""
import copy
import json
import time

import numpy as np
import pandas as pd
import pytest
import yaml

from softcli.config import ConfigError
from softcli.errors import DeviceLost, InputError
from softcli.experiments import plans
from softcli.experiments.runner import CsvLog, run_experiment
from softcli.experiments.spec import experiment_from_dict

TRACK = {"kind": "tracking", "name": "t-small", "dwell_s": 0.2, "average_samples": 3,
         "paths": [{"name": "circle", "shape": "circle", "radius_m": 0.03, "z_m": 0.12, "n": 8},
                   {"name": "square", "shape": "square", "half_side_m": 0.03, "z_m": 0.12, "n": 8}]}


def run(d, tmp_path, **kw):
    return run_experiment(experiment_from_dict(copy.deepcopy(d)), None, out=str(tmp_path), progress=False,
                          report=False, **kw)


def test_a_run_directory_holds_everything_interfaces_md_promises(tmp_path):
    res = run(TRACK, tmp_path)
    d = tmp_path / res["run_dir"].split("/")[-1]
    assert res["status"] == "complete"
    meta = yaml.safe_load((d / "run.yaml").read_text())
    for key in ("experiment", "robot", "rig", "softcli_version", "git_commit", "seed", "start_time", "end_time", "status"):
        assert key in meta
    assert meta["status"] == "complete" and meta["finished_conditions"] == ["circle", "square"]
    log = pd.read_csv(d / "log.csv")
    for col in ("p1_cmd", "p2_cmd", "p3_cmd", "x", "y", "z", "t", "condition", "point", "p1", "qw", "x_ref"):
        assert col in log.columns
    assert np.array_equal(np.diff(log["frame"].to_numpy()) > 0, np.ones(len(log) - 1, bool))  # every sample, in order
    pts = pd.read_csv(d / "points.csv")
    assert len(pts) == 16
    summ = json.loads((d / "summary.json").read_text())
    assert summ["status"] == "complete"
    # on the nominal simulated rig tracking is within a millimetre (noise 0.3 mm, regulators 0.01 bar)
    assert summ["conditions"]["circle"]["rmse_mm"] < 1.0 and summ["conditions"]["square"]["rmse_mm"] < 1.0


def test_a_bad_experiment_is_refused_before_anything_moves(tmp_path):
    bad = copy.deepcopy(TRACK)
    bad["dwel_s"] = 0.2
    with pytest.raises(ConfigError, match="dwel_s.*unknown key"):
        experiment_from_dict(bad)
    bad = copy.deepcopy(TRACK)
    bad["paths"][0]["radius_m"] = -0.03
    with pytest.raises(ConfigError, match="radius_m = -0.03"):
        experiment_from_dict(bad)
    with pytest.raises(ConfigError, match=r"filter_tau_s = -0.1: must be in \[0, 10\] \(s\)"):
        experiment_from_dict({**copy.deepcopy(TRACK), "filter_tau_s": -0.1})
    stiff = {"kind": "stiffness", "name": "s", "repeats": 1, "hold_s": 0.5,
             "configurations": [{"name": "x", "pressures_bar": [0.5, 0, 0], "axis": "x", "gains_n_m": [-8], "loads_g": [2]}]}
    with pytest.raises(InputError, match="k_x = -8 N/m.*smallest admissible"):
        run(stiff, tmp_path)
    assert not any(tmp_path.iterdir())  # no run directory for a refused plan


def test_interrupted_run_vents_keeps_its_data_and_resumes(tmp_path, monkeypatch):
    real = plans.execute
    calls = {"n": 0}
    vents = []

    def flaky(cond, ctx):
        if not vents:
            orig_vent = ctx.rig.vent
            ctx.rig.vent = lambda: (vents.append(1), orig_vent())
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        return real(cond, ctx)

    monkeypatch.setattr(plans, "execute", flaky)
    res = run(TRACK, tmp_path)
    assert res["status"] == "interrupted" and vents
    d = res["run_dir"]
    meta = yaml.safe_load(open(f"{d}/run.yaml"))
    assert meta["status"] == "interrupted" and meta["finished_conditions"] == ["circle"]
    assert len(pd.read_csv(f"{d}/points.csv")) == 8
    monkeypatch.setattr(plans, "execute", real)
    res2 = run(TRACK, tmp_path, resume=d)
    assert res2["status"] == "complete" and res2["run_dir"] == d
    pts = pd.read_csv(f"{d}/points.csv")
    assert len(pts) == 16 and list(pts["condition"].unique()) == ["circle", "square"]


def test_a_lost_device_stops_the_run_vented_with_exit_code_4(tmp_path, monkeypatch):
    real = plans.execute

    def lost(cond, ctx):
        if cond.id == "square":
            raise DeviceLost("port vanished")
        return real(cond, ctx)

    monkeypatch.setattr(plans, "execute", lost)
    res = run(TRACK, tmp_path)
    assert res["status"] == "interrupted" and res["exit_code"] == 4
    assert "port vanished" in res["summary"]["reason"]
    assert len(pd.read_csv(f"{res['run_dir']}/points.csv")) == 8


def test_logs_are_on_disk_within_a_second_of_being_written(tmp_path):
    log = CsvLog(tmp_path / "log.csv")
    log.write({"t": 0.0, "x": 1.0})
    time.sleep(1.05)
    log.write({"t": 1.0, "x": 2.0})  # this write is older than the flush period: both rows reach disk
    on_disk = (tmp_path / "log.csv").read_text().strip().splitlines()
    assert len(on_disk) == 3
    log.close()


@pytest.fixture
def emulated_serial_rig(tmp_path):
    """Both emulators in this process, and a rig-serial.yaml that points at their ptys."""
    from softcli.rig.emulate import make_backend, serve

    backend = make_backend(seed=5)
    servers = serve("both", backend, out=open(tmp_path / "ports.txt", "w"))
    cfg = yaml.safe_load(open("configs/rig-serial.yaml"))
    cfg["aurora"]["port"], cfg["teensy"]["port"] = servers[0].path, servers[1].path
    path = tmp_path / "rig-serial.yaml"
    path.write_text(yaml.safe_dump(cfg))
    yield path, backend, servers
    for s in servers:
        s.close()


def assert_every_received_frame_logged_once(res):
    """Every frame the client received reaches log.csv once, in order. A frame the tracker made
    while this process was descheduled for over 25 ms (a loaded machine) is never received, as on
    a real Aurora: it must be counted in the summary, exactly, and stay rare. On an idle machine
    there are none (`softcli bench`: aurora_frame_gaps)."""
    log = pd.read_csv(f"{res['run_dir']}/log.csv")
    steps = np.diff(log["frame"].to_numpy())
    assert len(steps) > 0 and np.all(steps >= 1)
    # every hole in the log is counted; the count may hold more: frames skipped while nothing was
    # logged (between the rig's opening and the first dwell, on a descheduled start)
    assert int(np.sum(steps - 1)) <= res["summary"]["tracker_frames_skipped"] <= int(np.sum(steps - 1)) + 5
    assert res["summary"]["tracker_frames_skipped"] <= 0.05 * len(steps)
    return log


@pytest.mark.parametrize("offset_s", [0.0, 0.0004, 0.0123, 0.0249])
def test_closed_loop_dwells_back_to_back_log_every_frame_once(offset_s):
    """Dwells of 0.25 s (ten frames at 40 Hz) one after another, from any phase of the frame
    clock: the next dwell must neither repeat the frame the last one ended on nor skip one."""
    from types import SimpleNamespace

    from softcli.control import ComplianceController
    from softcli.model import RobotModel
    from softcli.rig.sim import SimRig

    model, logged = RobotModel(), []
    rig = SimRig(seed=0)
    ctx = SimpleNamespace(rig=rig, exp=SimpleNamespace(control_rate_hz=1000.0),
                          log_sample=lambda s, *a: logged.append((s.frame, a[1])))
    ctl = ComplianceController(model)
    p0 = model.forward([0.5, 0, 0], warm=False).tip
    with rig:
        rig.set_pressures(ctl.set_reference(p0, [2.0, 0, 0]))
        rig.read()
        rig.wait(offset_s)
        for point in range(12):
            plans.dwell(ctx, 0.25, "c", point, ctl.P_cmd, 3, ref=p0, K=np.zeros(3), ctl=ctl)
    frames = np.array([f for f, _ in logged])
    assert len({p for _, p in logged}) == 12 and len(frames) >= 12 * 10 - 1
    assert np.array_equal(np.diff(frames), np.ones(len(frames) - 1))


def test_serial_rig_against_the_emulators_tracks_like_the_simulated_rig(tmp_path, emulated_serial_rig):
    path, backend, _ = emulated_serial_rig
    small = copy.deepcopy(TRACK)
    small["paths"] = small["paths"][:1]
    res = run(small, tmp_path / "serial", rig_kind="serial", rig_config=str(path))
    assert res["status"] == "complete"
    sim = run(small, tmp_path / "sim")
    a = res["summary"]["conditions"]["circle"]["rmse_mm"]
    b = sim["summary"]["conditions"]["circle"]["rmse_mm"]
    assert a < 1.0 and abs(a - b) < 0.5
    assert_every_received_frame_logged_once(res)
    assert backend.sim.vent_count >= 1  # vented at the end


def test_serial_run_stops_safely_when_the_tracker_vanishes(tmp_path, emulated_serial_rig):
    path, backend, servers = emulated_serial_rig
    import threading

    small = copy.deepcopy(TRACK)
    small["paths"][0]["n"] = 40
    vents_before = backend.sim.vent_count
    threading.Timer(1.5, servers[0].close).start()  # the Aurora's port disappears mid-run
    res = run(small, tmp_path, rig_kind="serial", rig_config=str(path))
    assert res["status"] == "interrupted" and res["exit_code"] == 4
    assert backend.sim.vent_count > vents_before
    log = pd.read_csv(f"{res['run_dir']}/log.csv")
    assert len(log) > 20  # what was measured before the fault is kept


@pytest.mark.parametrize("device, fault, kw, says", [
    (0, "missing", {}, "missing"),             # the tool goes missing mid-run
    (0, "corrupt_crc", {"replies": 50}, "CRC"),  # corrupted replies from the tracker, beyond its retries
    (1, "stall", {"n": 1000}, "no reply"),      # the pressure controller stops answering
])
def test_serial_faults_mid_run_stop_vented_with_the_data_so_far(tmp_path, emulated_serial_rig, device, fault, kw, says):
    import threading

    path, backend, servers = emulated_serial_rig
    small = copy.deepcopy(TRACK)
    small["paths"] = small["paths"][:1]
    small["paths"][0]["n"] = 40
    vents_before = backend.sim.vent_count
    threading.Timer(1.2, lambda: servers[device].handler.inject(fault, **kw)).start()
    res = run(small, tmp_path, rig_kind="serial", rig_config=str(path))
    assert res["status"] == "interrupted" and res["exit_code"] == 4
    assert says.lower() in res["summary"]["reason"].lower()
    assert backend.sim.vent_count > vents_before or servers[1].handler.vent_count > 0
    log = pd.read_csv(f"{res['run_dir']}/log.csv")
    assert len(log) > 20


def test_closed_loop_through_the_serial_path_loses_no_sample(tmp_path, emulated_serial_rig):
    path, backend, servers = emulated_serial_rig
    d = {"kind": "interaction", "name": "i-serial", "pressures_bar": [0.5, 0, 0],
         "stages": [{"gains_n_m": [5, 0, 0], "axis": "x", "amplitude_n": 0.0, "duration_s": 2.0}]}
    res = run(d, tmp_path, rig_kind="serial", rig_config=str(path))
    assert res["status"] == "complete"
    log = assert_every_received_frame_logged_once(res)
    assert len(log) >= 70  # 2 s at 40 Hz, less start-up
