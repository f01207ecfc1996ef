"""Trajectory tracking (docs/protocols.md): open-loop IK to each waypoint of each path; RMSE per path."""
from __future__ import annotations

from typing import Literal

import numpy as np

from ..fields import Common, PathSpec
from ..paths import make_path
from ..runtypes import Condition
from ..steps import dwell, pressure_columns, reached_pressures, rmse_mm_between, xyz_columns
from .base import ExperimentKind, metrics_per_row, register

__all__ = ["Tracking", "TrackingKind"]


class Tracking(Common):
    kind: Literal["tracking"]
    paths: list[PathSpec]


@register
class TrackingKind(ExperimentKind):
    name = "tracking"
    title = "Trajectory tracking"
    spec = Tracking
    command = "track"
    default_file = "tracking.yaml"
    help = "Trajectory tracking (circle, square, heart, ...)."
    order = 1
    figures = "softcli.report.tracking"  # its plots, tables and overlays
    columns = ("condition", "point", "x_ref", "y_ref", "z_ref", "x", "y", "z", "x_model", "y_model", "z_model",
               "p{g}_cmd", "p{g}_meas", "reachable", "ik_error_mm", "error_mm", "model_error_mm")

    reference_matcher = "softcli.analysis.reference:tracking_rows"  # its numbers beside reference data
    gallery_file, gallery_figures = "tracking.yaml", ("tracking-circle", "tracking-centreline")

    def gallery_reduce(self, d):
        """The gallery's quick cut (softcli.report.gallery, reduced): the circle, 8 points."""
        d["paths"] = [dict(p, n=min(int(p["n"]), 8)) if "n" in p else dict(p) for p in d["paths"]
                      if p.get("name") == "circle"]
        return d

    def build(self, exp, model):
        return [Condition(id=p.name, label=f"track {p.name}", params={"path": p},
                          points=len(make_path(p.args()))) for p in exp.paths]

    def execute(self, cond, ctx):
        exp, model = ctx.exp, ctx.model
        pts = make_path(cond.params["path"].args())
        model.reset()
        for i, q in enumerate(pts):
            ik = model.inverse(q)
            mean, valid = dwell(ctx, exp.dwell_s, cond.id, i, ik.pressures_bar, exp.average_samples, ref=q)
            # the model's prediction for the pressures the regulators reached (their reading over the
            # averaged samples; the command where there is none): measured minus this is the model's
            # error, without the inverse solver's miss or the regulators' rounding
            p_meas = np.minimum(reached_pressures(valid, ik.pressures_bar), model.pressure_max_bar)
            model_tip = model.forward(p_meas).tip if len(p_meas) else ik.tip
            ctx.points.write({"condition": cond.id, "point": i, **xyz_columns("_ref", q), **xyz_columns("", mean),
                              **xyz_columns("_model", model_tip), **pressure_columns(ik.pressures_bar),
                              **pressure_columns(p_meas, "_meas"), "reachable": int(ik.converged),
                              "ik_error_mm": ik.error_m * 1e3, "error_mm": np.linalg.norm(mean - q) * 1e3,
                              "model_error_mm": np.linalg.norm(mean - model_tip) * 1e3})
            ctx.progress.advance_point()

    def summarize(self, exp, pts, run_dir):
        out = {}
        for cond, df in pts.groupby("condition", sort=False):
            out[cond] = {"rmse_mm": rmse_mm_between(df, "", "_ref"), "model_rmse_mm": rmse_mm_between(df, "", "_model"),
                         "points": int(len(df)), "unreachable_points": int((df["reachable"] == 0).sum()),
                         "max_error_mm": float(df["error_mm"].max())}
        return {"conditions": out}

    def compare_metrics(self, run):
        return metrics_per_row(run.summary.get("conditions"), {
            "RMSE [mm]": "rmse_mm",
            "model error RMSE [mm]": "model_rmse_mm",
        })

    def console_tables(self, summary):
        rows = [[c, v.get("points"), v.get("unreachable_points"), v.get("rmse_mm"), v.get("model_rmse_mm"),
                 v.get("max_error_mm")] for c, v in (summary.get("conditions") or {}).items()]
        return [("tracking: measured tip vs the target, and vs the model's tip for the pressures reached",
                 ["path", "points", "unreachable", "RMSE [mm]", "model error RMSE [mm]", "max error [mm]"], rows)]
