"""Plans: what each kind of experiment does, as conditions executed through a Context.

build(exp, model)   -> the conditions (checked before anything moves: gains admissible, ...)
execute(cond, ctx)  -> runs one condition, writing log.csv rows (every tracker sample) and
                       points.csv rows (one per steady-state point)
summarize(exp, dir) -> the metrics of summary.json, from the recorded CSVs alone
"""
from __future__ import annotations

import itertools

import numpy as np
import pandas as pd

from ..control import ComplianceController, GainSchedule, check_gains, natural_stiffness
from ..units import G_ACC
from ..errors import InputError
from ..geometry import bending_angle_deg, quat_to_rot
from ..rig.base import Load, MovableObstacle, TruthSource
from .paths import make_path
from .runtypes import Condition

AXES = "xyz"


# =============================================================================================
# building plans
# =============================================================================================
def build(exp, model) -> list[Condition]:
    return {"tracking": _build_tracking, "calibration": _build_calibration, "stiffness": _build_stiffness,
            "interaction": _build_interaction, "holding": _build_holding,
            "avoidance": _build_avoidance}[exp.kind](exp, model)


def _check_pressures(model, p, where):
    try:
        model.pressures_pa(p)
    except InputError as e:
        raise InputError(f"{where}: {e}") from None


def _build_tracking(exp, model):
    return [Condition(id=p.name, label=f"track {p.name}", params={"path": p},
                      points=len(make_path(p.args()))) for p in exp.paths]


def calibration_tests(G: int):
    """The seed's bending tests: each group alone, then each neighbouring pair at equal pressure."""
    tests = [(f"single-{g + 1}", (g,)) for g in range(G)]
    tests += [(f"dual-{g + 1}{(g + 1) % G + 1}", (g, (g + 1) % G)) for g in range(G)] if G > 1 else []
    return tests


def _build_calibration(exp, model):
    steps = np.arange(exp.pressure_start_bar, exp.pressure_stop_bar + 1e-9, exp.pressure_step_bar)
    if steps.size == 0 or steps.max() > model.pressure_max_bar + 1e-9:
        raise InputError(f"pressure_stop_bar = {exp.pressure_stop_bar:g}: above the robot's "
                         f"pressure_max_bar = {model.pressure_max_bar:g}")
    out = []
    for name, groups in calibration_tests(model.n_groups):
        if (len(groups) == 1 and exp.single) or (len(groups) == 2 and exp.dual):
            out.append(Condition(id=name, label=f"bending {name}", params={"groups": groups, "steps": steps},
                                 points=len(steps)))
    return out


def _gains_at(model, pressures, K, where):
    fr = model.forward(pressures, compliance=True, warm=False)
    check_gains(natural_stiffness(fr.compliance), np.diag(K), where)


def _build_stiffness(exp, model):
    out = []
    for c in exp.configurations:
        _check_pressures(model, c.pressures_bar, f"configuration {c.name}")
        ax = AXES.index(c.axis)
        for k in c.gains_n_m:
            K = np.zeros(3)
            K[ax] = k
            _gains_at(model, c.pressures_bar, K, f" at configuration {c.name} (p = {c.pressures_bar} bar)")
            for rep in range(exp.repeats):
                out.append(Condition(id=f"{c.name}-k{k:g}-r{rep + 1}", label=f"{c.name} k_{c.axis}={k:g} #{rep + 1}",
                                     params={"cfg": c, "gain": k, "axis": ax, "repeat": rep + 1},
                                     points=len(c.loads_g) + 1))
    return out


def _build_interaction(exp, model):
    _check_pressures(model, exp.pressures_bar, "pressures_bar")
    out = []
    for i, st in enumerate(exp.stages):
        _gains_at(model, exp.pressures_bar, st.gains_n_m, f" at stage {i + 1}")
        out.append(Condition(id=f"stage{i + 1}-{st.axis}", label=f"interaction K={st.gains_n_m} push ±{st.axis}",
                             params={"stage": st}, points=1))
    return out


def _build_holding(exp, model):
    out = []
    for p in exp.paths:
        n = len(make_path(p.args()))
        for g, K, rep in itertools.product(exp.loads_g, exp.gains_n_m, range(exp.repeats)):
            ks = "-".join(f"{k:g}" for k in K)
            out.append(Condition(id=f"{p.name}-{g:g}g-k{ks}-r{rep + 1}", label=f"hold {p.name} {g:g} g K={K} #{rep + 1}",
                                 params={"path": p, "grams": g, "K": K, "repeat": rep + 1}, points=n))
    return out


