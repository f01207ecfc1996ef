"""Tests of softcli.config: the defaults are docs/model.md's numbers, and every mistake is one clear line."""

import math
import re
from pathlib import Path

import numpy as np
import pytest

from softcli import config
from softcli.config import (ConfigError, RobotConfig, default_robot_dict, load_robot_config,
                            robot_config_from_dict)

REPO = Path(__file__).resolve().parents[1]
DEFAULT_FILE = REPO / "configs" / "robot.yaml"


def e_model_md(p):
    """docs/model.md: E(p) = 216.83 + 44.13 tanh(1.414 - 1.113 p) [kPa]."""
    return 216.83 + 44.13 * math.tanh(1.414 - 1.113 * p)


def with_value(path, value, base=None):
    """The default dict with the value at `path` (keys and list indices) replaced."""
    d = default_robot_dict() if base is None else base
    node = d
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return d


def config_error(d) -> str:
    with pytest.raises(ConfigError) as info:
        robot_config_from_dict(d, source="cfg.yaml")
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("cfg.yaml: ") and "Traceback" not in msg
    return msg


# ----------------------------------------------------------------------------- defaults
@pytest.mark.parametrize("loader", [lambda: load_robot_config(), lambda: load_robot_config(DEFAULT_FILE),
                                    lambda: load_robot_config(str(DEFAULT_FILE)), RobotConfig])
def test_defaults_are_model_md(loader):
    cfg = loader()
    r = cfg.robot
    assert (r.length_m, r.outer_radius_m, r.lumen_radius_m) == (0.115, 0.0115, 0.005)
    assert (r.density_kg_m3, r.poisson_ratio, r.pressure_max_bar) == (1070, 0.5, 2.0)
    assert r.gravity_m_s2 == [0.0, 0.0, 9.81]
    assert (cfg.chambers.radius_m, cfg.chambers.distance_m) == (0.00225, 0.00825)
    assert [g.angle_deg for g in cfg.chambers.groups] == [0, 120, 240]
    assert all(g.offsets_deg == [-40, 0, 40] for g in cfg.chambers.groups)
    m = cfg.modulus
    assert (m.law, m.a_kpa, m.b_kpa, m.c, m.d_per_bar, m.delta_kpa) == ("tanh", 216.83, 44.13, 1.414, 1.113, 0.0)
    assert m.constant_kpa is None and m.pressure == "max"
    s = cfg.solver
    assert (s.steps, s.tol, s.max_iter, s.shearable, s.extensible) == (24, 1e-9, 50, True, True)
    assert cfg.effects == {}


def test_default_modulus_law():
    m = load_robot_config().modulus
    for p in (0.0, 0.5, 1.0, 2.0):
        assert m.e_kpa(p) == pytest.approx(e_model_md(p), rel=1e-12)
    # the seed's law E(p) = 246.83 + 44.13 tanh(1.414 - 1.113 p), minus 30
    assert m.e_kpa(0.0) == pytest.approx(246.83 + 44.13 * math.tanh(1.414) - 30, rel=1e-12)
    assert m.e_kpa_for([0.3, 1.2, 0.0]) == pytest.approx(e_model_md(1.2))
    mean = robot_config_from_dict(with_value(("modulus", "pressure"), "mean")).modulus
    assert mean.e_kpa_for([0.3, 1.2, 0.0]) == pytest.approx(e_model_md(0.5))


def test_default_chamber_layout():
    layout = load_robot_config().chamber_layout()
    assert [len(g) for g in layout] == [3, 3, 3]
    d, rc = 0.00825, 0.00225
    x, y, r = layout[0][0]  # group 0, chamber 0: at -40 deg
    assert (x, y, r) == pytest.approx((d * math.cos(math.radians(-40)), d * math.sin(math.radians(-40)), rc))
    assert layout[1][1][:2] == pytest.approx((d * math.cos(math.radians(120)), d * math.sin(math.radians(120))))
    # the 9 chambers are evenly spaced, 40 deg apart, all at the same distance
    angles = sorted(round(math.degrees(math.atan2(y, x)) % 360, 9) for g in layout for x, y, _ in g)
    assert angles == pytest.approx(sorted((k * 40) % 360 for k in range(9)))
    assert all(math.hypot(x, y) == pytest.approx(d) for g in layout for x, y, _ in g)


