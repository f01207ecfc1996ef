"""The supervisor (docs/control.md): it stops a diverging loop with ControllerDiverged, and the run
engine turns that into a vented stop with every row kept (exit 5); it does not fire on a load step,
a new waypoint or a loop that holds."""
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


def loop(**kw):
    d = dict(goal_m=np.zeros(3), p_ref=np.zeros(3), P_cmd=np.array([0.5, 0.0, 0.0]),
             P_ref=np.array([0.5, 0.0, 0.0]), flags={}, probing=False)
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
