"""The adaptive law (docs/control.md): it learns a known stiffness mismatch from a load change, holds
K_nat,true + K_d of the *true* robot, and its estimates never leave their bounds."""
import copy
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from softcli.config import default_robot_dict, load_rig_sim_config, robot_config_from_dict
from softcli.control import AdaptiveSettings, ComplianceController, natural_stiffness, project_compliance
from softcli.model import RobotModel
from softcli.rig.base import Load
from softcli.rig.sim import SimRig

SCALE = 3.3  # the true robot's stiffness_scale; the controller's model has 1.0


@pytest.fixture(scope="module")
def model():
    return RobotModel()


@pytest.fixture(scope="module")
def stiff_robot_cfg():
    d = copy.deepcopy(default_robot_dict())
    d["effects"] = {"stiffness_scale": {"factor": SCALE}}
    return robot_config_from_dict(d)


def hold(model, rig, law, k, grams, axis=0, p0=(0.5, 0.0, 0.0), seconds=(1.0, 1.5), adaptive=None):
    """Hold the model's tip at p0 under pulley loads along `axis` (one tracker frame per tick):
    returns (controller, mean tip of the second half of each hold, measured pressures at the first)."""
    p_ref = model.forward(list(p0), warm=False).tip
    K = np.zeros(3)
    K[axis] = k
    ctl = ComplianceController(model, law=law, adaptive=adaptive)
    d = np.zeros(3)
    d[axis] = 1.0
    means, P_hold = [], None
    with rig:
        P = ctl.set_reference(p_ref, K)
        rig.set_pressures(P)
        for j, g in enumerate(grams):
            load = Load("pulley", grams=g, direction=tuple(d))
            rig.set_load(load)
            F = load.force(p_ref, 0.0, 9.81)
            xs, ps = [], []
            t_end = rig.time() + seconds[min(j, 1)]
            while rig.time() < t_end - 1e-9:
                s = rig.read()
                ctl.observe_load(F)
                P = ctl.step(s.position, s.pressures_bar, s.t)
                rig.set_pressures(P)
                if rig.time() > t_end - seconds[min(j, 1)] / 2:
                    xs.append(s.position)
                    ps.append(s.pressures_bar)
            means.append(np.mean(xs, axis=0))
            if j == 0:
                P_hold = np.mean(ps, axis=0)
    return ctl, p_ref, means, P_hold


def test_the_estimate_converges_to_the_true_robot_and_the_loop_holds_its_stiffness(model, stiff_robot_cfg):
    """A robot 3.3x stiffer than the model: one 10 g load change is enough to learn its compliance
    (checked against the true robot's exact compliance at the pressures the loop held), and the
    deflection then is that of K_nat,true + K_d, not of the model's K_nat + K_d (3x softer)."""
    rig = SimRig(load_rig_sim_config(None), robot_cfg=stiff_robot_cfg, seed=3)
    k = 5.0
    ctl, p_ref, means, P_hold = hold(model, rig, "adaptive", k, grams=(0.0, 10.0))
    truth = RobotModel(rig.true_cfg)
    C_true = np.linalg.inv(natural_stiffness(truth.forward(P_hold, compliance=True, warm=False).compliance))
    C_model = np.linalg.inv(natural_stiffness(ctl.C_ref))
    assert ctl.n_updates >= 1
    # the learnt compliance along the loaded axis is the true one, not the model's
    assert abs(ctl.C_hat[0, 0] / C_true[0, 0] - 1) < 0.05, (ctl.C_hat[0, 0], C_true[0, 0], C_model[0, 0])
    assert abs(C_model[0, 0] / C_true[0, 0] - SCALE) < 0.6  # (the mismatch it had to learn)
    K_d = np.diag([k, 0, 0])
    F = 10.0 * 9.81e-3
    wanted = np.linalg.inv(np.linalg.inv(C_true) + K_d)[0, 0] * F
    model_said = np.linalg.inv(natural_stiffness(ctl.C_ref) + K_d)[0, 0] * F
    got = means[1][0] - means[0][0]
    assert abs(got / wanted - 1) < 0.10, (got, wanted, model_said)
    assert abs(model_said / wanted - 1) > 0.5  # the model alone would have been far off


