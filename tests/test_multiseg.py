"""Multi-segment robots (issue 24): the piecewise-constant-curvature closed form, the reductions to
one segment, the exact compliance at every segment end against central finite differences, the
redundant inverse's optimality and round trips, the config's messages and the controller's table.

Every model is built once per module (the kernels are numba-cached on disk: nothing compiles per test).
"""
import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest

from softcli.config import ConfigError, RobotConfig, default_robot_dict, robot_config_from_dict
from softcli.model import RobotModel
from softcli.multiseg import (MultiSegModel, achievable_compliance, control_table, load_multiseg_config, main,
                              multiseg_from_dict)

ROOT = Path(__file__).resolve().parents[1]
TWO = ROOT / "configs" / "robot-2seg.yaml"
THREE = ROOT / "configs" / "robot-3seg.yaml"


def _cfg_dict(path):
    return load_multiseg_config(path).to_dict()


@pytest.fixture(scope="module")
def two():
    return MultiSegModel(load_multiseg_config(TWO))


@pytest.fixture(scope="module")
def three():
    return MultiSegModel(load_multiseg_config(THREE))


# ----------------------------------------------------------------------------- (a) closed form
def _segment_section(seg):
    """Area, second moments and chamber centres of docs/model.md's section, written out here."""
    R, rl = seg["outer_radius_m"], seg["lumen_radius_m"]
    rc, d = seg["chambers"]["radius_m"], seg["chambers"]["distance_m"]
    Ac = math.pi * rc**2
    groups = [[(d * math.cos(math.radians(g["angle_deg"] + o)), d * math.sin(math.radians(g["angle_deg"] + o)))
               for o in g["offsets_deg"]] for g in seg["chambers"]["groups"]]
    chambers = [c for g in groups for c in g]
    A = math.pi * (R**2 - rl**2) - len(chambers) * Ac
    Ixx = math.pi / 4 * (R**4 - rl**4) - sum(math.pi * rc**4 / 4 + Ac * y**2 for _, y in chambers)
    Iyy = math.pi / 4 * (R**4 - rl**4) - sum(math.pi * rc**4 / 4 + Ac * x**2 for x, _ in chambers)
    return A, Ixx, Iyy, Ac, groups


def _rodrigues(k, th):
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * K @ K


def pcc_tip(cfg_dict, pressures_bar):
    """Gravity off, no load: n = 0 and m = 0 everywhere, so each segment has the constant strains
    u = l_P/(E I), v_z = 1 + f_P/(E A): an arc. Compose each segment's arc transform."""
    p, R, g0 = np.zeros(3), np.eye(3), 0
    for seg in cfg_dict["segments"]:
        A, Ixx, Iyy, Ac, groups = _segment_section(seg)
        P = np.array(pressures_bar[g0:g0 + len(groups)]) * 1e5
        g0 += len(groups)
        m = seg["modulus"]
        E = (m["a_kpa"] + m["b_kpa"] * math.tanh(m["c"] - m["d_per_bar"] * P.max() / 1e5) + m["delta_kpa"]) * 1e3
        fz = sum(Pk * Ac * len(gr) for Pk, gr in zip(P, groups))
        lx = sum(Pk * Ac * y for Pk, gr in zip(P, groups) for _, y in gr)
        ly = sum(-Pk * Ac * x for Pk, gr in zip(P, groups) for x, _ in gr)
        u = np.array([lx / (E * Ixx), ly / (E * Iyy), 0.0])
        vz, L = 1 + fz / (E * A), seg["length_m"]
        kap = np.linalg.norm(u)
        if kap * L < 1e-12:
            dp, dR = np.array([0, 0, vz * L]), np.eye(3)
        else:
            k = u / kap
            dp = vz * (math.sin(kap * L) / kap * np.array([0, 0, 1.0])
                       + (1 - math.cos(kap * L)) / kap * np.cross(k, [0, 0, 1.0]))
            dR = _rodrigues(k, kap * L)
        p, R = p + R @ dp, R @ dR
    return p