def test_file_and_code_defaults_agree_and_round_trip():
    cfg = load_robot_config(DEFAULT_FILE)
    assert cfg.to_dict() == default_robot_dict()
    assert robot_config_from_dict(cfg.to_dict()) == cfg
    assert "radius_m" not in cfg.to_dict()["chambers"]["groups"][0]  # unset overrides are omitted


def test_default_robot_dict_is_a_fresh_copy():
    d = default_robot_dict()
    d["robot"]["gravity_m_s2"][2] = 0.0
    d["chambers"]["groups"].clear()
    fresh = default_robot_dict()
    assert fresh["robot"]["gravity_m_s2"] == [0.0, 0.0, 9.81] and len(fresh["chambers"]["groups"]) == 3


def test_fallback_to_builtin_defaults(monkeypatch, tmp_path):
    monkeypatch.setattr(config, "DEFAULT_PATH", tmp_path / "absent.yaml")
    assert load_robot_config().to_dict() == default_robot_dict()


def test_missing_keys_take_defaults():
    assert robot_config_from_dict({}).to_dict() == default_robot_dict()
    cfg = robot_config_from_dict({"robot": {"length_m": 0.2}, "effects": None})
    assert cfg.robot.length_m == 0.2 and cfg.robot.outer_radius_m == 0.0115 and cfg.effects == {}


# ----------------------------------------------------------------------------- variants that load
def test_no_chambers():
    cfg = robot_config_from_dict(with_value(("chambers", "groups"), []))
    assert cfg.chamber_layout() == []


def test_solid_section():
    assert robot_config_from_dict(with_value(("robot", "lumen_radius_m"), 0)).robot.lumen_radius_m == 0
    # a solid section may even have a chamber on the axis
    centred = [{"angle_deg": 0, "offsets_deg": [0], "distance_m": 0}]
    d = with_value(("robot", "lumen_radius_m"), 0, with_value(("chambers", "groups"), centred))
    assert robot_config_from_dict(d).chamber_layout() == [[(0.0, 0.0, 0.00225)]]


def test_four_groups_of_two():
    groups = [{"angle_deg": a, "offsets_deg": [-20, 20]} for a in (0, 90, 180, 270)]
    layout = robot_config_from_dict(with_value(("chambers", "groups"), groups)).chamber_layout()
    assert [len(g) for g in layout] == [2, 2, 2, 2]
    d = 0.00825
    assert layout[1][1][:2] == pytest.approx((d * math.cos(math.radians(110)), d * math.sin(math.radians(110))))


def test_group_overrides_radius_and_distance():
    groups = [{"angle_deg": 0, "offsets_deg": [0], "radius_m": 0.002, "distance_m": 0.008},
              {"angle_deg": 180, "offsets_deg": [0]}]
    cfg = robot_config_from_dict(with_value(("chambers", "groups"), groups))
    assert cfg.chamber_layout()[0][0] == pytest.approx((0.008, 0.0, 0.002))
    assert cfg.chamber_layout()[1][0] == pytest.approx((-0.00825, 0.0, 0.00225), abs=1e-15)
    assert cfg.to_dict()["chambers"]["groups"][0]["radius_m"] == 0.002


@pytest.mark.parametrize("g", [[9.81, 0.0, 0.0], [0, -9.81, 0], [0, 0, 0]])
def test_any_gravity(g):
    assert robot_config_from_dict(with_value(("robot", "gravity_m_s2"), g)).robot.gravity_m_s2 == g


def test_constant_modulus():
    d = default_robot_dict()
    d["modulus"].update(law="constant", constant_kpa=250.0, delta_kpa=-10.0)
    m = robot_config_from_dict(d).modulus
    assert m.e_kpa(0.0) == m.e_kpa(2.0) == 240.0


