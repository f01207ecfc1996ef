"""The effect registry (softcli.effects) and the physics of the effects that bending-only calibration
cannot see: stiffness_scale, axial_stiffness_scale, tip_offset. Checked against closed forms (a
straight rod under uniform pressure), exact scalings of the statics without gravity, and finite
differences of the forward solve."""
import copy
import math

import numpy as np
import pytest

from conftest import make_model
from softcli import effects as fx
from softcli.config import (ConfigError, EFFECT_PARAMETERS, RigSimConfig, default_robot_dict, load_rig_sim_config,
                            model_from_dict, robot_config_from_dict)
from softcli.model import RobotModel
from softcli.rig.base import Load
from softcli.rig.sim import SimRig


def model_with(effects=None, gravity=None):
    d = copy.deepcopy(default_robot_dict())
    d["effects"] = effects or {}
    if gravity is not None:
        d["robot"]["gravity_m_s2"] = gravity
    return RobotModel(robot_config_from_dict(d))


NO_G = [0.0, 0.0, 0.0]


# ---------------------------------------------------------------------------------------------
# the registry
# ---------------------------------------------------------------------------------------------
def test_every_effect_is_declared_once_with_its_hooks():
    assert set(fx.NAMES) == set(EFFECT_PARAMETERS)
    assert {"stiffness_scale", "axial_stiffness_scale", "tip_offset"} <= set(fx.NAMES)
    for name, spec in fx.EFFECTS.items():
        assert spec.kind in fx.KINDS and spec.doc
        assert EFFECT_PARAMETERS[name] == tuple(p.name for p in spec.parameters)
        # the neutral parameters map to the neutral fit vector and back
        assert np.allclose(spec.vector(spec.neutral_parameters()), spec.neutral(), atol=1e-9) or spec.kind == "time"


def test_an_incomplete_effect_is_refused_with_what_is_missing():
    with pytest.raises(TypeError, match="declare .*labels"):
        class Broken(fx.EffectSpec):  # noqa: F841
            name, kind, doc = "broken", "static", "x"
            parameters = (fx.Parameter("k", None, 1.0),)
    assert "broken" not in fx.EFFECTS


@pytest.mark.parametrize("effects", [{"stiffness_scale": {"factor": 1.0}}, {"axial_stiffness_scale": {"factor": 1.0}},
                                     {"tip_offset": {"offset_mm": [0, 0, 0]}}])
def test_neutral_values_are_the_nominal_model(effects):
    m, nominal = model_with(effects), model_with()
    for p in ([0.5, 0, 0], [0.8, 0.3, 0.1]):
        a = m.forward(p, tip_force=[0.01, 0, 0], compliance=True, warm=False)
        b = nominal.forward(p, tip_force=[0.01, 0, 0], compliance=True, warm=False)
        assert np.array_equal(a.tip, b.tip) and np.array_equal(a.compliance, b.compliance)


@pytest.mark.parametrize("effect, params, expected", [
    ("stiffness_scale", {"factor": 0}, "effects.stiffness_scale.factor = 0: must be > 0"),
    ("axial_stiffness_scale", {}, "effects.axial_stiffness_scale.factor: is required"),
    ("tip_offset", {"offset_mm": [1, 2]}, "effects.tip_offset.offset_mm = [1, 2]: must be a list of 3 numbers"),
    ("tip_offset", {"offset": [1, 2, 3]}, "effects.tip_offset.offset: unknown key; allowed keys: offset_mm"),
])
def test_config_validates_the_new_effects_in_one_line(effect, params, expected):
    with pytest.raises(ConfigError) as e:
        robot_config_from_dict({"effects": {effect: params}}, "cfg.yaml")
    assert expected in str(e.value) and "\n" not in str(e.value)


# ---------------------------------------------------------------------------------------------
# stiffness_scale
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("factor", [0.5, 3.0])
def test_stiffness_scale_leaves_pressure_bending_and_divides_compliance_without_gravity(factor):
    """Without gravity and tip load n = m = 0 along the rod, so v and u depend on the ratio of fluid load
    to stiffness only; the linearisation about that pose scales exactly with 1/factor."""
    nominal, scaled = model_with(gravity=NO_G), model_with({"stiffness_scale": {"factor": factor}}, gravity=NO_G)
    for p in ([0.5, 0, 0], [0.8, 0.3, 0.0], [1.2, 1.2, 1.2]):
        a, b = nominal.forward(p, compliance=True), scaled.forward(p, compliance=True)
        assert np.linalg.norm(a.tip - b.tip) < 1e-9 and np.allclose(a.rotation, b.rotation, atol=1e-9)
        assert np.allclose(b.compliance, a.compliance / factor, rtol=1e-6, atol=1e-9 * np.abs(a.compliance).max())


def test_stiffness_scale_divides_the_tip_load_deflection_under_gravity():
    """With gravity the pose itself changes a little (the sag is divided too); the secant compliance
    over a 10 g lateral load still falls close to 1/factor."""
    F = np.array([0.0981, 0.0, 0.0])
    for factor in (2.0, 3.0):
        nominal, scaled = model_with(), model_with({"stiffness_scale": {"factor": factor}})
        p = [0.5, 0, 0]
        d_nom = nominal.forward(p, tip_force=F).tip - nominal.forward(p).tip
        d_sc = scaled.forward(p, tip_force=F).tip - scaled.forward(p).tip
        assert np.linalg.norm(d_sc) * factor == pytest.approx(np.linalg.norm(d_nom), rel=0.15)


