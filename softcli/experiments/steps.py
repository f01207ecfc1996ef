"""The steps plans are made of: dwell and log, follow waypoints under the compliance controller, columns.

Shared by the experiment kinds (experiments/kinds/); each takes the Context a plan gets and never
touches a device or a file any other way.
"""
from __future__ import annotations

import numpy as np

from ..control import AdaptiveSettings, ComplianceController, Supervisor, SupervisorSettings, check_gains, natural_stiffness
from ..errors import InputError

__all__ = ["AXES", "check_pressures", "check_gains_at", "dwell", "mean_quaternion", "xyz_columns",
           "pressure_columns", "reached_pressures", "make_controller", "start_controller", "track_with_controller", "rmse_mm_between"]

AXES = "xyz"
PRELOAD_S = 0.5  # adaptive law, holding and avoidance paths under a load: unloaded settle before it


def check_pressures(model, p, where):
    try:
        model.pressures_pa(p)
    except InputError as e:
        raise InputError(f"{where}: {e}") from None


def check_gains_at(model, pressures, K, where, exp=None):
    """Refuse gains for which K_nat + K_d is not positive definite on the controller's model; with
    the experiment's `gain_check: measured` (adaptive law only), on the stiffest robot the adaptive
    law's bounds allow: the law checks the robot's measured K_nat at run time (exit 3 if refused)."""
    fr = model.forward(pressures, compliance=True, warm=False)
    K_nat = natural_stiffness(fr.compliance)
    if getattr(exp, "gain_check", "model") == "measured":
        if exp.law != "adaptive":
            raise InputError(f"gain_check = measured: only law adaptive measures the robot's stiffness "
                             f"(law = {exp.law}); use gain_check: model")
        K_nat = K_nat / AdaptiveSettings().compliance_ratio_min
    check_gains(K_nat, np.diag(K), where)


def dwell(ctx, seconds, cond_id, point, p_cmd, n_avg, ref=None, K=None, force=None, ctl=None, extra=None,
          known_load=True):
    """Hold for `seconds` (open loop, or closing the loop with `ctl` at the control rate),
    logging every tracker sample; returns (mean position of the last n_avg valid samples, samples).

    `force` [N] (or force(t, position)) is the tip load the plan applies: logged, and handed to the
    controller each tick as a known load unless known_load is False (a scripted finger, contact);
    None: no known load. The controller's supervisor, if it has one, checks every tick and raises
    ControllerDiverged (the run engine vents and keeps the data: every sample up to it is logged)."""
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
                if hasattr(ctl, "observe_load"):
                    ctl.observe_load(f, known_load)
                p_cmd = ctl.step(s.position, s.pressures_bar, s.t)
            rig.set_pressures(p_cmd)
            sup = getattr(ctl, "supervisor", None)
            if new and sup is not None and s.valid:
                sup.check(s.t, s.position, ctl, f", condition {cond_id}, point {point}")
            rig.wait(dt)
    valid = [x for x in got if x.valid][-n_avg:]
    mean = np.mean([x.position for x in valid], axis=0) if valid else np.full(3, np.nan)
    return mean, valid


def reached_pressures(samples, p_cmd) -> np.ndarray:
    """The mean pressures [bar] the regulators reported over `samples`; the command where none did."""
    readings = [np.asarray(s.pressures_bar, float) for s in samples if s.pressures_bar is not None]
    if readings:
        p = np.mean(readings, axis=0)
        if p.shape == np.shape(p_cmd) and np.all(np.isfinite(p)):
            return np.clip(p, 0.0, None)
    return np.asarray(p_cmd, float)


def mean_quaternion(samples):
    q = np.array([s.quaternion for s in samples])
    q = q * np.sign(q @ q[0])[:, None]
    m = q.mean(axis=0)
    return m / np.linalg.norm(m)


def xyz_columns(prefix, v):
    return {f"x{prefix}": v[0], f"y{prefix}": v[1], f"z{prefix}": v[2]}


def pressure_columns(p, suffix="_cmd"):
    return {f"p{i + 1}{suffix}": x for i, x in enumerate(p)}


def make_controller(ctx):
    """The experiment's compliance controller (its law, filter, reach rule) with its supervisor."""
    exp = ctx.exp
    ctl = ComplianceController(ctx.model, law=exp.law, filter_tau_s=exp.filter_tau_s,
                               allow_unreachable=getattr(exp, "allow_unreachable", False),
                               gain_check=getattr(exp, "gain_check", "model"))
    spec = getattr(exp, "supervisor", None)
    settings = SupervisorSettings(**spec.model_dump()) if spec is not None else SupervisorSettings()
    if settings.enabled:
        ctl.supervisor = Supervisor(settings, ctx.model.pressure_max_bar)
    return ctl


def start_controller(ctx, p_ref, K, where=""):
    ctl = make_controller(ctx)
    P = ctl.set_reference(p_ref, K, where)
    return ctl, P


def track_with_controller(ctx, cond, pts, schedule, load, region=None, extra_fn=None):
    """Follow waypoints with the compliance controller; one points.csv row per waypoint."""
    exp, rig, model = ctx.exp, ctx.rig, ctx.model
    model.reset()
    ctl = make_controller(ctx)
    force = None if load is None else (lambda t, p: load.force(p, t, model.gravity_m_s2))
    # the adaptive law learns the robot's compliance from a change of the known load: it starts
    # at the first waypoint unloaded, then the load is applied there (logged as point 0, force 0
    # then the load) and held while the law probes it; the points start after that
    probe = (exp.law == "adaptive" and load is not None and np.any(load.force(np.asarray(pts[0], float), 0.0, model.gravity_m_s2)))
    rig.set_load(None if probe else load)
    for i, q in enumerate(pts):
        K = schedule.at(i)
        P = ctl.set_reference(q, np.diag(K), f" at waypoint {i}")
        if i == 0:
            rig.set_pressures(P)
        if i == 0 and probe:
            dwell(ctx, PRELOAD_S, cond.id, i, P, 1, ref=q, K=K, force=np.zeros(3), ctl=ctl)
            rig.set_load(load)
            dwell(ctx, ctl.adapt.probe_s + PRELOAD_S, cond.id, i, P, 1, ref=q, K=K, force=force, ctl=ctl)
            P = ctl.P_cmd
        mean, _ = dwell(ctx, exp.dwell_s, cond.id, i, P, exp.average_samples, ref=q, K=K, force=force, ctl=ctl)
        row = {"condition": cond.id, "point": i, **xyz_columns("_ref", q), **xyz_columns("", mean),
               "kx": K[0, 0], "ky": K[1, 1], "kz": K[2, 2], "error_mm": np.linalg.norm(mean - q) * 1e3, **pressure_columns(ctl.P_cmd),
               "in_region": int(region is not None and bool(region[i]))}
        if extra_fn:
            row.update(extra_fn())
        ctx.points.write(row)
        ctx.progress.advance_point()
    rig.set_load(None)


def rmse_mm_between(df, a, b):
    d = df[[f"x{a}", f"y{a}", f"z{a}"]].to_numpy() - df[[f"x{b}", f"y{b}", f"z{b}"]].to_numpy()
    d = d[np.all(np.isfinite(d), axis=1)]
    return float(np.sqrt((d**2).sum(axis=1).mean()) * 1e3) if len(d) else float("nan")

