"""`softcli calibrate`: the runs of a calibration, in order, and what they come to.

bending run (the calibration kind, with its loaded stage when the experiment has one) -> E(p)
identified from its points (analysis.calibration) -> stiffness_scale and axial_stiffness_scale
from the loaded stage given E(p), then E(p) again given them, until both settle (absolute
stiffness; said plainly when there is no load source) -> tracking with the nominal model ("before") -> dE refined on `refine_path` (tracking runs on a
grid, then a bounded 1-D search) -> tracking with the calibrated model ("after") on the
refinement and validation paths -> noise floor -> calibrated robot config written.

This is orchestration (it runs experiments through the run engine); the numbers come from the
pure functions of softcli.analysis.calibration applied to what the runs recorded.
"""
from __future__ import annotations

import copy
import datetime as _dt
import json
import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from .. import defaults
from ..analysis.calibration import (identify_modulus, identify_stiffness_scale, loaded_rows, modulus_dict, noise_floor,
                                    robot_with_modulus, robot_with_scales)
from ..config import ConfigError, load_robot_config
from ..errors import HardwareError, InfeasibleError, InputError
from ..serialize import plain, write_atomic
from .runner import report_subscriber, run_experiment
from .runtypes import status
from .spec import experiment_from_dict, load_experiment

__all__ = ["calibrate", "TrackingRunner", "Tracked", "refine_offset", "verdict_warnings", "write_robot_yaml"]

log = logging.getLogger(__name__)