# ---------------------------------------------------------------------------------------------
# axial_stiffness_scale
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("factor", [1.0, 2.0, 5.0])
def test_axial_scale_divides_uniform_pressure_elongation_closed_form(section, factor):
    """Equal pressure p in every group, no gravity: the rod stays straight and stretches by the strain
    f_P / (factor E(p) A) with f_P = 9 p A_c (docs/model.md, v = e3 + K_se^-1 f_P)."""
    from conftest import e_model_pa

    m = model_with({"axial_stiffness_scale": {"factor": factor}}, gravity=NO_G)
    for p_bar in (0.3, 1.0):
        tip = m.forward([p_bar] * 3).tip
        strain = 9 * p_bar * 1e5 * section["Ac"] / (factor * e_model_pa(p_bar) * section["A"])
        assert np.linalg.norm(tip[:2]) < 1e-12
        assert tip[2] == pytest.approx(section["L"] * (1 + strain), rel=1e-9)


def test_axial_scale_leaves_bending_stiffness_alone():
    m, nominal = model_with({"axial_stiffness_scale": {"factor": 3.0}}), model_with()
    Ca, Cn = m.forward([0.5, 0, 0], compliance=True).compliance, nominal.forward([0.5, 0, 0], compliance=True).compliance
    assert Ca[3:, 3:] == pytest.approx(Cn[3:, 3:], rel=0.25)  # rotations: mostly bending
    from softcli.core.layout import GEO_KBT_S, GEO_KSE_AXIAL

    assert m.geo[GEO_KSE_AXIAL] == pytest.approx(3 * nominal.geo[GEO_KSE_AXIAL])
    assert np.array_equal(m.geo[GEO_KBT_S], nominal.geo[GEO_KBT_S])


# ---------------------------------------------------------------------------------------------
# tip_offset
# ---------------------------------------------------------------------------------------------
OFFSET_MM = np.array([3.0, -2.0, 8.0])


@pytest.fixture(scope="module")
def offset_model():
    return model_with({"tip_offset": {"offset_mm": OFFSET_MM.tolist()}})


def test_tip_offset_moves_the_tracked_point_by_R_times_offset(model, offset_model):
    for p in ([0, 0, 0], [0.5, 0, 0], [1.5, 1.0, 0]):
        a, b = model.forward(p), offset_model.forward(p)
        assert np.linalg.norm(b.end - a.tip) < 1e-10  # loads and statics unchanged
        assert np.linalg.norm(b.tip - (a.tip + a.rotation @ OFFSET_MM * 1e-3)) < 1e-10
        batch = offset_model.forward_batch(np.array([p]))
        assert np.linalg.norm(batch.tips[0] - b.tip) < 1e-9
        assert np.linalg.norm(offset_model.forward_batch(np.array([p]), tracked=False).tips[0] - b.end) < 1e-9


def test_tip_offset_compliance_is_the_tracked_points_against_finite_differences(offset_model):
    from test_compliance import finite_difference_compliance

    p = [0.5, 0.2, 0.0]
    C = offset_model.forward(p, compliance=True).compliance
    Cfd = finite_difference_compliance(offset_model, p)
    assert np.allclose(C, Cfd, rtol=2e-3, atol=2e-3 * np.abs(Cfd).max())


def test_inverse_puts_the_tracked_point_on_the_target(offset_model):
    for p in ([0.4, 0.1, 0.0], [0.2, 0.6, 0.3]):
        target = offset_model.forward(p).tip
        r = offset_model.inverse(target, warm=False)
        assert r.converged and r.error_m < 1e-7
        assert np.linalg.norm(offset_model.forward(r.pressures_bar).tip - target) < 1e-7
        assert np.allclose(r.pressures_bar, p, atol=1e-5)


# ---------------------------------------------------------------------------------------------
# the simulated rig carries them as hidden effects
# ---------------------------------------------------------------------------------------------
def quiet_rig(effects):
    d = copy.deepcopy(load_rig_sim_config(None).to_dict())
    d["tracker"].update(noise_mm=0.0, noise_deg=0.0)
    d["effects"] = effects
    return SimRig(model_from_dict(RigSimConfig, d, "test"))


@pytest.mark.parametrize("effects", [{"stiffness_scale": {"factor": 2.0}}, {"axial_stiffness_scale": {"factor": 2.0}},
                                     {"tip_offset": {"offset_mm": OFFSET_MM.tolist()}}])
def test_hidden_new_effects_change_the_true_robot(effects):
    rig, truth = quiet_rig(effects), model_with(effects)
    rig.set_pressures([0.6, 0.1, 0])
    rig.set_load(Load("pulley", grams=10, direction=(0, 1, 0)))
    s = rig.settle(1.0, 4)
    expected = truth.forward([0.6, 0.1, 0], tip_force=[0, 0.01 * 9.81, 0]).tip
    assert np.linalg.norm(s.position - expected) < 1e-9
    nominal = model_with().forward([0.6, 0.1, 0], tip_force=[0, 0.01 * 9.81, 0]).tip
    assert np.linalg.norm(s.position - nominal) > 5e-4
