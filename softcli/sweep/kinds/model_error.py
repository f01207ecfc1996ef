"""`task: model-error`: the compliance laws on true robots that differ from the controller's model.

    task: model-error
    name: model-error
    model: null                        # the controller's robot config (null: configs/robot.yaml)
    cells:                             # the true robots: name -> a rig-sim config (effects, robot)
      exact: ../../configs/model-error/exact.yaml
      stiffness-x3.3: ../../configs/model-error/stiffness-x3.3.yaml
    baseline: exact                    # the cell whose true robot is the model
    protocols:                         # at most one file per role (stiffness, hold, track)
      stiffness: model-error/stiffness.yaml
      hold: model-error/hold.yaml
      track: model-error/track.yaml
    laws: [seed, observer]             # any law the experiment files accept (one value adds one)
    softening_fractions: [0.5]         # softening gains: these fractions of the TRUE robot's smallest
    runaway_mm: 20                     # a tip this far from where the commanded spring puts it ran away
    oracle: false                      # true: add the oracle runs (below)

One task per cell x protocol x law, on the simulated rig whose `rig:` is the cell's config; its
run directories are kept in runs/<task>/. Everything a row calls "commanded" is computed from the
TRUE robot (the cell's rig robot with its static effects), never from the controller's model:

- stiffness: each configuration's gains plus, per fraction f, k = f * k_min,true (k_min,true =
  -1 / C_true[a, a], the infimum of the gains for which K_nat,true + K_d stays positive definite,
  at the reference the controller holds). Loads are scaled up by C_model / C_true along the axis
  where the true robot is stiffer (it then deflects as far as the model would). A listed gain at
  or below k_min,true is recorded as
  `inadmissible` and not run. Each gain is its own run, so a gain the controller's model refuses
  is recorded as `refused` and the others go on. Row: the achieved compliance along the loaded
  axis (softcli stiffness-test's pooled slope), the commanded one, [(K_nat,true + K_d)^-1]_aa at the
  pose held (the mean unloaded tip) and `stiffness_ratio` = achieved / commanded stiffness.
- hold: one row per load: `hold_rmse_mm` (softcli hold's RMSE, tip against the reference), the
  RMSE against where the commanded spring puts the tip, ref + (K_nat,true + K_d)^-1 F, and the
  RMSE a perfect spring would have (`ideal_rmse_mm`); whether the pressures can hold that spring
  at all (`spring_reach_miss_mm`: the true robot's IK miss at the spring's pose under the load,
  the largest over the waypoints, with that waypoint's pressures).
- track: `track_rmse_mm` over the laps after the first (the path must be a helix of >= 2 turns
  with `points_per_turn`), the first lap's, and the largest error.

A run `runaway` when any steady-state tip is more than `runaway_mm` from where the commanded
spring puts it, or when it did not complete; `supervisor_stop` when it ended with a reason that
starts "controller diverged".

`oracle: true` adds one run per cell x {hold, track} x law (rows with model = "oracle"; the others
have model = "given") on the same true robot with the controller's model made exact: the cell's
robot file (its `robot:`, else `model`) with the cell's hidden effects in its `effects:`, which a
robot config's model holds for the static effects of softcli.effects. A cell whose model is exact
already (no effects, no robot of its own) is its own oracle; a cell with an effect no model holds
(a time or sensor effect: actuation_lag) has none, and the oracle reading takes the baseline
cell's run there.

The summary gives, per cell and law, the holding and tracking RMSEs' ratios under both readings
of issue 20's "a run whose model is exact": `ratio` over the baseline cell's run with the same law
(a different true robot), `oracle_ratio` over the oracle reading's run (the same true robot); the
acceptance (stiffness within 15 %, holding RMSE at most 1.2x, tracking at most 1.5x, no runaways)
is counted under both, `acceptance.reading` naming the one docs/model-error.md argues for. `publish(results_dir, json_path, png_path)` writes the
committed results file and the figure of docs/model-error.md; `markdown_tables(summary)` its tables.
"""
from __future__ import annotations

import copy
import io
import json
import math
import re
import tarfile
import tempfile
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field

from .. import adapters
from ..spec import SweepModel, validate
from . import Plan, Task, TaskOutput

__all__ = ["ModelErrorSweep", "ROLES", "load", "run", "summary", "figures", "true_stiffness",
           "smallest_gain", "markdown_tables", "publish", "draw"]

UNIT = "runs"
ROLES = {"stiffness": "stiffness", "hold": "holding", "track": "holding"}  # role -> experiment kind
ORDER = ("stiffness", "hold", "track")
G_ACC = 9.81          # m/s^2 (softcli.units): m grams weigh m * G_ACC * 1e-3 N, so C [m/N] * G_ACC = mm/g
NAME = r"^[A-Za-z0-9_.+-]+$"
STIFFNESS_TOL = 0.15  # issue 20's acceptance: achieved stiffness within 15 % of K_nat,true + K_d
HOLD_MAX, TRACK_MAX = 1.2, 1.5


class ModelErrorSweep(SweepModel):
    task: Literal["model-error"]
    name: str = Field(pattern=NAME)
    description: str = ""
    seed: int = Field(0, ge=0, le=2**31 - 1)
    model: str | None = None
    cells: dict[str, str] = Field(min_length=1)
    baseline: str = "exact"
    protocols: dict[Literal["stiffness", "hold", "track"], str] = Field(min_length=1)
    laws: list[str] = Field(min_length=1)
    softening_fractions: list[float] = Field(default_factory=lambda: [0.5])
    runaway_mm: float = Field(20.0, gt=0)
    oracle: bool = False
    figures: bool = True


# ------------------------------------------------------------------------------------ the file
def _resolve(path: str, *bases: Path) -> Path:
    """path as given if it exists (the working directory), else under the first base that has it."""
    p = Path(path)
    if p.is_absolute() or p.exists():
        return p
    for b in bases:
        if (b / p).exists():
            return b / p
    return p


def _file(source, field, value, *bases) -> Path:
    p = _resolve(value, *bases)
    if not p.is_file():
        raise adapters.InputError(f"{source}: {field} = {value!r}: file not found (looked in the working "
                                  f"directory and in {', '.join(str(b) for b in bases)})")
    return p


