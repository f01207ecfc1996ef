"""Directional stiffness (docs/protocols.md): known loads x gains x configurations under the compliance controller."""
from __future__ import annotations

from typing import Literal

import numpy as np

from ...config import ConfigModel
from ...rig.base import Load, ScriptedLoads
from ...units import G_ACC
from ..fields import Common, Gain, Grams, NonNeg, Pos, StrictBool, integer, number
from ..runtypes import Condition
from ..steps import AXES, check_gains_at, check_pressures, dwell, pressure_columns, start_controller, xyz_columns
from .base import ExperimentKind, register

__all__ = ["StiffnessConfiguration", "Stiffness", "StiffnessKind", "MM_PER_G_TO_MM_PER_N"]

MM_PER_G_TO_MM_PER_N = 1e3 / G_ACC  # a compliance in mm/g, per newton: 1 g weighs G_ACC * 1e-3 N


class StiffnessConfiguration(ConfigModel):
    name: str
    pressures_bar: list[NonNeg]
    axis: Literal["x", "y", "z"]
    gains_n_m: list[Gain]
    loads_g: list[Grams]
    load: Literal["pulley", "hanging"] = "pulley"  # pulley: along +axis; hanging: +z (gravity)
    # stiffening gains shrink the deflection towards the regulators' resolution (0.01 bar ~ 0.5 mm):
    # scale each gain's loads by C_nat / C_desired (>= 1) so every gain deflects about as much
    scale_loads_with_gain: StrictBool = False


class Stiffness(Common):
    kind: Literal["stiffness"]
    configurations: list[StiffnessConfiguration]
    repeats: integer(1, 100) = 3
    hold_s: Pos = 2.0  # control loop time under each load
    settle_fraction: number(gt=0, lt=1) = 0.5  # the mean of the last part of each hold is the deflection