def test_the_adaptive_law_on_an_exact_model_learns_nothing_and_holds_the_model_stiffness(model):
    """No mismatch: the probes' innovations are noise, inside the dead zone, so the estimate stays
    the model's and the loop behaves as K_nat + K_d of the model (= the truth here)."""
    rig = SimRig(load_rig_sim_config(None), seed=5)
    ctl, p_ref, means, _ = hold(model, rig, "adaptive", 5.0, grams=(0.0, 3.0))
    assert ctl.n_updates == 0
    np.testing.assert_allclose(ctl.C_hat, 0.5 * (ctl.C_ref[:3, :3] + ctl.C_ref[:3, :3].T), rtol=1e-9, atol=1e-12)
    wanted = np.linalg.inv(ctl.expected_stiffness())[0, 0] * 3.0 * 9.81e-3
    assert abs((means[1][0] - means[0][0]) / wanted - 1) < 0.15


# ---- the offset's gate and memory, the pooled dead zone -------------------------------------------
ROOT = Path(__file__).resolve().parents[1]


def cell_rig(name, seed):
    """The simulated rig of a model-error cell (configs/model-error/<name>.yaml) over configs/robot.yaml."""
    return SimRig(load_rig_sim_config(ROOT / "configs" / "model-error" / f"{name}.yaml"), seed=seed)


def visit(model, rig, refs, dwell_s=0.5, **settings):
    """The adaptive law following `refs` unloaded (a known zero load), K_d = 5 N/m, one tracker frame
    per tick: per waypoint, the offset right after set_reference, the offset and the mean tip of the
    last 5 frames at its end."""
    ctl = ComplianceController(model, law="adaptive", adaptive=AdaptiveSettings(**settings))
    out = []
    with rig:
        for i, q in enumerate(refs):
            P = ctl.set_reference(q, [5.0, 5.0, 5.0])
            b_start = ctl.b_hat.copy()
            if i == 0:
                rig.set_pressures(P)
            xs = []
            t_end = rig.time() + dwell_s
            while rig.time() < t_end - 1e-9:
                s = rig.read()
                ctl.observe_load(np.zeros(3))
                rig.set_pressures(ctl.step(s.position, s.pressures_bar, s.t))
                xs.append(s.position)
            out.append((b_start, ctl.b_hat.copy(), np.mean(xs[-5:], axis=0)))
    return out


def waypoints(model):
    return [model.forward(list(P), warm=False).tip for P in ((0.6, 0.2, 0.2), (0.2, 0.6, 0.2), (0.2, 0.2, 0.6))]


def test_an_unmodelled_actuation_lag_is_not_learnt_as_a_tip_offset(model):
    """The rig's statics are the model's; only a hidden 0.1 s lag sits between regulators and
    chambers. The offset integrator waits for the tip to settle after each new reference, so the
    offset it learns stays near the true one (zero: what it reads is the lag's last creep, about
    1 mm after 30-40 mm steps) and the tip ends within the lag's own tail of the waypoint;
    integrating the transient instead (the gate open from the first frame) reads the lag as over
    4 mm of offset and ends 7-12 mm off."""
    refs = waypoints(model) * 2
    gated = visit(model, cell_rig("actuation-lag", 11), refs)
    ungated = visit(model, cell_rig("actuation-lag", 11), refs, offset_settle_max_s=0.0)
    b_gated = max(np.linalg.norm(b) for _, b, _ in gated)
    b_ungated = max(np.linalg.norm(b) for _, b, _ in ungated)
    err = [np.linalg.norm(x - q) for (_, _, x), q in zip(gated, refs)]
    err_ungated = [np.linalg.norm(x - q) for (_, _, x), q in zip(ungated, refs)]
    assert b_gated < 1.5e-3, b_gated
    assert max(err) < 2e-3, err
    assert b_ungated > 3 * b_gated and min(err_ungated) > 2 * max(err), (b_ungated, b_gated, err_ungated)