def _cell(source, name, value, base_dir, robot) -> dict:
    """A cell's rig overrides, its own robot (a dict or None) and its true robot (a dict)."""
    where = f"{source}: cells.{name}"
    if not re.match(NAME, name):
        raise adapters.InputError(f"{where}: the name may use letters, digits and _ . + - only")
    path = _file(source, f"cells.{name}", value, base_dir)
    rig = adapters.read_yaml(path)
    if rig is None:
        rig = {}
    if not isinstance(rig, dict):
        raise adapters.InputError(f"{path}: expected a rig-sim config (a mapping: effects, robot, tracker, ...)")
    rig = dict(rig)
    own = None
    if rig.get("robot"):
        rpath = _file(str(path), "robot", rig["robot"], path.parent, *path.parent.parents)
        own = adapters.default_robot_dict(str(rpath))
        rig["robot"] = str(rpath.resolve())
    true = copy.deepcopy(own if own is not None else robot)
    true["effects"] = {**(true.get("effects") or {}), **(rig.get("effects") or {})}  # the model applies the static ones
    adapters.robot_config(true, f"{path} (its true robot)")
    return {"file": str(value), "rig": rig, "own_robot": own, "true_robot": true,
            **_oracle_of(robot, own, rig.get("effects") or {})}


def static_effects() -> tuple[str, ...]:
    """The effects a robot config's model holds (softcli.effects' static ones: the robot itself)."""
    from ...effects import of_kind

    return of_kind("static")


def _oracle_of(robot, own, effects) -> dict:
    """The cell's oracle: the controller's model made exact, the cell's robot file (if it names one)
    with the cell's hidden effects in its `effects:`. Possible only if every hidden effect is one a
    model holds (static); a time or sensor effect (actuation_lag) has no exact model in softcli.
    {"oracle_robot": dict or None, "oracle": "run" | "same" (the model is already exact: the cell's
    own run is its oracle) | "impossible", "not_held": the effects the model cannot hold}"""
    held = static_effects()
    not_held = sorted(k for k in effects if k not in held)
    if not_held:
        return {"oracle_robot": None, "oracle": "impossible", "not_held": not_held}
    o = copy.deepcopy(own if own is not None else robot)
    o["effects"] = {**(o.get("effects") or {}), **effects}
    return {"oracle_robot": o, "oracle": "same" if o == robot else "run", "not_held": []}


def _protocol(source, role, value, base_dir) -> dict:
    path = _file(source, f"protocols.{role}", value, base_dir)
    d = adapters.experiment_dict(path)
    if d.get("kind") != ROLES[role]:
        raise adapters.InputError(f"{source}: protocols.{role} = {value!r}: is a {d.get('kind')!r} experiment; "
                                  f"the {role} protocol must be kind: {ROLES[role]}")
    if role in ("hold", "track") and (d.get("load") or {}).get("kind") not in ("pulley", "hanging"):
        raise adapters.InputError(f"{source}: protocols.{role} = {value!r}: load.kind = "
                                  f"{(d.get('load') or {}).get('kind')!r}: the benchmark knows the force of "
                                  "pulley and hanging loads only")
    if role == "track":
        if any(g != 0 for g in d.get("loads_g") or []):
            raise adapters.InputError(f"{source}: protocols.track = {value!r}: loads_g = {d.get('loads_g')}: "
                                      "tracking is unloaded (give loads_g: [0])")
        for i, p in enumerate(d.get("paths") or []):
            if p.get("shape") not in ("cylindrical_helix", "square_helix") or int(p.get("turns") or 0) < 2 \
                    or not p.get("points_per_turn"):
                raise adapters.InputError(
                    f"{source}: protocols.track = {value!r}: paths.{i}: laps are needed (tracking is scored from "
                    "the second lap on): give a cylindrical_helix or square_helix with turns >= 2 and points_per_turn")
    return {"file": str(value), "experiment": d}


def load(data: dict, source: str, base_dir: Path) -> Plan:
    spec = validate(ModelErrorSweep, data, source)
    try:
        robot = adapters.default_robot_dict(str(_file(source, "model", spec.model, base_dir)) if spec.model else None)
    except adapters.InputError as e:
        raise adapters.InputError(f"{source}: {e}" if source not in str(e) else str(e)) from None
    if spec.baseline not in spec.cells:
        raise adapters.InputError(f"{source}: baseline = {spec.baseline!r}: not a cell; cells: {', '.join(spec.cells)}")
    for f in spec.softening_fractions:
        if not 0 < f < 1:
            raise adapters.InputError(f"{source}: softening_fractions = {spec.softening_fractions}: each must lie "
                                      "in (0, 1) (a fraction of the true robot's smallest admissible gain)")
    if len(set(spec.laws)) != len(spec.laws):
        raise adapters.InputError(f"{source}: laws = {spec.laws}: a law is named twice")
    cells = {name: _cell(source, name, value, base_dir, robot) for name, value in spec.cells.items()}
    protocols = {role: _protocol(source, role, spec.protocols[role], base_dir)
                 for role in ORDER if role in spec.protocols}
    tasks, exps = [], []
    # the runs as given (the controller knows `model`), then (oracle: true) the oracle runs: the same
    # true robot, hold and track, with the controller's model made exact where a model can be
    variants = [("given", None)] + ([("oracle", r) for r in ("hold", "track")] if spec.oracle else [])
    for variant, only in variants:
        for role in protocols:
            if only is not None and role != only:
                continue
            for cname, cell in cells.items():
                if variant == "oracle" and cell["oracle"] != "run":
                    continue
                for law in spec.laws:
                    d = copy.deepcopy(protocols[role]["experiment"])
                    d["law"] = law
                    if law == "adaptive":  # every gain the TRUE robot admits: checked on the stiffness it measures
                        d.setdefault("gain_check", "measured")
                    d["rig"] = {**(d.get("rig") or {}), **cell["rig"]}
                    adapters.check_experiment(d, f"{source}: laws = {law!r}, cells.{cname}, protocols.{role}")
                    exps.append(d)
                    if variant == "given":
                        tid, ctl_robot, own = f"{len(tasks):03d}-{role}-{cname}-{law}", robot, cell["own_robot"]
                    else:  # the rig's true robot pinned to the cell's (not the run's, now the oracle's)
                        tid, ctl_robot = f"{len(tasks):03d}-{role}-{cname}-{law}-oracle", cell["oracle_robot"]
                        own = cell["own_robot"] if cell["own_robot"] is not None else robot
                    tasks.append(Task(id=tid, kind="model-error",
                                      params={"cell": cname, "protocol": role, "law": law, "model": variant},
                                      payload={"experiment": d, "robot": ctl_robot, "own_robot": own,
                                               "true_robot": cell["true_robot"], "role": role,
                                               "fractions": list(spec.softening_fractions),
                                               "runaway_mm": float(spec.runaway_mm)}))
    dumped = spec.model_dump()
    dumped["oracles"] = {c: {"oracle": v["oracle"], "not_held": v["not_held"]} for c, v in cells.items()}
    return Plan(kind="model-error", name=spec.name, unit=UNIT, spec=dumped, tasks=tasks,
                fingerprint_inputs={"experiments": exps, "robot": robot,
                                    "true_robots": {c: v["true_robot"] for c, v in cells.items()},
                                    **({"oracle_robots": {c: v["oracle_robot"] for c, v in cells.items()}}
                                       if spec.oracle else {})},
                figures=figures if spec.figures else None, summary=summary)


