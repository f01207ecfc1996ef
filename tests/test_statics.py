"""Forward statics against results nobody here computed: docs/model.md's table, closed forms,
Mattiasson's elastica table, symmetry, and the plain-scipy baseline."""
import math

import numpy as np
import pytest

from conftest import e_model_pa, make_model, rot_z
from softcli.errors import InputError

# docs/model.md, "Reference values": (p1, p2, p3) bar -> tip mm, bending angle deg
REFERENCE = [
    ((0, 0, 0), (0.000, 0.000, 115.271), 0.0),
    ((1, 1, 1), (0.000, 0.000, 152.276), 0.0),
    ((0.5, 0, 0), (-45.534, 0.000, 108.259), 48.2),
    ((0, 0.5, 0), (22.767, -39.434, 108.259), 48.2),
    ((0.8, 0, 0), (-70.537, 0.000, 90.548), 80.3),
    ((1.5, 1, 0), (-77.625, -67.225, 33.648), 153.9),
]


@pytest.mark.parametrize("p, tip_mm, angle", REFERENCE)
def test_reference_table_of_model_md(model, p, tip_mm, angle):
    r = model.forward(p, warm=False)
    assert r.converged
    assert np.abs(r.tip * 1e3 - np.array(tip_mm)).max() < 0.01
    # the table gives angles to 0.1 deg: we can only hold it to half of its last digit
    assert abs(r.bending_angle_deg - angle) < 0.05


def test_reference_table_holds_with_warm_starts_in_any_order(model):
    for p, tip_mm, _ in REFERENCE[::-1] + REFERENCE:
        r = model.forward(p)
        assert r.converged and np.abs(r.tip * 1e3 - np.array(tip_mm)).max() < 0.01


def test_uniform_pressure_elongation_matches_closed_form(section):
    m = make_model(robot__gravity_m_s2=[0.0, 0.0, 0.0])
    for p in (0.3, 1.0, 2.0):
        r = m.forward([p, p, p], warm=False)
        strain = 9 * p * 1e5 * section["Ac"] / (e_model_pa(p) * section["A"])
        expected = section["L"] * (1 + strain)
        assert abs(r.tip[2] - expected) / expected < 1e-9
        assert np.abs(r.tip[:2]).max() < 1e-12


def test_self_weight_elongation_of_a_hanging_rod_matches_closed_form(section):
    # n(s) = rho A g (L - s)  ->  z(L) = L + rho g L^2 / (2 E)
    m = make_model()
    r = m.forward([0, 0, 0], warm=False)
    L = section["L"]
    expected = L + section["rho"] * 9.81 * L**2 / (2 * e_model_pa(0.0))
    assert abs(r.tip[2] - expected) / expected < 1e-9


def _arc_tip(u, v3, L):
    """Tip of a circular arc bent about +y with curvature u (body), stretch v3: closed form."""
    return np.array([v3 * (1 - math.cos(u * L)) / u, 0.0, v3 * math.sin(u * L) / u])


def test_pressure_bending_is_a_constant_curvature_arc(section):
    E = 230e3
    m = make_model(steps=400, robot__gravity_m_s2=[0.0, 0.0, 0.0], modulus__law="constant",
                   modulus__constant_kpa=E / 1e3)
    for p in (0.2, 0.5, 0.9):
        r = m.forward([p, 0, 0], warm=False)
        P = p * 1e5
        # group 1: chambers at -40, 0, 40 deg: l_P = P A_c sum (y_k, -x_k, 0)
        ly = -P * section["Ac"] * section["d"] * (1 + 2 * math.cos(math.radians(40)))
        u = ly / (E * section["Iyy"])
        v3 = 1 + 3 * P * section["Ac"] / (E * section["A"])  # three chambers carry P A_c each
        expected = _arc_tip(u, v3, section["L"])
        assert np.linalg.norm(r.tip - expected) / np.linalg.norm(expected) < 1e-6
        assert abs(r.bending_angle_deg - math.degrees(abs(u) * section["L"])) < 1e-4


