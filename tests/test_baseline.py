"""Tests for softcli.baseline: the plain-scipy reference of docs/model.md's forward statics."""

import math

import numpy as np
import pytest

from softcli.baseline import baseline_forward, baseline_ik, default_params

# docs/model.md reference table (defaults, no tip load): tip position [mm], bending angle [deg]
REFERENCE = [
    ((0.0, 0.0, 0.0), (0.000, 0.000, 115.271), 0.0),
    ((1.0, 1.0, 1.0), (0.000, 0.000, 152.276), 0.0),
    ((0.5, 0.0, 0.0), (-45.534, 0.000, 108.259), 48.2),
    ((0.0, 0.5, 0.0), (22.767, -39.434, 108.259), 48.2),
    ((0.8, 0.0, 0.0), (-70.537, 0.000, 90.548), 80.3),
    ((1.5, 1.0, 0.0), (-77.625, -67.225, 33.648), 153.9),
]


@pytest.mark.parametrize("pressures, tip_mm, angle_deg", REFERENCE)
def test_reference_table(pressures, tip_mm, angle_deg):
    out = baseline_forward(pressures)
    assert out["converged"]
    assert out["residual"] < 1e-10
    err_mm = np.abs(out["tip"] * 1e3 - np.array(tip_mm))
    assert err_mm.max() < 0.01, (out["tip"] * 1e3, err_mm)
    assert abs(out["bending_angle_deg"] - angle_deg) < 0.1, out["bending_angle_deg"]
    R = out["R"]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-6)
    assert math.isclose(np.linalg.det(R), 1.0, abs_tol=1e-6)


def test_default_params_layout():
    p = default_params()
    ch = np.asarray(p["chambers"])
    assert ch.shape == (9, 2)
    assert list(p["chamber_group"]) == [0, 0, 0, 1, 1, 1, 2, 2, 2]
    np.testing.assert_allclose(np.hypot(ch[:, 0], ch[:, 1]), 8.25e-3)
    ang = np.degrees(np.arctan2(ch[:, 1], ch[:, 0])) % 360.0
    np.testing.assert_allclose(ang, [320, 0, 40, 80, 120, 160, 200, 240, 280], atol=1e-9)
    assert p["gravity_m_s2"] == (0.0, 0.0, 9.81)


def test_warm_start_and_tip_load():
    cold = baseline_forward((0.5, 0.2, 0.0))
    warm = baseline_forward((0.5, 0.2, 0.0), m0_guess=cold["m0"])
    assert warm["converged"]
    np.testing.assert_allclose(warm["tip"], cold["tip"], atol=1e-9)
    # a small downward (+z) tip force: the bent robot sags towards +z and extends
    loaded = baseline_forward((0.5, 0.0, 0.0), tip_force=(0.0, 0.0, 0.01))
    free = baseline_forward((0.5, 0.0, 0.0))
    assert loaded["converged"]
    assert loaded["tip"][2] > free["tip"][2]
    assert loaded["bending_angle_deg"] < free["bending_angle_deg"]


def test_ik_round_trip():
    target = baseline_forward((0.5, 0.2, 0.0))["tip"]
    out = baseline_ik(target)
    assert out["converged"]
    assert out["error_m"] < 1e-5
    np.testing.assert_allclose(out["tip"], target, atol=1e-5)
    assert np.all(out["pressures_bar"] >= 0.0) and np.all(out["pressures_bar"] <= 2.0)


def test_tiny_warm_start_does_not_freeze_shooting():
    # regression: hybr's first step is bounded by |x0|, a ~1e-19 warm start (from an
    # axisymmetric state, m0 = 0) used to freeze it and return an unconverged tip
    ref = baseline_forward((0.5, 0.2, 0.0))
    out = baseline_forward((0.5, 0.2, 0.0), m0_guess=(1e-19, -4e-19, 0.0))
    assert out["converged"]
    np.testing.assert_allclose(out["tip"], ref["tip"], atol=1e-9)


def test_symmetry_between_groups():
    # group 2 at 120 deg gives the group-1 result rotated by 120 deg about z
    a = baseline_forward((0.6, 0.0, 0.0))["tip"]
    b = baseline_forward((0.0, 0.6, 0.0))["tip"]
    c, s = math.cos(2 * math.pi / 3), math.sin(2 * math.pi / 3)
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    np.testing.assert_allclose(b, rot @ a, atol=1e-8)
