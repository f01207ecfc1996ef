"""Every protocol over serial equals the simulated rig (issue 21's acceptance).

Each experiment of tests/fixtures/serial/ runs twice with one seed: over `softcli emulate both`
(in-process `serve`, real time, the known loads and the obstacle through the load link), and on
the simulated rig with the same rig-sim config the emulator's backend solves (its physics are
those of `--realtime`: real time only sleeps). The results must agree within the tracker's noise:
slopes (compliances) within 5 %, RMSEs within 10 %. Before the fix the serial closed loop read
0 bar (a stiffness slope of -4.03 mm/g against 1.74) and loads never reached the emulated robot.
"""
import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from softcli.config import RIG_SIM_PATH, read_yaml
from softcli.experiments.runner import run_experiment
from softcli.experiments.spec import experiment_from_dict

SEED = 11
FIXTURES = Path(__file__).parent / "fixtures" / "serial"


@pytest.fixture
def emulated(tmp_path):
    from softcli.rig.emulate import make_backend, serve

    link = tmp_path / "load.link"
    backend = make_backend(rig_sim_config=RIG_SIM_PATH, seed=SEED, load_link_path=link)
    servers = serve("both", backend, out=open(tmp_path / "ports.txt", "w"))
    cfg = yaml.safe_load(open("configs/rig-serial.yaml"))
    cfg["aurora"]["port"], cfg["teensy"]["port"] = servers[0].path, servers[1].path
    cfg["load_link"] = str(link)
    path = tmp_path / "rig-serial.yaml"
    path.write_text(yaml.safe_dump(cfg))
    yield path, backend, servers
    for s in servers:
        s.close()
    backend.load_link.close()


def both(kind, tmp_path, emulated):
    """(serial result, simulated result) of one fixture experiment, same seed: run()'s dicts."""
    d = read_yaml(FIXTURES / f"{kind}.yaml")
    path, backend, servers = emulated

    def go(out, **kw):
        return run_experiment(experiment_from_dict(copy.deepcopy(d)), None, out=str(tmp_path / out), progress=False,
                              report=False, seed=SEED, **kw)

    serial = go("serial", rig_kind="serial", rig_config=str(path))
    assert serial["status"] == "complete", serial["summary"].get("reason")
    assert servers[1].handler.watchdog_vents == 0
    sim = go("sim", rig_kind="sim", rig_config=str(RIG_SIM_PATH))
    assert sim["status"] == "complete"
    return serial, sim


def close(a, b, rel):
    assert np.isfinite(a) and np.isfinite(b) and abs(a - b) <= rel * abs(b), (a, b, rel)


def test_tracking_over_serial_equals_the_simulated_rig(tmp_path, emulated):
    """Open-loop IK: both rigs get the same commands, so each waypoint's mean tip differs by the
    tracker's noise only (0.3 mm per axis, averaged over average_samples, in each run): within
    4.5 sigma on every axis. The RMSEs (mostly the 0.01 bar regulator grid, ~0.45 mm) within 10 %."""
    import pandas as pd

    a, b = both("tracking", tmp_path, emulated)
    pa, pb = (pd.read_csv(f"{r['run_dir']}/points.csv").sort_values("point") for r in (a, b))
    sigma_mm = 0.3 * np.sqrt(2.0 / 20)  # configs/rig-sim.yaml noise_mm; average_samples of the fixture
    diff_mm = (pa[["x", "y", "z"]].to_numpy() - pb[["x", "y", "z"]].to_numpy()) * 1e3
    assert len(diff_mm) == 8 and np.all(np.abs(diff_mm) < 4.5 * sigma_mm), diff_mm
    close(a["summary"]["conditions"]["circle"]["rmse_mm"], b["summary"]["conditions"]["circle"]["rmse_mm"], 0.10)