def write_robot_yaml(path: Path, data: dict, comment) -> None:
    """A robot config YAML headed by a comment (what wrote it: one line, or a list of lines),
    replaced atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [comment] if isinstance(comment, str) else list(comment)
    head = "".join(f"# {ln}\n" for ln in lines)
    write_atomic(path, head + yaml.safe_dump(plain(data), sort_keys=False))


def _dump(run_dir: Path, data: dict) -> None:
    write_atomic(Path(run_dir) / "calibration.json", json.dumps(plain(data), indent=2))


class TrackingRunner:
    """Runs tracking experiments of given paths with given robot configs, under one directory.

    Every run uses the same seed (common random numbers: the RMSE as a function of dE is then
    smooth, not noisy) and the same true robot: on the simulated rig, whose true robot is
    otherwise the model's config, it is pinned to the nominal robot (unless the experiment or
    the rig config names one), so that changing the model does not change the robot.
    """

    def __init__(self, exp, base_dir: Path, true_robot_path, rig_kind, seed, rig_config=None, progress=False,
                 live: bool = False, operator: str | None = None):
        self.exp, self.dir = exp, Path(base_dir)
        self.live, self.operator = live, operator
        self.dir.mkdir(parents=True, exist_ok=True)
        self.rig_kind, self.seed, self.rig_config, self.progress = rig_kind, seed, rig_config, progress
        rig = copy.deepcopy(dict(exp.rig or {}))
        from ..rig.registry import RIGS

        entry = RIGS.get(rig_kind)  # a rig whose true robot follows the run's robot config is pinned
        follows = getattr(entry, "follows_run_robot", None)
        if follows is not None and entry.overrides and not rig.get("robot"):
            if follows(rig_config) and true_robot_path is not None:
                rig["robot"] = str(Path(true_robot_path).resolve())
        self.rig = rig
        self.runs: list[dict] = []

    def run(self, tag: str, robot_dict: dict, paths) -> dict:
        """Track `paths` (PathSpec list) with the model `robot_dict`; {path: rmse_mm, ...} + run_dir."""
        cfg_path = self.dir / f"robot.{tag}.yaml"
        write_robot_yaml(cfg_path, robot_dict, f"model used by the tracking run '{tag}' of softcli calibrate")
        d = {"kind": "tracking", "name": f"{self.exp.name}-{tag}", "seed": self.exp.seed,
             "description": f"softcli calibrate: {tag}", "rig": copy.deepcopy(self.rig),
             "paths": [p.model_dump(exclude_none=True) for p in paths]}
        texp = experiment_from_dict(d, f"calibrate tracking '{tag}'")
        log.info("calibrate: tracking run %s (%s)", tag, ", ".join(p.name for p in paths))
        res = run_experiment(texp, None, robot_cfg_path=str(cfg_path), rig_kind=self.rig_kind, out=str(self.dir),
                             seed=self.seed, progress=self.progress, report=False, rig_config=self.rig_config,
                             allow_unreachable=True,  # its paths were checked by the bending run
                             live=self.live, operator=self.operator)
        if res["status"] != "complete":
            if res.get("exit_code") == 4:
                raise HardwareError(f"tracking run {tag} ({res['run_dir']}): {res['summary'].get('reason')}")
            raise KeyboardInterrupt
        conds = res["summary"].get("conditions", {})
        out = {"tag": tag, "run_dir": res["run_dir"], "average_samples": int(texp.average_samples),
               "rmse_mm": {k: float(v["rmse_mm"]) for k, v in conds.items()},
               "model_rmse_mm": {k: float(v["model_rmse_mm"]) for k, v in conds.items()},
               "unreachable_points": {k: int(v["unreachable_points"]) for k, v in conds.items()}}
        self.runs.append(out)
        return out


def refine_offset(exp, model_dict: dict, tracker: TrackingRunner, grid=None, evaluations: int = 6,
                  xatol_kpa: float = 0.5) -> dict:
    """The seed's dE refinement on `exp.refine_path`: the grid, then bounded Brent around its best.

    model_dict: the robot config (dict) whose modulus is the identified law (its delta_kpa is
    replaced by each candidate). Returns {"grid": [{delta_kpa, rmse_mm, run_dir}], "search":
    [...], "best_delta_kpa", "best_rmse_mm", "warnings"}.
    """
    from scipy.optimize import minimize_scalar

    if exp.refine_path is None:
        raise InputError("refine_path: the experiment has no refinement path")
    grid = sorted({float(g) for g in (exp.refine_delta_kpa if grid is None else grid)}, reverse=True)
    if not grid:
        grid = [0.0]
    warnings: list[str] = []
    seen: dict[float, dict] = {}
    name = exp.refine_path.name

    def rmse_at(dE: float) -> float:
        dE = round(float(dE), 3)
        if dE in seen:
            return seen[dE]["rmse_mm"]
        mod = dict(model_dict["modulus"], delta_kpa=dE)
        try:
            robot = robot_with_modulus(model_dict, mod)
        except ConfigError:
            seen[dE] = {"delta_kpa": dE, "rmse_mm": float("inf"), "run_dir": None}
            warnings.append(f"dE = {dE:g} kPa makes E(p) non-positive in range: not tried")
            return float("inf")
        r = tracker.run(f"refine-dE{dE:+g}", robot, [exp.refine_path])
        seen[dE] = {"delta_kpa": dE, "rmse_mm": r["rmse_mm"][name], "run_dir": r["run_dir"],
                    "unreachable_points": r["unreachable_points"][name]}
        return seen[dE]["rmse_mm"]

    grid_rows = []
    for g in grid:
        rmse_at(g)
        grid_rows.append(dict(seen[round(g, 3)]))
    k = int(np.argmin([r["rmse_mm"] for r in grid_rows]))
    if not np.isfinite(grid_rows[k]["rmse_mm"]):
        raise InfeasibleError("dE refinement: no candidate of refine_delta_kpa gives a usable model")
    step = min(abs(a - b) for a, b in zip(grid, grid[1:])) if len(grid) > 1 else 15.0
    lo = grid[k + 1] if k + 1 < len(grid) else grid[k] - step
    hi = grid[k - 1] if k > 0 else grid[k] + step
    n_before = len(seen)
    if evaluations > 0:
        minimize_scalar(rmse_at, bounds=(lo, hi), method="bounded",
                        options={"xatol": xatol_kpa, "maxiter": int(evaluations)})
    # The regulator's resolution makes RMSE(dE) jitter by a few 0.01 mm from one dE to the next,
    # as the commanded pressures round differently: the vertex of a parabola fitted to RMSE^2
    # over every evaluation in the bracket averages that out, where the single lowest one does not.
    best_eval = min(seen.values(), key=lambda r: r["rmse_mm"])
    pts = np.array([(v["delta_kpa"], v["rmse_mm"]) for v in seen.values()
                    if lo - 1e-9 <= v["delta_kpa"] <= hi + 1e-9 and np.isfinite(v["rmse_mm"])])
    vertex = None
    if len(pts) >= 4:
        c2, c1, c0 = np.polyfit(pts[:, 0], pts[:, 1] ** 2, 2)
        if c2 > 0 and lo <= -c1 / (2 * c2) <= hi:
            vertex = float(round(-c1 / (2 * c2), 2))
            rmse_at(vertex)
    best = seen[round(vertex, 3)] if vertex is not None else best_eval
    search = [dict(v) for d, v in seen.items() if d not in {round(g, 3) for g in grid}]
    if k in (0, len(grid) - 1) and len(grid) > 1 and abs(best["delta_kpa"] - (lo if k == len(grid) - 1 else hi)) < 2 * xatol_kpa:
        warnings.append(f"the best dE ({best['delta_kpa']:g} kPa) lies at the edge of the search: widen "
                        "refine_delta_kpa")
    return {"path": name, "grid": grid_rows, "search": search, "evaluations": len(seen) - n_before + len(grid_rows),
            "best_delta_kpa": float(best["delta_kpa"]), "best_rmse_mm": float(best["rmse_mm"]),
            "method": "parabola vertex" if vertex is not None else "lowest evaluation",
            "lowest_evaluation": {"delta_kpa": float(best_eval["delta_kpa"]), "rmse_mm": float(best_eval["rmse_mm"])},
            "bounds_kpa": [float(lo), float(hi)], "warnings": warnings}



# =============================================================================================
# the whole calibration
# =============================================================================================
def calibrate(exp, robot_cfg_path=None, rig_kind: str = "sim", out: str = "results", seed: int | None = None,
              progress: bool = False, write_config: str | None = "configs/robot.calibrated.yaml",
              rig_config=None, report: bool = False, refine_evaluations: int = 6,
              exp_path: str | None = None, record: dict | None = None, live: bool = False,
              operator: str | None = None) -> dict:
    """`softcli calibrate`: bending tests -> E(p) -> dE on the refinement path -> cross-validation.

    exp: a Calibration experiment (or the path of its YAML; exp_path names the file of an
    experiment object, for run.yaml). robot_cfg_path: the nominal robot (None: configs/robot.yaml),
    which is what "before" means. write_config: where the calibrated robot config goes (None: not
    written). rig_config: the rig YAML, as for run_experiment. refine_evaluations: tracking runs
    of the bounded 1-D dE search after the grid. Returns the calibration dict (also written as
    calibration.json in the calibration run directory, and, in short, under "calibration" in its
    summary.json) together with the runner's keys run_dir, status and summary. record: more of the
    bending run's run.yaml (the CLI's overrides and tags); live, operator: as run_experiment's, for
    every run of the calibration (each run serves its own live view).
    """
    clock = {"start": time.perf_counter()}
    exp, exp_path = _calibration_experiment(exp, exp_path)
    robot_cfg_path = defaults.robot_config(robot_cfg_path)  # ./configs first, then the packaged files
    rig_config = defaults.rig_config(rig_kind, rig_config)
    nominal = load_robot_config(robot_cfg_path)
    bending = run_experiment(exp, exp_path, robot_cfg_path=robot_cfg_path, rig_kind=rig_kind, out=out, seed=seed,
                             progress=progress, report=False, rig_config=rig_config, record=record, live=live,
                             operator=operator)
    if bending["status"] != "complete":
        return bending  # interrupted: the runner's result (with its exit code) is all there is
    run_dir = Path(bending["run_dir"])
    clock["bending"] = time.perf_counter()
    nominal_path = run_dir / "robot.nominal.yaml"
    write_robot_yaml(nominal_path, nominal.to_dict(), "the nominal robot softcli calibrate started from")
    log.info("calibrate: identifying E(p) and the absolute stiffness from %s", run_dir)
    with status(progress, "calibrate: identifying E(p)"):
        ident, ident_mod, ident_dict, absolute = _identify_with_absolute_stiffness(exp, run_dir, nominal)
    clock["identification"] = time.perf_counter()
    tracker = TrackingRunner(exp, run_dir / "tracking", nominal_path, rig_kind, seed, rig_config, progress,
                             live=live, operator=operator)
    tracked = _track_refine_validate(exp, tracker, nominal.to_dict(), ident_mod, ident_dict, refine_evaluations)
    warnings = (list(ident["warnings"]) + absolute["warnings"] + tracked.warnings
                + verdict_warnings(exp, tracked))
    written = _write_calibrated_config(write_config, run_dir, tracked, absolute)
    result = _calibration_result(run_dir, ident, tracked, tracker, warnings, written, clock, absolute)
    _dump(run_dir, result)
    result["summary"] = _write_calibration_summary(run_dir, bending["summary"], ident, tracked, warnings, written,
                                                   absolute)
    if report:
        t0 = time.perf_counter()
        with status(progress, "report: figures and report.md"):
            report_subscriber(result)
        log.info("report: %s (%.1f s)", run_dir / "report.md", time.perf_counter() - t0)
    return result


@dataclass
class Tracked:
    """What the tracking runs of a calibration gave: before, the dE refinement, after, floors."""

    final_mod: dict
    final_dict: dict
    paths: list
    before: dict | None = None
    refine: dict | None = None
    after: dict | None = None
    floors: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)

    @property
    def floor(self) -> dict | None:
        """The noise floor of the first path (the refinement path when there is one)."""
        return self.floors[self.paths[0].name] if self.after and self.paths else None

    @property
    def rmse_before(self) -> dict:
        return self.before["rmse_mm"] if self.before else {}

    @property
    def rmse_after(self) -> dict:
        return self.after["rmse_mm"] if self.after else {}

    @property
    def reduction_pct(self) -> dict:
        rb, ra = self.rmse_before, self.rmse_after
        return {k: 100.0 * (1.0 - ra[k] / rb[k]) for k in ra if rb.get(k)}


def _calibration_experiment(exp, exp_path):
    """The Calibration experiment (loaded if given as a path) and the file it came from."""
    if isinstance(exp, (str, Path)):
        exp_path = str(exp)
        exp = load_experiment(exp)
    if getattr(exp, "kind", None) != "calibration":
        raise InputError(f"calibrate: the experiment is of kind {getattr(exp, 'kind', None)!r}, expected 'calibration'")
    return exp, exp_path


def _identify(run_dir: Path, nominal, points=None, base: dict | None = None):
    """E(p) from the bending run's points: (identification, its modulus, the robot config with it).
    base: the robot config (dict) the model of the identification is (default: the nominal one;
    with the scales of the loaded stage once they are known). An identification that fails is
    recorded in calibration.json before the error goes up."""
    base = nominal.to_dict() if base is None else base
    points = pd.read_csv(run_dir / "points.csv") if points is None else points
    try:
        ident = identify_modulus(points, base)
    except InfeasibleError as e:
        _dump(run_dir, {"run_dir": str(run_dir), "status": "infeasible", "reason": str(e)})
        raise
    ident_mod = modulus_dict(ident, 0.0, nominal.modulus.pressure)
    try:
        ident_dict = robot_with_modulus(base, ident_mod)
    except ConfigError as e:  # E(p) <= 0 somewhere in range
        _dump(run_dir, {"run_dir": str(run_dir), "status": "infeasible", "identification": ident,
                        "warnings": list(ident["warnings"])})
        raise InfeasibleError(f"calibration: the identified E(p) is not a usable modulus law ({e})") from None
    # what is known so far survives an interruption of the tracking runs
    _dump(run_dir, {"run_dir": str(run_dir), "status": "identified", "identification": ident})
    return ident, ident_mod, ident_dict


SCALES = ("stiffness_scale", "axial_stiffness_scale")
ABSOLUTE_ITERATIONS = 6  # E(p) given the scales, the scales given E(p): at most this many rounds
ABSOLUTE_TOL = 2e-3  # ... until no scale moves by more than this (relative)
NOT_CALIBRATED = "absolute stiffness was not calibrated"


def _identify_with_absolute_stiffness(exp, run_dir: Path, nominal):
    """E(p), and the absolute stiffness from the loaded stage where there is one.

    The loaded deflections depend on E(p) times the scale, and the bending angles depend a little
    on the scales too (the rod's own weight sags it by 1 / stiffness_scale, the elongation under
    pressure is divided by axial_stiffness_scale and lengthens the bend): the scales are fitted
    given E(p), E(p) again given the scales, until neither moves. Returns (identification, its
    modulus, the robot config with both, the absolute-stiffness record)."""
    points = pd.read_csv(run_dir / "points.csv")
    base = nominal.to_dict()
    ident, ident_mod, ident_dict = _identify(run_dir, nominal, points, base)
    absent = _no_load_source(exp, points)
    if absent:
        return ident, ident_mod, ident_dict, {"calibrated": False, "reason": absent, "warnings": [
            f"{NOT_CALIBRATED}: {absent}; the config keeps its stiffness_scale and axial_stiffness_scale "
            f"({_scales_text(base)})"], "notes": []}
    history = []
    fitted: dict = {}
    stiff = None
    for it in range(ABSOLUTE_ITERATIONS):
        try:
            stiff = identify_stiffness_scale(points, ident_dict,
                                             reference_scales={n: _config_scale(base, n) for n in SCALES})
        except InfeasibleError as e:
            return ident, ident_mod, ident_dict, {"calibrated": False, "reason": str(e),
                                                  "warnings": [f"{NOT_CALIBRATED}: {e}"], "notes": []}
        new = {n: v["factor"] for n, v in stiff["scales"].items() if v["identified"]}
        history.append({"iteration": it + 1, **{n: v["factor"] for n, v in stiff["scales"].items()},
                        "identified": [n for n in SCALES if n in new], "a_kpa": ident["a_kpa"],
                        "e0_kpa": ident["e0_kpa"]})
        moved = max([abs(math.log(new[n] / fitted[n])) if n in fitted else math.inf for n in new] or [0.0])
        fitted = new
        if not new or moved < ABSOLUTE_TOL:
            break
        ident, ident_mod, ident_dict = _identify(run_dir, nominal, points, robot_with_scales(base, fitted))
    scales = stiff["scales"]
    ok = scales["stiffness_scale"]["identified"]
    if not ok:  # nothing absolute is written without stiffness_scale (E(p) back to the nominal scales)
        fitted = {}
        if len(history) > 1:
            ident, ident_mod, ident_dict = _identify(run_dir, nominal, points, base)
    # the config carries exactly the scales reported (the last fit's), the others as the nominal had them
    ident_dict = robot_with_modulus(robot_with_scales(base, {n: float(f"{v:.6g}") for n, v in fitted.items()}),
                                    ident_mod)
    ax = scales["axial_stiffness_scale"]
    notes = list(stiff["notes"])
    if ok:
        parts = [f"stiffness_scale = {_pm(scales['stiffness_scale'])}"]
        parts.append(f"axial_stiffness_scale = {_pm(ax)}" if ax["identified"] else
                     f"axial_stiffness_scale not identified ({ax['why']}), kept at {_config_scale(base, SCALES[1]):g}")
        notes.append("absolute stiffness from the loaded stage (1 sigma, given E(p)): " + "; ".join(parts)
                     + f"; {len(history)} round(s) of E(p) and scales")
    warnings = list(stiff["warnings"])
    if not ok:
        warnings.append(f"{NOT_CALIBRATED}: {scales['stiffness_scale']['why']}")
    return ident, ident_mod, ident_dict, {
        "calibrated": bool(ok), "reason": None if ok else scales["stiffness_scale"]["why"],
        "scales": scales, "prior": stiff["prior"], "fit": stiff["fit"], "per_condition": stiff["per_condition"],
        "iterations": history, "warnings": warnings, "notes": notes,
        "effects": {n: {"factor": float(f"{v['factor']:.5g}")} for n, v in scales.items() if v["identified"]}}


def _no_load_source(exp, points) -> str | None:
    """Why the run has no loads to identify absolute stiffness from (None: it has them)."""
    if getattr(exp, "loaded", None) is None:
        return "the experiment has no loaded stage (`loaded:`: known weights at the tip at a few poses)"
    if "test" in points.columns:
        stage = points[points["test"].astype(str) == "loaded"]
        if len(stage) and not len(loaded_rows(points)):
            notes = [str(n) for n in stage.get("note", pd.Series(dtype=str)).dropna().unique() if str(n)]
            return notes[0] if notes else "no loaded-stage row has a load source"
    if not len(loaded_rows(points)):
        return "the loaded stage recorded nothing"
    return None


def _config_scale(d: dict, name: str) -> float:
    return float(((d.get("effects") or {}).get(name) or {}).get("factor", 1.0))


def _pm(v: dict) -> str:
    return f"{v['factor']:.4g} +/- {v['sigma']:.2g}" if v.get("sigma") is not None else f"{v['factor']:.4g}"


def _scales_text(d: dict) -> str:
    return ", ".join(f"{n} {_config_scale(d, n):g}" for n in SCALES)


def _track_refine_validate(exp, tracker, nominal_dict, ident_mod, ident_dict, refine_evaluations) -> Tracked:
    """Tracking before (nominal model), the dE refinement, tracking after (calibrated model)."""
    paths = ([exp.refine_path] if exp.refine_path is not None else []) + list(exp.validate_paths)
    out = Tracked(final_mod=ident_mod, final_dict={}, paths=paths)
    if paths:
        out.before = tracker.run("before", nominal_dict, paths)
    if exp.refine_path is not None:
        out.refine = refine_offset(exp, ident_dict, tracker, evaluations=refine_evaluations)
        out.warnings += out.refine["warnings"]
        out.final_mod = dict(ident_mod, delta_kpa=out.refine["best_delta_kpa"])
    else:
        out.warnings.append("the experiment has no refine_path: dE is not refined (0)")
    out.final_dict = robot_with_modulus(ident_dict, out.final_mod)  # with the scales of the loaded stage
    if paths:
        out.after = tracker.run("after", out.final_dict, paths)
        out.floors = {pth.name: noise_floor(out.after["run_dir"], pth.name, out.final_dict,
                                            out.after["average_samples"]) for pth in paths}
    return out


def verdict_warnings(exp, tracked: Tracked) -> list[str]:
    """What the after-runs say about the calibrated model: above the noise floor, not generalising
    to a validation path, or worse than before."""
    warnings: list[str] = []
    rb, ra, floor, floors = tracked.rmse_before, tracked.rmse_after, tracked.floor, tracked.floors
    if not (tracked.after and exp.refine_path is not None):
        return warnings
    name = exp.refine_path.name
    if floor and ra[name] - floor["total_mm"] > 0.5:
        warnings.append(f"after calibration the {name} RMSE ({ra[name]:.2f} mm) stays "
                        f"{ra[name] - floor['total_mm']:.2f} mm above the noise floor ({floor['total_mm']:.2f} mm): "
                        "something besides E(p) is missing from the model (try softcli diagnose)")
    for k in ra:
        # at the noise floor the paths differ by their own floors (how the resolution rounds
        # their pressures): only an excess over the path's own floor is the model's
        excess = ra[k] - floors[k]["total_mm"]
        if k != name and ra[name] > 0 and ra[k] / ra[name] - 1.0 > 0.2 and excess > 0.5:
            warnings.append(f"cross-validation: the {k} RMSE after calibration ({ra[k]:.2f} mm) is "
                            f"{100 * (ra[k] / ra[name] - 1):+.0f} % above the {name}'s ({ra[name]:.2f} mm) and "
                            f"{excess:.2f} mm above its noise floor: the calibrated model does not generalise "
                            "to that path")
    for k in ra:  # any path the calibrated model tracks worse than the nominal one is said
        if k in rb and ra[k] > rb[k]:
            warnings.append(f"the {k} RMSE is worse after calibration ({rb[k]:.2f} -> {ra[k]:.2f} mm, "
                            f"{100 * (ra[k] / rb[k] - 1):+.1f} %)" if rb[k] > 0 else
                            f"the {k} RMSE is worse after calibration ({rb[k]:.2f} -> {ra[k]:.2f} mm)")
    return warnings


def _write_calibrated_config(write_config, run_dir: Path, tracked: Tracked, absolute: dict | None = None) -> str | None:
    if not write_config:
        return None
    m = tracked.final_mod
    e_txt = (f"E(p) = {m['a_kpa']:.4g} + {m['b_kpa']:.4g} tanh({m['c']:.4g} - "
             f"{m['d_per_bar']:.4g} p) {m['delta_kpa']:+.4g} kPa")
    when = _dt.datetime.now().isoformat(timespec="seconds")
    lines = [f"written by softcli calibrate ({run_dir}, {when}): {e_txt}"]
    if absolute is not None and absolute.get("calibrated"):
        for n, v in absolute["scales"].items():
            lines.append(f"  {n}: factor = {_pm(v)} (1 sigma, from the loaded stage given E(p))" if v["identified"]
                         else f"  {n}: not identified ({v['why']}): not written")
    elif absolute is not None:
        lines.append(f"  {NOT_CALIBRATED}: {absolute['reason']}")
    write_robot_yaml(Path(write_config), tracked.final_dict, lines)
    return str(write_config)


def _calibration_result(run_dir, ident, tracked: Tracked, tracker, warnings, written, clock, absolute=None) -> dict:
    """calibration.json: the law, its uncertainty, the runs and their RMSEs, the timings."""
    before, after, floor = tracked.before, tracked.after, tracked.floor
    end = time.perf_counter()
    t_bend = clock["bending"] - clock["start"]
    t_ident = clock["identification"] - clock["bending"]
    result = {
        "run_dir": str(run_dir), "status": "complete",
        "modulus": tracked.final_mod,
        "uncertainty": dict(ident["uncertainty"]),
        "delta_resolution_kpa": 0.5 if tracked.refine else None,
        "identified": {k: ident[k] for k in ("a_kpa", "b_kpa", "c", "d_per_bar", "e0_kpa", "e_min_kpa",
                                             "band_max_kpa", "fit", "covariance", "curve", "notes")},
        "steps": ident["steps"],
        "refine": tracked.refine,
        "rmse_before_mm": tracked.rmse_before, "rmse_after_mm": tracked.rmse_after,
        "reduction_pct": tracked.reduction_pct,
        "model_rmse_after_mm": after["model_rmse_mm"] if after else {},
        "unreachable_before": before["unreachable_points"] if before else {},
        "noise_floor_mm": floor,
        "noise_floor_by_path_mm": {k: v["total_mm"] for k, v in tracked.floors.items()},
        "absolute_stiffness": {k: v for k, v in (absolute or {}).items() if k not in ("warnings", "notes")},
        "effects": (tracked.final_dict.get("effects") or {}),
        "warnings": warnings, "notes": list(ident["notes"]) + list((absolute or {}).get("notes", [])),
        "runs": {"bending": str(run_dir), "tracking": [r["run_dir"] for r in tracker.runs],
                 "before": before["run_dir"] if before else None, "after": after["run_dir"] if after else None},
        "config_written": written,
        "timing_s": {"bending": t_bend, "identification": t_ident, "total": end - clock["start"],
                     "tracking": end - clock["start"] - t_bend - t_ident},
    }
    return plain(result)


def _write_calibration_summary(run_dir: Path, summary: dict, ident, tracked: Tracked, warnings, written,
                               absolute=None) -> dict:
    """The bending run's summary.json plus the calibration in short and the shape the report's
    E(p) figure reads (per-step E* and the final law)."""
    m, floor = tracked.final_mod, tracked.floor
    summary = dict(summary)
    summary["calibration"] = plain({
        **{k: m[k] for k in ("a_kpa", "b_kpa", "c", "d_per_bar", "delta_kpa")},
        "uncertainty": dict(ident["uncertainty"]),
        "fit_rms_kpa": ident["fit"]["rms_kpa"],
        "rmse_before_mm": tracked.rmse_before, "rmse_after_mm": tracked.rmse_after,
        "reduction_pct": tracked.reduction_pct,
        "noise_floor_mm": floor["total_mm"] if floor else None,
        "absolute_stiffness": _absolute_summary(absolute),
        "warnings": len(warnings), "config_written": written})
    summary["identification"] = plain({
        "points": [{k: r[k] for k in ("condition", "test", "pressure_bar", "e_kpa")}
                   for r in ident["steps"] if r["used"]],
        "fit": {k: m[k] for k in ("a_kpa", "b_kpa", "c", "d_per_bar", "delta_kpa")}})
    write_atomic(run_dir / "summary.json", json.dumps(plain(summary), indent=2))
    return summary


def _absolute_summary(absolute: dict | None) -> dict:
    """summary.json's short account of absolute stiffness: each scale with its 1 sigma, or why not."""
    if not absolute:
        return {"calibrated": False, "reason": "not attempted"}
    if not absolute.get("scales"):
        return {"calibrated": False, "reason": f"{NOT_CALIBRATED}: {absolute.get('reason')}"}
    out = {"calibrated": bool(absolute["calibrated"])}
    for n, v in absolute["scales"].items():
        out[n] = {"factor": v["factor"], "sigma": v["sigma"], "identified": v["identified"],
                  "written": bool(v["identified"] and absolute["calibrated"]), "why_not": v.get("why")}
    if not absolute["calibrated"]:
        out["reason"] = f"{NOT_CALIBRATED}: {absolute.get('reason')}"
    return out
