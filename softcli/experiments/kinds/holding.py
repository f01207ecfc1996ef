"""Trajectory holding (docs/protocols.md): follow a path under a known load with stiffening gains; RMSE and Welch tests."""
from __future__ import annotations

import itertools
from typing import Literal

import numpy as np

from ...config import ConfigModel
from ...control import GainSchedule
from ...rig.base import Load, ScriptedLoads
from ..fields import Common, Gains3, Grams, PathSpec, Vec3, integer
from ..paths import make_path
from ..runtypes import Condition
from ..steps import rmse_mm_between, track_with_controller
from .base import ExperimentKind, register

__all__ = ["HoldingLoad", "Holding", "HoldingKind"]


class HoldingLoad(ConfigModel):
    kind: Literal["pulley", "pulley_point", "hanging"]
    direction: Vec3 | None = None
    point_m: Vec3 | None = None


class Holding(Common):
    kind: Literal["holding"]
    paths: list[PathSpec]
    load: HoldingLoad
    loads_g: list[Grams]
    gains_n_m: list[Gains3]
    repeats: integer(1, 100) = 3


def _holding_load(exp, grams):
    L = exp.load
    return Load(L.kind, grams=grams, direction=tuple(L.direction or (1, 0, 0)), point_m=tuple(L.point_m or (0, 0, 0)))


@register
class HoldingKind(ExperimentKind):
    name = "holding"
    title = "Trajectory holding under load"
    spec = Holding
    command = "hold"
    default_file = "holding-line.yaml"
    help = "Trajectory holding under external load with stiffening gains."
    order = 5
    figures = "softcli.report.holding"  # its plots, tables and overlays
    columns = ("condition", "point", "x_ref", "y_ref", "z_ref", "x", "y", "z", "kx", "ky", "kz", "error_mm", "p{g}_cmd",
               "in_region", "load_g", "repeat", "path")
    requires = (ScriptedLoads,)  # the known load along the path

    reference_matcher = "softcli.analysis.reference:holding_rows"  # its numbers beside reference data
    gallery_file = "holding-line.yaml"
    gallery_figures = ("holding-line-20g", "holding-line-rmse", "holding-line-pressures")

    def gallery_reduce(self, d):
        """The gallery's quick cut (softcli.report.gallery, reduced): three repeats, 5 points one way,
        0 g and 20 g, the first and the last gain."""
        d["repeats"] = 3
        d["paths"] = [(dict(p, n=min(int(p["n"]), 5)) if "n" in p else dict(p)) | {"back_and_forth": False}
                      for p in d["paths"]]
        d["loads_g"] = [g for g in d["loads_g"] if g in (0, 20)]
        d["gains_n_m"] = [d["gains_n_m"][0], d["gains_n_m"][-1]]
        return d

    def build(self, exp, model):
        out = []
        for p in exp.paths:
            n = len(make_path(p.args()))
            for g, K, rep in itertools.product(exp.loads_g, exp.gains_n_m, range(exp.repeats)):
                ks = "-".join(f"{k:g}" for k in K)
                out.append(Condition(id=f"{p.name}-{g:g}g-k{ks}-r{rep + 1}",
                                     label=f"hold {p.name} {g:g} g K={K} #{rep + 1}",
                                     params={"path": p, "grams": g, "K": K, "repeat": rep + 1}, points=n))
        return out

    def execute(self, cond, ctx):
        p = cond.params
        pts = make_path(p["path"].args())
        load = _holding_load(ctx.exp, p["grams"])
        track_with_controller(ctx, cond, pts, GainSchedule(default=tuple(p["K"])), load,
                               extra_fn=lambda: {"load_g": p["grams"], "repeat": p["repeat"], "path": p["path"].name})

    def summarize(self, exp, pts, run_dir):
        from ...analysis.metrics import welch_pairs

        out = {}
        for (path, g), df in pts.groupby(["path", "load_g"], sort=False):
            per_gain = {}
            for key, d2 in df.groupby(["kx", "ky", "kz"], sort=False):
                label = "k=" + "/".join(f"{k:g}" for k in key)
                per_gain[label] = [rmse_mm_between(r, "", "_ref") for _, r in d2.groupby("repeat")]
            out.setdefault(path, {})[f"{g:g}g"] = {
                "rmse_mm": {k: float(np.mean(v)) for k, v in per_gain.items()},
                "rmse_std_mm": {k: float(np.std(v, ddof=1)) if len(v) > 1 else float("nan")
                                for k, v in per_gain.items()},
                "welch": welch_pairs(per_gain)}
        return {"paths": out}

    def compare_metrics(self, run):
        s = run.summary
        rows = {}
        for path, loads in (s.get("paths") or {}).items():
            for load, v in (loads or {}).items():
                for g, r in (v.get("rmse_mm") or {}).items():
                    rows[f"{path} {load} {g}"] = r
        return [("RMSE [mm]", rows)]

    def console_tables(self, summary):
        rows = []
        for path, loads in (summary.get("paths") or {}).items():
            for load, v in (loads or {}).items():
                first = next(iter(v.get("rmse_mm") or {}), None)
                p_vs_first = {w["b"]: w["p"] for w in v.get("welch") or [] if w.get("a") == first}
                for g, r in (v.get("rmse_mm") or {}).items():
                    rows.append([path, load, g, r, (v.get("rmse_std_mm") or {}).get(g), p_vs_first.get(g)])
        return [("trajectory RMSE under load (mean over repeats; Welch p against the first gain)",
                 ["path", "load", "gain [N/m]", "RMSE [mm]", "repeat std [mm]", "Welch p"], rows)]