# ----------------------------------------------------------------------------- the true robot
def _sym(C):
    return 0.5 * (C + C.T)


def true_stiffness(model, tip) -> tuple[np.ndarray, float]:
    """K_nat of `model` [N/m] with its tip held at `tip` [m] (no load), and the IK miss [m] there."""
    ik = model.inverse(np.asarray(tip, float), warm=False)
    fr = model.forward(ik.pressures_bar, compliance=True, warm=False)
    return np.linalg.inv(_sym(fr.compliance[:3, :3])), float(ik.error_m)


def smallest_gain(K_nat: np.ndarray, axis: int) -> float:
    """Infimum of k with K_nat + k e_a e_a^T positive definite: -1 / [K_nat^-1]_aa (a Schur complement)."""
    return -1.0 / float(np.linalg.inv(_sym(K_nat))[axis, axis])


def _spring(K_nat, K_d, F):
    return np.linalg.solve(_sym(K_nat) + K_d, np.asarray(F, float))


def _force(kind, grams, axis_dir):
    w = grams * 1e-3 * G_ACC
    if kind == "hanging":
        return np.array([0.0, 0.0, w])
    d = np.asarray(axis_dir, float)
    return w * d / np.linalg.norm(d)


# ---------------------------------------------------------------------------------- the worker
def _run_one(d, tmp, robot_path, label):
    """One experiment on the simulated rig: (result or None, refusal message or None)."""
    out = Path(tmp) / "runs" / label
    try:
        res = adapters.run_experiment(d, out=str(out), seed=None, report=False, robot_path=robot_path)
    except adapters.SoftcliError as e:  # refused before anything moved (a gain, an unreachable plan)
        return None, " ".join(str(e).split())
    return res, None


def _outcome(res, refusal) -> dict:
    if res is None:
        return {"status": "refused", "reason": refusal, "supervisor_stop": False}
    reason = res.get("reason") or res["summary"].get("reason")
    return {"status": res["status"], "reason": reason,
            "supervisor_stop": bool(reason and str(reason).startswith("controller diverged"))}


def _points(res):
    import pandas as pd

    p = Path(res["run_dir"]) / "points.csv"
    if not p.is_file() or p.stat().st_size == 0:
        return pd.DataFrame()
    return pd.read_csv(p)


def _stiffness_rows(pl, ctl, true, tmp, robot_path):
    exp = pl["experiment"]
    rows = []
    for c in exp["configurations"]:
        ax = "xyz".index(c["axis"])
        p_ref = ctl.forward(c["pressures_bar"], warm=False).tip
        K_ref, _ = true_stiffness(true, p_ref)
        k_min = smallest_gain(K_ref, ax)
        # a true robot stiffer than the model gets loads scaled up by C_model / C_true along the axis, so
        # that it deflects as far as the model would (not down into the regulators' 0.01 bar resolution)
        fr = ctl.forward(c["pressures_bar"], compliance=True, warm=False)
        scale = max(1.0, float(_sym(fr.compliance[:3, :3])[ax, ax]) / float(np.linalg.inv(_sym(K_ref))[ax, ax]))
        gains = sorted({float(k) for k in c["gains_n_m"]} | {round(f * k_min, 2) for f in pl["fractions"]})
        kind = c.get("load", "pulley")
        direction = np.eye(3)[ax]
        for k in gains:
            row = {"condition": f"{c['name']} k={k:g}", "configuration": c["name"], "axis": c["axis"],
                   "gain_n_m": k, "k_min_true_n_m": k_min, "load_scale": scale, "run_dir": ""}
            if k <= k_min:
                rows.append({**row, "status": "inadmissible", "supervisor_stop": False, "runaway": False,
                             "reason": f"K_nat,true + K_d is not positive definite (k_min,true = {k_min:.3g} N/m)"})
                continue
            d = copy.deepcopy(exp)
            cc = copy.deepcopy(c)
            cc["gains_n_m"] = [k]
            cc["loads_g"] = [round(g * scale, 3) for g in c["loads_g"]]
            d["configurations"] = [cc]
            label = f"{c['name']}-k{k:g}"
            res, refusal = _run_one(d, tmp, robot_path, label)
            row.update(_outcome(res, refusal))
            if res is None:
                rows.append({**row, "runaway": False})
                continue
            row["run_dir"] = label
            pts = _points(res)
            K_d = np.zeros((3, 3))
            K_d[ax, ax] = k
            if len(pts) and (pts["load_g"] == 0).any():
                held = pts.loc[pts["load_g"] == 0, ["x", "y", "z"]].to_numpy().mean(axis=0)
                K_true, miss = true_stiffness(true, held)
                c_cmd = float(np.linalg.inv(_sym(K_true) + K_d)[ax, ax])
                g = (((res["summary"].get("configurations") or {}).get(c["name"]) or {}).get("gains") or {}).get(f"{k:g}") or {}
                ach = g.get("compliance_mm_per_g", float("nan"))
                ach = float("nan") if ach is None else float(ach)
                err = [np.linalg.norm(r[["x", "y", "z"]].to_numpy(float)
                                      - (p_ref + _spring(K_true, K_d, _force(kind, r["load_g"], direction)))) * 1e3
                       for _, r in pts.iterrows()]
                row.update({"held_x_mm": held[0] * 1e3, "held_y_mm": held[1] * 1e3, "held_z_mm": held[2] * 1e3,
                            "held_miss_mm": miss * 1e3, "held_offset_mm": float(np.linalg.norm(held - p_ref) * 1e3),
                            "commanded_mm_per_g": c_cmd * G_ACC,
                            "commanded_n_m": 1.0 / c_cmd, "natural_true_n_m": 1.0 / float(np.linalg.inv(_sym(K_true))[ax, ax]),
                            "achieved_mm_per_g": ach, "r2": g.get("r2"),
                            "model_expected_mm_per_g": g.get("expected_mm_per_g"),
                            "stiffness_ratio": (c_cmd * G_ACC) / ach if ach and np.isfinite(ach) else float("nan"),
                            "max_error_mm": float(max(err))})
            row["runaway"] = bool(row["status"] != "complete" or row.get("max_error_mm", 0.0) > pl["runaway_mm"])
            rows.append(row)
    return rows