PCC_PRESSURES = {
    TWO: [(0.5, 0, 0, 0, 0, 0), (0, 0, 0, 0.6, 0, 0), (0.4, 0, 0, 0, 0.5, 0), (0.3, 0.8, 0, 0.2, 0, 0.7),
          (1, 1, 1, 0.5, 0.5, 0.5)],
    THREE: [(0.5, 0, 0, 0, 0.4, 0, 0, 0, 0.6), (0.2, 0.6, 0, 0, 0, 0.7, 0.5, 0.1, 0), (0, 0, 0, 0, 0, 0, 1, 0, 0)],
}


@pytest.mark.parametrize("path", [TWO, THREE], ids=["2seg", "3seg"])
def test_gravity_off_each_segment_is_an_arc_pcc_closed_form(path):
    d = _cfg_dict(path)
    d["robot"]["gravity_m_s2"] = [0.0, 0.0, 0.0]
    model = MultiSegModel(multiseg_from_dict(d))
    for P in PCC_PRESSURES[path]:
        r = model.forward(P, warm=False)
        assert r.converged
        err = np.linalg.norm(r.tip - pcc_tip(d, P))
        assert err < 1e-6, (P, err)
    # and the test's closed form is not trivially satisfied: the tips move by centimetres
    assert np.linalg.norm(pcc_tip(d, PCC_PRESSURES[path][0]) - pcc_tip(d, PCC_PRESSURES[path][-1])) > 0.02


# ----------------------------------------------------------------------------- (b) reductions
def _two_of(first: dict, second: dict) -> dict:
    def seg(d):
        rb = d["robot"]
        return {"length_m": rb["length_m"], "outer_radius_m": rb["outer_radius_m"],
                "lumen_radius_m": rb["lumen_radius_m"], "density_kg_m3": rb["density_kg_m3"],
                "poisson_ratio": rb["poisson_ratio"], "chambers": d["chambers"], "modulus": d["modulus"]}

    return {"robot": {"gravity_m_s2": first["robot"]["gravity_m_s2"], "pressure_max_bar": 2.0},
            "segments": [seg(first), seg(second)], "solver": first["solver"]}


CASES_1SEG = [((0.5, 0, 0), None), ((0.8, 0.3, 0), (0.02, -0.01, 0.03)), ((1.5, 1.0, 0), None), ((0, 0, 0), (0, 0.05, 0))]


def test_zero_length_unpressurised_distal_segment_is_the_single_segment_answer():
    single = RobotModel()
    d2 = copy.deepcopy(default_robot_dict())
    d2["robot"]["length_m"] = 1.0  # replaced by 0 below (a RobotConfig needs a length > 0)
    cfg = _two_of(default_robot_dict(), d2)
    cfg["segments"][1]["length_m"] = 0.0
    model = MultiSegModel(multiseg_from_dict(cfg))
    for P, F in CASES_1SEG:
        a = single.forward(P, tip_force=F, warm=False)
        b = model.forward(list(P) + [0, 0, 0], tip_force=F, warm=False)
        assert a.converged and b.converged
        assert np.linalg.norm(a.tip - b.tip) < 1e-9, (P, a.tip, b.tip)
        assert np.abs(a.rotation - b.rotation).max() < 1e-8


def test_two_identical_segments_in_series_are_one_segment_of_double_length():
    d = default_robot_dict()
    double = copy.deepcopy(d)
    double["robot"]["length_m"] = 2 * d["robot"]["length_m"]
    double["solver"]["steps"] = 2 * d["solver"]["steps"]
    single = RobotModel(robot_config_from_dict(double))
    model = MultiSegModel(multiseg_from_dict(_two_of(d, d)))
    for P, F in [((0.3, 0, 0), None), ((0.5, 0.2, 0), (0.01, 0, 0.02)), ((0.6, 0.6, 0.6), None)]:
        a = single.forward(P, tip_force=F, warm=False)
        b = model.forward(list(P) * 2, tip_force=F, warm=False)
        assert a.converged and b.converged
        assert np.linalg.norm(a.tip - b.tip) < 1e-6, (P, a.tip, b.tip)
    assert np.linalg.norm(a.tip - single.forward([0, 0, 0]).tip) > 0.01  # the pressures did something


