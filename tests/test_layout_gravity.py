"""The physics contract: the packed geo/elaw arrays have names (softcli.core.layout) and nothing
else indexes them by number; the robot has one gravity vector, and the rod's weight, a tip mass and
a hung load all follow it when a config or an effect turns it.

The deflections are checked against a Timoshenko cantilever in closed form (small deflection: a
light rod, 1 g loads, so the tip moves about 1 % of L): under a uniform load w, delta = w L^4 / (8 E I)
+ w L^2 / (2 G A_s); under a tip force F, delta = F L^3 / (3 E I) + F L / (G A_s), with the model's
shear rigidity G A_s = E A / (2 (1 + nu)) and the section's A and I worked out here from the config.
"""
import copy
import math
import re
from pathlib import Path

import numpy as np
import pytest

from softcli.config import RigSimConfig, default_robot_dict, load_rig_sim_config, model_from_dict, robot_config_from_dict
from softcli.core import layout
from softcli.effects import spec
from softcli.model import RobotModel
from softcli.rig.base import Load
from softcli.rig.sim import SimRig

G = 9.81
E_KPA = 250.0
DENSITY = 50.0  # kg/m^3: a light rod, so its self-weight sag stays small against L
DOWN, SIDE_X, SIDE_Y = (0.0, 0.0, G), (G, 0.0, 0.0), (0.0, G, 0.0)


def robot_dict(gravity=DOWN, effects=None):
    d = copy.deepcopy(default_robot_dict())
    d["robot"]["gravity_m_s2"] = list(gravity)
    d["robot"]["density_kg_m3"] = DENSITY
    d["modulus"].update(law="constant", constant_kpa=E_KPA, delta_kpa=0.0)
    d["effects"] = effects or {}
    return d


def make(gravity=DOWN, effects=None):
    return RobotModel(robot_config_from_dict(robot_dict(gravity, effects), "test"))


def section(d):
    """A and I of the config's section (outer circle less lumen and chambers, parallel axes); the
    chambers lie evenly round the axis, so I is the same about every axis through it."""
    rb, ch = d["robot"], d["chambers"]
    A = math.pi * (rb["outer_radius_m"] ** 2 - rb["lumen_radius_m"] ** 2)
    I = math.pi / 4 * (rb["outer_radius_m"] ** 4 - rb["lumen_radius_m"] ** 4)
    for grp in ch["groups"]:
        for off in grp["offsets_deg"]:
            a = math.radians(grp["angle_deg"] + off)
            rc, dc = ch["radius_m"], ch["distance_m"]
            Ac = math.pi * rc**2
            A -= Ac
            I -= math.pi * rc**4 / 4 + Ac * (dc * math.cos(a)) ** 2
    return A, I


D = robot_dict()
L = D["robot"]["length_m"]
A, I = section(D)
EI = E_KPA * 1e3 * I
GAs = E_KPA * 1e3 * A / (2 * (1 + D["robot"]["poisson_ratio"]))
SAG = DENSITY * A * G * (L**4 / (8 * EI) + L**2 / (2 * GAs))  # self-weight sideways, 1.1 mm
TIP_PER_N = L**3 / (3 * EI) + L / GAs  # tip force sideways, m per N (a gram: 2.3 mm)


def test_the_closed_form_is_in_its_small_deflection_range():
    assert 0.003 * L < SAG < 0.015 * L and 0.003 * L < TIP_PER_N * 1e-3 * G < 0.03 * L


# ---- one gravity vector ----------------------------------------------------------------------
def test_a_hung_weight_is_its_mass_times_the_robots_gravity():
    tilted = np.array([G * math.sin(0.5), 0.0, G * math.cos(0.5)])
    for g in (np.array(SIDE_X), tilted):
        assert np.allclose(Load("hanging", grams=20.0).force(np.zeros(3), 0.0, g), 20e-3 * g, rtol=0, atol=1e-15)
        # a weight over a pulley keeps its direction; its size is the weight's
        f = Load("pulley", grams=20.0, direction=(0, 1, 0)).force(np.zeros(3), 0.0, g)
        assert np.allclose(f, [0.0, 20e-3 * G, 0.0], rtol=1e-12)
    # a bare number is the default robot's gravity, along +z (what the callers with units.G_ACC mean)
    assert np.allclose(Load("hanging", grams=20.0).force(np.zeros(3), 0.0, G), [0, 0, 20e-3 * G])


def test_the_models_gravity_is_the_configs():
    assert np.array_equal(make(SIDE_X).gravity_m_s2, SIDE_X)
    assert np.array_equal(RobotModel().gravity_m_s2, RobotModel().cfg.robot.gravity_m_s2)


def test_self_weight_turns_with_gravity():
    down = make(DOWN).forward(np.zeros(3), warm=False)
    x = make(SIDE_X).forward(np.zeros(3), warm=False)
    y = make(SIDE_Y).forward(np.zeros(3), warm=False)
    assert abs(down.tip[0]) < 1e-12 and abs(down.tip[1]) < 1e-12
    # 90 degrees from the axis: the rod sags sideways by the cantilever's closed form
    assert x.tip[0] == pytest.approx(SAG, rel=0.01) and abs(x.tip[1]) < 1e-12
    assert np.allclose(x.base_force, DENSITY * A * L * np.array(SIDE_X), rtol=1e-9, atol=1e-15)
    # gravity turned 90 degrees about the axis turns the sag with it (the section bends alike every way)
    assert np.allclose(y.tip, [-x.tip[1], x.tip[0], x.tip[2]], rtol=0, atol=1e-9)


