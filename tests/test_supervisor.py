"""The supervisor (docs/control.md): it stops a diverging loop with ControllerDiverged, and the run
engine turns that into a vented stop with every row kept (exit 5); it does not fire on a load step,
a new waypoint or a loop that holds. A steady run-away (the tip settled far from the commanded
spring's pose under the known load) is stopped too, and a run that holds on the same rig is not."""
import copy
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
import yaml

from softcli.control import Supervisor, SupervisorSettings
from softcli.config import ConfigError
from softcli.errors import ControllerDiverged
from softcli.experiments.runner import run_experiment
from softcli.experiments.spec import experiment_from_dict


class FakeLoop(SimpleNamespace):
    """What the supervisor reads of a controller: its goal, commands and reference pressures."""

    def estimates_at_bound(self):
        return self.flags

    def spring_pose(self):  # None: the load is not known (no pose to hold the tip to)
        return self.spring


def loop(**kw):
    d = dict(goal_m=np.zeros(3), p_ref=np.zeros(3), P_cmd=np.array([0.5, 0.0, 0.0]),
             P_ref=np.array([0.5, 0.0, 0.0]), flags={}, probing=False, spring=None)
    d.update(kw)
    return FakeLoop(**d)


def feed(sup, ctl, errors_mm, dt=0.025, t0=0.0, on_tick=None):
    """Tips at the given distances [mm] from the goal, one per tracker frame; the time of the stop or None."""
    for i, e in enumerate(errors_mm):
        t = t0 + i * dt
        if on_tick:
            on_tick(i, ctl)
        try:
            sup.check(t, np.array([e * 1e-3, 0.0, 0.0]), ctl)
        except ControllerDiverged as ex:
            return t, str(ex)
    return None


def test_a_growing_tip_error_is_stopped_within_its_window():
    e = [0.3] * 40 + [0.3 * 1.15 ** i for i in range(60)]  # growing 15 % per frame from t = 1 s
    t, msg = feed(Supervisor(), loop(), e)
    assert 1.0 < t <= 1.0 + 2.0
    assert "the tip error grew from" in msg and "mm over 1 s" in msg


def test_a_load_step_that_decays_and_a_steady_offset_never_fire():
    step = [0.3] * 40 + [30.0 * np.exp(-i / 8) + 0.3 for i in range(120)]  # a jump, then the loop pulls back
    steady = [0.3] * 40 + [25.0] * 200  # a spring that deflects and holds
    waypoints = [3.0 * np.exp(-(i % 12) / 3) for i in range(400)]  # a new waypoint every 0.3 s
    noisy = list(np.abs(np.random.default_rng(0).normal(0, 0.5, 400)))
    for e in (step, steady, waypoints, noisy):
        assert feed(Supervisor(), loop(), e) is None


def test_beyond_the_error_ceiling_it_stops_after_max_error_s():
    t, msg = feed(Supervisor(SupervisorSettings(max_error_mm=50.0)), loop(), [1.0] * 10 + [60.0] * 40)
    assert 0.25 <= t - 0.25 <= 0.25 + 0.05 and "beyond 50 mm" in msg


def test_a_pressure_pinned_at_its_bound_fires_only_with_the_tip_off_its_goal():
    def pin(i, ctl):  # p1 at 2 bar on all but every fifth tick (an oscillating loop leaves it now and then)
        ctl.P_cmd = np.array([2.0 if i % 5 else 1.2, 0.0, 0.0])

    t, msg = feed(Supervisor(), loop(), [20.0] * 100, on_tick=pin)
    assert t <= 1.0 + 0.05 and "pressure p1 pinned at 2 bar" in msg
    assert feed(Supervisor(), loop(), [1.0] * 100, on_tick=pin) is None  # at its bound but where it should be
    # idle groups at 0 bar where the reference has them at 0 bar are not pinned
    assert feed(Supervisor(), loop(P_cmd=np.array([0.5, 0.0, 0.0])), [20.0] * 100) is None


