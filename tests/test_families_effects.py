"""The effect families of issue 26 item 1 (group_gain, mount_tilt, sensor_scale): their physics against
exact equivalences of the statics (a per-group gain under a constant modulus law is a commanded
pressure scaled by hand; a tilted mount is a robot configured with the turned gravity vector), the
simulated rig hiding them as the registry says, the config refusing them in one line, and
evidence_sim weighing every known load along the candidate robot's gravity vector."""
import copy
from types import SimpleNamespace

import numpy as np
import pytest

from softcli import effects as fx
from softcli.config import ConfigError, RigSimConfig, default_robot_dict, load_rig_sim_config, model_from_dict, \
    robot_config_from_dict
from softcli.errors import InputError
from softcli.model import RobotModel
from softcli.rig.base import Load
from softcli.rig.sim import SimRig

G = 9.81  # units.G_ACC, the default robot's gravity


def robot_dict(effects=None, constant_law=False, gravity=None):
    d = copy.deepcopy(default_robot_dict())
    d["effects"] = effects or {}
    if constant_law:
        d["modulus"].update(law="constant", constant_kpa=230.0)
    if gravity is not None:
        d["robot"]["gravity_m_s2"] = list(gravity)
    return d


def model_with(effects=None, **kw):
    return RobotModel(robot_config_from_dict(robot_dict(effects, **kw)))


def rot_x(deg):
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


# ---------------------------------------------------------------------------------------------
# group_gain
# ---------------------------------------------------------------------------------------------
def test_group_gain_is_the_commanded_pressure_of_each_group_scaled_under_a_constant_law():
    """With E independent of p, a group's fluid loads are linear in its pressure: gains (1, 0.8, 1.1)
    at p equal the nominal robot at (p1, 0.8 p2, 1.1 p3) exactly."""
    gains = [1.0, 0.8, 1.1]
    m, nominal = model_with({"group_gain": {"gains": gains}}, constant_law=True), model_with(constant_law=True)
    for p in ([0.0, 0.9, 0.0], [0.5, 0.2, 0.7], [1.0, 1.0, 1.0]):
        a = m.forward(p, warm=False)
        b = nominal.forward(np.multiply(p, gains), warm=False)
        assert np.linalg.norm(a.tip - b.tip) < 1e-10 and np.allclose(a.rotation, b.rotation, atol=1e-10)
    # equal gains are regulator_gain's common gain (identical under a constant law)
    eq = model_with({"group_gain": {"gains": [0.9] * 3}}, constant_law=True)
    rg = model_with({"regulator_gain": {"gain": 0.9}}, constant_law=True)
    assert np.linalg.norm(eq.forward([0.8, 0.3, 0]).tip - rg.forward([0.8, 0.3, 0]).tip) < 1e-10
    assert {"regulator_gain"} == fx.excluded_by(["group_gain"]) and {"group_gain"} == fx.excluded_by(["regulator_gain"])


def test_group_gain_refuses_a_robot_of_another_group_count_in_one_line():
    d = robot_dict({"group_gain": {"gains": [1.0, 0.9, 1.0]}})
    d["chambers"]["groups"] = [{"angle_deg": a, "offsets_deg": [0.0]} for a in (0.0, 90.0, 180.0, 270.0)]
    with pytest.raises(InputError) as e:
        RobotModel(robot_config_from_dict(d))
    assert "effects.group_gain.gains = [1.0, 0.9, 1.0]" in str(e.value) and "4 groups" in str(e.value)
    assert "\n" not in str(e.value)
    with pytest.raises(ConfigError) as e:
        robot_config_from_dict({"effects": {"group_gain": {"gains": [1.0, 0.0, 1.0]}}}, "cfg.yaml")
    assert "effects.group_gain.gains" in str(e.value) and "\n" not in str(e.value)


