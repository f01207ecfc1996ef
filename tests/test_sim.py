"""The simulated rig: determinism, noise, rates, lags, loads, hidden effects, venting, obstacle."""
import copy
import math

import numpy as np
import pytest

from softcli.config import RigSimConfig, load_rig_sim_config, model_from_dict
from softcli.geometry import quat_to_rot, rot_z
from softcli.model import RobotModel
from softcli.rig.base import Load
from softcli.rig.sim import SimRig


def rig_with(seed=0, **changes):
    d = copy.deepcopy(load_rig_sim_config(None).to_dict())
    for key, value in changes.items():
        section, field = key.split("__") if "__" in key else (key, None)
        if field is None:
            d[section] = value
        else:
            d[section][field] = value
    return SimRig(model_from_dict(RigSimConfig, d, "test"), seed=seed)


def quiet(**changes):
    return rig_with(tracker__noise_mm=0.0, tracker__noise_deg=0.0, **changes)


@pytest.fixture(scope="module")
def nominal():
    return RobotModel()


def test_same_seed_same_samples_other_seed_other_samples():
    def run(seed):
        rig = rig_with(seed=seed)
        rig.set_pressures([0.4, 0.1, 0])
        return np.array([rig.read().position for _ in range(20)])

    assert np.array_equal(run(3), run(3))
    assert not np.allclose(run(3), run(4))


def test_tracker_noise_is_0_3_mm_rms_per_axis_at_40_hz(nominal):
    rig = rig_with(seed=1)
    rig.set_pressures([0.5, 0, 0])
    rig.wait(1.0)
    s = [rig.read() for _ in range(800)]
    t = np.array([x.t for x in s])
    assert np.allclose(np.diff(t), 1 / 40)
    assert np.array_equal(np.diff([x.frame for x in s]), np.ones(799))
    err = np.array([x.position for x in s]) - nominal.forward([0.5, 0, 0]).tip
    rms = np.sqrt((err**2).mean(axis=0)) * 1e3
    assert np.all(np.abs(rms - 0.3) < 0.05)
    # orientation noise ~0.1 deg per axis: angle between measured and true tip frames
    Rt = nominal.forward([0.5, 0, 0]).rotation
    ang = [math.degrees(math.acos(min(1, (np.trace(Rt.T @ quat_to_rot(x.quaternion)) - 1) / 2))) for x in s]
    assert 0.1 < np.sqrt(np.mean(np.square(ang))) < 0.25  # |3-axis noise| ~ sqrt(3) * 0.1


def test_regulator_is_a_first_order_lag_with_0_01_bar_resolution():
    rig = quiet()
    tau = rig.cfg.regulator.tau_s
    rig.set_pressures([1.004, 0.5, 0])
    assert rig._p_cmd[0] == pytest.approx(1.0)  # quantised to 0.01 bar
    rig.wait(tau)
    assert rig.measured_pressures()[0] == pytest.approx(1.0 * (1 - math.exp(-1)), rel=1e-9)
    rig.wait(20 * tau)
    assert rig.measured_pressures() == pytest.approx([1.0, 0.5, 0.0], abs=1e-8)


def test_noise_free_rig_without_effects_is_the_nominal_model(nominal):
    rig = quiet()
    for p in ([0.5, 0, 0], [0.8, 0.3, 0.1]):
        rig.set_pressures(p)
        s = rig.settle(1.0, 4)
        assert np.linalg.norm(s.position - nominal.forward(p).tip) < 1e-9


def test_known_loads_act_as_tip_forces(nominal):
    rig = quiet()
    rig.set_pressures([0.5, 0, 0])
    rig.set_load(Load("pulley", grams=20, direction=(0, 1, 0)))
    s = rig.settle(1.0, 4)
    assert np.linalg.norm(s.position - nominal.forward([0.5, 0, 0], tip_force=[0, 0.02 * 9.81, 0]).tip) < 1e-9
    rig.set_load(Load("hanging", grams=20))
    s = rig.settle(0.2, 4)
    assert np.linalg.norm(s.position - nominal.forward([0.5, 0, 0], tip_force=[0, 0, 0.02 * 9.81]).tip) < 1e-9
    # a string to a fixed point: the force points from the tip to the pulley
    point = np.array([0.0, 0.5, 0.1])
    rig.set_load(Load("pulley_point", grams=20, point_m=point))
    s = rig.settle(0.2, 4)
    d = point - s.position
    expected = nominal.forward([0.5, 0, 0], tip_force=0.02 * 9.81 * d / np.linalg.norm(d)).tip
    assert np.linalg.norm(s.position - expected) < 1e-6