def _waypoint_stiffness(true, pts):
    """K_nat,true at every distinct reference of points.csv (one IK each)."""
    cache = {}
    for q in pts[["x_ref", "y_ref", "z_ref"]].to_numpy(float):
        key = tuple(np.round(q, 9))
        if key not in cache:
            cache[key] = true_stiffness(true, q)[0]
    return cache


def _hold_rows(pl, ctl, true, tmp, robot_path):
    exp = pl["experiment"]
    res, refusal = _run_one(exp, tmp, robot_path, "hold")
    out = _outcome(res, refusal)
    pts = _points(res) if res is not None else None
    K = _waypoint_stiffness(true, pts) if pts is not None and len(pts) else {}
    kind = exp["load"]["kind"]
    direction = exp["load"].get("direction") or [1, 0, 0]
    rows = []
    for g in exp["loads_g"]:
        row = {"condition": f"{g:g}g", "load_g": float(g), "run_dir": "hold" if res is not None else "", **out}
        d = pts[pts["load_g"] == g] if pts is not None and len(pts) else None
        if d is not None and len(d):
            q = d[["x_ref", "y_ref", "z_ref"]].to_numpy(float)
            x = d[["x", "y", "z"]].to_numpy(float)
            Kd = [np.diag(r) for r in d[["kx", "ky", "kz"]].to_numpy(float)]
            F = _force(kind, g, direction)
            tgt = np.array([qi + _spring(K[tuple(np.round(qi, 9))], kd, F) for qi, kd in zip(q, Kd)])
            e_ref = np.linalg.norm(x - q, axis=1) * 1e3
            e_tgt = np.linalg.norm(x - tgt, axis=1) * 1e3
            row.update({"points": int(len(d)), "hold_rmse_mm": float(np.sqrt(np.mean(e_ref ** 2))),
                        "spring_rmse_mm": float(np.sqrt(np.mean(e_tgt ** 2))),
                        "ideal_rmse_mm": float(np.sqrt(np.mean(np.sum((tgt - q) ** 2, axis=1))) * 1e3),
                        "max_error_mm": float(e_tgt.max())})
        if pts is not None and len(pts):
            row.update(_spring_reach(true, pts, K, _force(kind, g, direction)))
        row["runaway"] = bool(out["status"] != "complete" or row.get("max_error_mm", math.inf) > pl["runaway_mm"])
        rows.append(row)
    return rows


def _spring_reach(true, pts, K, F) -> dict:
    """Whether the pressures can hold the commanded spring at all: at every waypoint of the run (any
    load's rows: the path is the same), the TRUE robot's IK for the spring's pose under the load F,
    within the pressure bounds. `spring_reach_miss_mm`: the largest distance from that pose to the
    nearest tip the pressures reach under F (0: every pose is reachable), with its waypoint's
    pressures (`spring_reach_p{i}_bar`, a group at 0 bar there would need to go below it) and how many
    waypoints are out of reach (`spring_unreachable_points`, a miss above 0.5 mm)."""
    refs = pts[["x_ref", "y_ref", "z_ref", "kx", "ky", "kz"]].drop_duplicates().to_numpy(float)
    worst, out, P_worst = 0.0, 0, None
    for r in refs:
        q = r[:3]
        tgt = q + _spring(K[tuple(np.round(q, 9))], np.diag(r[3:]), F)
        ik = true.inverse(tgt, tip_force=F, warm=False)
        miss = float(ik.error_m) * 1e3
        out += miss > 0.5
        if P_worst is None or miss > worst:
            worst, P_worst = miss, np.asarray(ik.pressures_bar, float)
    return {"spring_reach_miss_mm": worst, "spring_unreachable_points": int(out),
            **{f"spring_reach_p{i + 1}_bar": float(x) for i, x in enumerate(P_worst)}}


def _track_rows(pl, ctl, true, tmp, robot_path):
    exp = pl["experiment"]
    res, refusal = _run_one(exp, tmp, robot_path, "track")
    out = _outcome(res, refusal)
    pts = _points(res) if res is not None else None
    rows = []
    for path in exp["paths"]:
        lap = int(path["points_per_turn"])
        row = {"condition": path["name"], "laps": int(path["turns"]), "run_dir": "track" if res is not None else "", **out}
        d = pts[pts["path"] == path["name"]] if pts is not None and len(pts) else None
        if d is not None and len(d):
            e = np.linalg.norm(d[["x", "y", "z"]].to_numpy(float) - d[["x_ref", "y_ref", "z_ref"]].to_numpy(float),
                               axis=1) * 1e3
            later = d["point"].to_numpy() >= lap
            row.update({"points": int(len(d)), "first_lap_rmse_mm": float(np.sqrt(np.mean(e[~later] ** 2))),
                        "track_rmse_mm": float(np.sqrt(np.mean(e[later] ** 2))) if later.any() else float("nan"),
                        "max_error_mm": float(e.max())})
        row["runaway"] = bool(out["status"] != "complete" or not row.get("max_error_mm", math.inf) <= pl["runaway_mm"])
        rows.append(row)
    return rows


ROLE_ROWS = {"stiffness": _stiffness_rows, "hold": _hold_rows, "track": _track_rows}