def test_all_effects_load():
    """Every registered effect, at its declared typical magnitude (drawn as the diagnose study draws it),
    is a valid config value, round-trips, and reads back as that magnitude: the list is the registry's."""
    from softcli import effects as fx

    rng = np.random.default_rng(7)
    effects = {name: spec.magnitude.draw(spec.magnitude.typical, rng) for name, spec in fx.EFFECTS.items()}
    effects["sensor_offset"] = {"offset_mm": [1, -2, 0.5]}  # ints become floats
    cfg = robot_config_from_dict(with_value(("effects",), effects))
    assert cfg.effects["sensor_offset"] == {"offset_mm": [1.0, -2.0, 0.5]}
    assert set(cfg.effects) == set(effects) == set(config.EFFECT_PARAMETERS) == set(fx.NAMES)
    assert len(fx.NAMES) >= 17
    for name, spec in fx.EFFECTS.items():
        if name != "sensor_offset":
            assert spec.magnitude.size(cfg.effects[name]) == pytest.approx(spec.magnitude.typical, rel=1e-12), name
        assert set(cfg.effects[name]) == {p.name for p in spec.parameters}, name
    assert robot_config_from_dict(cfg.to_dict()) == cfg


def test_yaml_file_with_changes_loads(tmp_path):
    text = DEFAULT_FILE.read_text().replace("lumen_radius_m: 0.005", "lumen_radius_m: 0")
    text = text.replace("tol: 1.0e-9", "tol: 1e-9")  # YAML 1.1 reads 1e-9 as a string: still accepted
    (tmp_path / "r.yaml").write_text(text.replace("effects: {}", "effects:\n  tip_mass: {grams: 12}"))
    cfg = load_robot_config(tmp_path / "r.yaml")
    assert cfg.robot.lumen_radius_m == 0 and cfg.effects == {"tip_mass": {"grams": 12.0}}
    assert cfg.solver.tol == 1e-9