def test_hidden_sensor_effects_transform_the_measurement(nominal):
    rig = quiet(effects={"sensor_offset": {"offset_mm": [1.0, -2.0, 0.5]}, "frame_rotation": {"yaw_deg": 3.0}})
    rig.set_pressures([0.5, 0, 0])
    s = rig.settle(1.0, 4)
    expected = rot_z(3.0) @ nominal.forward([0.5, 0, 0]).tip + np.array([1.0, -2.0, 0.5]) * 1e-3
    assert np.linalg.norm(s.position - expected) < 1e-9


@pytest.mark.parametrize("effect, same_as", [
    ({"modulus_offset": {"delta_kpa": -20.0}}, {"modulus__delta_kpa": -20.0}),
    ({"tip_mass": {"grams": 5.0}}, "tip_force"),
    ({"regulator_gain": {"gain": 0.9}}, "gain"),
])
def test_hidden_static_effects_change_the_true_robot(nominal, effect, same_as):
    from conftest import make_model

    rig = quiet(effects=effect)
    rig.set_pressures([0.6, 0.1, 0])
    s = rig.settle(1.0, 4)
    if same_as == "tip_force":
        expected = nominal.forward([0.6, 0.1, 0], tip_force=[0, 0, 5e-3 * 9.81]).tip
    elif same_as == "gain":
        expected = nominal.forward([0.54, 0.09, 0]).tip
    else:
        expected = make_model(**same_as).forward([0.6, 0.1, 0]).tip
    assert np.linalg.norm(s.position - expected) < 1e-9
    assert np.linalg.norm(s.position - nominal.forward([0.6, 0.1, 0]).tip) > 5e-4


def test_actuation_lag_slows_the_response():
    fast, slow = quiet(), quiet(effects={"actuation_lag": {"tau_s": 0.3}})
    for rig in (fast, slow):
        rig.set_pressures([0.6, 0, 0])
        rig.wait(0.2)
    assert abs(slow.latest().position[0]) < 0.6 * abs(fast.latest().position[0])
    slow.wait(5.0)
    fast.wait(5.0)
    assert np.linalg.norm(slow.latest().position - fast.latest().position) < 1e-6


def test_viscoelastic_creep_is_a_standard_linear_solid():
    frac, tau = 0.1, 2.0
    rig = quiet(effects={"viscoelastic_creep": {"tau_s": tau, "fraction": frac}})
    ref = quiet()
    for r in (rig, ref):
        r.set_pressures([0.5, 0, 0])
    rest = ref.model.forward([0, 0, 0]).tip
    ref.wait(1.0)
    d = ref.latest().position - rest
    rig.wait(0.3)
    while rig.time() < 1.0 + 1e-9:
        rig.read()
    d1 = rig.latest().position - rest
    while rig.time() < 20.0:
        rig.read()
    d20 = rig.latest().position - rest
    assert np.linalg.norm(d20 - (1 + frac) * d) < 1e-3 * np.linalg.norm(d)
    # after ~1 s the creep part is ~(1 - e^{-0.85/2}) of its final size (step at ~0.15 s)
    part = np.linalg.norm(d1 - d) / (frac * np.linalg.norm(d))
    assert 0.25 < part < 0.45


def test_every_way_out_vents():
    rig = quiet()
    with pytest.raises(RuntimeError):
        with rig:
            rig.set_pressures([1.0, 0, 0])
            raise RuntimeError("boom")
    assert rig.vent_count == 1 and np.all(rig._p_cmd == 0)
    rig2 = quiet()
    with pytest.raises(KeyboardInterrupt):
        with rig2:
            rig2.set_pressures([1.0, 0, 0])
            raise KeyboardInterrupt
    assert rig2.vent_count == 1 and np.all(rig2._p_cmd == 0)


def test_a_light_obstacle_is_pushed_and_a_heavy_one_holds():
    def push(mass_g):
        rig = quiet(obstacle__enabled=True, obstacle__mass_g=mass_g)
        x0 = rig.obstacle_xy.copy()
        for p in np.linspace(0, 0.6, 7):
            rig.set_pressures([0, p, p])  # bends towards +x, into the cylinder at x = 0.04
            rig.settle(0.3, 2)
        return rig, np.linalg.norm(rig.obstacle_xy - x0)

    heavy, moved_heavy = push(1000.0)
    light, moved_light = push(2.0)
    assert moved_heavy == 0.0 and np.linalg.norm(heavy.contact_force) > 0.01
    assert moved_light > 0.005
    # the cylinder's contact pushes the robot back, away from the obstacle (towards -x)
    assert heavy.contact_force[0] < 0
