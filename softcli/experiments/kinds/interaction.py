"""Active interaction (docs/protocols.md): a fixed pose, a gain per stage, a scripted push (sim) or a finger."""
from __future__ import annotations

from typing import Literal

import numpy as np

from ...config import ConfigModel
from ...rig.base import Load, ScriptedLoads
from ...units import G_ACC
from ..fields import Common, Field, Gains3, NonNeg, Pos, Real
from ..runtypes import Condition
from ..steps import AXES, check_gains_at, check_pressures, dwell, start_controller
from .base import ExperimentKind, RunView, metrics_per_row, register

__all__ = ["Stage", "Interaction", "InteractionKind", "push_profile"]


class Stage(ConfigModel):
    """One interaction stage: a gain and a scripted push (sim) / a finger (hardware)."""

    gains_n_m: Gains3
    axis: Literal["x", "y", "z"]
    amplitude_n: Real = 0.03
    duration_s: Pos = 8.0


class Interaction(Common):
    kind: Literal["interaction"]
    pressures_bar: list[NonNeg] = Field(default_factory=lambda: [0.5, 0.0, 0.0])
    stages: list[Stage]


def _push_window(df, force_column):
    """The rows of a stage from its push on: a serial rig logs every frame it queued, including
    those of the settling before the push (the pressures rising from the previous stage), which are
    no part of the compliance; the simulated rig hands over only the frame at the push's start.
    From one tracker frame (25 ms) before the first row with a force; every row if none has one."""
    pushed = df.index[df[force_column].abs() > 0]
    if len(pushed) == 0:
        return df
    t0 = float(df.loc[pushed[0], "t"]) - 0.025
    return df[df["t"] >= t0 - 1e-9]


def _times(v, k):
    return None if v is None else v * k


def push_profile(axis: int, amplitude_n: float, duration_s: float, t0: float):
    """Scripted finger: +push, release, -push, release, each a quarter of the stage (smooth ramps)."""
    q = duration_s / 4

    def f(t):
        tau = t - t0
        out = np.zeros(3)
        if 0 <= tau < duration_s:
            phase = int(tau // q)
            sign = (1, 0, -1, 0)[min(phase, 3)]
            ramp = min(1.0, (tau % q) / (0.2 * q), (q - tau % q) / (0.2 * q))
            out[axis] = sign * amplitude_n * ramp
        return out

    return f


@register
class InteractionKind(ExperimentKind):
    name = "interaction"
    title = "Active interaction"
    spec = Interaction
    command = "interact"
    default_file = "interaction.yaml"
    help = "Active interaction: scripted or live perturbations at a fixed pose."
    order = 4
    figures = "softcli.report.interaction"  # its plots, tables and overlays
    plots_from_log = True  # its figures come from log.csv
    columns = ("condition", "point", "axis", "kx", "ky", "kz", "amplitude_n", "expected_mm_per_n")
    requires = (ScriptedLoads,)  # the scripted push (a finger, announced, on hardware)

    gallery_file, gallery_figures = "interaction.yaml", ("interaction-time",)

    def gallery_reduce(self, d):
        """The gallery's quick cut (softcli.report.gallery, reduced): stages of 1 s at most."""
        for s in d["stages"]:
            s["duration_s"] = min(float(s.get("duration_s", 2.0)), 1.0)
        return d

    def build(self, exp, model):
        check_pressures(model, exp.pressures_bar, "pressures_bar")
        out = []
        for i, st in enumerate(exp.stages):
            check_gains_at(model, exp.pressures_bar, st.gains_n_m, f" at stage {i + 1}")
            out.append(Condition(id=f"stage{i + 1}-{st.axis}", label=f"interaction K={st.gains_n_m} push ±{st.axis}",
                                 params={"stage": st}, points=1))
        return out

    def execute(self, cond, ctx):
        exp, rig, model = ctx.exp, ctx.rig, ctx.model
        st = cond.params["stage"]
        ax = AXES.index(st.axis)
        p_ref = model.forward(exp.pressures_bar, warm=False).tip
        ctl, P = start_controller(ctx, p_ref, st.gains_n_m)
        rig.set_load(None)
        rig.set_pressures(P)
        rig.wait(0.5)
        prof = push_profile(ax, st.amplitude_n, st.duration_s, rig.time())
        rig.set_load(Load("profile", profile=prof))
        mean, valid = dwell(ctx, st.duration_s, cond.id, 0, P, 1, ref=p_ref, K=np.diag(st.gains_n_m),
                            force=lambda t, p: prof(t), ctl=ctl, known_load=False)
        rig.set_load(None)
        ctx.points.write({"condition": cond.id, "point": 0, "axis": st.axis,
                          "kx": st.gains_n_m[0], "ky": st.gains_n_m[1], "kz": st.gains_n_m[2], "amplitude_n": st.amplitude_n,
                          "expected_mm_per_n": np.linalg.inv(ctl.expected_stiffness())[ax, ax] * 1e3})
        ctx.progress.advance_point()

    def summarize(self, exp, pts, run):
        log = RunView.of(run).log  # the view's log.csv (a directory is viewed as well)
        out = {}
        for cond, df in log.groupby("condition", sort=False):
            ax = cond.split("-")[-1]
            df = _push_window(df, f"f{ax}")
            d = df[ax] - df[f"{ax}_ref"]
            f = df[f"f{ax}"]
            slope = float(np.polyfit(f, d, 1)[0] * 1e3) if f.abs().max() > 0 else float("nan")
            out[cond] = {"max_displacement_mm": float(d.abs().max() * 1e3), "compliance_mm_per_n": slope,
                         "expected_mm_per_n": float(pts.loc[pts["condition"] == cond, "expected_mm_per_n"].iloc[0])}
        return {"stages": out}

    def estimate_s(self, exp, conditions):
        """Each stage: half a second to settle, then its push."""
        return sum(0.5 + st.duration_s for st in exp.stages)

    def console_tables(self, summary):
        to_g = G_ACC * 1e-3  # mm/N -> mm/g: a gram's weight is G_ACC mN
        rows = [[c, v.get("compliance_mm_per_n"), _times(v.get("compliance_mm_per_n"), to_g), v.get("expected_mm_per_n"),
                 v.get("max_displacement_mm")] for c, v in (summary.get("stages") or {}).items()]
        return [("compliance under the scripted push",
                 ["stage", "compliance [mm/N]", "[mm/g]", "expected [mm/N]", "max displacement [mm]"], rows)]

    def compare_metrics(self, run):
        return metrics_per_row(run.summary.get("stages"), {
            "compliance [mm/N]": "compliance_mm_per_n",
            "max displacement [mm]": "max_displacement_mm",
        })