def test_a_tip_mass_turns_with_gravity():
    bare = make(SIDE_X).forward(np.zeros(3), warm=False).tip
    massed = make(SIDE_X, {"tip_mass": {"grams": 1.0}})
    d = massed.forward(np.zeros(3), warm=False).tip - bare
    assert d[0] == pytest.approx(1e-3 * G * TIP_PER_N, rel=0.01)
    assert abs(d[1]) < 1e-12 and abs(d[2]) < 0.05 * d[0]
    assert np.allclose(massed.forward(np.zeros(3), warm=False).base_force,
                       (DENSITY * A * L + 1e-3) * np.array(SIDE_X), rtol=1e-9, atol=1e-15)


def _settled(rig, load=None):
    rig.set_load(load)
    return rig.settle(0.5, 4).position


def test_a_hung_load_on_the_simulated_rig_turns_with_gravity():
    rig_d = copy.deepcopy(load_rig_sim_config(None).to_dict())
    rig_d.update(effects={}, tracker={**rig_d["tracker"], "noise_mm": 0.0, "noise_deg": 0.0})
    rig_cfg = model_from_dict(RigSimConfig, rig_d, "test")
    robot = robot_config_from_dict(robot_dict(SIDE_X), "test")
    rig = SimRig(rig_cfg, robot_cfg=robot, seed=0)
    rig.set_pressures(np.zeros(rig.n_groups))
    bare = _settled(rig)
    d = _settled(rig, Load("hanging", grams=1.0)) - bare
    # the weight hangs along the robot's gravity, sideways: the tip moves as under a sideways tip force
    assert d[0] == pytest.approx(1e-3 * G * TIP_PER_N, rel=0.01)
    assert abs(d[1]) < 1e-9 and abs(d[2]) < 0.05 * d[0]


def test_an_effect_that_turns_gravity_turns_every_weight(monkeypatch):
    # stiffness_scale (factor 1) standing in for an effect that tilts the robot: it applies after
    # tip_mass in the chain, and still the rod's weight and the tip mass follow the gravity it leaves
    scale = spec("stiffness_scale")
    plain = scale.apply_robot

    def tilt(params, robot):
        plain(params, robot)
        robot.gravity = np.array(SIDE_X)

    monkeypatch.setattr(scale, "apply_robot", tilt)
    effects = {"tip_mass": {"grams": 1.0}, "stiffness_scale": {"factor": 1.0}}
    turned = make(DOWN, effects)
    configured = make(SIDE_X, {"tip_mass": {"grams": 1.0}})
    assert np.array_equal(turned.gravity_m_s2, SIDE_X)
    a = turned.forward(np.zeros(3), warm=False)
    b = configured.forward(np.zeros(3), warm=False)
    assert np.allclose(a.tip, b.tip, rtol=0, atol=1e-12)
    assert a.tip[0] == pytest.approx(SAG + 1e-3 * G * TIP_PER_N, rel=0.01)


def test_an_effect_that_writes_the_weight_slots_is_refused(monkeypatch):
    # weights are derived from masses and gravity after the chain; a write into geo's would be lost
    def heavier(params, robot):
        robot.geo[layout.GEO_W_S] *= 2.0

    monkeypatch.setattr(spec("stiffness_scale"), "apply_robot", heavier)
    with pytest.raises(TypeError, match="GEO_W_S"):
        make(DOWN, {"stiffness_scale": {"factor": 1.0}})


# ---- the named layout ------------------------------------------------------------------------
def test_the_named_slots_are_what_the_kernels_read():
    m = make(DOWN, {"modulus_offset": {"delta_kpa": 7.0}})
    assert m.elaw[layout.ELAW_KIND] == layout.LAW_CONSTANT
    assert m.elaw[layout.ELAW_CONSTANT] == E_KPA and m.elaw[layout.ELAW_DELTA] == 7.0
    assert m.modulus_kpa(np.zeros(3)) == pytest.approx(E_KPA + 7.0, rel=1e-12)
    m.elaw[layout.ELAW_CONSTANT] = 100.0  # what the calibration's constant-E search edits
    assert m.modulus_kpa(np.zeros(3)) == pytest.approx(107.0, rel=1e-12)
    assert m.geo[layout.GEO_L] == L and m.geo.shape == (layout.GEO_SIZE,) and m.elaw.shape == (layout.ELAW_SIZE,)
    assert np.allclose(m.geo[layout.GEO_W_S], DENSITY * A * np.array(DOWN), rtol=1e-12)
    assert m.geo[layout.GEO_KBT + 1] == pytest.approx(I, rel=1e-12)  # bending about y
    assert m.geo[layout.GEO_KSE_AXIAL] == pytest.approx(A, rel=1e-12)


LITERAL = re.compile(r"\b(geo|elaw)\s*\[\s*(-?\d|:\s*-?\d)")


def test_the_pattern_finds_literal_indices():
    for bad in ("robot.elaw[6] = e", "c0 = 1 / (E * self.geo[1:7])", "self.geo[7:10] * L", "geo[ 3 ]",
                "elaw[:2]", "geo[-1]"):
        assert LITERAL.search(bad), bad
    for good in ("geo[GEO_KSE + 1]", "elaw[ELAW_CONSTANT]", "self.geo[GEO_W_S]", "geometry[3]", "kgeo[1]"):
        assert not LITERAL.search(good), good


def test_nothing_but_the_layout_indexes_geo_or_elaw_by_number():
    package = Path(__file__).resolve().parents[1] / "softcli"
    own = package / "core" / "layout.py"
    found = []
    for path in sorted(package.rglob("*.py")):
        if path == own:
            continue
        for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if LITERAL.search(line):
                found.append(f"{path.relative_to(package.parent)}:{i}: {line.strip()}")
    assert not found, "index geo/elaw by softcli.core.layout's names:\n" + "\n".join(found)