def run(task: Task) -> TaskOutput:
    import pandas as pd
    import yaml

    pl = task.payload
    ctl = adapters.robot_model(adapters.robot_config(pl["robot"], "the controller's model"))
    true = adapters.robot_model(adapters.robot_config(pl["true_robot"], "the true robot"))
    with tempfile.TemporaryDirectory(prefix="softcli-model-error-") as tmp:
        robot_path = adapters.write_robot(pl["robot"], tmp)
        exp = copy.deepcopy(pl["experiment"])
        if pl["own_robot"] is not None:  # the cell's rig names its own robot: the task carries it
            p = Path(tmp) / "true-robot.yaml"
            p.write_text(yaml.safe_dump(pl["own_robot"], sort_keys=False))
            exp["rig"]["robot"] = str(p)
        pl = {**pl, "experiment": exp}
        rows = ROLE_ROWS[pl["role"]](pl, ctl, true, tmp, robot_path)
        buf = io.BytesIO()
        runs = Path(tmp) / "runs"
        with tarfile.open(fileobj=buf, mode="w:gz") as tar:
            if runs.is_dir():
                for sub in sorted(runs.iterdir()):
                    for run_dir in sorted(sub.iterdir()):  # the runner's <stamp>-<name>/ inside each label
                        tar.add(run_dir, arcname=sub.name)
    for r in rows:
        r.update(task.params)
        if r.get("run_dir"):
            r["run_dir"] = f"runs/{task.id}/{r['run_dir']}"
    return TaskOutput(rows=pd.DataFrame(rows), files=buf.getvalue())


# ---------------------------------------------------------------------------------- the summary
def _f(v):
    try:
        v = float(v)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _ratio(a, b):
    a, b = _f(a), _f(b)
    return a / b if a is not None and b and b > 0 else None


def _whole(df, role, cond, *rows):
    """Whether every row covers the condition's every waypoint (the most any row of it has): a run
    stopped part-way has an RMSE over other waypoints, so no ratio of it."""
    if "points" not in df:
        return all(len(r) for r in rows)
    full = _f(df.loc[(df["protocol"] == role) & (df["condition"] == cond), "points"].max())
    return all(len(r) and _f(r["points"].iloc[0]) == full for r in rows)


