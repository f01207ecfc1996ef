"""Know before you run: what an experiment will ask of the robot, checked before anything moves.

- check_actuated: a robot without pressure groups has nothing an experiment can drive;
- check_rig_groups: the rig drives as many groups as the robot config has;
- reachability: inverse statics for every waypoint of every path of the experiment (the
  configured robot, no load), with the unreachable ones named;
- refuse_all_unreachable: an experiment none of whose waypoints the robot can reach is refused
  (exit 3) before a run directory is made, unless the user asks for it (`--allow-unreachable`);
- warm_up: the solves a run's loop makes (forward with compliance, inverse with a metric and a tip
  force, as the compliance controller calls them) done once, so numba's kernels are compiled or
  loaded from its cache before the first pressure is commanded, never while the robot is
  pressurised (on a serial rig the Teensy's watchdog would go unfed); compiling is said on stderr;
- estimate_s: how long the conditions take on the rig (the kind's estimate; the simulated rig
  runs faster than this unless --realtime).
"""
from __future__ import annotations

import numpy as np

from ..errors import InfeasibleError, InputError, note
from .kinds import get_kind
from .paths import make_path
from .spec import path_specs

__all__ = ["check_actuated", "check_rig_groups", "reachability", "refuse_all_unreachable", "estimate_s",
           "describe_duration", "warm_up", "kernel_signatures"]



def check_actuated(model, robot_path=None) -> None:
    if model.n_groups == 0:
        where = f"{robot_path}: " if robot_path else ""
        raise InputError(f"{where}chambers.groups = []: the robot has no pressure groups, so an experiment has "
                         "nothing to drive (fk and ik still work for it)")


def check_rig_groups(rig, model, robot_path=None) -> None:
    """The rig's pressure channels against the robot's groups, before the rig is opened."""
    n = getattr(rig, "n_groups", None)
    if n is None or n == model.n_groups:
        return
    own = getattr(getattr(rig, "cfg", None), "robot", None)
    robot = f"the robot config {robot_path}" if robot_path else "the robot config"
    hint = (f"the rig config names its own true robot ({own}): give it one with {model.n_groups} groups, or set its "
            "robot: null so the simulated rig uses the --config robot" if own else
            f"give a rig config with {model.n_groups} pressure channels")
    raise InputError(f"the rig has {n} pressure groups but {robot} has {model.n_groups}: {hint}")


def reachability(exp, model, stop_at_first_reachable: bool = False) -> list[dict]:
    """Per path of the experiment: {"path", "points", "unreachable" (indices), "worst_mm" (largest
    distance from a waypoint to the nearest admissible tip)}. Inverse statics with warm starts
    along each path, as a run solves them; the model's warm starts are reset afterwards."""
    out = []
    try:
        for spec in path_specs(exp):
            pts = make_path(spec.args())
            model.reset()
            bad, worst = [], 0.0
            with np.errstate(all="ignore"):
                for i, q in enumerate(pts):
                    r = model.inverse(q)
                    if r.converged:
                        if stop_at_first_reachable:
                            return out + [{"path": spec.name, "points": len(pts), "unreachable": bad, "worst_mm": worst,
                                           "stopped_at": i}]
                    else:
                        bad.append(i)
                        if np.isfinite(r.error_m):
                            worst = max(worst, float(r.error_m) * 1e3)
            out.append({"path": spec.name, "points": len(pts), "unreachable": bad, "worst_mm": worst})
    finally:
        model.reset()
    return out


def refuse_all_unreachable(exp, model) -> None:
    """InfeasibleError (exit 3) when the experiment has waypoints and the robot reaches none."""
    rows = reachability(exp, model, stop_at_first_reachable=True)
    if not rows or any(len(r["unreachable"]) < r["points"] for r in rows):
        return
    total = sum(r["points"] for r in rows)
    names = ", ".join(r["path"] for r in rows)
    raise InfeasibleError(f"none of the {total} waypoints ({names}) is reachable by this robot (the nearest misses by "
                          f"up to {max(r['worst_mm'] for r in rows):.1f} mm): check the robot config and the paths "
                          "(`softcli run FILE --dry-run` lists them), or give --allow-unreachable to run anyway")


def kernel_signatures() -> dict:
    """{kernel name: number of compiled (or cache-loaded) signatures} of softcli's numba kernels."""
    from ..core import kernels

    out = {}
    for name in dir(kernels):
        sigs = getattr(getattr(kernels, name), "signatures", None)
        if isinstance(sigs, list):
            out[name] = len(sigs)
    return out