def _build_avoidance(exp, model):
    out = []
    for run in exp.runs:
        n = len(make_path(run.path.args()))
        for strat in exp.strategies:
            out.append(Condition(id=f"{run.path.name}-{strat}", label=f"avoid {run.path.name} ({strat})",
                                 params={"run": run, "strategy": strat}, points=n))
    return out


# =============================================================================================
# executing conditions
# =============================================================================================
def execute(cond: Condition, ctx) -> None:
    {"tracking": _run_tracking, "calibration": _run_calibration, "stiffness": _run_stiffness,
     "interaction": _run_interaction, "holding": _run_holding, "avoidance": _run_avoidance}[ctx.exp.kind](cond, ctx)


def dwell(ctx, seconds, cond_id, point, p_cmd, n_avg, ref=None, K=None, force=None, ctl=None, extra=None):
    """Hold for `seconds` (open loop, or closing the loop with `ctl` at the control rate),
    logging every tracker sample; returns (mean position of the last n_avg valid samples, samples)."""
    rig = ctx.rig
    got = []
    t_end = rig.time() + seconds
    if ctl is None:
        rig.set_pressures(p_cmd)
        while True:
            s = rig.read()
            ctx.log_sample(s, cond_id, point, p_cmd, ref, K, force, extra)
            got.append(s)
            if s.t >= t_end - 1e-9 and sum(x.valid for x in got) >= n_avg:
                break
    else:
        dt = 1.0 / ctx.exp.control_rate_hz
        while rig.time() < t_end - 1e-9 or sum(x.valid for x in got[-n_avg:]) < n_avg:
            new = rig.fresh()  # every frame once, across dwells too
            for s in new:
                f = force(s.t, s.position) if callable(force) else force
                # p*_cmd in log.csv is always the command in effect when the sample was taken
                ctx.log_sample(s, cond_id, point, p_cmd, ref, K, f, extra)
                got.append(s)
            if new:
                s = new[-1]
                p_cmd = ctl.step(s.position, s.pressures_bar, s.t)
            rig.set_pressures(p_cmd)
            rig.wait(dt)
    valid = [x for x in got if x.valid][-n_avg:]
    mean = np.mean([x.position for x in valid], axis=0) if valid else np.full(3, np.nan)
    return mean, valid


def _q_mean(samples):
    q = np.array([s.quaternion for s in samples])
    q = q * np.sign(q @ q[0])[:, None]
    m = q.mean(axis=0)
    return m / np.linalg.norm(m)


def _xyz(prefix, v):
    return {f"x{prefix}": v[0], f"y{prefix}": v[1], f"z{prefix}": v[2]}


def _pcols(p, suffix="_cmd"):
    return {f"p{i + 1}{suffix}": x for i, x in enumerate(p)}


def _run_tracking(cond, ctx):
    exp, model = ctx.exp, ctx.model
    pts = make_path(cond.params["path"].args())
    model.reset()
    for i, q in enumerate(pts):
        ik = model.inverse(q)
        mean, _ = dwell(ctx, exp.dwell_s, cond.id, i, ik.pressures_bar, exp.average_samples, ref=q)
        ctx.points.write({"condition": cond.id, "point": i, **_xyz("_ref", q), **_xyz("", mean),
                          **_xyz("_model", ik.tip), **_pcols(ik.pressures_bar), "reachable": int(ik.converged),
                          "ik_error_mm": ik.error_m * 1e3, "error_mm": np.linalg.norm(mean - q) * 1e3,
                          "model_error_mm": np.linalg.norm(mean - ik.tip) * 1e3})
        ctx.progress.advance_point()


def _run_calibration(cond, ctx):
    exp, model = ctx.exp, ctx.model
    groups = cond.params["groups"]
    test = "single" if len(groups) == 1 else "dual"
    for i, p in enumerate(cond.params["steps"]):
        P = np.zeros(model.n_groups)
        P[list(groups)] = p
        mean, valid = dwell(ctx, exp.dwell_s, cond.id, i, P, exp.average_samples)
        theta = bending_angle_deg(quat_to_rot(_q_mean(valid))) if valid else np.nan
        fr = model.forward(P)
        ctx.points.write({"condition": cond.id, "point": i, "test": test, "groups": "".join(str(g + 1) for g in groups),
                          "pressure_bar": p, **_pcols(P), **_xyz("", mean), **_xyz("_model", fr.tip),
                          "theta_deg": theta, "theta_model_deg": fr.bending_angle_deg})
        ctx.progress.advance_point()