def summary(df, plan: Plan) -> dict:
    """Per cell and law: the stiffness ratios, RMSEs and their ratios under both readings of "a run
    whose model is exact" (the baseline cell's run; the oracle run on the same true robot), runaways."""
    # long: the summary's tables are built together per cell and law (both readings of the baseline,
    # stiffness, hold, track, run-aways); split, each would re-group the same rows
    spec = plan.spec
    cells, laws, base = list(spec["cells"]), list(spec["laws"]), spec["baseline"]
    oracles = spec.get("oracles") or {}
    df = df.assign(model=df["model"].fillna("given") if "model" in df else "given")
    orc, df_all, df = df[df["model"] == "oracle"], df, df[df["model"] == "given"]
    out = {"baseline": base, "cells": cells, "laws": laws, "protocols": list(spec["protocols"]),
           "runaway_mm": spec["runaway_mm"], "softening_fractions": spec["softening_fractions"],
           "acceptance": {"stiffness_within": STIFFNESS_TOL, "hold_ratio_max": HOLD_MAX, "track_ratio_max": TRACK_MAX,
                          "reading": "oracle"},
           "oracles": {c: {"oracle": (oracles.get(c) or {}).get("oracle"),
                           "not_held": (oracles.get(c) or {}).get("not_held") or []} for c in cells},
           "results": {}}

    def sel(cell, law, role, frame=None):
        frame = df if frame is None else frame
        m = (frame["cell"] == cell) & (frame["law"] == law) & (frame["protocol"] == role)
        return frame[m]

    for cell in cells:
        per = out["results"][cell] = {}
        kind = out["oracles"][cell]["oracle"]
        for law in laws:
            r = {"runs": 0, "runaways": 0, "supervisor_stops": 0, "refused": 0}
            st = sel(cell, law, "stiffness")
            if len(st):
                gains = {}
                for _, x in st.iterrows():
                    gains[x["condition"]] = {
                        "gain_n_m": _f(x["gain_n_m"]), "status": x["status"],
                        "commanded_n_m": _f(x.get("commanded_n_m")), "natural_true_n_m": _f(x.get("natural_true_n_m")),
                        "commanded_mm_per_g": _f(x.get("commanded_mm_per_g")),
                        "achieved_mm_per_g": _f(x.get("achieved_mm_per_g")),
                        "ratio": _f(x.get("stiffness_ratio")), "runaway": bool(x["runaway"])}
                ran = [g for g in gains.values() if g["status"] not in ("inadmissible", "refused")]
                ratios = [g["ratio"] for g in ran if g["ratio"] is not None and g["ratio"] > 0]
                worst = max(ratios, key=lambda v: abs(math.log(v))) if ratios else None
                r["stiffness"] = {"gains": gains, "worst_ratio": worst,
                                  "within": sum(1 for g in ran if g["ratio"] is not None
                                                and abs(g["ratio"] - 1) <= STIFFNESS_TOL and not g["runaway"]),
                                  "run": len(ran),
                                  "refused": sum(1 for g in gains.values() if g["status"] == "refused"),
                                  "inadmissible": sum(1 for g in gains.values() if g["status"] == "inadmissible")}
            for role, key in (("hold", "hold_rmse_mm"), ("track", "track_rmse_mm")):
                d = sel(cell, law, role)
                if not len(d):
                    continue
                b, o = sel(base, law, role), sel(cell, law, role, orc)
                vals = {}
                for _, x in d.iterrows():
                    cond = x["condition"]
                    bx, ox, mx = b[b["condition"] == cond], o[o["condition"] == cond], d[d["condition"] == cond]
                    bv = bx[key].iloc[0] if len(bx) and key in bx else None
                    v = {"rmse_mm": _f(x.get(key)), "ratio": _ratio(x.get(key), bv) if _whole(df, role, cond, mx, bx) else None,
                         "points": _f(x.get("points")), "status": x["status"],
                         "runaway": bool(x["runaway"]), "max_error_mm": _f(x.get("max_error_mm"))}
                    # the oracle reading: over the same true robot's run with an exact model (the oracle
                    # run; the run itself where the model is exact already; the baseline cell's where no
                    # model holds the cell's effects)
                    if kind == "run":
                        ov = ox[key].iloc[0] if len(ox) and key in ox else None
                        v.update(oracle_baseline="oracle run", oracle_rmse_mm=_f(ov),
                                 oracle_ratio=_ratio(x.get(key), ov) if _whole(df_all, role, cond, mx, ox) else None,
                                 oracle_status=ox["status"].iloc[0] if len(ox) else None,
                                 oracle_runaway=bool(ox["runaway"].iloc[0]) if len(ox) else None)
                    elif kind == "same":
                        v.update(oracle_baseline="own run", oracle_rmse_mm=v["rmse_mm"],
                                 oracle_ratio=_ratio(x.get(key), x.get(key)) if _whole(df, role, cond, mx) else None)
                    elif kind == "impossible":
                        v.update(oracle_baseline=base, oracle_rmse_mm=_f(bv), oracle_ratio=v["ratio"])
                    else:  # a sweep run before oracles existed
                        v.update(oracle_baseline=None, oracle_rmse_mm=None, oracle_ratio=None)
                    if role == "hold":
                        v["ideal_rmse_mm"] = _f(x.get("ideal_rmse_mm"))
                        v["spring_rmse_mm"] = _f(x.get("spring_rmse_mm"))
                        # the spring's pose beyond the pressures' authority on the true robot (a sweep
                        # run before it was measured has none)
                        v["spring_reach_miss_mm"] = _f(x.get("spring_reach_miss_mm"))
                        v["spring_unreachable_points"] = _f(x.get("spring_unreachable_points"))
                        v["spring_reach_p_bar"] = [_f(x.get(f"spring_reach_p{i}_bar")) for i in range(1, 4)
                                                   if f"spring_reach_p{i}_bar" in x and _f(x.get(f"spring_reach_p{i}_bar")) is not None] or None
                        bi = bx["ideal_rmse_mm"].iloc[0] if len(bx) and "ideal_rmse_mm" in bx else None
                        v["ideal_ratio"] = _ratio(x.get("ideal_rmse_mm"), bi) if _whole(df, role, cond, mx, bx) else None
                    else:
                        v["first_lap_rmse_mm"] = _f(x.get("first_lap_rmse_mm"))
                    vals[cond] = v
                r[role] = vals
            mine = df[(df["cell"] == cell) & (df["law"] == law)]
            ran = mine[~mine["status"].isin(["inadmissible", "refused"])]
            # one run per stiffness gain, one per hold or track file (its rows share the run)
            runs = ran.groupby("run_dir")[["runaway", "supervisor_stop"]].agg(lambda v: bool(v.astype(bool).any()))
            r["runs"] = int(len(runs))
            r["runaways"] = int(runs["runaway"].sum())
            r["supervisor_stops"] = int(runs["supervisor_stop"].sum())
            r["runaways_not_stopped"] = int((runs["runaway"] & ~runs["supervisor_stop"]).sum())
            r["refused"] = int((mine["status"] == "refused").sum())
            mo = orc[(orc["cell"] == cell) & (orc["law"] == law)]
            if len(mo):
                oruns = mo.groupby("run_dir")[["runaway", "supervisor_stop"]].agg(lambda v: bool(v.astype(bool).any()))
                r["oracle_runs"], r["oracle_runaways"] = int(len(oruns)), int(oruns["runaway"].sum())
            meets = {"no_runaways": r["runaways"] == 0}
            for key, limit in (("hold", HOLD_MAX), ("track", TRACK_MAX)):
                vs = (r.get(key) or {}).values()
                meets[key] = all(v["ratio"] is not None and v["ratio"] <= limit for v in vs) if key in r else None
                meets[f"{key}_oracle"] = (all(v["oracle_ratio"] is not None and v["oracle_ratio"] <= limit for v in vs)
                                          if key in r else None)
            stf = r.get("stiffness")
            meets["stiffness"] = bool(stf["within"] == stf["run"] and stf["refused"] == 0) if stf else None  # a refused gain: not met
            r["meets"] = meets
            per[law] = r
    out["totals"] = {}
    for law in laws:
        rs = [out["results"][c][law] for c in cells]
        t = {k: int(sum(r[k] for r in rs)) for k in ("runs", "runaways", "supervisor_stops", "runaways_not_stopped",
                                                     "refused")}
        st = [r["stiffness"] for r in rs if r.get("stiffness")]
        t["gains_within"] = int(sum(x["within"] for x in st))
        t["gains_admissible"] = int(sum(x["run"] + x["refused"] for x in st))  # admitted by the true robot
        for key in ("hold", "track", "hold_oracle", "track_oracle"):
            judged = [r["meets"][key] for c, r in zip(cells, rs) if c != base and r["meets"][key] is not None]
            t[f"{key}_cells_met"], t[f"{key}_cells"] = int(sum(judged)), len(judged)
        t["oracle_runs"] = int(sum(r.get("oracle_runs", 0) for r in rs))
        t["oracle_runaways"] = int(sum(r.get("oracle_runaways", 0) for r in rs))
        out["totals"][law] = t
    return adapters.plain(out)


# ---------------------------------------------------------------------------------- the figure
METRICS = (("stiffness", "stiffness\nachieved / commanded"), ("hold-10g", "hold 10 g\nRMSE / oracle's"),
           ("hold-20g", "hold 20 g\nRMSE / oracle's"), ("track", "track, laps 2+\nRMSE / oracle's"))


def _metric(r, key):
    """(value, runaway) of one heat-map entry of one cell and law."""
    if key == "stiffness":
        s = r.get("stiffness") or {}
        bad = any(g["runaway"] for g in (s.get("gains") or {}).values())
        return s.get("worst_ratio"), bad
    role, cond = ("hold", key.split("-")[1]) if key.startswith("hold") else ("track", None)
    vals = r.get(role) or {}
    v = vals.get(cond) if cond else (next(iter(vals.values())) if vals else None)
    if not v:
        return None, False
    return v.get("oracle_ratio"), v.get("runaway", False)  # the acceptance's reading


def draw(summ: dict, path: Path) -> Path:
    """The heat map of docs/model-error.md, written as a PNG in the house style."""
    from ...report import style

    style.save(build_figure(summ), Path(path), ("png",))
    return Path(path)