# ---------------------------------------------------------------------------------------------
# mount_tilt
# ---------------------------------------------------------------------------------------------
def test_mount_tilt_is_the_robot_configured_with_the_turned_gravity():
    """About x alone by a: gravity (0, 0, g) becomes (0, -g sin a, g cos a) (a closed form), and the
    model is the one configured with that vector: self-weight and tip masses alike."""
    eff = {"mount_tilt": {"about_x_deg": 4.0, "about_y_deg": 0.0}, "tip_mass": {"grams": 5.0}}
    m = model_with(eff)
    g_expected = rot_x(4.0) @ np.array([0, 0, G])
    assert np.allclose(m.gravity_m_s2, g_expected, atol=1e-12)
    ref = model_with({"tip_mass": {"grams": 5.0}}, gravity=g_expected)
    for p in ([0, 0, 0], [0.7, 0.0, 0.2]):
        assert np.linalg.norm(m.forward(p, warm=False).tip - ref.forward(p, warm=False).tip) < 1e-12
    # the rest pose swings toward -y (gravity's new component), by millimetres at 4 degrees
    rest = m.forward([0, 0, 0], warm=False).tip
    assert rest[1] < -1e-3 and abs(rest[0]) < 1e-9
    # both angles: the rotation vector (x, y, 0), |g| kept
    m2 = model_with({"mount_tilt": {"about_x_deg": 3.0, "about_y_deg": -2.0}})
    assert np.linalg.norm(m2.gravity_m_s2) == pytest.approx(G, rel=1e-12)
    assert np.degrees(np.arccos(m2.gravity_m_s2[2] / G)) == pytest.approx(np.hypot(3.0, 2.0), rel=1e-9)


def quiet_rig(effects):
    d = copy.deepcopy(load_rig_sim_config(None).to_dict())
    d["tracker"].update(noise_mm=0.0, noise_deg=0.0)
    d["effects"] = effects
    return SimRig(model_from_dict(RigSimConfig, d, "test"))


def test_the_rig_hangs_a_weight_along_the_tilted_gravity_and_scales_what_its_tracker_reports():
    eff = {"mount_tilt": {"about_x_deg": 5.0, "about_y_deg": 0.0}, "sensor_scale": {"factor": 1.02}}
    rig = quiet_rig(eff)
    rig.set_pressures([0.0, 0.0, 0.0])
    rig.set_load(Load("hanging", grams=20))
    s = rig.settle(1.0, 4)
    g_tilt = rot_x(5.0) @ np.array([0, 0, G])
    truth = model_with(gravity=g_tilt)
    expected = truth.forward([0, 0, 0], tip_force=0.020 * g_tilt).tip
    assert np.linalg.norm(s.position - 1.02 * expected) < 1e-9


def test_every_sensor_effect_undoes_what_it_does():
    rng = np.random.default_rng(0)
    pos = rng.normal(size=(5, 3)) * 0.05
    params = {"sensor_offset": {"offset_mm": [1.0, -2.0, 3.0]}, "frame_rotation": {"yaw_deg": 7.0},
              "sensor_scale": {"factor": 0.97}}
    for name in fx.of_kind("sensor"):
        s, p = fx.EFFECTS[name], params[name]
        meas = s.to_measured(p, pos, None)[0]
        assert np.linalg.norm(meas - pos) > 1e-4
        assert np.allclose(s.from_measured(p, meas), pos, atol=1e-15)