def _controller(ctx, p_ref, K, where=""):
    ctl = ComplianceController(ctx.model, law=ctx.exp.law, filter_tau_s=ctx.exp.filter_tau_s)
    P = ctl.set_reference(p_ref, K, where)
    return ctl, P


def _run_stiffness(cond, ctx):
    exp, rig, model = ctx.exp, ctx.rig, ctx.model
    c, ax, k = cond.params["cfg"], cond.params["axis"], cond.params["gain"]
    K = np.zeros(3)
    K[ax] = k
    p_ref = model.forward(c.pressures_bar, warm=False).tip
    ctl, P = _controller(ctx, p_ref, K)
    rig.set_load(None)
    rig.set_pressures(P)
    base = None
    scale = 1.0
    if c.scale_loads_with_gain:
        c_nat = np.linalg.inv(0.5 * (ctl.K_nat + ctl.K_nat.T))[ax, ax]
        scale = max(1.0, c_nat / np.linalg.inv(ctl.expected_stiffness())[ax, ax])
    for j, g in enumerate([0.0] + [g * scale for g in c.loads_g]):
        if c.load == "hanging":
            load = Load("hanging", grams=g)
        else:
            d = np.zeros(3)
            d[ax] = 1.0
            load = Load("pulley", grams=g, direction=tuple(d))
        rig.set_load(load)
        f = load.force(p_ref, 0.0, G_ACC)
        n_avg = max(exp.average_samples, int(exp.hold_s * exp.settle_fraction * 40))
        mean, valid = dwell(ctx, exp.hold_s, cond.id, j, P, n_avg, ref=p_ref, K=np.diag(K), force=f, ctl=ctl)
        if base is None:
            base = mean
        d = (mean - base) * 1e3
        ctx.points.write({"condition": cond.id, "point": j, "configuration": c.name, "axis": c.axis, "gain_n_m": k,
                          "repeat": cond.params["repeat"], "load_g": g, "deflection_mm": d[ax],
                          "dx_mm": d[0], "dy_mm": d[1], "dz_mm": d[2], **_xyz("", mean), **_pcols(ctl.P_cmd),
                          "expected_mm_per_g": np.linalg.inv(ctl.expected_stiffness())[ax, ax] * 9.81,
                          "natural_mm_per_g": np.linalg.inv(0.5 * (ctl.K_nat + ctl.K_nat.T))[ax, ax] * 9.81})
        ctx.progress.advance_point()
    rig.set_load(None)