def test_a_single_segment_config_converts_to_one_segment_with_the_same_answers():
    single = RobotModel()
    model = MultiSegModel(RobotConfig())
    assert model.n_segments == 1 and [g["name"] for g in model.groups] == ["p1", "p2", "p3"]
    a = single.forward([0.5, 0.2, 0], tip_force=(0.01, 0, 0), compliance=True, warm=False)
    b = model.forward([0.5, 0.2, 0], tip_force=(0.01, 0, 0), compliance=True, warm=False)
    assert np.linalg.norm(a.tip - b.tip) < 1e-9
    assert np.abs(a.compliance - b.compliance).max() < 1e-6 * np.abs(a.compliance).max()


# ----------------------------------------------------------------------------- (c) compliance
def _rotvec(Ra, Rb):
    D = Ra @ Rb.T
    return 0.5 * np.array([D[2, 1] - D[1, 2], D[0, 2] - D[2, 0], D[1, 0] - D[0, 1]])


def _fd_block(model, P, F_tip, k, l, hF=2e-4, hM=2e-6):
    """Central differences: a wrench at the end of segment k, the twist of the end of segment l."""
    S = model.n_segments
    C = np.zeros((6, 6))
    for j in range(6):
        EF, EM = np.zeros((S, 3)), np.zeros((S, 3))
        h = hF if j < 3 else hM
        (EF if j < 3 else EM)[k, j % 3] = h
        a = model.forward(P, F_tip, end_forces=EF, end_moments=EM, warm=False)
        b = model.forward(P, F_tip, end_forces=-EF, end_moments=-EM, warm=False)
        assert a.converged and b.converged
        C[:3, j] = (a.ends[l] - b.ends[l]) / (2 * h)
        C[3:, j] = _rotvec(a.end_rotations[l], b.end_rotations[l]) / (2 * h)
    return C


def _close(C, Cfd, rel=5e-3):
    big = np.abs(C) > 0.01 * np.abs(C).max()
    assert (np.abs(C - Cfd)[big] / np.abs(C)[big]).max() < rel
    assert np.abs(C - Cfd)[~big].max() < rel * np.abs(C).max()


@pytest.mark.parametrize("which, P, F", [
    ("two", (0.5, 0, 0, 0, 0.4, 0), (0.02, -0.01, 0.03)),
    ("two", (0.3, 0.8, 0, 0.2, 0, 0.7), (0.0, 0.03, 0.0)),
    ("three", (0.5, 0, 0, 0, 0.4, 0, 0, 0, 0.6), (0.01, 0.01, 0.02)),
])
def test_exact_compliance_at_every_segment_end_equals_central_finite_differences(request, which, P, F):
    model = request.getfixturevalue(which)
    r = model.forward(P, tip_force=F, compliance=True, warm=False)
    S = model.n_segments
    blocks = [(S - 1, S - 1), (0, 0)] + ([(1, 1)] if S == 3 else [(S - 1, 0)])
    for k, l in blocks:  # the tip, the first segment's end, and another end (or a cross block)
        _close(r.compliance_full[6 * l:6 * l + 6, 6 * k:6 * k + 6], _fd_block(model, P, F, k, l))
    assert np.allclose(r.compliance, r.end_compliances[-1])
    Cff = r.compliance[:3, :3]
    assert np.linalg.eigvalsh(0.5 * (Cff + Cff.T)).min() > 0


# ----------------------------------------------------------------------------- (d) inverse
def _fd_jacobian(model, P, h=1e-5):
    J = np.zeros((3, len(P)))
    for i in range(len(P)):
        a, b = np.array(P, float), np.array(P, float)
        a[i] += h
        b[i] -= h
        J[:, i] = (model.forward(a, warm=False).tip - model.forward(b, warm=False).tip) / (2 * h)
    return J