# ----------------------------------------------------------------------------- errors
G = ("chambers", "groups")
BAD = [  # (path, bad value, text the message must contain)
    (("robot", "length_m"), -0.1, "robot.length_m = -0.1: must be > 0 (metres)"),
    (("robot", "length_m"), "long", "robot.length_m = 'long': must be a number"),
    (("robot", "length_m"), True, "robot.length_m = true"),
    (("robot", "outer_radius_m"), 0, "robot.outer_radius_m = 0"),
    (("robot", "lumen_radius_m"), -0.001, "robot.lumen_radius_m = -0.001"),
    (("robot", "lumen_radius_m"), 0.0115,
     "robot.lumen_radius_m = 0.0115: must be >= 0 and < robot.outer_radius_m"),
    (("robot", "density_kg_m3"), 0, "robot.density_kg_m3 = 0"),
    (("robot", "poisson_ratio"), -0.1, "robot.poisson_ratio = -0.1: must be in [0, 0.5]"),
    (("robot", "poisson_ratio"), 0.6, "robot.poisson_ratio = 0.6: must be in [0, 0.5]"),
    (("robot", "gravity_m_s2"), [0, 9.81], "robot.gravity_m_s2 = [0, 9.81]: must be a list of 3"),
    (("robot", "gravity_m_s2"), [0, 0, 9.81, 0], "robot.gravity_m_s2 = [0, 0, 9.81, 0]"),
    (("robot", "gravity_m_s2"), [0, 0, float("inf")], "robot.gravity_m_s2[2] = inf: must be a finite"),
    (("robot", "gravity_m_s2"), [0, "x", 0], "robot.gravity_m_s2[1] = 'x'"),
    (("robot", "gravity_m_s2"), "down", "robot.gravity_m_s2 = 'down': must be a list"),
    (("robot", "pressure_max_bar"), 0, "robot.pressure_max_bar = 0: must be in (0, 10]"),
    (("robot", "pressure_max_bar"), 12, "robot.pressure_max_bar = 12"),
    (("robot", "lenght_m"), 0.1, "robot.lenght_m: unknown key; allowed keys: length_m"),
    (("robots",), {}, "robots: unknown key; allowed keys: robot, chambers, modulus, solver, effects"),
    (G + (1, "angle"), 3, "chambers.groups[1].angle: unknown key; allowed keys: angle_deg, offsets_deg"),
    (G + (1, "offsets_deg"), [], "chambers.groups[1].offsets_deg = []: must have at least 1"),
    (G + (1, "offsets_deg"), "0", "chambers.groups[1].offsets_deg = '0': must be a list"),
    (G + (2, "angle_deg"), None, "chambers.groups[2].angle_deg = null: must be a number"),
    (G + (2, "radius_m"), -0.001, "chambers.groups[2].radius_m = -0.001: must be > 0"),
    (G, {"angle_deg": 0}, "chambers.groups = {'angle_deg': 0}: must be a list"),
    (("chambers", "radius_m"), 0, "chambers.radius_m = 0"),
    (("chambers", "distance_m"), -0.008, "chambers.distance_m = -0.008"),
    # chambers outside the annulus: through the outer wall, into the lumen, by a group override
    (("chambers", "distance_m"), 0.0095,
     "chambers.groups[0].offsets_deg[0] = -40.0: the chamber (chambers.distance_m = 9.5 mm"),
    (("chambers", "distance_m"), 0.007,
     "chambers.groups[0].offsets_deg[0] = -40.0: the chamber (chambers.distance_m = 7 mm"),
    (G + (2, "radius_m"), 0.004, "chambers.groups[2].offsets_deg[0] = -40.0: the chamber "
                                 "(chambers.distance_m = 8.25 mm, chambers.groups[2].radius_m = 4 mm"),
    (("robot", "outer_radius_m"), 0.01, "chambers.groups[0].offsets_deg[0] = -40.0: the chamber"),
    # overlaps: within a group and across groups
    (G + (0, "offsets_deg"), [0, 10],
     "chambers.groups[0].offsets_deg[1] = 10.0: the chamber at 10 deg overlaps chamber 0"),
    (G + (1, "angle_deg"), 10, "chambers.groups[1].offsets_deg[0] = -40.0: the chamber at -30 deg "
                               "overlaps chamber 0 of chambers.groups[0] at -40 deg"),
    (("modulus", "law"), "linear", "modulus.law = 'linear': must be one of 'tanh' or 'constant'"),
    (("modulus", "pressure"), "min", "modulus.pressure = 'min': must be one of 'max' or 'mean'"),
    (("modulus", "a_kpa"), float("nan"), "modulus.a_kpa = nan: must be a finite number"),
    (("modulus", "b_kpa"), "big", "modulus.b_kpa = 'big'"),
    (("modulus", "c"), float("inf"), "modulus.c = inf"),
    (("modulus", "d_per_bar"), None, "modulus.d_per_bar = null"),
    (("modulus", "law"), "constant",
     "modulus.constant_kpa = null: must be > 0 (kPa) when modulus.law is constant"),
    (("modulus", "constant_kpa"), -5, "modulus.constant_kpa = -5"),
    (("solver", "steps"), 3, "solver.steps = 3: must be an integer in [4, 10000]"),
    (("solver", "steps"), 10001, "solver.steps = 10001"),
    (("solver", "steps"), 40.5, "solver.steps = 40.5: must be an integer"),
    (("solver", "tol"), 0, "solver.tol = 0: must be in (0, 0.001]"),
    (("solver", "tol"), 1e-2, "solver.tol = 0.01"),
    (("solver", "tol"), "1e-2", "solver.tol = '1e-2'"),  # as the user wrote it (YAML reads 1e-2 as a string)
    (("solver", "max_iter"), 0, "solver.max_iter = 0: must be an integer in [1, 1000]"),
    (("solver", "max_iter"), 1001, "solver.max_iter = 1001"),
    (("solver", "shearable"), "maybe", "solver.shearable = 'maybe': must be true or false"),
    (("solver", "extensible"), 1, "solver.extensible = 1"),
    (("effects",), [], "effects = []: must be a mapping"),
    (("effects", "magic"), {}, "effects.magic: unknown key; allowed keys: sensor_offset, frame_rotation"),
    (("effects", "tip_mass"), {"kg": 1}, "effects.tip_mass.kg: unknown key; allowed keys: grams"),
    (("effects", "tip_mass"), {}, "effects.tip_mass.grams: is required"),
    (("effects", "tip_mass"), {"grams": -1}, "effects.tip_mass.grams = -1"),
    (("effects", "tip_mass"), 5, "effects.tip_mass = 5: must be a mapping"),
    (("effects", "sensor_offset"), {"offset_mm": [1, 2]}, "effects.sensor_offset.offset_mm = [1, 2]"),
    (("effects", "frame_rotation"), {"yaw_deg": "x"}, "effects.frame_rotation.yaw_deg = 'x'"),
    (("effects", "modulus_offset"), {"delta_kpa": float("nan")}, "effects.modulus_offset.delta_kpa = nan"),
    (("effects", "chamber_rotation"), {"angle_deg": None}, "effects.chamber_rotation.angle_deg = null"),
    (("effects", "regulator_gain"), {"gain": 0}, "effects.regulator_gain.gain = 0: must be > 0"),
    (("effects", "actuation_lag"), {"tau_s": 0}, "effects.actuation_lag.tau_s = 0: must be > 0"),
    (("effects", "viscoelastic_creep"), {"tau_s": -1, "fraction": 0.1}, "effects.viscoelastic_creep.tau_s = -1"),
    (("effects", "viscoelastic_creep"), {"tau_s": 1, "fraction": 1.0},
     "effects.viscoelastic_creep.fraction = 1.0: must be in [0, 1)"),
]


