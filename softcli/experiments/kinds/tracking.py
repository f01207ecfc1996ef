"""Trajectory tracking (PROTOCOLS.md): open-loop IK to each waypoint of each path; RMSE per path."""
from __future__ import annotations

from typing import Literal

import numpy as np

from ..fields import Common, PathSpec
from ..paths import make_path
from ..runtypes import Condition
from ..steps import dwell, pressure_columns, rmse_mm_between, xyz_columns
from .base import ExperimentKind, register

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

    def build(self, exp, model):
        return [Condition(id=p.name, label=f"track {p.name}", params={"path": p},
                          points=len(make_path(p.args()))) for p in exp.paths]

    def execute(self, cond, ctx):
        exp, model = ctx.exp, ctx.model
        pts = make_path(cond.params["path"].args())
        model.reset()
        for i, q in enumerate(pts):
            ik = model.inverse(q)
            mean, _ = dwell(ctx, exp.dwell_s, cond.id, i, ik.pressures_bar, exp.average_samples, ref=q)
            ctx.points.write({"condition": cond.id, "point": i, **xyz_columns("_ref", q), **xyz_columns("", mean),
                              **xyz_columns("_model", ik.tip), **pressure_columns(ik.pressures_bar), "reachable": int(ik.converged),
                              "ik_error_mm": ik.error_m * 1e3, "error_mm": np.linalg.norm(mean - q) * 1e3,
                              "model_error_mm": np.linalg.norm(mean - ik.tip) * 1e3})
            ctx.progress.advance_point()

    def summarize(self, exp, pts, run_dir):
        out = {}
        for cond, df in pts.groupby("condition", sort=False):
            out[cond] = {"rmse_mm": rmse_mm_between(df, "", "_ref"), "model_rmse_mm": rmse_mm_between(df, "", "_model"),
                         "points": int(len(df)), "unreachable_points": int((df["reachable"] == 0).sum()),
                         "max_error_mm": float(df["error_mm"].max())}
        return {"conditions": out}


    # ---- its report (figures in softcli/report/tracking.py) ----------------------------------------
    def plots(self, run):
        from ...report import tracking as figures

        return figures.plots(run)

    def tables(self, run):
        from ...report import tracking as figures

        return figures.tables(run)

    def compare_plots(self, runs):
        from ...report import tracking as figures

        return figures.compare_plots(runs)

    def compare_metrics(self, run):
        s = run.summary
        c = s.get("conditions") or {}
        return [("RMSE [mm]", {n: v.get("rmse_mm") for n, v in c.items()}),
                ("RMSE vs model [mm]", {n: v.get("model_rmse_mm") for n, v in c.items()})]