# ---------------------------------------------------------------------------------------------
# evidence_sim: known loads along the candidate robot's gravity vector
# ---------------------------------------------------------------------------------------------
def test_evidence_holding_weighs_its_load_along_the_candidates_gravity():
    """A holding entry without gains under a 20 g hung weight: the candidate with a tilted mount and a
    tracker scale carries 20 g x its turned gravity, as the rig hangs it (checked against the
    robot configured with that gravity, the tracker applied by hand)."""
    from softcli.analysis.evidence_sim import Simulator

    entry = SimpleNamespace(id="h1", kind="holding_rmse", load_g=20.0, gains_n_m=[0.0, 0.0, 0.0],
                            load=SimpleNamespace(kind="hanging", direction=None, point_m=None),
                            path=SimpleNamespace(args=lambda: {"shape": "circle", "radius_m": 0.02, "z_m": 0.11, "n": 6}),
                            e_law=None, delta_e_kpa=0.0)
    sim = Simulator()
    eff = {"mount_tilt": {"about_x_deg": 0.0, "about_y_deg": 6.0}, "sensor_scale": {"factor": 1.01}}
    got = sim.predict(entry, robot_dict(eff))
    pts, P = sim._waypoints_and_pressures(entry)
    g_tilt = np.array([G * np.sin(np.radians(6.0)), 0.0, G * np.cos(np.radians(6.0))])
    truth = model_with(gravity=g_tilt)
    tips = 1.01 * truth.forward_batch(P, tip_force=0.020 * g_tilt).tips
    expected = float(np.sqrt(np.mean(np.sum((tips - pts) ** 2, axis=1))) * 1e3)
    assert got == pytest.approx(expected, rel=1e-9)
    # and the untilted robot's weight hangs along +z, as before
    plain = sim.predict(entry, robot_dict({}))
    tips0 = model_with().forward_batch(P, tip_force=[0.0, 0.0, 0.020 * G]).tips
    assert plain == pytest.approx(float(np.sqrt(np.mean(np.sum((tips0 - pts) ** 2, axis=1))) * 1e3), rel=1e-9)


# ---------------------------------------------------------------------------------------------
# modulus_shape
# ---------------------------------------------------------------------------------------------
def test_modulus_shape_moves_E_at_p_max_by_high_kpa_and_not_at_0_bar():
    """E(p) of docs/model.md's tanh law, closed form: the change is high_kpa x (tanh(c - d p) - tanh(c)) /
    (tanh(c - d p_max) - tanh(c)): 0 at 0 bar, high_kpa at p_max, monotone in between."""
    law = default_robot_dict()["modulus"]
    pmax = default_robot_dict()["robot"]["pressure_max_bar"]
    c, d = law["c"], law["d_per_bar"]
    m, nominal = model_with({"modulus_shape": {"high_kpa": -30.0}}), model_with()
    for p in (0.0, 0.4, 1.0, pmax):
        share = (np.tanh(c - d * p) - np.tanh(c)) / (np.tanh(c - d * pmax) - np.tanh(c))
        assert m.modulus_kpa([p, 0, 0]) == pytest.approx(nominal.modulus_kpa([p, 0, 0]) - 30.0 * share, abs=1e-9)
    assert m.modulus_kpa([0, 0, 0]) == pytest.approx(nominal.modulus_kpa([0, 0, 0]), abs=1e-9)


def test_modulus_shape_refuses_a_constant_law_and_a_nonpositive_modulus_in_one_line():
    with pytest.raises(InputError) as e:
        model_with({"modulus_shape": {"high_kpa": -10.0}}, constant_law=True)
    assert "constant modulus law" in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(InputError) as e:
        model_with({"modulus_shape": {"high_kpa": -400.0}})
    assert "<= 0" in str(e.value) and "\n" not in str(e.value)