def test_stiffness_over_serial_equals_the_simulated_rig(tmp_path, emulated):
    """Was -4.03 mm/g over serial (p = 0 fed to the observer) against 1.74 on the simulated rig,
    with no load reaching the emulated robot at all."""
    a, b = (r["summary"] for r in both("stiffness", tmp_path, emulated))
    ga, gb = a["configurations"]["c1"]["gains"], b["configurations"]["c1"]["gains"]
    assert set(ga) == set(gb) == {"0", "5"}
    for k in ga:
        close(ga[k]["compliance_mm_per_g"], gb[k]["compliance_mm_per_g"], 0.05)
    assert a["configurations"]["c1"]["monotonic"] and b["configurations"]["c1"]["monotonic"]
    # the loads did reach the robot: its compliance is the robot's, not the tracker's noise
    assert ga["0"]["compliance_mm_per_g"] > 1.0 and ga["0"]["r2"] > 0.99


def test_holding_over_serial_equals_the_simulated_rig(tmp_path, emulated):
    a, b = (r["summary"] for r in both("holding", tmp_path, emulated))
    ra, rb = a["paths"]["line"]["10g"]["rmse_mm"], b["paths"]["line"]["10g"]["rmse_mm"]
    assert set(ra) == set(rb) == {"k=0/0/0", "k=5/0/0"}
    for k in ra:
        close(ra[k], rb[k], 0.10)
    assert ra["k=5/0/0"] < 0.7 * ra["k=0/0/0"]  # the gain holds the path against the 10 g load


def test_interaction_over_serial_equals_the_simulated_rig(tmp_path, emulated):
    """The scripted push crosses the link as sampled (t, F) points on the shared monotonic clock.
    Compared: the compliance along the push (slope of displacement on the logged force) over the
    push itself. (The summary's own slope and maximum also take in the rows logged before the
    push, and the serial rig logs every frame queued since it opened, the rise from 0 bar among
    them, where the simulated rig has none: those two differ by design, see the report.)"""
    import pandas as pd

    a, b = both("interaction", tmp_path, emulated)

    def push_compliance(run):
        log = pd.read_csv(f"{run['run_dir']}/log.csv")
        on = np.flatnonzero(log["fx"].abs().to_numpy() > 0)
        push = log.iloc[on[0]:on[-1] + 1]
        return float(np.polyfit(push["fx"], push["x"] - push["x_ref"], 1)[0] * 1e3)

    ca, cb = push_compliance(a), push_compliance(b)
    close(ca, cb, 0.05)
    expected = b["summary"]["stages"]["stage1-x"]["expected_mm_per_n"]
    assert 0.5 * expected < ca < 2.0 * expected  # the push reached the robot: a compliance, not noise


def test_avoidance_over_serial_equals_the_simulated_rig(tmp_path, emulated):
    """The obstacle is placed through the link (LinkedSerialRig.place_obstacle); its displacement
    and contact force are the simulation's truth, which the serial rig does not have."""
    a, b = (r["summary"] for r in both("avoidance", tmp_path, emulated))
    close(a["conditions"]["circle-region"]["rmse_mm"], b["conditions"]["circle-region"]["rmse_mm"], 0.10)
    for key in ("obstacle_displacement_mm", "max_contact_n", "max_penetration_mm"):  # unseen: null, not NaN
        assert a["conditions"]["circle-region"][key] is None
        assert isinstance(b["conditions"]["circle-region"][key], float) and math.isfinite(b["conditions"]["circle-region"][key])
    backend = emulated[1]
    assert backend.sim.cfg.obstacle.enabled and backend.sim.cfg.obstacle.radius_m == 0.02


def test_calibration_over_serial_equals_the_simulated_rig(tmp_path, emulated):
    """Bending angles agree within the tracker's orientation noise (0.1 deg per axis); the loaded
    stage's compliance (weights through the link) within 5 %."""
    a, b = (r["summary"] for r in both("calibration", tmp_path, emulated))
    assert set(a["conditions"]) == set(b["conditions"]) == {"single-1", "single-2", "single-3"}
    for c in a["conditions"]:
        assert abs(a["conditions"][c]["max_angle_deg"] - b["conditions"][c]["max_angle_deg"]) < 0.3
        assert a["conditions"][c]["angle_rmse_deg"] < 0.3 and b["conditions"][c]["angle_rmse_deg"] < 0.3
    la, lb = a["loaded"]["loaded-x-pose1-r1"], b["loaded"]["loaded-x-pose1-r1"]
    close(la["compliance_mm_per_g"], lb["compliance_mm_per_g"], 0.05)