def test_an_estimate_at_its_bound_fires_and_a_probe_is_not_an_error():
    ctl = loop(flags={"offset": "the tip-offset estimate |b| = 30.0 mm at its bound 30 mm"})
    t, msg = feed(Supervisor(), ctl, [0.5] * 100)
    assert 1.0 <= t <= 1.05 and msg.startswith("the tip-offset estimate")
    probing = loop(probing=True)
    assert feed(Supervisor(), probing, [0.3] * 10 + [5.0 * 1.2 ** i for i in range(30)]) is None
    assert feed(Supervisor(SupervisorSettings(enabled=False)), loop(), [0.3 * 1.3 ** i for i in range(60)]) is None


def test_the_supervisor_settings_are_validated_with_one_clear_line():
    d = {"kind": "stiffness", "name": "s", "configurations": [], "supervisor": {"window_s": -1}}
    with pytest.raises(ConfigError) as e:
        experiment_from_dict(d)
    assert "supervisor.window_s" in str(e.value) and "\n" not in str(e.value)
    exp = experiment_from_dict({"kind": "stiffness", "name": "s", "configurations": []})
    assert exp.supervisor.enabled and exp.supervisor.window_s == SupervisorSettings().window_s


def test_a_forced_divergence_is_stopped_vented_within_2_s_with_every_row_kept(tmp_path):
    """The seed law at k = 20 N/m laterally (about 4x K_nat: beyond its iteration's stability limit)
    leaves the reference even unloaded; the supervisor stops the run: exit 5, vented, status
    interrupted, and log.csv has every tracker frame up to the stop, within 2 s of the divergence."""
    d = {"kind": "stiffness", "name": "forced", "law": "seed", "repeats": 1, "hold_s": 4.0,
         "configurations": [{"name": "x", "pressures_bar": [0.5, 0, 0], "axis": "x",
                             "gains_n_m": [20], "loads_g": [2]}]}
    res = run_experiment(experiment_from_dict(copy.deepcopy(d)), None, out=str(tmp_path), progress=False,
                         report=False, seed=1)
    assert res["status"] == "interrupted" and res["exit_code"] == 5
    meta = yaml.safe_load(open(f"{res['run_dir']}/run.yaml"))
    assert meta["status"] == "interrupted" and meta["vented"] is True
    assert meta["reason"].startswith("controller diverged: ")
    log = pd.read_csv(f"{res['run_dir']}/log.csv")
    assert (np.diff(log["frame"].to_numpy()) == 1).all() and log["frame"].iloc[0] == 0
    err = np.linalg.norm(log[["x", "y", "z"]].to_numpy() - log[["x_ref", "y_ref", "z_ref"]].to_numpy(), axis=1)
    # the divergence: the first frame the tip is 5 mm (~10 noise sigmas) off its reference
    t_div = float(log["t"].to_numpy()[np.argmax(err > 5e-3)])
    assert err.max() > 5e-3
    assert float(log["t"].iloc[-1]) - t_div <= 2.0, (t_div, float(log["t"].iloc[-1]), meta["reason"])


def test_the_seed_laws_goal_under_a_known_load_is_its_spring_equilibrium():
    """A hold under a known 20 g pulley: the seed law aims at p_ref + (K_nat + K_d)^-1 F, not at
    p_ref, so a loop that holds its spring is never taken for one that has left its goal."""
    from softcli.control import ComplianceController
    from softcli.model import RobotModel

    m = RobotModel()
    ctl = ComplianceController(m, law="seed")
    p_ref = m.forward([0.5, 0.0, 0.0], warm=False).tip
    ctl.set_reference(p_ref, [2.5, 0.0, 0.0])
    F = np.array([0.02 * 9.81, 0.0, 0.0])
    ctl.observe_load(F)
    ctl.step(p_ref, None, 0.0)
    want = p_ref + np.linalg.solve(ctl.expected_stiffness(), F)
    np.testing.assert_allclose(ctl.goal_m, want, atol=1e-12)
    assert np.linalg.norm(want - p_ref) > 0.02