def _cached(*names) -> bool:
    """Whether numba's on-disk cache has an index for each named kernel (False: it will compile)."""
    import os

    from ..core import kernels

    for name in names:
        try:
            if not os.path.exists(getattr(kernels, name)._cache._cache_file._index_path):
                return False
        except AttributeError:  # another numba: say nothing beforehand, the after-the-fact line still comes
            continue
    return True


def _cache_misses() -> int:
    from ..core import kernels

    n = 0
    for name in dir(kernels):
        stats = getattr(getattr(kernels, name), "stats", None)
        misses = getattr(stats, "cache_misses", None)
        if misses:
            n += sum(misses.values())
    return n


def warm_up(model, exp=None) -> dict:
    """The solves the run's loop will make, once, before the rig opens: forward with a tip force and
    the exact compliance (and with node forces and the centreline, as the simulated rig's contact
    does), inverse with a tip force and a stiffness metric, and a plain inverse (tracking).
    Returns {"seconds", "compiled"}; says on stderr when numba compiles (an empty kernel cache).
    The model's warm starts are reset afterwards, so the run starts exactly as it would have."""
    import time

    def say(msg):
        note(msg, "softcli.preflight")

    t0 = time.perf_counter()
    misses0 = _cache_misses()
    if not _cached("forward", "inverse"):
        say("compiling the solver kernels before the rig opens (once after an install or upgrade; up to a minute)")
    try:
        n = model.n_groups
        pmax = float(getattr(model, "pressure_max_bar", 1.0) or 1.0)
        P = [0.25 * pmax] + [0.0] * (n - 1) if n else []
        F = np.array([0.0, 0.0, -0.01])
        with np.errstate(all="ignore"):
            fr = model.forward(P, tip_force=F, compliance=True)
            model.forward(P, tip_force=F, compliance=True, centreline=True,
                          node_forces=np.zeros((model.steps + 1, 3)))
            if n:
                target = np.asarray(fr.tip, dtype=float)
                model.inverse(target, tip_force=F, metric=np.eye(3))
                model.inverse(target)
    finally:
        model.reset()
    seconds = time.perf_counter() - t0
    compiled = _cache_misses() > misses0
    if compiled:
        say(f"compiled the solver kernels in {seconds:.0f} s (cached for later runs)")
    return {"seconds": seconds, "compiled": compiled}


def estimate_s(exp, conditions) -> float:
    """Seconds of rig time the conditions take (the kind's estimate)."""
    return float(get_kind(exp.kind).estimate_s(exp, conditions))


def describe_duration(seconds: float) -> str:
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


def dry_run(exp, exp_path=None, robot_cfg_path=None, rig_kind: str = "sim", rig_config=None) -> dict:
    """Everything `softcli run FILE --dry-run` checks, nothing moved and no directory made: the
    experiment built against the configured robot, the rig config loaded and matched to it, the
    reachability of every waypoint and the expected rig time."""
    from .. import defaults
    from ..config import load_robot_config
    from ..model import RobotModel
    from ..rig.registry import make_rig
    from . import plans

    robot_path = defaults.robot_config(robot_cfg_path)
    robot_cfg = load_robot_config(robot_path)
    model = RobotModel(robot_cfg)
    check_actuated(model, robot_path)
    conditions = plans.build(exp, model)
    rig_path = defaults.rig_config(rig_kind, rig_config)
    rig = make_rig(rig_kind, exp.rig, exp.seed, False, rig_path, robot_cfg=robot_cfg)
    check_rig_groups(rig, model, robot_path)
    plans.kind_of(exp.kind).check_rig(rig)  # a capability the kind's plans need (ScriptedLoads), as a run checks
    paths = reachability(exp, model)
    unreachable = sum(len(p["unreachable"]) for p in paths)
    waypoints = sum(p["points"] for p in paths)
    seconds = estimate_s(exp, conditions)
    return {"experiment_file": None if exp_path is None else str(exp_path), "kind": exp.kind, "name": exp.name,
            "robot_file": None if robot_path is None else str(robot_path), "groups": model.n_groups,
            "rig": rig_kind, "rig_file": None if rig_path is None else str(rig_path),
            "conditions": [{"id": c.id, "label": c.label, "points": c.points} for c in conditions],
            "points": sum(c.points for c in conditions), "estimated_duration_s": seconds,
            "paths": paths, "waypoints": waypoints, "unreachable_points": unreachable,
            "all_unreachable": bool(waypoints) and unreachable == waypoints}