def build_figure(summ: dict):
    """The heat map: cells x laws, per metric, log colour scale centred on 1 (not written)."""
    import matplotlib
    from matplotlib.colors import LogNorm

    from ...report import style

    cells, laws = summ["cells"], summ["laws"]
    with matplotlib.rc_context(style.STYLE):
        fig = style.new_figure(style.DOUBLE, 0.9 + 0.27 * len(cells))
        axs = fig.subplots(1, len(METRICS), sharey=True)
        norm = LogNorm(vmin=0.25, vmax=4.0)
        cmap = matplotlib.colormaps["PuOr_r"].copy()
        cmap.set_bad("0.85")
        im = None
        for ax, (key, title) in zip(axs, METRICS):
            M = np.full((len(cells), len(laws)), np.nan)
            for i, c in enumerate(cells):
                for j, law in enumerate(laws):
                    v, bad = _metric(summ["results"][c][law], key)
                    if v is not None and v > 0:
                        M[i, j] = v
                    txt = "–" if v is None else (f"{v:.2f}" if v < 9.95 else f"{v:.0f}")
                    if bad:
                        txt += " R"
                    ax.text(j, i, txt, ha="center", va="center", fontsize=style.FONT_PT,
                            color="white" if v is not None and v > 0 and abs(math.log(max(min(v, 4), 0.25))) > 0.9
                            else "black")
            im = ax.imshow(np.ma.masked_invalid(M), cmap=cmap, norm=norm, aspect="auto")
            ax.set_xticks(range(len(laws)), laws, rotation=90)  # upright names overlap; slanted boxes too
            ax.set_yticks(range(len(cells)), cells)
            ax.grid(False)
            ax.set_title(title, fontsize=style.FONT_PT)
        cb = fig.colorbar(im, ax=list(axs), shrink=0.9, pad=0.01)
        cb.set_label("ratio (1 = ideal / as exact)")
        cb.set_ticks([0.25, 0.5, 0.8, 1, 1.25, 2, 4], labels=["0.25", "0.5", "0.8", "1", "1.25", "2", "4"])
        cb.minorticks_off()
        style.suptitle(fig, f"Compliance laws on true robots that differ from the model. Stiffness: the gain "
                            f"farthest from 1; hold, track: over the same robot's run with an exact model (oracle; "
                            f"{summ['baseline']} where no model holds the effect); R: a run-away "
                            f"(> {summ['runaway_mm']:g} mm off the commanded spring, or stopped); grey: no number")
    return fig


def figures(df, out_dir: Path, plan: Plan) -> list[str]:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    return [str(draw(summary(df, plan), out_dir / "model-error.png"))]


# ---------------------------------------------------------------------------------- the tables
def _n(v, nd=2):
    return "–" if v is None else f"{v:.{nd}f}"


ORACLE_TEXT = {"run": "its own oracle runs", "same": "its own run (the model is exact already)"}


