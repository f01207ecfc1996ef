"""Inverse statics: reachable targets to 1e-6 m, bounds never violated, FK->IK round trips
(hypothesis), warm starts along a trajectory, known loads, and unreachable targets."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from softcli.model import RobotModel

pressure = st.floats(min_value=0.0, max_value=1.2, allow_nan=False)


@pytest.fixture(scope="module")
def ikmodel():
    return RobotModel()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(p1=pressure, p2=pressure, p3=pressure)
def test_fk_then_ik_returns_the_pressures(ikmodel, p1, p2, p3):
    p = np.array([p1, p2, p3])
    tip = ikmodel.forward(p, warm=False).tip
    r = ikmodel.inverse(tip, warm=False)
    assert r.converged
    assert r.error_m < 1e-6
    assert np.all(r.pressures_bar >= 0) and np.all(r.pressures_bar <= ikmodel.pressure_max_bar)
    # the solved pressures really put the tip there (checked by an independent forward solve)
    assert np.linalg.norm(ikmodel.forward(r.pressures_bar, warm=False).tip - tip) < 1e-6
    assert np.abs(r.pressures_bar - p).max() < 1e-4


def test_warm_started_trajectory_reaches_every_point(ikmodel):
    th = np.linspace(0, 2 * np.pi, 80, endpoint=False)
    pts = np.c_[0.03 * np.cos(th), 0.03 * np.sin(th), np.full(80, 0.12)]
    ikmodel.inverse(pts[0], warm=False)
    for q in pts:
        r = ikmodel.inverse(q)
        assert r.converged and r.error_m < 1e-6
        assert np.all(r.pressures_bar >= 0) and np.all(r.pressures_bar <= 2.0)


def test_inverse_under_a_known_tip_load(ikmodel):
    F = np.array([0.0, 0.02, 0.05])
    p = np.array([0.6, 0.1, 0.3])
    tip = ikmodel.forward(p, tip_force=F, warm=False).tip
    r = ikmodel.inverse(tip, tip_force=F, warm=False)
    assert r.converged and r.error_m < 1e-6
    assert np.abs(r.pressures_bar - p).max() < 1e-4
    # ignoring the load would need other pressures
    assert np.abs(ikmodel.inverse(tip, warm=False).pressures_bar - p).max() > 1e-2


@pytest.mark.parametrize("target", [(0.2, 0.0, 0.05), (0.0, 0.0, 0.30), (0.0, 0.03, 0.11)])
def test_unreachable_target_returns_nearest_admissible_and_says_so(ikmodel, target):
    r = ikmodel.inverse(target, warm=False)
    assert not r.converged
    assert np.all(r.pressures_bar >= 0) and np.all(r.pressures_bar <= 2.0)
    # the reported distance is the distance of an equilibrium
    f = ikmodel.forward(r.pressures_bar, warm=False)
    assert abs(np.linalg.norm(f.tip - np.array(target)) - r.error_m) < 1e-7
    # and nothing on a dense grid of admissible pressures is noticeably nearer
    g = np.linspace(0, 2, 21)
    grid = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    b = ikmodel.forward_batch(grid)
    d = np.linalg.norm(b.tips[b.converged] - np.array(target), axis=1)
    assert r.error_m <= d.min() + 1e-6


def test_orientation_target_is_met_when_it_is_consistent(ikmodel):
    p = np.array([0.7, 0.2, 0.0])
    f = ikmodel.forward(p, warm=False)
    r = ikmodel.inverse(f.tip, orientation=f.rotation, warm=False)
    assert r.converged and r.error_m < 1e-6 and r.orientation_error_rad < 1e-6
    assert np.abs(r.pressures_bar - p).max() < 1e-4


def test_narrower_bounds_are_respected(ikmodel):
    tip = ikmodel.forward([0.9, 0.0, 0.0], warm=False).tip
    r = ikmodel.inverse(tip, warm=False, bounds_bar=([0, 0, 0], [0.5, 2, 2]))
    assert not r.converged and r.pressures_bar[0] <= 0.5 + 1e-12


def test_a_metric_leaves_reachable_targets_alone_and_picks_the_nearest_miss_in_it(ikmodel):
    from softcli.errors import InputError

    W = np.diag([1.0, 1.0, 25.0])  # a z error costs 5x as much as a lateral one
    tip = ikmodel.forward([0.6, 0.1, 0.3], warm=False).tip
    r = ikmodel.inverse(tip, warm=False, metric=W)
    assert r.converged and r.error_m < 1e-6

    target = np.array([0.0, 0.03, 0.11])  # out of reach (the test above)
    plain = ikmodel.inverse(target, warm=False)
    r = ikmodel.inverse(target, warm=False, metric=W)
    assert not r.converged and np.all(r.pressures_bar >= 0)

    def cost(tips):
        e = np.atleast_2d(tips) - target
        return np.einsum("ij,jk,ik->i", e, W, e)

    g = np.linspace(0, 2, 21)
    grid = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    b = ikmodel.forward_batch(grid)
    assert cost(r.tip)[0] <= cost(b.tips[b.converged]).min() + 1e-12
    assert abs(r.tip[2] - target[2]) < abs(plain.tip[2] - target[2])  # z is held first
    assert r.error_m >= plain.error_m - 1e-9  # at a larger distance in metres
    for bad in (np.eye(2), np.diag([1.0, 1.0, -1.0]), np.full((3, 3), np.nan)):
        with pytest.raises(InputError, match="metric"):
            ikmodel.inverse(target, metric=bad)


@pytest.mark.parametrize("p", [(0.62, 1e-5, 1e-5), (1e-5, 0.575, 1e-5), (1e-5, 1e-5, 0.64),
                               (1.19921875, 0.125, 6e-8)])
def test_a_target_just_inside_a_bound_is_reached_from_a_cold_start(ikmodel, p):
    """Groups a hair above 0 bar: a cold solve used to stop on the bound 0.3 um short and say
    'not converged' (found by hypothesis and a 3000-point sweep)."""
    tip = ikmodel.forward(p, warm=False).tip
    r = ikmodel.inverse(tip, warm=False)
    assert r.converged and r.error_m < 1e-8
    assert np.abs(r.pressures_bar - np.array(p)).max() < 1e-4
