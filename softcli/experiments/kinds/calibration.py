"""Bending calibration (PROTOCOLS.md, thesis 4.2.2): each group alone, then neighbouring pairs, stepped in pressure.

`softcli calibrate` runs this kind and then identifies E(p) (experiments/calibrate.py); `softcli run`
runs the bending tests alone."""
from __future__ import annotations

from typing import Literal

import numpy as np

from ...errors import InputError
from ...geometry import bending_angle_deg, quat_to_rot
from ..fields import Common, Field, NonNeg, PathSpec, Pos, Real, StrictBool, integer
from ..runtypes import Condition
from ..steps import dwell, mean_quaternion, pressure_columns, xyz_columns
from .base import ExperimentKind, metrics_per_row, register

__all__ = ["Calibration", "CalibrationKind", "calibration_tests"]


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
    help = ("Bending tests, E(p) identification, Delta E refinement on the circle, cross-validation; "
            "writes the calibrated config.")
    order = 2
    figures = "softcli.report.calibration"  # its plots, tables and overlays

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
        return out

    def execute(self, cond, ctx):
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
                              "theta_deg": theta, "theta_model_deg": fr.bending_angle_deg})
            ctx.progress.advance_point()

    def summarize(self, exp, pts, run_dir):
        from ...analysis.calibration import unfold_bending_angles

        out = {}
        for cond, df in pts.groupby("condition", sort=False):
            # past 180 deg the measured acos(R33) folds back: unfolded as the report draws them
            thm, th, _ = unfold_bending_angles(df["pressure_bar"], df["theta_model_deg"], df["theta_deg"])
            e = th - thm
            out[cond] = {"angle_rmse_deg": float(np.sqrt(np.nanmean(e**2))) if np.isfinite(e).any() else float("nan"),
                         "max_angle_deg": float(np.nanmax(th)) if np.isfinite(th).any() else float("nan"),
                         "max_angle_model_deg": float(np.nanmax(thm)) if np.isfinite(thm).any() else float("nan")}
        return {"conditions": out}

    def console_tables(self, summary):
        rows = [[c, v.get("max_angle_deg"), v.get("max_angle_model_deg"), v.get("angle_rmse_deg")]
                for c, v in (summary.get("conditions") or {}).items()]
        return [("bending tests (angles unfolded past 180 deg, as in the report)",
                 ["test", "max angle [deg]", "model max angle [deg]", "angle RMSE [deg]"], rows)]

    def compare_metrics(self, run):
        return metrics_per_row(run.summary.get("conditions"), {
            "angle RMSE [deg]": "angle_rmse_deg",
        })
