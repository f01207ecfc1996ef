"""Compliance control on the simulated rig: achieved stiffness, refusal of indefinite gains,
the seed law's high-gain oscillation, gain schedules."""
import numpy as np
import pytest

from softcli.control import ComplianceController, GainSchedule, check_gains, smallest_admissible_gain
from softcli.errors import InputError
from softcli.model import RobotModel
from softcli.rig.base import Load
from softcli.rig.sim import SimRig


@pytest.fixture(scope="module")
def model():
    return RobotModel()


def hold_under_loads(model, law, k, grams=(0, 2, 4, 6), dt=0.002, seconds=1.5, seed=0):
    """Deflection along x under pulley loads along +x, at p = (0.5, 0, 0): (loads N, mean dx, std dx)."""
    p0 = model.forward([0.5, 0, 0], warm=False).tip
    rig = SimRig(seed=seed)
    ctl = ComplianceController(model, law=law)
    with rig:
        rig.set_pressures(ctl.set_reference(p0, [k, 0, 0]))
        rig.wait(0.5)
        out = []
        for g in grams:
            rig.set_load(Load("pulley", grams=g, direction=(1, 0, 0)))
            xs = []
            for tick in range(int(seconds / dt)):
                s = rig.latest()
                rig.set_pressures(ctl.step(s.position, rig.measured_pressures(), rig.time()))
                rig.wait(dt)
                if tick * dt > seconds / 2:
                    xs.append(s.position[0] - p0[0])
            out.append((g * 9.81e-3, np.mean(xs), np.std(xs)))
    return np.array(out), ctl


@pytest.mark.parametrize("k", [-2.0, 0.0, 5.0, 10.0])
def test_observer_law_reaches_natural_plus_desired_stiffness(model, k):
    res, ctl = hold_under_loads(model, "observer", k)
    slope = np.polyfit(res[:, 0], res[:, 1], 1)[0]
    predicted = np.linalg.inv(ctl.expected_stiffness())[0, 0]
    assert abs(slope - predicted) / predicted < 0.10


def test_compliance_falls_monotonically_with_the_gain(model):
    slopes = [np.polyfit(*hold_under_loads(model, "observer", k, grams=(0, 6))[0][:, :2].T, 1)[0]
              for k in (-2.0, 0.0, 5.0, 10.0)]
    assert all(a > b for a, b in zip(slopes, slopes[1:]))


def test_seed_law_is_unstable_above_the_natural_stiffness_and_the_observer_is_not(model):
    k = 20.0  # about four times K_nat laterally at this pose
    seed_res, ctl = hold_under_loads(model, "seed", k, grams=(0, 4))
    obs_res, _ = hold_under_loads(model, "observer", k, grams=(0, 4))
    assert k > np.linalg.eigvalsh(ctl.K_nat)[:2].max()
    # the seed's iteration is unstable there: it leaves the reference even without a load, into a
    # limit cycle or a run-away to the pressure bounds, whichever the noise starts first
    seed_off = np.abs(seed_res[:, 1]) + seed_res[:, 2]
    assert seed_off.max() > 5e-3
    assert np.abs(obs_res[0, 1]) < 1e-3 and obs_res[:, 2].max() < 1e-3  # noise and a little more


def test_indefinite_gain_is_refused_naming_the_smallest_admissible_gain(model):
    ctl = ComplianceController(model)
    p0 = model.forward([0.5, 0, 0], warm=False).tip
    with pytest.raises(InputError, match=r"k_x = -10 N/m.*smallest admissible k_x there is above -[0-9.]+"):
        ctl.set_reference(p0, [-10.0, 0, 0])
    ctl.set_reference(p0, [0.0, 0, 0])
    K_nat = ctl.K_nat
    k_min = smallest_admissible_gain(K_nat, np.zeros((3, 3)), 0)
    check_gains(K_nat, np.diag([k_min + 1e-3, 0, 0]))
    with pytest.raises(InputError):
        check_gains(K_nat, np.diag([k_min - 1e-3, 0, 0]))
    # the bound is where the smallest eigenvalue of K_nat + K_d crosses zero
    assert abs(np.linalg.eigvalsh(K_nat + np.diag([k_min, 0, 0])).min()) < 1e-6


def test_gain_schedule_gates_regions():
    s = GainSchedule(default=(0, 0, 0), regions=[(35, 65, (-3, -3, 0))])
    assert np.allclose(np.diag(s.at(34)), 0) and np.allclose(np.diag(s.at(35)), [-3, -3, 0])
    assert np.allclose(np.diag(s.at(65)), [-3, -3, 0]) and np.allclose(np.diag(s.at(66)), 0)


def test_a_sudden_large_sideways_load_is_read_as_sideways_not_as_a_buckling_axial_force(model):
    """20 g pulled along +x at the start of the holding line (k_x = 5): the tip swings 50 mm at
    once. Its lift along the rod is geometry, not an axial force; read as one, the estimate went to
    a near-buckling compressive force (-0.9 N) and IK under that force let the robot go."""
    rig = SimRig(seed=0)
    ctl = ComplianceController(model)
    p_ref = np.array([-0.035, 0.0, 0.12])
    true_F = np.array([20 * 9.81e-3, 0.0, 0.0])
    with rig:
        rig.set_pressures(ctl.set_reference(p_ref, [5.0, 0, 0]))
        rig.wait(0.5)
        rig.set_load(Load("pulley", grams=20, direction=(1, 0, 0)))
        worst_axial, tips = 0.0, []
        for _ in range(2000):
            s = rig.latest()
            rig.set_pressures(ctl.step(s.position, rig.measured_pressures(), rig.time()))
            rig.wait(0.001)
            worst_axial = max(worst_axial, abs(ctl.F_hat[2]))
            tips.append(s.position)
    assert np.linalg.norm(ctl.F_hat - true_F) < 0.1 * np.linalg.norm(true_F)
    assert worst_axial < 0.1
    # the spring holds: the tip ends nearer the reference than the 50 mm swing of the first frames
    assert np.linalg.norm(tips[-1] - p_ref) < 0.6 * max(np.linalg.norm(t - p_ref) for t in tips[:100])
