"""Obstacle avoidance (docs/protocols.md): region-gated softening against none and full-path softening."""
from __future__ import annotations

from typing import Annotated, Literal

import numpy as np

from ...config import ConfigModel
from ...control import GainSchedule
from ...rig.base import MovableObstacle, TruthSource
from ..fields import Common, Field, Gains3, PathSpec, Pos, Vec2, integer, list_of
from ..paths import make_path
from ..runtypes import Condition
from ..steps import rmse_mm_between, track_with_controller
from .base import ExperimentKind, metrics_per_row, register

__all__ = ["ObstacleSpec", "AvoidanceRun", "Avoidance", "AvoidanceKind"]


class ObstacleSpec(ConfigModel):
    centre_m: Vec2
    radius_m: Pos = 0.02
    height_m: Pos = 0.035


class AvoidanceRun(ConfigModel):
    path: PathSpec
    obstacle: ObstacleSpec
    region_points: Annotated[list[integer(0, 10**7)], list_of(2)]  # first, last waypoint softened
    region_period: integer(1, 10**7) | None = None  # repeat the region every N points (helices: one turn)


class Avoidance(Common):
    kind: Literal["avoidance"]
    runs: list[AvoidanceRun]
    softening_n_m: Gains3 = Field(default_factory=lambda: [-3.0, -3.0, 0.0])
    strategies: list[Literal["none", "region", "full"]] = Field(default_factory=lambda: ["none", "region", "full"])


@register
class AvoidanceKind(ExperimentKind):
    name = "avoidance"
    title = "Obstacle avoidance"
    spec = Avoidance
    command = "avoid"
    default_file = "avoidance.yaml"
    help = "Obstacle avoidance by region-gated softening."
    order = 6
    figures = "softcli.report.avoidance"  # its plots, tables and overlays
    columns = ("condition", "point", "x_ref", "y_ref", "z_ref", "x", "y", "z", "kx", "ky", "kz", "error_mm", "p{g}_cmd",
               "in_region", "obstacle_x", "obstacle_y", "obstacle_shift_mm", "contact_n", "penetration_mm", "strategy")

    gallery_file, gallery_figures = "avoidance.yaml", ("avoidance-circle",)

    def gallery_reduce(self, d):
        """The gallery's quick cut (softcli.report.gallery, reduced): the circle runs, 16 points, the
        region's points scaled to them."""
        runs = [r for r in d["runs"] if (r.get("path") or {}).get("name") == "circle"]
        for r in runs:
            n0 = int(r["path"]["n"])
            r["path"] = dict(r["path"], n=min(int(r["path"]["n"]), 16)) if "n" in r["path"] else dict(r["path"])
            n = int(r["path"]["n"])
            r["region_points"] = [int(round(i * n / n0)) for i in r["region_points"]]
        d["runs"] = runs
        return d

    def build(self, exp, model):
        out = []
        for run in exp.runs:
            n = len(make_path(run.path.args()))
            for strat in exp.strategies:
                out.append(Condition(id=f"{run.path.name}-{strat}", label=f"avoid {run.path.name} ({strat})",
                                     params={"run": run, "strategy": strat}, points=n))
        return out

    def execute(self, cond, ctx):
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
        track_with_controller(ctx, cond, pts, schedule, None, region=in_region, extra_fn=obstacle_state)

    def summarize(self, exp, pts, run_dir):
        out = {}
        for cond, df in pts.groupby("condition", sort=False):
            outside = df[df["in_region"] == 0]
            out[cond] = {"strategy": str(df["strategy"].iloc[0]),
                         "obstacle_displacement_mm": _observed_max(df["obstacle_shift_mm"]),
                         "max_contact_n": _observed_max(df["contact_n"]),
                         "max_penetration_mm": _observed_max(df["penetration_mm"]),
                         "rmse_outside_region_mm": rmse_mm_between(outside, "", "_ref"),
                         "rmse_mm": rmse_mm_between(df, "", "_ref")}
        return {"conditions": out}

    def console_tables(self, summary):
        rows = [[c, v.get("strategy"), v.get("obstacle_displacement_mm"), v.get("max_contact_n"),
                 v.get("max_penetration_mm"), v.get("rmse_outside_region_mm"), v.get("rmse_mm")]
                for c, v in (summary.get("conditions") or {}).items()]
        return [("obstacle avoidance",
                 ["condition", "strategy", "obstacle moved [mm]", "max contact [N]", "max penetration [mm]",
                  "RMSE outside region [mm]", "RMSE [mm]"], rows)]

    def compare_metrics(self, run):
        return metrics_per_row(run.summary.get("conditions"), {
            "obstacle moved [mm]": "obstacle_displacement_mm",
            "RMSE outside region [mm]": "rmse_outside_region_mm",
        })


def _observed_max(column) -> float | None:
    """The largest value a rig reported; None where it reports none (a serial rig sees no obstacle:
    the report prints '–', the JSON null, never NaN)."""
    values = np.asarray(column, float)
    values = values[np.isfinite(values)]
    return float(values.max()) if values.size else None