def test_a_later_lap_starts_each_waypoint_from_the_offset_learnt_there(model):
    """On a rig whose regulators deliver 0.8x the command, the offset differs per pose. On the second
    lap each waypoint starts from the offset its first visit ended with (to the bit), and ends nearer
    the waypoint than the first lap did."""
    wp = waypoints(model)
    out = visit(model, cell_rig("regulator-gain-0.8", 12), wp * 2)
    lap1, lap2 = out[:3], out[3:]
    for (_, b_end, _), (b_start, _, _) in zip(lap1, lap2):
        np.testing.assert_array_equal(b_start, b_end)
    assert max(np.linalg.norm(b) for _, b, _ in lap1) > 1e-3  # there is a pose-dependent offset to learn
    e1 = np.mean([np.linalg.norm(x - q) for (_, _, x), q in zip(lap1, wp)])
    e2 = np.mean([np.linalg.norm(x - q) for (_, _, x), q in zip(lap2, wp)])
    assert e2 < 0.7 * e1, (e1, e2)


@pytest.mark.parametrize("axis, p0, grams", [(0, (0.6, 0.2, 0.2), (0.0, 1.0, 2.0)),
                                             (2, (0.9, 0.3, 0.3), (0.0, 2.0, 4.0))], ids=["x", "z"])
def test_a_small_mismatch_is_learnt_from_the_benchmarks_small_probes(model, axis, p0, grams):
    """A 10 g tip mass the model does not know makes the robot 12-20 % stiffer than the model, a
    deflection difference of 0.2-0.3 mm under the benchmark's 1-4 g probes with 0.3 mm tracker noise.
    The learnt compliance along the loaded axis is the true one within 8 % (the model's is not)."""
    truth = RobotModel(cell_rig("tip-mass-10g", 0).true_cfg)
    rig = cell_rig("tip-mass-10g", 4)
    ctl, _, _, P_hold = hold(model, rig, "adaptive", 0.0, grams=grams, axis=axis, p0=p0, seconds=(2.0, 1.5))
    C_true = np.linalg.inv(natural_stiffness(truth.forward(P_hold, compliance=True, warm=False).compliance))
    C_model = np.linalg.inv(natural_stiffness(ctl.C_ref))
    got = (ctl.n_updates, ctl.C_hat[axis, axis] / C_true[axis, axis], C_model[axis, axis] / C_true[axis, axis])
    assert abs(got[2] - 1) > 0.12, got  # the mismatch to learn
    assert got[0] >= 1 and abs(got[1] - 1) < 0.08, got


# ---- bounds under adversarial data ---------------------------------------------------------------
def _rel_eigs(C, C_model):
    L = np.linalg.cholesky(C_model)
    Li = np.linalg.inv(L)
    return np.linalg.eigvalsh(Li @ C @ Li.T)


finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None)
@given(st.lists(finite, min_size=9, max_size=9), st.floats(1e-3, 1e3), st.floats(-3, 3))
def test_the_projection_keeps_every_direction_within_its_bounds(entries, scale, log_cond):
    A = np.array(entries).reshape(3, 3)
    rng = np.random.default_rng(0)
    Q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    C_model = Q @ np.diag([1.0, 10 ** log_cond, 10 ** (-log_cond)]) @ Q.T * 1e-2
    C, _ = project_compliance(A * scale, C_model, 0.1, 10.0)
    np.testing.assert_allclose(C, C.T, atol=1e-12 * max(1.0, np.abs(C).max()))
    w = _rel_eigs(C, C_model)
    assert w.min() >= 0.1 * (1 - 1e-6) and w.max() <= 10.0 * (1 + 1e-6)


@pytest.fixture(scope="module")
def ctl_at_reference(model):
    ctl = ComplianceController(model, law="adaptive")
    ctl.set_reference(model.forward([0.5, 0.0, 0.0], warm=False).tip, [5.0, 0.0, 0.0])
    return ctl