def test_tip_moment_bending_is_a_constant_curvature_arc(section):
    E = 200e3
    m = make_model(steps=400, robot__gravity_m_s2=[0.0, 0.0, 0.0], modulus__law="constant",
                   modulus__constant_kpa=E / 1e3)
    for M in (2e-3, 8e-3):
        r = m.forward([0, 0, 0], tip_moment=[0, M, 0], warm=False)
        u = M / (E * section["Iyy"])
        expected = _arc_tip(u, 1.0, section["L"])
        assert np.linalg.norm(r.tip - expected) / np.linalg.norm(expected) < 1e-6


# Mattiasson (1981), Table 1: tip-loaded elastica, load perpendicular to the undeformed axis
MATTIASSON = [(1, 0.30172, 0.05643), (2, 0.49346, 0.16064), (5, 0.71379, 0.38763), (10, 0.81061, 0.55500)]


@pytest.mark.parametrize("alpha, w_L, u_L", MATTIASSON)
def test_large_deflection_cantilever_matches_mattiasson_table(alpha, w_L, u_L):
    m = make_model(steps=200, robot__gravity_m_s2=[0.0, 0.0, 0.0], modulus__law="constant",
                   modulus__constant_kpa=250.0, solver__shearable=False, solver__extensible=False,
                   chambers__groups=[])
    L = m.length_m
    EI = 250e3 * m.Iyy
    r = m.forward([], tip_force=[alpha * EI / L**2, 0, 0], warm=False)
    assert r.converged
    assert abs(r.tip[0] / L - w_L) / w_L < 1e-3
    assert abs((L - r.tip[2]) / L - u_L) / u_L < 1e-3


def test_small_sideways_self_weight_deflection_matches_beam_theory():
    # gravity along +x, tiny: w = q L^4 / (8 E I) (Euler-Bernoulli cantilever, uniform load)
    g = 1e-3
    m = make_model(steps=100, robot__gravity_m_s2=[g, 0.0, 0.0], modulus__law="constant",
                   modulus__constant_kpa=250.0, solver__shearable=False)
    q = m.cfg.robot.density_kg_m3 * m.area_m2 * g
    expected = q * m.length_m**4 / (8 * 250e3 * m.Iyy)
    r = m.forward([0, 0, 0], warm=False)
    assert abs(r.tip[0] - expected) / expected < 1e-3


@pytest.mark.parametrize("p", [(0.3, 0.1, 0.0), (0.9, 0.2, 0.5), (1.4, 0.0, 0.7)])
def test_permuting_group_pressures_rotates_the_tip_by_120_degrees(model, p):
    a, b, c = p
    tip = model.forward(p, warm=False).tip
    # group 2 (at 120 deg) now gets what group 1 had: the whole shape turns by +120 deg
    assert np.allclose(model.forward((c, a, b), warm=False).tip, rot_z(120) @ tip, atol=1e-10)
    assert np.allclose(model.forward((b, c, a), warm=False).tip, rot_z(-120) @ tip, atol=1e-10)


def test_group_one_bends_towards_minus_x_and_group_two_towards_plus_x_minus_y(model):
    t1 = model.forward([0.4, 0, 0]).tip
    t2 = model.forward([0, 0.4, 0]).tip
    assert t1[0] < -0.01 and abs(t1[1]) < 1e-12
    assert t2[0] > 0.005 and t2[1] < -0.01


def test_base_wrench_balances_gravity_and_tip_load(model, section):
    F = np.array([0.01, -0.02, 0.03])
    r = model.forward([0.5, 0.2, 0], tip_force=F)
    weight = section["rho"] * section["A"] * 9.81 * section["L"]
    assert np.allclose(r.base_force, F + [0, 0, weight], rtol=1e-12, atol=1e-15)
    # moment balance about the base: m(0) = M_tip + p(L) x F + integral of p x w ds
    cl = model.forward([0.5, 0.2, 0], tip_force=F, centreline=True).centreline
    w = np.array([0, 0, section["rho"] * section["A"] * 9.81])
    s = np.linspace(0, section["L"], cl.shape[0])
    integrand = np.cross(cl[:, 0:3], w)
    from scipy.integrate import simpson

    expected = np.cross(r.tip, F) + simpson(integrand, x=s, axis=0)
    assert np.allclose(r.base_moment, expected, rtol=0, atol=2e-7)


