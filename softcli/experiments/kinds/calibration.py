"""Bending calibration (docs/protocols.md, thesis 4.2.2): each group alone, then neighbouring pairs, stepped in pressure;
then, when the experiment has a `loaded:` stage, known weights at the tip at a few poses (absolute stiffness).

`softcli calibrate` runs this kind and then identifies E(p) and, from the loaded stage, stiffness_scale and
axial_stiffness_scale (experiments/calibrate.py); `softcli run` runs the tests alone.

The loaded stage is open loop: at each pose (pressures) and load direction, the unloaded tip is
measured first, then each weight of `loads_g` in turn (held `hold_s`, the last samples averaged).
Direction x, y, -x, -y: a weight over a pulley pulling the tip along that axis; z: a weight hanging
from the tip (+z, gravity). The simulated rig applies the load (its ScriptedLoads capability); on
hardware the serial rig announces each weight and the operator hangs it. A rig that can do neither
(no load source) records the stage's rows with load_source = 0 and a note, and the calibration says
that absolute stiffness was not calibrated.
"""
from __future__ import annotations

import sys
from typing import Literal

import numpy as np

from ...config import ConfigModel
from ...errors import InputError
from ...geometry import bending_angle_deg, quat_to_rot
from ...rig.base import Load, Rig
from ..fields import Common, Field, Grams, NonNeg, PathSpec, Pos, Real, StrictBool, integer
from ..runtypes import Condition
from ..steps import check_pressures, dwell, mean_quaternion, pressure_columns, reached_pressures, xyz_columns
from .base import ExperimentKind, metrics_per_row, register

__all__ = ["Calibration", "CalibrationKind", "LoadedStage", "calibration_tests", "load_direction", "load_source",
           "LOADED_TEST"]

LOADED_TEST = "loaded"  # the `test` of the loaded stage's rows in points.csv
DIRECTIONS = ("x", "y", "-x", "-y", "z")


class LoadedStage(ConfigModel):
    """Known weights at the tip at a few poses, open loop: what absolute stiffness is identified from."""

    poses_bar: list[list[NonNeg]]  # each: one pressure per group [bar]
    loads_g: list[Grams] = Field(default_factory=lambda: [0.0, 10.0, 20.0])  # an unloaded reference comes first
    directions: list[Literal["x", "y", "-x", "-y", "z"]] = Field(default_factory=lambda: ["x", "y", "z"])
    hold_s: Pos = 1.0  # time under each load (and unloaded)
    repeats: integer(1, 100) = 1
    average_samples: integer(1, 1000) | None = None  # default: the last half of each hold (40 Hz)


def load_direction(direction: str) -> Load:
    """A 1 g load of a direction of the loaded stage (x, y, -x, -y: a pulley; z: hanging)."""
    if direction == "z":
        return Load("hanging", grams=1.0)
    d = np.zeros(3)
    d["xy".index(direction[-1])] = -1.0 if direction.startswith("-") else 1.0
    return Load("pulley", grams=1.0, direction=tuple(d))


def load_source(rig) -> tuple[bool, str]:
    """Whether the rig can put a known load on the tip: (yes, how) or (no, why not).

    A rig whose class keeps the base Rig.set_load stores the load and nothing more: it cannot
    apply one. A serial rig with a load link (its emulator applies the loads) has one. A rig with an operator (the serial rig: `operator_prompts`) has a load source only
    when the operator is asked to confirm each weight (prompts on and a terminal to answer at);
    the simulated rig applies its scripted loads itself."""
    if type(rig).set_load is Rig.set_load:
        return False, f"the {getattr(rig, 'name', 'rig')} rig cannot apply loads"
    cfg = getattr(rig, "cfg", None)
    if getattr(rig, "load_link", None) is not None or getattr(cfg, "load_link", None):
        return True, "applied through the rig's load link"
    if cfg is not None and hasattr(cfg, "operator_prompts"):
        if not cfg.operator_prompts:
            return False, "the loads are hung by an operator and operator_prompts is off (nobody confirms them)"
        if sys.stdin is None or not sys.stdin.isatty():
            return False, "the loads are hung by an operator and there is no terminal to confirm them at"
        return True, "hung by the operator"
    return True, "applied by the rig"