@pytest.mark.parametrize("path,value,expected", BAD, ids=[f"{'.'.join(map(str, p))}={v!r}" for p, v, _ in BAD])
def test_bad_value_is_named(path, value, expected):
    assert expected in config_error(with_value(path, value))


def test_top_level_must_be_a_mapping():
    assert "top level = [1, 2]: must be a mapping" in config_error([1, 2])


def _e_failure(msg):
    found = re.search(r"E\(([-\d.e+]+) bar\) = ([-\d.e+]+) kPa", msg)
    assert found and msg.startswith("cfg.yaml: modulus: E(p) must be > 0 kPa for every p in 0..2 bar"), msg
    return float(found.group(1)), float(found.group(2))


def test_modulus_non_positive_inside_the_range():
    # E(p) - 240 crosses 0 where tanh(1.414 - 1.113 p) = 23.17 / 44.13, inside 0..2 bar
    p_root = (1.414 - math.atanh((240 - 216.83) / 44.13)) / 1.113
    p, e = _e_failure(config_error(with_value(("modulus", "delta_kpa"), -240)))
    assert p_root <= p <= p_root + 2.0 / 200 and e <= 0
    assert e == pytest.approx(e_model_md(p) - 240, abs=1e-3)


def test_modulus_checked_up_to_the_endpoint_of_the_range():
    # E decreases with p: with delta = -E(2 bar) it is positive on [0, 2) and exactly 0 at 2 bar
    e2 = e_model_md(2.0)
    assert robot_config_from_dict(with_value(("modulus", "delta_kpa"), -e2 + 1e-6))
    p, e = _e_failure(config_error(with_value(("modulus", "delta_kpa"), -e2)))
    assert p == 2.0 and abs(e) < 1e-9
    # the range follows robot.pressure_max_bar
    d = with_value(("modulus", "delta_kpa"), -e2 + 1.0, with_value(("robot", "pressure_max_bar"), 4.0))
    assert config_error(d).startswith("cfg.yaml: modulus: E(p) must be > 0 kPa for every p in 0..4 bar")


def test_constant_modulus_non_positive():
    d = default_robot_dict()
    d["modulus"].update(law="constant", constant_kpa=100.0, delta_kpa=-150.0)
    assert _e_failure(config_error(d)) == (0.0, -50.0)


# ----------------------------------------------------------------------------- file errors
def test_missing_file(tmp_path):
    path = tmp_path / "nope.yaml"
    with pytest.raises(ConfigError, match=re.escape(f"{path}: file not found")) as info:
        load_robot_config(path)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("text,expected", [
    ("robot:\n  length_m: 0.1\n   outer_radius_m: 0.01\n", "invalid YAML at line 3"),
    ("robot: [1, 2\n", "invalid YAML"),
    ("robot:\n  length_m: 0.1\n  length_m: 0.2\n", "duplicate key 'length_m'"),
    ("", "the file is empty"),
])
def test_bad_yaml(tmp_path, text, expected):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_robot_config(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: ") and expected in msg and "\n" not in msg


def test_file_error_names_the_file(tmp_path):
    path = tmp_path / "robot.yaml"
    path.write_text(DEFAULT_FILE.read_text().replace("length_m: 0.115", "length_m: -0.1"))
    with pytest.raises(ConfigError, match=re.escape(f"{path}: robot.length_m = -0.1: must be > 0 (metres)")):
        load_robot_config(path)


def test_directory_is_not_a_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_robot_config(tmp_path)