# ------------------------------------------------------------------ the steady run-away (off the spring)
def test_a_tip_settled_off_the_commanded_springs_pose_is_stopped_within_its_window():
    """No growth, no pinned pressure: the tip just sits 25 mm from where the spring belongs (the
    observer law complying with a phantom load). Stopped once the last spring_error_s averages
    beyond spring_error_mm: within 2 s of the first frame beyond it."""
    on_spring = loop(spring=np.zeros(3))
    e = [0.3] * 40 + [25.0] * 200  # from t = 1 s
    t, msg = feed(Supervisor(), on_spring, e)
    assert 1.0 + 0.5 <= t <= 1.0 + 2.0, t
    assert "mm from the commanded spring's pose" in msg and "beyond 20 mm" in msg
    assert 20.0 < float(msg.split("the tip is ")[1].split(" mm")[0]) <= 25.0  # the window's mean
    # its thresholds are the settings'
    t, msg = feed(Supervisor(SupervisorSettings(spring_error_mm=10.0, spring_error_s=0.5)), on_spring,
                  [0.3] * 40 + [12.0] * 100)
    assert 1.0 + 0.25 <= t <= 1.0 + 1.0 and "beyond 10 mm" in msg


def test_a_spring_that_holds_its_pose_an_unknown_load_a_probe_and_a_start_never_fire_it():
    deflected = np.array([25e-3, 0.0, 0.0])  # a spring that deflects 25 mm under its load, and holds
    assert feed(Supervisor(), loop(spring=deflected, goal_m=deflected), [25.3] * 240) is None
    assert feed(Supervisor(), loop(spring=np.zeros(3)), [19.0] * 400) is None  # below the threshold
    assert feed(Supervisor(), loop(spring=None), [0.3] * 40 + [60.0] * 200) is None  # the load is unknown
    assert feed(Supervisor(), loop(spring=np.zeros(3), probing=True), [25.0] * 200) is None
    # the start of a run: the tip comes from the vented pose, 60 mm off, in a few frames
    assert feed(Supervisor(), loop(spring=np.zeros(3)), [60.0] * 6 + [0.5] * 200) is None
    # ... or, under an actuation lag, over more than a second
    assert feed(Supervisor(), loop(spring=np.zeros(3)), [60.0 * np.exp(-i / 20) + 0.5 for i in range(200)]) is None
    # a robot stiffer than the law believes: short of the spring's 25 mm pose, towards the reference
    assert feed(Supervisor(), loop(spring=deflected), [8.0] * 200) is None
    assert feed(Supervisor(), loop(spring=deflected), [48.0] * 200) is not None  # beyond it: 23 mm off
    # a new waypoint 30 mm away every 0.5 s, reached in a quarter of a second
    far = [30.0 * np.exp(-(i % 20) / 3) for i in range(400)]
    assert feed(Supervisor(), loop(spring=np.zeros(3)), far) is None


def test_the_spring_pose_is_the_known_loads_spring_with_the_laws_stiffness():
    """p_ref + (K_nat + K_d)^-1 F under a known load F, bounded as the law bounds its excursion; None
    before the plan says which load is known and under an unknown one."""
    from softcli.control import ComplianceController
    from softcli.model import RobotModel

    m = RobotModel()
    ctl = ComplianceController(m, law="observer")
    p_ref = m.forward([0.6, 0.2, 0.2], warm=False).tip
    ctl.set_reference(p_ref, [5.0, 0.0, 0.0])
    assert ctl.spring_pose() is None
    F = np.array([0.01, 0.0, 0.005])
    ctl.observe_load(F)
    np.testing.assert_allclose(ctl.spring_pose(), p_ref + np.linalg.solve(ctl.expected_stiffness(), F), atol=1e-12)
    ctl.observe_load(100 * F)  # beyond the excursion bound: on the same ray, at the bound
    dx = ctl.spring_pose() - p_ref
    assert abs(np.linalg.norm(dx) - ctl.max_excursion_m) < 1e-12
    np.testing.assert_allclose(dx / np.linalg.norm(dx), np.linalg.solve(ctl.expected_stiffness(), F)
                               / np.linalg.norm(np.linalg.solve(ctl.expected_stiffness(), F)), atol=1e-12)
    ctl.observe_load(F, known=False)
    assert ctl.spring_pose() is None