def _kkt_residual(model, P, ref):
    """Stationarity of 1/2 |P - ref|^2 on the fibre tip(P) = const with P >= 0, by finite differences:
    (P - ref) + J^T mu = nu, nu >= 0 only where P is at 0. Returns (residual [bar], min nu)."""
    J = _fd_jacobian(model, np.maximum(P, 1e-5))
    free = P > 1e-6
    g = P - ref
    mu = np.linalg.lstsq(-J[:, free].T, g[free], rcond=None)[0]
    res = np.abs(J[:, free].T @ mu + g[free]).max()
    nu = g[~free] + J[:, ~free].T @ mu
    return res, (nu.min() if nu.size else 0.0)


def test_inverse_least_pressure_norm_round_trip(two):
    P_star = np.array([0.6, 0.1, 0.0, 0.2, 0.5, 0.0])
    t = two.forward(P_star, warm=False).tip
    two.reset()
    r = two.inverse(t)  # the default secondary objective: the least pressure norm
    assert r.reachable and r.objective == "norm" and r.error_m < 1e-8
    assert np.linalg.norm(r.pressures_bar) < np.linalg.norm(P_star) - 1e-3  # redundancy used
    res, nu_min = _kkt_residual(two, r.pressures_bar, np.zeros(6))
    assert res < 2e-4 and nu_min > -2e-4
    # pressures -> tip -> pressures, from another start
    t2 = two.forward(r.pressures_bar, warm=False).tip
    r2 = two.inverse(t2, guess_bar=P_star)
    assert r2.reachable and np.abs(r2.pressures_bar - r.pressures_bar).max() < 1e-4


def test_inverse_least_change_from_the_last_solution(two):
    two.reset()
    a = two.inverse(two.forward([0.4, 0, 0, 0, 0.4, 0], warm=False).tip, objective="change")
    P_b = np.array([0.5, 0.1, 0.0, 0.1, 0.5, 0.1])
    b = two.inverse(two.forward(P_b, warm=False).tip, objective="change")
    assert a.reachable and b.reachable and b.error_m < 1e-8
    res, nu_min = _kkt_residual(two, b.pressures_bar, a.pressures_bar)
    assert res < 2e-4 and nu_min > -2e-4
    assert np.linalg.norm(b.pressures_bar - a.pressures_bar) <= np.linalg.norm(P_b - a.pressures_bar) + 1e-9
    # round trip with the same reference
    c = two.inverse(two.forward(b.pressures_bar, warm=False).tip, objective="reference",
                    reference_bar=a.pressures_bar, guess_bar=P_b)
    assert np.abs(c.pressures_bar - b.pressures_bar).max() < 1e-4


def test_unreachable_target_gets_the_nearest_admissible_flagged(two):
    two.reset()
    r = two.inverse([0.0, 0.0, 0.5])  # beyond the longest the robot gets: all groups at 2 bar
    straight = two.forward([2.0] * 6, warm=False).tip
    assert not r.reachable and not r.converged
    assert np.abs(r.pressures_bar - 2.0).max() < 1e-4
    assert abs(r.error_m - np.linalg.norm(straight - [0, 0, 0.5])) < 1e-6
    assert main(["ik", str(TWO), "0", "0", "500"]) == 3
    reachable_mm = two.forward([0, 0.3, 0.3, 0, 0.2, 0.2], warm=False).tip * 1e3
    assert main(["ik", str(TWO)] + [f"{v:.6f}" for v in reachable_mm]) == 0


def test_inverse_batch_warm_starts_along_a_path(two):
    two.reset()
    tips = [two.forward([0.3 + 0.05 * k, 0, 0, 0, 0.3, 0], warm=False).tip for k in range(4)]
    out = two.inverse_batch(tips)
    assert all(r.reachable and r.error_m < 1e-8 for r in out)