def _loaded_columns(G: int) -> dict:
    """The loaded stage's own columns of points.csv (blank in the bending rows: one header for both)."""
    return {"pose": "", "direction": "", "repeat": "", "load_g": float("nan"), "fx_n": float("nan"),
            "fy_n": float("nan"), "fz_n": float("nan"), **{f"p{i + 1}_meas": float("nan") for i in range(G)},
            "n_samples": "", "load_source": "", "note": ""}


class Calibration(Common):
    kind: Literal["calibration"]
    pressure_start_bar: NonNeg = 0.0
    pressure_stop_bar: NonNeg = 2.0
    pressure_step_bar: Pos = 0.1
    single: StrictBool = True  # each group alone
    dual: StrictBool = True  # each pair of groups at equal pressure
    dwell_s: NonNeg = 1.0
    average_samples: integer(1, 1000) = 10
    refine_path: PathSpec | None = None  # tracking run that refines Delta E (softcli calibrate)
    refine_delta_kpa: list[Real] = Field(default_factory=lambda: [0.0, -15.0, -30.0, -45.0])
    validate_paths: list[PathSpec] = Field(default_factory=list)
    loaded: LoadedStage | None = None  # known tip loads at a few poses: absolute stiffness (softcli calibrate)


def calibration_tests(G: int):
    """The seed's bending tests: each group alone, then each neighbouring pair at equal pressure."""
    tests = [(f"single-{g + 1}", (g,)) for g in range(G)]
    tests += [(f"dual-{g + 1}{(g + 1) % G + 1}", (g, (g + 1) % G)) for g in range(G)] if G > 1 else []
    return tests