def markdown_tables(summ: dict, run: dict | None = None) -> str:
    """The tables of docs/model-error.md, every number from `summ` (the committed summary); `run`
    (the results file's `sweep` record) adds the line saying which run they are."""
    cells, laws, base = summ["cells"], summ["laws"], summ["baseline"]
    lines = []
    if run:
        r0 = (run.get("runs") or [{}])[-1]
        sched = run.get("scheduler") or {}
        lines += [f"The run: `softcli sweep {run.get('sweep_file')}` at commit `{str(run.get('git_commit'))[:7]}`, "
                  f"{(run.get('tasks') or {}).get('total')} tasks, {_n(r0.get('elapsed_s'), 0)} s on a "
                  f"{sched.get('kind')} of {sched.get('workers')} workers (the tasks' own CPU time "
                  f"{_n(r0.get('task_cpu_s'), 0)} s), started {run.get('start_time')} UTC.", ""]
    lines += ["**The exact-model runs** (the oracle reading's denominator, per cell; the oracle runs' controller "
              "knows the cell's robot file with its hidden effects in `effects:`):", "",
              "| cell | exact-model run of the oracle reading | effects no model holds |", "| --- | --- | --- |"]
    for c in cells:
        o = (summ.get("oracles") or {}).get(c) or {}
        kind = o.get("oracle")
        txt = ORACLE_TEXT.get(kind) or (f"`{base}`'s runs (no model holds the effect)" if kind == "impossible" else "–")
        lines.append(f"| {c} | {txt} | {', '.join(o.get('not_held') or []) or '–'} |")
    ideal = []
    for c in cells:
        if c == base:
            continue
        # per load, from any law whose run got through it (the perfect spring is the same for all)
        got = [next((v for law in reversed(laws) if (v := (((summ["results"][c][law].get("hold") or {}).get(k) or {})
                                                              .get("ideal_ratio"))) is not None), None)
               for k in ("10g", "20g")]
        if any(v is not None for v in got):
            ideal.append(f"| {c} | {_n(got[0])} | {_n(got[1])} |")
    if ideal:
        lines += ["", f"**A perfect spring under the exact-cell reading** (the RMSE a perfect K_nat,true + K_d spring "
                      f"gives on the cell's true robot over the one it gives on `{base}`'s: what a flawless controller "
                      f"scores in the exact-cell reading; the acceptance's limit is {HOLD_MAX:g}):", "",
                  f"| cell | ideal hold 10 g ÷ {base} | ideal hold 20 g ÷ {base} |", "| --- | --- | --- |", *ideal]
    lines += ["", "**Acceptance of issue 20, per law, over the whole grid** (hold and track: the cells other than "
              f"`{base}` whose every ratio is at most {HOLD_MAX:g}× and {TRACK_MAX:g}×, under each reading of "
              "\"a run whose model is exact\": the oracle reading, which the acceptance uses, and the exact-cell "
              "reading; gains: the gains the true robots admit, refused ones counted as not met):", "",
              "| law | run-aways | supervisor stops | run-aways not stopped | runs | gains within 15 % | hold ≤ 1.2× "
              "(oracle) | track ≤ 1.5× (oracle) | hold ≤ 1.2× (exact cell) | track ≤ 1.5× (exact cell) |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for law in laws:
        t = summ["totals"][law]
        lines.append(f"| {law} | {t['runaways']} | {t['supervisor_stops']} | {t['runaways_not_stopped']} | {t['runs']} | "
                     f"{t['gains_within']}/{t['gains_admissible']} | "
                     f"{t['hold_oracle_cells_met']}/{t['hold_oracle_cells']} | "
                     f"{t['track_oracle_cells_met']}/{t['track_oracle_cells']} | "
                     f"{t['hold_cells_met']}/{t['hold_cells']} | {t['track_cells_met']}/{t['track_cells']} |")
    lines += ["", "**Per cell and law** (hold and track: the RMSE over the oracle reading's exact-model run and over "
              f"`{base}`'s, with the same law; – where either run was stopped before the condition's last waypoint; "
              "stiffness: achieved / "
              f"commanded at the gain farthest from 1, and how many of the gains run were within "
              f"{STIFFNESS_TOL:.0%}; R = run-aways, S = supervisor stops, of the runs):", "",
              "| cell | law | stiffness worst | gains within 15 % | hold 10 g ÷ oracle | hold 20 g ÷ oracle "
              f"| track ÷ oracle | hold 10 g ÷ {base} | hold 20 g ÷ {base} | track ÷ {base} | R | S | runs |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for c in cells:
        for law in laws:
            r = summ["results"][c][law]
            s = r.get("stiffness") or {}
            h10, h20 = (r.get("hold") or {}).get("10g") or {}, (r.get("hold") or {}).get("20g") or {}
            t = next(iter((r.get("track") or {}).values()), {})
            within = f"{s.get('within', 0)}/{s.get('run', 0)}" if s else "–"
            if s.get("refused"):
                within += f" ({s['refused']} refused)"
            lines.append(f"| {c} | {law} | {_n(s.get('worst_ratio'))} | {within} | {_n(h10.get('oracle_ratio'))} "
                         f"| {_n(h20.get('oracle_ratio'))} | {_n(t.get('oracle_ratio'))} | {_n(h10.get('ratio'))} "
                         f"| {_n(h20.get('ratio'))} | {_n(t.get('ratio'))} | {r['runaways']} "
                         f"| {r['supervisor_stops']} | {r['runs']} |")
    lines += ["", f"**Absolute RMSEs** [mm] (hold: tip against the reference, as `softcli hold` reports it; oracle: "
                  "the oracle reading's exact-model run; ideal: what a perfect K_nat,true + K_d spring would give; "
                  "track: laps 2 and 3):", "",
              "| cell | law | hold 10 g | oracle 10 g | ideal 10 g | hold 20 g | oracle 20 g | ideal 20 g | "
              "track laps 2+ | oracle track | track lap 1 |",
              "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for c in cells:
        for law in laws:
            r = summ["results"][c][law]
            h10, h20 = (r.get("hold") or {}).get("10g") or {}, (r.get("hold") or {}).get("20g") or {}
            t = next(iter((r.get("track") or {}).values()), {})
            lines.append(f"| {c} | {law} | {_n(h10.get('rmse_mm'))} | {_n(h10.get('oracle_rmse_mm'))} | "
                         f"{_n(h10.get('ideal_rmse_mm'))} | {_n(h20.get('rmse_mm'))} | {_n(h20.get('oracle_rmse_mm'))} | "
                         f"{_n(h20.get('ideal_rmse_mm'))} | {_n(t.get('rmse_mm'))} | {_n(t.get('oracle_rmse_mm'))} | "
                         f"{_n(t.get('first_lap_rmse_mm'))} |")
    conds = []
    for c in cells:
        for law in laws:
            for k in ((summ["results"][c][law].get("stiffness") or {}).get("gains") or {}):
                if k not in conds:
                    conds.append(k)
    lines += ["", "**Stiffness per gain**: commanded K_nat,true + K_d along the loaded axis [N/m] at the pose held "
                  f"(each law's own; the column shows {laws[-1]}'s where it has one), "
                  "and achieved / commanded per law (`refused`: the controller's model does not admit the gain; "
                  "`inadmissible`: the true robot does not):", "",
              "| cell | gain | commanded [N/m] | " + " | ".join(laws) + " |",
              "| --- | --- | --- | " + " | ".join("---" for _ in laws) + " |"]
    for c in cells:
        gains = {}
        for law in laws:
            for k, g in ((summ["results"][c][law].get("stiffness") or {}).get("gains") or {}).items():
                gains.setdefault(k, {})[law] = g
        for k, per in gains.items():
            # at the pose the last law (in the file's order) with a number held: each law holds its own
            cmd = next((per[law]["commanded_n_m"] for law in reversed(laws)
                        if law in per and per[law].get("commanded_n_m") is not None), None)
            cells_txt = []
            for law in laws:
                g = per.get(law)
                if g is None:
                    cells_txt.append("–")
                elif g["status"] in ("refused", "inadmissible"):
                    cells_txt.append(g["status"])
                else:
                    cells_txt.append(_n(g["ratio"]) + (" R" if g["runaway"] else ""))
            lines.append(f"| {c} | {k} | {_n(cmd, 1)} | " + " | ".join(cells_txt) + " |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------- publishing
START, END = "<!-- model-error tables: start (written by softcli.sweep.kinds.model_error.publish) -->", \
    "<!-- model-error tables: end -->"


def publish(results_dir, json_path, png_path, md_path=None) -> dict:
    """A finished sweep's summary and rows to the committed results file, its figure, and (md_path)
    the tables between the START/END markers of the doc."""
    import yaml

    from ..store import read_results

    results_dir = Path(results_dir)
    meta = yaml.safe_load((results_dir / "sweep.yaml").read_text())
    df = read_results(results_dir)
    # the summary recomputed from the rows with this code (sweep.yaml's is the one of the code that ran)
    summ = summary(df, Plan(kind="model-error", name=meta.get("name", ""), unit=UNIT, spec=meta["sweep"], tasks=[],
                            fingerprint_inputs={}))
    keep = ("sweep_file", "fingerprint", "git_commit", "versions", "start_time", "end_time", "status", "tasks", "runs")
    info = {k: meta.get(k) for k in keep if k in meta}
    sched = meta.get("scheduler") or {}
    info["scheduler"] = {k: sched[k] for k in ("kind", "workers", "threads_per_worker") if k in sched}  # no address
    record = {"sweep": info, "summary": summ,
              "rows": [{k: v for k, v in r.items() if v is not None}  # a row's empty columns left out
                       for r in json.loads(df.to_json(orient="records"))]}
    Path(json_path).parent.mkdir(parents=True, exist_ok=True)
    Path(json_path).write_text(json.dumps(adapters.plain(record), indent=1, sort_keys=False) + "\n")
    draw(summ, Path(png_path))
    if md_path:
        text = Path(md_path).read_text()
        a, b = text.index(START) + len(START), text.index(END)
        Path(md_path).write_text(text[:a] + "\n\n" + markdown_tables(summ, info) + "\n" + text[b:])
    return record


if __name__ == "__main__":  # python -m softcli.sweep.kinds.model_error RESULTS_DIR JSON PNG [MD]
    import sys

    publish(*sys.argv[1:5])