def test_numba_inverse_three_segments_meets_kkt_with_groups_on_their_bounds(three):
    """The kernel's path (ms_inverse) where the bound multipliers matter: nine groups, three segments,
    the least-pressure answer with several groups at 0 bar. Checked against the KKT conditions by
    finite differences of the forward solve (not the kernel's own multipliers), and a round trip."""
    P_star = np.array([0.5, 0.0, 0.0, 0.0, 0.4, 0.0, 0.0, 0.0, 0.6])
    t = three.forward(P_star, warm=False).tip
    three.reset()
    r = three.inverse(t)
    assert r.reachable and r.error_m < 1e-8
    assert np.linalg.norm(three.forward(r.pressures_bar, warm=False).tip - t) < 1e-8  # its tip, solved apart
    assert r.at_bounds and np.linalg.norm(r.pressures_bar) < np.linalg.norm(P_star) - 1e-3
    res, nu_min = _kkt_residual(three, r.pressures_bar, np.zeros(9))
    assert res < 2e-4 and nu_min > -2e-4
    r2 = three.inverse(three.forward(r.pressures_bar, warm=False).tip, guess_bar=P_star)
    assert r2.reachable and np.abs(r2.pressures_bar - r.pressures_bar).max() < 1e-4


def test_a_warm_inverse_along_a_path_gives_the_answer_of_a_cold_solve(two):
    """Along a path (targets within PATH_STEP_M) the least-pressure inverse follows the last answer
    alone: it must end where a solve from nothing (reset, both starts) ends."""
    from softcli.multiseg import PATH_STEP_M

    tips = [two.forward([0.4 + 0.02 * k, 0.1, 0, 0.1, 0.4 - 0.02 * k, 0], warm=False).tip for k in range(4)]
    assert max(np.linalg.norm(a - b) for a, b in zip(tips, tips[1:])) < PATH_STEP_M
    two.reset()
    warm = two.inverse_batch(tips)
    for t, w in zip(tips, warm):
        two.reset()
        c = two.inverse(t)
        assert w.reachable and c.reachable
        assert np.abs(w.pressures_bar - c.pressures_bar).max() < 1e-4, (w.pressures_bar, c.pressures_bar)


def test_the_first_multisegment_model_says_it_compiles_when_the_cache_is_empty(two, monkeypatch, capsys):
    import softcli.core as core
    from softcli.core import multiseg_kernels as mk

    two.forward([0.1] * 6)
    assert core._cache_present(multiseg=True)  # compiled by now, so on disk
    monkeypatch.setattr(core, "_checked_multiseg", False)
    monkeypatch.setattr(mk.ms_forward._cache._cache_file, "_load_index", lambda: {})
    core.ensure_compiled(multiseg=True)
    core.ensure_compiled(multiseg=True)  # once per process
    err = capsys.readouterr().err
    assert err.count("compiling the solver kernels (multi-segment)") == 1, err


# ----------------------------------------------------------------------------- config and labels
def test_groups_are_numbered_across_the_robot_with_their_segment(three):
    assert [g["name"] for g in three.groups] == [f"p{i}" for i in range(1, 10)]
    assert [g["segment"] for g in three.groups] == [1, 1, 1, 2, 2, 2, 3, 3, 3]
    r = three.forward([0] * 9)
    assert r.to_json()["groups"][4] == {"name": "p5", "segment": 2, "angle_deg": 120.0}


@pytest.mark.parametrize("change, expect", [
    (lambda d: d["segments"][1].update(length_m=-0.1), "segments[1].length_m = -0.1: must be >= 0"),
    (lambda d: d["segments"][1]["chambers"].update(distance_m=0.009),
     "segments[1].chambers.groups[0].offsets_deg[0]"),
    (lambda d: d["segments"][0]["modulus"].update(law="linear"), "segments[0].modulus.law = 'linear'"),
    (lambda d: d.update(segments=[]), "segments = []: must have at least 1 item"),
    (lambda d: d.update(effects={"tip_mass": {"mass_g": 5}}), "effects"),
    (lambda d: d["segments"][0].update(colour="red"), "segments[0].colour"),
])
def test_a_bad_field_is_one_line_naming_it(change, expect):
    d = _cfg_dict(TWO)
    change(d)
    with pytest.raises(ConfigError) as e:
        multiseg_from_dict(d, "robot-2seg.yaml")
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("robot-2seg.yaml: ") and expect in msg, msg