def test_agrees_with_the_plain_scipy_baseline():
    from softcli.baseline import baseline_forward

    m = make_model(steps=60)
    for p, F in [((0.7, 0.3, 0.1), (0, 0, 0)), ((0.2, 1.1, 0.4), (0.02, 0, -0.01))]:
        a = m.forward(p, tip_force=F, warm=False)
        b = baseline_forward(p, tip_force=F)
        assert np.linalg.norm(a.tip - b["tip"]) < 1e-7
        assert np.allclose(a.rotation, b["R"], atol=1e-6)


def test_rotation_stays_orthonormal_to_rk4_accuracy(model):
    # R is integrated as nine numbers: RK4's drift from SO(3) is O(h^4), 8e-7 at 24 steps
    R = model.forward([1.5, 1.0, 0.0]).rotation
    assert np.abs(R @ R.T - np.eye(3)).max() < 2e-6
    fine = make_model(steps=96).forward([1.5, 1.0, 0.0]).rotation
    assert np.abs(fine @ fine.T - np.eye(3)).max() < 1e-8


def test_impossible_load_reports_failure_instead_of_nan():
    m = make_model(solver__max_iter=3)
    r = m.forward([2.0, 0, 0], tip_force=[0, 0, -50.0], warm=False)  # 50 N pushing the rod up
    assert not r.converged
    assert np.all(np.isfinite(r.tip)) and np.isfinite(r.residual) and r.residual > m.tol


@pytest.mark.parametrize("bad", [[0.5, 0, -0.1], [0.5, 0, 2.5], [0.5, float("nan"), 0], [0.5, 0]])
def test_bad_pressures_are_refused_with_a_clear_error(model, bad):
    with pytest.raises(InputError, match="p[0-9]|groups"):
        model.forward(bad)


def test_batch_equals_one_by_one(model):
    rng = np.random.default_rng(3)
    P = rng.uniform(0, 1.5, size=(64, 3))
    b = model.forward_batch(P)
    assert b.converged.all()
    for i in (0, 17, 63):
        r = model.forward(P[i], warm=False)
        assert np.linalg.norm(b.tips[i] - r.tip) < 1e-9
        assert np.allclose(b.rotations[i], r.rotation, atol=1e-9)


def test_other_robots_solve(section):
    # four groups of two chambers, a solid section, a constant E: still a valid rod
    groups = [{"angle_deg": a, "offsets_deg": [-20, 20]} for a in (0, 90, 180, 270)]
    m = make_model(chambers__groups=groups, robot__lumen_radius_m=0.0, modulus__law="constant",
                   modulus__constant_kpa=300.0)
    r = m.forward([0.5, 0, 0, 0], warm=False)
    assert r.converged and r.tip[0] < -0.01 and abs(r.tip[1]) < 1e-12
    r2 = m.forward([0, 0.5, 0, 0], warm=False)
    assert np.allclose(r2.tip, rot_z(90) @ r.tip, atol=1e-10)


def test_a_point_force_at_the_tip_node_is_a_tip_force(model):
    Fn = np.zeros((model.steps + 1, 3))
    Fn[-1] = [0.02, -0.01, 0.03]
    a = model.forward([0.5, 0.2, 0], node_forces=Fn, compliance=True)
    b = model.forward([0.5, 0.2, 0], tip_force=Fn[-1], compliance=True)
    assert np.linalg.norm(a.tip - b.tip) < 1e-12
    assert np.allclose(a.compliance, b.compliance, rtol=1e-10, atol=1e-14)


def test_a_small_point_force_along_the_rod_matches_beam_theory():
    # cantilever, force F at distance a from the clamp: w_tip = F a^2 (3L - a) / (6 E I)
    m = make_model(steps=100, robot__gravity_m_s2=[0.0, 0.0, 0.0], modulus__law="constant",
                   modulus__constant_kpa=250.0, solver__shearable=False)
    F = 1e-5
    for k in (30, 60):
        Fn = np.zeros((m.steps + 1, 3))
        Fn[k, 0] = F
        a = k * m.length_m / m.steps
        expected = F * a**2 * (3 * m.length_m - a) / (6 * 250e3 * m.Iyy)
        assert m.forward([0, 0, 0], node_forces=Fn, warm=False).tip[0] == pytest.approx(expected, rel=1e-3)