@register
class CalibrationKind(ExperimentKind):
    name = "calibration"
    title = "Bending calibration"
    spec = Calibration
    command = None
    default_file = "calibration.yaml"
    help = ("Bending tests, E(p) identification, absolute stiffness from known tip loads, Delta E refinement on "
            "the circle, cross-validation; writes the calibrated config.")
    order = 2
    figures = "softcli.report.calibration"  # its plots, tables and overlays
    # the bending rows and the loaded stage's share one header (the loaded columns blank in bending rows)
    columns = ("condition", "point", "test", "groups", "pressure_bar", "p{g}_cmd", "x", "y", "z", "x_model", "y_model",
               "z_model", "theta_deg", "theta_model_deg", "pose", "direction", "repeat", "load_g", "fx_n", "fy_n", "fz_n",
               "p{g}_meas", "n_samples", "load_source", "note")

    gallery_file, gallery_figures = "calibration.yaml", ("calibration-angles",)

    def gallery_reduce(self, d):
        """The gallery's quick cut (softcli.report.gallery, reduced): 0.5 bar steps at least."""
        d["pressure_step_bar"] = max(float(d.get("pressure_step_bar", 0.1)), 0.5)
        return d

    def build(self, exp, model):
        steps = np.arange(exp.pressure_start_bar, exp.pressure_stop_bar + 1e-9, exp.pressure_step_bar)
        if steps.size == 0 or steps.max() > model.pressure_max_bar + 1e-9:
            raise InputError(f"pressure_stop_bar = {exp.pressure_stop_bar:g}: above the robot's "
                             f"pressure_max_bar = {model.pressure_max_bar:g}")
        out = []
        for name, groups in calibration_tests(model.n_groups):
            if (len(groups) == 1 and exp.single) or (len(groups) == 2 and exp.dual):
                out.append(Condition(id=name, label=f"bending {name}", params={"groups": groups, "steps": steps},
                                     points=len(steps)))
        if exp.loaded is not None:
            out += self._loaded_conditions(exp.loaded, model)
        return out

    @staticmethod
    def _loaded_conditions(st: LoadedStage, model) -> list:
        """One condition per direction, pose and repeat: unloaded, then each weight."""
        if not st.poses_bar:
            raise InputError("loaded: poses_bar = []: give at least one pose (one pressure per group, in bar)")
        for i, pose in enumerate(st.poses_bar):
            check_pressures(model, pose, f"loaded: poses_bar[{i}]")
        loads = [float(g) for g in st.loads_g if g > 0]
        if not loads:
            raise InputError(f"loaded: loads_g = {[float(g) for g in st.loads_g]}: give at least one load above 0 g")
        if not st.directions or len(set(st.directions)) < len(st.directions):
            raise InputError(f"loaded: directions = {list(st.directions)}: give each of {', '.join(DIRECTIONS)} "
                             "at most once, and at least one")
        out = []
        for d in st.directions:
            for i, pose in enumerate(st.poses_bar):
                for rep in range(st.repeats):
                    tag = d.replace("-", "neg")
                    out.append(Condition(id=f"loaded-{tag}-pose{i + 1}-r{rep + 1}",
                                         label=f"loaded {d} at p = {[float(x) for x in pose]} bar #{rep + 1}",
                                         params={"loaded": True, "pose": [float(x) for x in pose], "pose_index": i + 1,
                                                 "direction": d, "repeat": rep + 1, "loads_g": [0.0] + loads},
                                         points=len(loads) + 1))
        return out

    def execute(self, cond, ctx):
        if cond.params.get("loaded"):
            return self._execute_loaded(cond, ctx)
        exp, model = ctx.exp, ctx.model
        groups = cond.params["groups"]
        test = "single" if len(groups) == 1 else "dual"
        for i, p in enumerate(cond.params["steps"]):
            P = np.zeros(model.n_groups)
            P[list(groups)] = p
            mean, valid = dwell(ctx, exp.dwell_s, cond.id, i, P, exp.average_samples)
            theta = bending_angle_deg(quat_to_rot(mean_quaternion(valid))) if valid else np.nan
            fr = model.forward(P)
            ctx.points.write({"condition": cond.id, "point": i, "test": test,
                              "groups": "".join(str(g + 1) for g in groups), "pressure_bar": p, **pressure_columns(P),
                              **xyz_columns("", mean), **xyz_columns("_model", fr.tip),
                              "theta_deg": theta, "theta_model_deg": fr.bending_angle_deg, **_loaded_columns(model.n_groups)})
            ctx.progress.advance_point()

    def _execute_loaded(self, cond, ctx):
        exp, rig, model = ctx.exp, ctx.rig, ctx.model
        st, prm = exp.loaded, cond.params
        G = model.n_groups
        P = np.asarray(prm["pose"], float)
        ok, how = load_source(rig)
        base = {"condition": cond.id, "test": LOADED_TEST, "groups": "", "pressure_bar": float(P.max()),
                **pressure_columns(P), "pose": prm["pose_index"], "direction": prm["direction"],
                "repeat": prm["repeat"]}
        if not ok:  # said, not faked: one row per weight, no measurement
            for j, g in enumerate(prm["loads_g"]):
                ctx.points.write({**base, "point": j, **_loaded_columns(G), **{k: base[k] for k in ("pose", "direction", "repeat")},
                                  "load_g": g, "load_source": 0, "note": f"no load source: {how}"})
                ctx.progress.advance_point()
            return
        unit = load_direction(prm["direction"])
        n_avg = st.average_samples or max(exp.average_samples, int(st.hold_s * 0.5 * 40))
        operator = how.startswith("hung")
        try:
            for j, g in enumerate(prm["loads_g"]):
                load = Load(unit.kind, grams=g, direction=unit.direction) if g > 0 else None
                if load is None and operator:
                    print("softcli: operator: remove every load from the tip", file=sys.stderr, flush=True)
                    input("press Enter when ready ")
                rig.set_load(load)
                f = (load or Load()).force(np.zeros(3), 0.0, ctx.model.gravity_m_s2)
                mean, valid = dwell(ctx, st.hold_s, cond.id, j, P, n_avg, force=f)
                theta = bending_angle_deg(quat_to_rot(mean_quaternion(valid))) if valid else np.nan
                fr = model.forward(P, tip_force=f, warm=False)
                Pm = reached_pressures(valid, P)
                ctx.points.write({**base, "point": j, **xyz_columns("", mean), **xyz_columns("_model", fr.tip),
                                  "theta_deg": theta, "theta_model_deg": fr.bending_angle_deg,
                                  **_loaded_columns(G), **{k: base[k] for k in ("pose", "direction", "repeat")},
                                  "load_g": g, "fx_n": f[0], "fy_n": f[1], "fz_n": f[2],
                                  **pressure_columns(Pm, "_meas"), "n_samples": len(valid),
                                  "load_source": 1, "note": how})
                ctx.progress.advance_point()
        finally:
            rig.set_load(None)

    def summarize(self, exp, pts, run_dir):
        from ...analysis.calibration import unfold_bending_angles

        out = {}
        loaded = pts[pts["test"] == LOADED_TEST] if "test" in pts.columns else pts.iloc[:0]
        pts = pts.drop(loaded.index)
        for cond, df in pts.groupby("condition", sort=False):
            # past 180 deg the measured acos(R33) folds back: unfolded as the report draws them
            thm, th, _ = unfold_bending_angles(df["pressure_bar"], df["theta_model_deg"], df["theta_deg"])
            e = th - thm
            out[cond] = {"angle_rmse_deg": float(np.sqrt(np.nanmean(e**2))) if np.isfinite(e).any() else float("nan"),
                         "max_angle_deg": float(np.nanmax(th)) if np.isfinite(th).any() else float("nan"),
                         "max_angle_model_deg": float(np.nanmax(thm)) if np.isfinite(thm).any() else float("nan")}
        res = {"conditions": out}
        if len(loaded):
            res["loaded"] = loaded_compliances(loaded)
        return res

    def console_tables(self, summary):
        rows = [[c, v.get("max_angle_deg"), v.get("max_angle_model_deg"), v.get("angle_rmse_deg")]
                for c, v in (summary.get("conditions") or {}).items()]
        out = [("bending tests (angles unfolded past 180 deg, as in the report)",
                ["test", "max angle [deg]", "model max angle [deg]", "angle RMSE [deg]"], rows)]
        loaded = summary.get("loaded") or {}
        if loaded:
            out.append(("loaded stage: tip compliance along the load (least-squares slope over the weights)",
                        ["condition", "measured [mm/g]", "model [mm/g]", "measured / model"],
                        [[c, v.get("compliance_mm_per_g"), v.get("model_mm_per_g"), v.get("ratio")]
                         for c, v in loaded.items()]))
        return out

    def estimate_s(self, exp, conditions):
        """Bending steps dwell dwell_s; every weight of the loaded stage is held hold_s."""
        bend = [c for c in conditions if not c.params.get("loaded")]
        hold = float(exp.loaded.hold_s) if exp.loaded is not None else 0.0
        return super().estimate_s(exp, bend) + sum(c.points for c in conditions if c.params.get("loaded")) * hold

    def compare_metrics(self, run):
        return metrics_per_row(run.summary.get("conditions"), {
            "angle RMSE [deg]": "angle_rmse_deg",
        })