def push_profile(axis: int, amplitude_n: float, duration_s: float, t0: float):
    """Scripted finger: +push, release, -push, release, each a quarter of the stage (smooth ramps)."""
    q = duration_s / 4

    def f(t):
        tau = t - t0
        out = np.zeros(3)
        if 0 <= tau < duration_s:
            phase = int(tau // q)
            sign = (1, 0, -1, 0)[min(phase, 3)]
            ramp = min(1.0, (tau % q) / (0.2 * q), (q - tau % q) / (0.2 * q))
            out[axis] = sign * amplitude_n * ramp
        return out

    return f


def _run_interaction(cond, ctx):
    exp, rig, model = ctx.exp, ctx.rig, ctx.model
    st = cond.params["stage"]
    ax = AXES.index(st.axis)
    p_ref = model.forward(exp.pressures_bar, warm=False).tip
    ctl, P = _controller(ctx, p_ref, st.gains_n_m)
    rig.set_load(None)
    rig.set_pressures(P)
    rig.wait(0.5)
    prof = push_profile(ax, st.amplitude_n, st.duration_s, rig.time())
    rig.set_load(Load("profile", profile=prof))
    mean, valid = dwell(ctx, st.duration_s, cond.id, 0, P, 1, ref=p_ref, K=np.diag(st.gains_n_m),
                        force=lambda t, p: prof(t), ctl=ctl)
    rig.set_load(None)
    ctx.points.write({"condition": cond.id, "point": 0, "axis": st.axis, "kx": st.gains_n_m[0], "ky": st.gains_n_m[1],
                      "kz": st.gains_n_m[2], "amplitude_n": st.amplitude_n,
                      "expected_mm_per_n": np.linalg.inv(ctl.expected_stiffness())[ax, ax] * 1e3})
    ctx.progress.advance_point()


def _holding_load(exp, grams):
    L = exp.load
    return Load(L.kind, grams=grams, direction=tuple(L.direction or (1, 0, 0)), point_m=tuple(L.point_m or (0, 0, 0)))


def _track_with_controller(ctx, cond, pts, schedule, load, region=None, extra_fn=None):
    """Follow waypoints with the compliance controller; one points.csv row per waypoint."""
    exp, rig, model = ctx.exp, ctx.rig, ctx.model
    model.reset()
    ctl = ComplianceController(model, law=exp.law, filter_tau_s=exp.filter_tau_s)
    rig.set_load(load)
    for i, q in enumerate(pts):
        K = schedule.at(i)
        P = ctl.set_reference(q, np.diag(K), f" at waypoint {i}")
        if i == 0:
            rig.set_pressures(P)
        force = None if load is None else (lambda t, p: load.force(p, t, G_ACC))
        mean, _ = dwell(ctx, exp.dwell_s, cond.id, i, P, exp.average_samples, ref=q, K=K, force=force, ctl=ctl)
        row = {"condition": cond.id, "point": i, **_xyz("_ref", q), **_xyz("", mean), "kx": K[0, 0], "ky": K[1, 1],
               "kz": K[2, 2], "error_mm": np.linalg.norm(mean - q) * 1e3, **_pcols(ctl.P_cmd),
               "in_region": int(region is not None and bool(region[i]))}
        if extra_fn:
            row.update(extra_fn())
        ctx.points.write(row)
        ctx.progress.advance_point()
    rig.set_load(None)


def _run_holding(cond, ctx):
    p = cond.params
    pts = make_path(p["path"].args())
    load = _holding_load(ctx.exp, p["grams"])
    _track_with_controller(ctx, cond, pts, GainSchedule(default=tuple(p["K"])), load,
                           extra_fn=lambda: {"load_g": p["grams"], "repeat": p["repeat"], "path": p["path"].name})


def _run_avoidance(cond, ctx):
    exp, rig = ctx.exp, ctx.rig
    run, strat = cond.params["run"], cond.params["strategy"]
    pts = make_path(run.path.args())
    soft = tuple(exp.softening_n_m)
    first, last = run.region_points
    period = run.region_period or len(pts)
    regions = [(first + k, last + k, soft) for k in range(0, len(pts), period)]
    schedule = {"none": GainSchedule(), "full": GainSchedule(default=soft),
                "region": GainSchedule(regions=regions)}[strat]
    if isinstance(rig, MovableObstacle):
        rig.place_obstacle(run.obstacle.centre_m, run.obstacle.radius_m, run.obstacle.height_m)
    x0 = np.array(run.obstacle.centre_m, float)

    def obstacle_state():
        t = rig.truth() if isinstance(rig, TruthSource) else {}
        ox, oy = t.get("obstacle_x", np.nan), t.get("obstacle_y", np.nan)
        return {"obstacle_x": ox, "obstacle_y": oy, "obstacle_shift_mm": np.hypot(ox - x0[0], oy - x0[1]) * 1e3,
                "contact_n": t.get("contact_n", np.nan), "penetration_mm": t.get("penetration_mm", np.nan),
                "strategy": strat}

    in_region = np.array([any(a <= i <= b for a, b, _ in regions) for i in range(len(pts))])
    _track_with_controller(ctx, cond, pts, schedule, None, region=in_region, extra_fn=obstacle_state)


# =============================================================================================
# summaries (from the recorded data alone)
# =============================================================================================
def summarize(exp, run_dir) -> dict:
    pts = pd.read_csv(run_dir / "points.csv")
    return {"tracking": _sum_tracking, "calibration": _sum_calibration, "stiffness": _sum_stiffness,
            "interaction": _sum_interaction, "holding": _sum_holding,
            "avoidance": _sum_avoidance}[exp.kind](exp, pts, run_dir)


def _rmse(df, a, b):
    d = df[[f"x{a}", f"y{a}", f"z{a}"]].to_numpy() - df[[f"x{b}", f"y{b}", f"z{b}"]].to_numpy()
    d = d[np.all(np.isfinite(d), axis=1)]
    return float(np.sqrt((d**2).sum(axis=1).mean()) * 1e3) if len(d) else float("nan")


def _sum_tracking(exp, pts, run_dir):
    out = {}
    for cond, df in pts.groupby("condition", sort=False):
        out[cond] = {"rmse_mm": _rmse(df, "", "_ref"), "model_rmse_mm": _rmse(df, "", "_model"),
                     "points": int(len(df)), "unreachable_points": int((df["reachable"] == 0).sum()),
                     "max_error_mm": float(df["error_mm"].max())}
    return {"conditions": out}


def _sum_calibration(exp, pts, run_dir):
    out = {}
    for cond, df in pts.groupby("condition", sort=False):
        e = df["theta_deg"] - df["theta_model_deg"]
        out[cond] = {"angle_rmse_deg": float(np.sqrt(np.nanmean(e**2))), "max_angle_deg": float(df["theta_deg"].max())}
    return {"conditions": out}


def _sum_stiffness(exp, pts, run_dir):
    from ..analysis.metrics import compliance_slope, variation_ratio_pct

    out = {}
    for (cfg, k), df in pts.groupby(["configuration", "gain_n_m"], sort=False):
        slopes = [compliance_slope(r["load_g"], r["deflection_mm"] * 1e-3)[0] for _, r in df.groupby("repeat")]
        pooled = compliance_slope(df["load_g"], df["deflection_mm"] * 1e-3)
        out.setdefault(cfg, {})[f"{k:g}"] = {
            "gain_n_m": float(k), "compliance_mm_per_g": pooled[0], "r2": pooled[2],
            "repeat_std_mm_per_g": float(np.std(slopes, ddof=1)) if len(slopes) > 1 else float("nan"),
            "expected_mm_per_g": float(df["expected_mm_per_g"].iloc[0]),
            "achieved_over_expected": pooled[0] / float(df["expected_mm_per_g"].iloc[0])}
    for cfg, rows in out.items():
        base = rows.get("0", {}).get("compliance_mm_per_g")
        for r in rows.values():
            r["variation_ratio_pct"] = variation_ratio_pct(r["compliance_mm_per_g"], base) if base else float("nan")
        ks = sorted(rows.values(), key=lambda r: r["gain_n_m"])
        rows_monotonic = all(a["compliance_mm_per_g"] > b["compliance_mm_per_g"] for a, b in zip(ks, ks[1:]))
        out[cfg] = {"gains": rows, "monotonic": bool(rows_monotonic)}
    return {"configurations": out}


def _sum_interaction(exp, pts, run_dir):
    log = pd.read_csv(run_dir / "log.csv")
    out = {}
    for cond, df in log.groupby("condition", sort=False):
        ax = cond.split("-")[-1]
        d = df[ax] - df[f"{ax}_ref"]
        f = df[f"f{ax}"]
        slope = float(np.polyfit(f, d, 1)[0] * 1e3) if f.abs().max() > 0 else float("nan")
        out[cond] = {"max_displacement_mm": float(d.abs().max() * 1e3), "compliance_mm_per_n": slope,
                     "expected_mm_per_n": float(pts.loc[pts["condition"] == cond, "expected_mm_per_n"].iloc[0])}
    return {"stages": out}


def _sum_holding(exp, pts, run_dir):
    from ..analysis.metrics import welch_pairs

    out = {}
    for (path, g), df in pts.groupby(["path", "load_g"], sort=False):
        per_gain = {}
        for key, d2 in df.groupby(["kx", "ky", "kz"], sort=False):
            label = "k=" + "/".join(f"{k:g}" for k in key)
            per_gain[label] = [_rmse(r, "", "_ref") for _, r in d2.groupby("repeat")]
        out.setdefault(path, {})[f"{g:g}g"] = {
            "rmse_mm": {k: float(np.mean(v)) for k, v in per_gain.items()},
            "rmse_std_mm": {k: float(np.std(v, ddof=1)) if len(v) > 1 else float("nan") for k, v in per_gain.items()},
            "welch": welch_pairs(per_gain)}
    return {"paths": out}


def _sum_avoidance(exp, pts, run_dir):
    out = {}
    for cond, df in pts.groupby("condition", sort=False):
        outside = df[df["in_region"] == 0]
        out[cond] = {"strategy": str(df["strategy"].iloc[0]),
                     "obstacle_displacement_mm": float(np.nanmax(df["obstacle_shift_mm"])),
                     "max_contact_n": float(np.nanmax(df["contact_n"])),
                     "max_penetration_mm": float(np.nanmax(df["penetration_mm"])),
                     "rmse_outside_region_mm": _rmse(outside, "", "_ref"), "rmse_mm": _rmse(df, "", "_ref")}
    return {"conditions": out}