probe = st.tuples(
    st.lists(st.floats(-0.05, 0.05), min_size=3, max_size=3),  # the tip's change [m]: anything, even absurd
    st.lists(st.floats(-0.5, 0.5), min_size=3, max_size=3),    # the known-load change [N]
    st.floats(0.0, 0.003),                                      # tracker noise [m]
)


@settings(max_examples=40, deadline=None)
@given(st.lists(probe, min_size=1, max_size=4), st.integers(0, 2**31 - 1))
def test_bounded_estimates_never_leave_their_bounds_under_noise(ctl_at_reference, probes, seed):
    """Whatever the probes say (noisy, contradictory, physically absurd), sigma, every direction of
    C_hat relative to the model's compliance and the tip offset stay inside their stated bounds, and
    C_hat stays symmetric positive definite."""
    ctl = copy.copy(ctl_at_reference)
    a = ctl.adapt
    ctl._theta = ctl_at_reference._theta.copy()
    ctl._Sigma = ctl_at_reference._Sigma.copy()
    ctl._theta_s, ctl._Sigma_s = ctl._theta.copy(), ctl._Sigma.copy()
    ctl.b_hat = np.zeros(3)
    ctl.updates = []
    rng = np.random.default_rng(seed)
    p0 = ctl.p_ref
    F0 = np.zeros(3)
    for dp, dF, noise in probes:
        F1 = F0 + np.array(dF)
        pre = np.hstack([p0 + noise * rng.standard_normal((12, 3)), np.tile(ctl.P_cmd, (12, 1))])
        post = np.hstack([p0 + np.array(dp) + noise * rng.standard_normal((10, 3)), np.tile(ctl.P_cmd, (10, 1))])
        try:
            ctl._learn(F0, pre, F1, post)
        except Exception as e:  # only the refusal of a gain the "measured" robot does not admit
            assert type(e).__name__ == "InfeasibleError", e
        F0 = F1
        assert a.compliance_ratio_min <= ctl._theta[0] <= a.compliance_ratio_max
        assert a.compliance_ratio_min <= ctl._theta_s[0] <= a.compliance_ratio_max  # the filter behind it too
        w = _rel_eigs(ctl.C_hat, ctl._C_model)
        assert w.min() >= a.compliance_ratio_min * (1 - 1e-6) and w.max() <= a.compliance_ratio_max * (1 + 1e-6)
        np.testing.assert_allclose(ctl.C_hat, ctl.C_hat.T, atol=1e-15)
        assert np.linalg.norm(ctl.b_hat) <= a.offset_max_m * (1 + 1e-9)


@settings(max_examples=15, deadline=None)
@given(st.lists(st.tuples(st.lists(st.floats(-0.08, 0.08), min_size=3, max_size=3), st.booleans()),
                min_size=5, max_size=25))
def test_the_offset_and_load_estimates_stay_bounded_and_rate_limited(model, ticks):
    """Tick by tick, with measured tips anywhere within 80 mm and the load known or not: |b| stays
    within offset_max_m and moves at most offset_rate_m_s * dt per tick; |F_hat| within force_max_n."""
    ctl = ComplianceController(model, law="adaptive", adaptive=AdaptiveSettings(offset_max_m=0.01))
    p_ref = model.forward([0.5, 0.0, 0.0], warm=False).tip
    ctl.set_reference(p_ref, [5.0, 0.0, 0.0])
    a = ctl.adapt
    t = 0.0
    F = np.array([0.05, 0.0, 0.0])
    for dp, known in ticks:
        t += 0.025
        b0 = ctl.b_hat.copy()
        ctl.observe_load(F, known)
        ctl.step(p_ref + np.array(dp), ctl.P_cmd, t)
        assert np.linalg.norm(ctl.b_hat) <= a.offset_max_m * (1 + 1e-9)
        if not ctl.probing and ctl.n_updates == 0:
            assert np.linalg.norm(ctl.b_hat - b0) <= a.offset_rate_m_s * 0.025 * (1 + 1e-6) + 1e-12
        assert np.linalg.norm(ctl.F_hat) <= a.force_max_n * (1 + 1e-9)
        assert np.all(np.isfinite(ctl.P_cmd))