WEAK_REGULATORS = {"kind": "stiffness", "name": "steady", "repeats": 1, "hold_s": 2.0,
                   "rig": {"effects": {"regulator_gain": {"gain": 1.2}}},
                   "configurations": [{"name": "x", "pressures_bar": [0.6, 0.2, 0.2], "axis": "x",
                                       "gains_n_m": [0], "loads_g": [1]}]}


def _spring_error_mm(log):
    """Each frame's distance [mm] from the commanded spring's pose, while the known load is zero
    (the pose is then the reference itself: k = 0 N/m, a closed form)."""
    assert (log[["fx", "fy", "fz"]].to_numpy() == 0).all()
    return np.linalg.norm(log[["x", "y", "z"]].to_numpy() - log[["x_ref", "y_ref", "z_ref"]].to_numpy(), axis=1) * 1e3


def test_a_steady_run_away_is_stopped_vented_within_2_s_with_every_row_kept(tmp_path):
    """The observer law on regulators 20 % stronger than its model: it reads the extra bend as a load
    and complies with it up to its excursion bound, 30 mm off the reference with no load on (the
    benchmark's steady run-away, which no growth or pinning check sees). Stopped: exit 5, vented,
    status interrupted, the reason naming the spring's pose, log.csv every frame to the stop, the
    stop within 2 s of the first frame 20 mm off."""
    d = copy.deepcopy(WEAK_REGULATORS)
    d["law"] = "observer"
    res = run_experiment(experiment_from_dict(d), None, out=str(tmp_path), progress=False, report=False, seed=1)
    assert res["status"] == "interrupted" and res["exit_code"] == 5
    meta = yaml.safe_load(open(f"{res['run_dir']}/run.yaml"))
    assert meta["status"] == "interrupted" and meta["vented"] is True
    assert meta["reason"].startswith("controller diverged: the tip is ") and "commanded spring's pose" in meta["reason"]
    log = pd.read_csv(f"{res['run_dir']}/log.csv")
    assert (np.diff(log["frame"].to_numpy()) == 1).all() and log["frame"].iloc[0] == 0
    err, t = _spring_error_mm(log), log["t"].to_numpy()
    late = t > 0.2  # after the first frames from the vented pose
    assert err[late].max() > 25.0
    t_off = float(t[late][np.argmax(err[late] > 20.0)])
    assert float(t[-1]) - t_off <= 2.0, (t_off, float(t[-1]), meta["reason"])


def test_the_adaptive_law_on_the_same_rig_holds_and_is_not_stopped(tmp_path):
    """The same weak-regulator rig under the adaptive law (it learns the offset): it completes, and its
    unloaded tip settles near the reference (the pose of the spring there)."""
    d = copy.deepcopy(WEAK_REGULATORS)
    d["law"] = "adaptive"
    res = run_experiment(experiment_from_dict(d), None, out=str(tmp_path), progress=False, report=False, seed=1)
    assert res["status"] == "complete" and res.get("exit_code", 0) == 0, res.get("reason")
    log = pd.read_csv(f"{res['run_dir']}/log.csv")
    unloaded = log[(log["point"] == 0) & (log["t"] > 1.0)]
    assert _spring_error_mm(unloaded).max() < 5.0
    assert len(pd.read_csv(f"{res['run_dir']}/points.csv")) == 2
