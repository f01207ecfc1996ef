"""kind: ramp: one group's pressure stepped from 0 to p_max_bar; measured and modelled tip at each step.

Its summary: the largest |tip x| [mm], and `shear_x_per_z`, the least-squares slope of the measured minus
the modelled tip x (the model at the pressures the regulators reported) against the modelled tip z: a
tracker shear of s shows as s."""
from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np

from softcli.experiments.fields import Common
from softcli.experiments.kinds.base import ExperimentKind, metrics_per_row
from softcli.experiments.runtypes import Condition
from softcli.experiments.steps import dwell, reached_pressures

HERE = Path(__file__).resolve().parent


class Ramp(Common):
    kind: Literal["ramp"]
    group: int = 1
    steps: int = 4
    p_max_bar: float = 1.0


class RampKind(ExperimentKind):  # registered by its entry point (softcli.kinds), not by @register
    name = "ramp"
    title = "Pressure ramp"
    spec = Ramp
    help = "One group's pressure stepped up; measured against modelled tip (a lab's own kind)."
    order = 50
    columns = ("condition", "point", "p_bar", "x", "y", "z", "x_model", "y_model", "z_model")
    gallery_file = str(HERE / "ramp.yaml")
    gallery_figures = ("ramp-tip",)

    def gallery_reduce(self, d):
        d["steps"] = min(int(d.get("steps", 4)), 3)
        return d

    def build(self, exp, model):
        if not 1 <= exp.group <= model.n_groups:
            from softcli.errors import InputError

            raise InputError(f"group = {exp.group}: allowed 1 to {model.n_groups}")
        return [Condition(id="ramp", label=f"ramp group {exp.group}", params={}, points=exp.steps)]

    def execute(self, cond, ctx):
        exp, model = ctx.exp, ctx.model
        for i, p in enumerate(np.linspace(0.0, exp.p_max_bar, exp.steps)):
            P = np.zeros(model.n_groups)
            P[exp.group - 1] = p
            mean, samples = dwell(ctx, exp.dwell_s, cond.id, i, P, exp.average_samples)
            # the model at the pressures the regulators reported over the averaged samples
            tip = model.forward(np.minimum(reached_pressures(samples, P), model.pressure_max_bar)).tip
            ctx.points.write({"condition": cond.id, "point": i, "p_bar": float(p), "x": mean[0], "y": mean[1],
                              "z": mean[2], "x_model": tip[0], "y_model": tip[1], "z_model": tip[2]})
            ctx.progress.advance_point()

    def summarize(self, exp, points, run):
        dx = (points["x"] - points["x_model"]).to_numpy()
        z = points["z_model"].to_numpy()
        return {"conditions": {"ramp": {"max_x_mm": float(points["x"].abs().max() * 1e3),
                                        "shear_x_per_z": float(dx @ z / (z @ z))}}}

    def plots(self, run):
        from softcli.report.base import Plot
        from softcli.report.style import SINGLE, new_figure

        def make():
            fig = new_figure(SINGLE, 2.6)
            ax = fig.add_subplot(111)
            ax.plot(run.points["p_bar"], run.points["x"] * 1e3, "o-", label="measured")
            ax.plot(run.points["p_bar"], run.points["x_model"] * 1e3, "s--", label="model")
            ax.set_xlabel("pressure [bar]")
            ax.set_ylabel("tip x [mm]")
            ax.legend()
            return fig

        return [Plot("ramp-tip", "Tip x against the ramped pressure, measured and modelled.", make)]

    def tables(self, run):
        return f"{len(run.points)} steps of the ramp.\n"

    def compare_metrics(self, run):
        return metrics_per_row(run.summary.get("conditions"), {"max tip x [mm]": "max_x_mm"})