# ---------------------------------------------------------------------------------------------
# group_rotation
# ---------------------------------------------------------------------------------------------
def test_group_rotation_turns_each_groups_fluid_moment_and_equal_angles_are_chamber_rotation():
    """A group pressurised alone bends the rod in the plane of its fluid moment: turning that group
    by 10 degrees turns its bending plane by 10 degrees (without gravity, a closed form of the
    symmetry) and leaves the other groups alone; equal angles are chamber_rotation exactly (the
    default layout has 3-fold symmetry, so its section does not change when turned)."""
    no_g = [0.0, 0.0, 0.0]
    m = model_with({"group_rotation": {"angles_deg": [0.0, 10.0, 0.0]}}, gravity=no_g)
    nominal = model_with(gravity=no_g)
    for p, turn in (([0.0, 0.9, 0.0], 10.0), ([0.9, 0.0, 0.0], 0.0), ([0.0, 0.0, 0.9], 0.0)):
        a, b = m.forward(p, warm=False).tip, nominal.forward(p, warm=False).tip
        ang = np.degrees(np.arctan2(a[1], a[0]) - np.arctan2(b[1], b[0]))
        assert ang == pytest.approx(turn, abs=1e-7)
        assert np.hypot(a[0], a[1]) == pytest.approx(np.hypot(b[0], b[1]), rel=1e-9) and a[2] == pytest.approx(b[2])
    eq = model_with({"group_rotation": {"angles_deg": [4.0, 4.0, 4.0]}})
    cr = model_with({"chamber_rotation": {"angle_deg": 4.0}})
    for p in ([0.8, 0.3, 0.0], [0.2, 0.0, 1.1]):
        assert np.linalg.norm(eq.forward(p, warm=False).tip - cr.forward(p, warm=False).tip) < 1e-9
    assert "chamber_rotation" in fx.excluded_by(["group_rotation"])


# ---------------------------------------------------------------------------------------------
# pressure_hysteresis
# ---------------------------------------------------------------------------------------------
def test_pressure_hysteresis_delivers_half_the_band_behind_the_motion_on_the_rig_and_offline():
    """A play operator of width w: settled at p approached from below the chambers see p - w/2,
    from above p + w/2, a reversal inside the band moves nothing (closed forms); the offline filter
    along the sampled measured pressures gives what the rig delivered at every sample."""
    w = 0.1
    rig = quiet_rig({"pressure_hysteresis": {"width_bar": w}})
    seq = [(1.0, 0.0, 0.0), (0.5, 0.3, 0.0), (0.52, 0.3, 0.0), (0.8, 0.0, 0.6)]
    expected = [(1.0 - w / 2, 0.0, 0.0), (0.5 + w / 2, 0.3 - w / 2, 0.0), (0.5 + w / 2, 0.3 - w / 2, 0.0),
                (0.8 - w / 2, 0.0 + w / 2, 0.6 - w / 2)]
    meas, delivered = [], []
    for P, e in zip(seq, expected):
        rig.set_pressures(P)
        for _ in range(20):  # 0.5 s at 40 Hz: the regulator (0.03 s) settles
            rig.read()
            meas.append(rig.measured_pressures())
            delivered.append(rig.delivered_pressures())
        assert np.allclose(delivered[-1], np.clip(e, 0, None), atol=1e-6), (P, delivered[-1])
    n = len(meas)
    start, rest = np.zeros(n, bool), np.zeros(n, bool)
    start[0] = rest[0] = True
    out = fx.EFFECTS["pressure_hysteresis"].filter_rows({"width_bar": w}, np.array(meas), fx.RowTiming(
        np.arange(n) / 40.0, start, rest))
    assert np.allclose(np.clip(out, 0, None), np.array(delivered), atol=1e-9)


# ---------------------------------------------------------------------------------------------
# the diagnose-study draws each family at a magnitude
# ---------------------------------------------------------------------------------------------
NEW = ("group_gain", "group_rotation", "mount_tilt", "sensor_scale", "modulus_shape", "pressure_hysteresis")


@pytest.mark.parametrize("name", NEW)
def test_the_study_draws_each_new_family_at_its_magnitude_as_a_valid_config(name):
    from softcli.sweep.kinds.diagnose_study import MAGNITUDE

    unit, draw, size = MAGNITUDE[name]
    rng = np.random.default_rng(3)
    for m in (0.01, 0.05, 0.2):
        params = draw(m, rng)
        assert size(params) == pytest.approx(m, rel=1e-12), (name, params)
        cfg = robot_config_from_dict({"effects": {name: params}}, "drawn")
        assert cfg.effects[name] == params