def test_pressures_name_the_group_and_its_segment(two):
    from softcli.errors import InputError

    with pytest.raises(InputError, match=r"pressure p5 \(segment 2\) = 2.5 bar: allowed 0 to 2 bar"):
        two.forward([0, 0, 0, 0, 2.5, 0])


# ----------------------------------------------------------------------------- stiffness and control
def test_the_null_space_changes_the_stiffness_at_a_held_tip(two):
    target = two.forward([0.4, 0, 0, 0, 0.4, 0], warm=False).tip
    reach = achievable_compliance(two, target, axes=((1, 0, 0),), samples=3)
    for s in reach["samples"]:
        assert np.linalg.norm(two.forward(s["pressures_bar"], warm=False).tip - target) < 1e-7
    ax = reach["axes"][0]
    assert ax["max_m_n"] > 1.2 * ax["min_m_n"]  # the redundancy reaches a range of stiffness


def test_docs_quote_the_committed_control_table_and_it_meets_the_limits():
    data = json.loads((ROOT / "data" / "multiseg" / "control.json").read_text())
    assert (ROOT / "docs" / "multisegment.md").read_text().count(control_table(data)) == 1
    assert len(data["rows"]) == 6 and data["tracker_noise_mm"] == 0.3
    for r in data["rows"]:
        assert r["tip_error_measured_mm"] <= 1.0 and r["tip_error_true_mm"] <= 1.0
        assert abs(r["compliance_error_pct"] - 100 * (r["compliance_measured_m_n"] * r["k_target_n_m"] - 1)) < 1e-9
        assert abs(r["compliance_error_pct"]) <= 15.0
    assert {tuple(r["axis"]) for r in data["rows"]} == {(1.0, 0.0, 0.0), (0.0, 1.0, 0.0)}
    assert len({tuple(r["pose_bar"]) for r in data["rows"]}) == 3


def test_docs_quote_the_committed_bench_figures():
    from softcli.multiseg import bench_table

    data = json.loads((ROOT / "data" / "multiseg" / "bench.json").read_text())
    assert (ROOT / "docs" / "multisegment.md").read_text().count(bench_table(data)) == 1
    for S in (1, 2, 3):  # the ratios are what the table says they are
        assert data[f"ratio_ms_fk_{S}"] > 0 and data[f"ms_fk_{S}_us"] > 0
    scipy_us = data["ms_ik_2_scipy_us"]
    assert abs(data["ratio_ms_ik_2_scipy"] * data["ms_ik_2_us"] - scipy_us) < 0.5 * scipy_us


def test_batch_puts_each_answer_in_its_row(two):
    Ps = np.array([[0.4, 0, 0, 0, 0.4, 0], [0, 0, 0, 0, 0, 0], [0.3, 0.8, 0, 0.2, 0, 0.7], [0.41, 0, 0, 0, 0.4, 0]])
    tips, Rs, conv = two.forward_batch(Ps, chunks=2)
    assert conv.all()
    for P, tip, R in zip(Ps, tips, Rs):
        r = two.forward(P, warm=False)
        assert np.linalg.norm(r.tip - tip) < 1e-9 and np.abs(r.rotation - R).max() < 1e-8


@pytest.mark.parametrize("name", ["robot-2seg.yaml", "robot-3seg.yaml"])
def test_a_multisegment_file_given_to_a_single_segment_command_is_one_line_naming_it(name):
    """Not "segments: unknown key": the line says what the file is and where it is taken."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "softcli", "fk", "0.5", "0", "0", "--config", str(ROOT / "configs" / name)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    line, = r.stderr.strip().splitlines()
    assert "segments: a multi-segment robot" in line and "softcli.multiseg" in line