@register
class StiffnessKind(ExperimentKind):
    name = "stiffness"
    title = "Directional stiffness"
    spec = Stiffness
    command = "stiffness-test"
    default_file = "stiffness.yaml"
    help = "Directional loading: weights x gains x configurations -> compliance table."
    order = 3
    figures = "softcli.report.stiffness"  # its plots, tables and overlays
    columns = ("condition", "point", "configuration", "axis", "gain_n_m", "repeat", "load_g", "deflection_mm", "dx_mm",
               "dy_mm", "dz_mm", "x", "y", "z", "p{g}_cmd", "expected_mm_per_g", "natural_mm_per_g")
    requires = (ScriptedLoads,)  # the known weights

    reference_matcher = "softcli.analysis.reference:stiffness_rows"  # its numbers beside reference data
    gallery_file = "stiffness.yaml"
    gallery_figures = ("stiffness-deflection", "stiffness-compliance", "stiffness-settling")

    def gallery_reduce(self, d):
        """The gallery's quick cut (softcli.report.gallery, reduced): z-p08 alone, one repeat, the
        second and the largest gain, holds of 0.4 s at most."""
        d["repeats"] = 1
        d["hold_s"] = min(float(d.get("hold_s", 1.0)), 0.4)
        cfgs = [c for c in d["configurations"] if c.get("name") == "z-p08"]
        for c in cfgs:
            c["gains_n_m"] = [c["gains_n_m"][1], c["gains_n_m"][-1]] if len(c["gains_n_m"]) > 2 else c["gains_n_m"]
        d["configurations"] = cfgs
        return d

    def build(self, exp, model):
        out = []
        for c in exp.configurations:
            check_pressures(model, c.pressures_bar, f"configuration {c.name}")
            ax = AXES.index(c.axis)
            for k in c.gains_n_m:
                K = np.zeros(3)
                K[ax] = k
                check_gains_at(model, c.pressures_bar, K, f" at configuration {c.name} (p = {c.pressures_bar} bar)", exp=exp)
                for rep in range(exp.repeats):
                    out.append(Condition(id=f"{c.name}-k{k:g}-r{rep + 1}",
                                         label=f"{c.name} k_{c.axis}={k:g} #{rep + 1}",
                                         params={"cfg": c, "gain": k, "axis": ax, "repeat": rep + 1},
                                         points=len(c.loads_g) + 1))
        return out

    def execute(self, cond, ctx):
        exp, rig, model = ctx.exp, ctx.rig, ctx.model
        c, ax, k = cond.params["cfg"], cond.params["axis"], cond.params["gain"]
        K = np.zeros(3)
        K[ax] = k
        p_ref = model.forward(c.pressures_bar, warm=False).tip
        ctl, P = start_controller(ctx, p_ref, K)
        rig.set_load(None)
        rig.set_pressures(P)
        base = None
        scale = 1.0
        if c.scale_loads_with_gain:
            c_nat = np.linalg.inv(0.5 * (ctl.K_nat + ctl.K_nat.T))[ax, ax]
            scale = max(1.0, c_nat / np.linalg.inv(ctl.expected_stiffness())[ax, ax])
        for j, g in enumerate([0.0] + [g * scale for g in c.loads_g]):
            if c.load == "hanging":
                load = Load("hanging", grams=g)
            else:
                d = np.zeros(3)
                d[ax] = 1.0
                load = Load("pulley", grams=g, direction=tuple(d))
            rig.set_load(load)
            f = load.force(p_ref, 0.0, ctx.model.gravity_m_s2)  # the robot's one gravity
            n_avg = max(exp.average_samples, int(exp.hold_s * exp.settle_fraction * 40))
            mean, valid = dwell(ctx, exp.hold_s, cond.id, j, P, n_avg, ref=p_ref, K=np.diag(K), force=f, ctl=ctl)
            if base is None:
                base = mean
            d = (mean - base) * 1e3
            ctx.points.write({"condition": cond.id, "point": j, "configuration": c.name, "axis": c.axis, "gain_n_m": k,
                              "repeat": cond.params["repeat"], "load_g": g, "deflection_mm": d[ax],
                              "dx_mm": d[0], "dy_mm": d[1], "dz_mm": d[2], **xyz_columns("", mean),
                              **pressure_columns(ctl.P_cmd),
                              "expected_mm_per_g": np.linalg.inv(ctl.expected_stiffness())[ax, ax] * 9.81,
                              "natural_mm_per_g": np.linalg.inv(0.5 * (ctl.K_nat + ctl.K_nat.T))[ax, ax] * 9.81})
            ctx.progress.advance_point()
        rig.set_load(None)

    def summarize(self, exp, pts, run_dir):
        from ...analysis.metrics import compliance_slope, variation_ratio_pct

        out = {}
        for (cfg, k), df in pts.groupby(["configuration", "gain_n_m"], sort=False):
            slopes = [compliance_slope(r["load_g"], r["deflection_mm"] * 1e-3)[0] for _, r in df.groupby("repeat")]
            pooled = compliance_slope(df["load_g"], df["deflection_mm"] * 1e-3)
            std = float(np.std(slopes, ddof=1)) if len(slopes) > 1 else float("nan")
            expected = float(df["expected_mm_per_g"].iloc[0])
            out.setdefault(cfg, {})[f"{k:g}"] = {
                "gain_n_m": float(k), "compliance_mm_per_g": pooled[0], "r2": pooled[2],
                "repeat_std_mm_per_g": std, "expected_mm_per_g": expected,
                "achieved_over_expected": pooled[0] / expected,
                # the same compliances per newton (a gram's weight is G_ACC mN), as interact speaks
                "compliance_mm_per_n": pooled[0] * MM_PER_G_TO_MM_PER_N, "repeat_std_mm_per_n": std * MM_PER_G_TO_MM_PER_N,
                "expected_mm_per_n": expected * MM_PER_G_TO_MM_PER_N}
        for cfg, rows in out.items():
            base = rows.get("0", {}).get("compliance_mm_per_g")
            for r in rows.values():
                r["variation_ratio_pct"] = variation_ratio_pct(r["compliance_mm_per_g"], base) if base else float("nan")
            ks = sorted(rows.values(), key=lambda r: r["gain_n_m"])
            rows_monotonic = all(a["compliance_mm_per_g"] > b["compliance_mm_per_g"] for a, b in zip(ks, ks[1:]))
            out[cfg] = {"gains": rows, "monotonic": bool(rows_monotonic)}
        return {"configurations": out}

    def compare_metrics(self, run):
        s = run.summary
        rows = {}
        for cfg, v in (s.get("configurations") or {}).items():
            for g, r in (v.get("gains") or {}).items():
                rows[f"{cfg} k={g}"] = r.get("compliance_mm_per_g")
        return [("compliance [mm/g]", rows)]

    def estimate_s(self, exp, conditions):
        """Each load is held hold_s (and the unloaded start too)."""
        return sum(c.points for c in conditions) * max(float(exp.hold_s), exp.average_samples / 40.0)

    def console_tables(self, summary):
        rows = []
        for cfg, v in (summary.get("configurations") or {}).items():
            for g, r in (v.get("gains") or {}).items():
                rows.append([cfg, r.get("gain_n_m"), r.get("compliance_mm_per_n"), r.get("compliance_mm_per_g"),
                             r.get("repeat_std_mm_per_n"), r.get("expected_mm_per_n"), r.get("achieved_over_expected"),
                             r.get("r2"), r.get("variation_ratio_pct")])
        return [("compliance along the loaded axis (pooled over repeats)",
                 ["configuration", "gain [N/m]", "compliance [mm/N]", "[mm/g]", "repeat std [mm/N]",
                  "expected [mm/N]", "achieved/expected", "r2", "change vs gain 0 [%]"], rows)]