def loaded_compliances(loaded) -> dict:
    """Per loaded-stage condition: the tip's compliance along its load [mm/g], measured and of the
    run's model (the slope of the deflection from the unloaded reference against the weight)."""
    out = {}
    for cond, d in loaded.groupby("condition", sort=False):
        d = d.sort_values("point")
        if "load_source" in d.columns and not (d["load_source"].astype(float) == 1).all():
            out[cond] = {"compliance_mm_per_g": None, "model_mm_per_g": None, "ratio": None,
                         "note": str(d["note"].iloc[0])}
            continue
        u = load_direction(str(d["direction"].iloc[0])).force(np.zeros(3), 0.0, 1.0)
        u = u / np.linalg.norm(u)
        g = d["load_g"].to_numpy(float)
        row = {}
        for key, suffix in (("compliance_mm_per_g", ""), ("model_mm_per_g", "_model")):
            xyz = d[[f"x{suffix}", f"y{suffix}", f"z{suffix}"]].to_numpy(float)
            defl = (xyz - xyz[0]) @ u * 1e3
            ok = np.isfinite(defl)
            row[key] = float(np.sum(g[ok] * defl[ok]) / np.sum(g[ok] ** 2)) if ok.sum() > 1 and np.any(g[ok]) else None
        row["ratio"] = (row["compliance_mm_per_g"] / row["model_mm_per_g"]
                        if row["compliance_mm_per_g"] is not None and row["model_mm_per_g"] else None)
        out[cond] = row
    return out
