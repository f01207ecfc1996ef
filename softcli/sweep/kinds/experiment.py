"""`task: experiment`: one experiment file over a grid of its parameters and seeds.

    task: experiment
    name: tracking-grid
    experiment: ../tracking.yaml     # relative to this file (or the working directory)
    robot: null                      # optional robot config file
    axes:                            # any key of the experiment file (dotted; list items by index)
      dwell_s: {list: [0.1, 0.3]}
      rig.tracker.noise_mm: {list: [0.1, 0.3]}
      seed: {list: [0, 1]}
    report: false                    # build each run's figures and report.md (slower)

Each point of the axes is one run on the simulated rig (a task), kept as runs/<task>/ (the run
directory the experiment runner writes), and one row: the swept values, `run_dir`, `status` and every number
of the run's summary.json, flattened to dotted columns (conditions.circle.rmse_mm, ...).
"""
from __future__ import annotations

import copy
import io
import json
import tarfile
import tempfile
from pathlib import Path
from typing import Literal

import numpy as np
from pandas.api.types import is_bool_dtype, is_numeric_dtype
from pydantic import Field

from .. import adapters
from ..spec import SweepModel, expand, parse_axes, set_dotted, validate
from . import Plan, Task, TaskOutput

__all__ = ["ExperimentSweep", "load", "run", "flatten", "figures", "summary"]

UNIT = "runs"
MAX_METRICS = 6


class ExperimentSweep(SweepModel):
    task: Literal["experiment"]
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$")
    description: str = ""
    seed: int = Field(0, ge=0, le=2**31 - 1)
    experiment: str
    robot: str | None = None
    axes: dict = Field(default_factory=dict)
    report: bool = False
    figures: bool = True


def _resolve(path: str, base_dir: Path) -> Path:
    p = Path(path)
    if not p.is_absolute() and not p.exists() and (base_dir / p).exists():
        p = base_dir / p
    return p


def load(data: dict, source: str, base_dir: Path) -> Plan:
    spec = validate(ExperimentSweep, data, source)
    exp_path = _resolve(spec.experiment, base_dir)
    if not exp_path.is_file():
        raise adapters.InputError(f"{source}: experiment = {spec.experiment!r}: file not found "
                                  f"(looked in the working directory and in {base_dir})")
    try:
        base = adapters.experiment_dict(exp_path)
        robot = adapters.default_robot_dict(str(_resolve(spec.robot, base_dir))) if spec.robot else None
    except adapters.InputError as e:
        raise adapters.InputError(f"{source}: {e}") from None
    points = expand(parse_axes(f"{source}: axes", spec.axes), spec.seed)
    tasks, exps = [], []
    for i, point in enumerate(points):
        d = copy.deepcopy(base)
        for k, v in point.items():
            set_dotted(d, k, v, f"{source}: axes.{k} = {v!r}")
        where = f"{source}: axes " + ", ".join(f"{k} = {v!r}" for k, v in point.items())
        adapters.check_experiment(d, where if point else source)
        exps.append(d)
        tasks.append(Task(id=f"r{i:04d}", kind="experiment", params=dict(point),
                          payload={"experiment": d, "robot": robot, "report": spec.report}))
    return Plan(kind="experiment", name=spec.name, unit=UNIT, spec=spec.model_dump(), tasks=tasks,
                fingerprint_inputs={"experiments": exps, "robot": robot},
                figures=figures if spec.figures else None, summary=summary)


def flatten(obj, prefix: str = "") -> dict:
    """Nested summary -> {dotted key: number | bool | str}; lists become JSON text."""
    out = {}
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.update(flatten(v, f"{prefix}{k}."))
        return out
    key = prefix[:-1]
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        out[key] = obj
    elif isinstance(obj, (int, float, np.integer, np.floating)):
        out[key] = float(obj)
    else:
        out[key] = json.dumps(adapters.plain(obj))
    return out


def run(task: Task) -> TaskOutput:
    import pandas as pd

    pl = task.payload
    with tempfile.TemporaryDirectory(prefix="softcli-sweep-") as tmp:
        robot_path = adapters.write_robot(pl["robot"], tmp)
        res = adapters.run_experiment(pl["experiment"], out=str(Path(tmp) / "out"), seed=None,
                                      report=pl["report"], robot_path=robot_path)
        if res["status"] != "complete":
            raise RuntimeError(f"run ended {res['status']}: {res['summary'].get('reason')}")
        buf = io.BytesIO()
        with tarfile.open(fileobj=buf, mode="w:gz") as tar:
            tar.add(res["run_dir"], arcname=".")
    row = dict(task.params)
    row["run_dir"] = f"runs/{task.id}"
    row.update({k: v for k, v in flatten(res["summary"]).items() if k not in row})
    return TaskOutput(rows=pd.DataFrame([row]), files=buf.getvalue())


def _metrics(df, params) -> list[str]:
    num = [c for c in df.columns if c not in params and c != "run_dir"
           and is_numeric_dtype(df[c]) and not is_bool_dtype(df[c]) and df[c].notna().any()]
    num.sort(key=lambda c: (0 if "rmse" in c else 1 if "error" in c else 2, c))
    return num[:MAX_METRICS]


def summary(df, plan: Plan) -> dict:
    params = list(plan.spec.get("axes", {}))
    out = {"runs": int(len(df))}
    for m in _metrics(df, params):
        out[m] = {"mean": float(df[m].mean()), "min": float(df[m].min()), "max": float(df[m].max())}
    return adapters.plain(out)


def _styled(build):
    """`build` under the house style, matplotlib imported only when drawn (softcli.figstyle.styled)."""
    from ...figstyle import styled

    return styled(build)


def _save_all(built, out_dir: Path) -> list[str]:
    from ...figstyle import save_all

    return save_all(built, out_dir)


def figures(df, out_dir: Path, plan: Plan) -> list[str]:
    """Each metric against each swept parameter: every run, and the mean per value (house style)."""
    return _save_all(build_figures(df, plan), out_dir)


def _wrap_key(label: str, width_in: float, pt: float = 8.0) -> str:
    """A dotted key's label in lines that fit width_in inches, broken after its dots (never inside a word)."""
    from ...report.style import fit_text

    n = max(12, int(width_in * 72.0 / (0.62 * pt)))
    lines, cur = [], ""
    for part in [x + "." for x in label.split(".")[:-1]] + [label.split(".")[-1]]:
        if cur and len(cur) + len(part) > n:
            lines.append(cur)
            cur = ""
        cur += part
    lines.append(cur)
    return "\n".join(fit_text(x, width_in, pt) if len(x) > n else x for x in lines)


@_styled
def build_figures(df, plan: Plan) -> list:
    """[(file name, Figure)] of figures(): nothing is written."""
    from matplotlib.lines import Line2D

    from ...report.style import (DOUBLE, MEASURED, OKABE_ITO, SINGLE, figure_legend, new_figure, panel_width,
                                 quantity_label, suptitle)

    params = list(plan.spec.get("axes", {}))
    metrics = _metrics(df, params)
    out = []
    runs_st = dict(ls="none", marker="o", ms=3, alpha=0.6, color=MEASURED["color"])
    mean_st = dict(ls="--", marker="s", ms=3.5, color=OKABE_ITO["vermillion"], lw=1.2)
    for p in params:
        if not metrics:
            break
        n = len(metrics)
        cols = min(3, n)
        rows = (n + cols - 1) // cols
        fig = new_figure(DOUBLE if cols > 1 else SINGLE, 0.9 + 1.9 * rows)
        numeric = is_numeric_dtype(df[p]) and not is_bool_dtype(df[p])
        levels = sorted(df[p].unique(), key=lambda v: (str(type(v)), v))
        xs = df[p].to_numpy(float) if numeric else np.array([levels.index(v) for v in df[p]], float)
        for k, m in enumerate(metrics):
            ax = fig.add_subplot(rows, cols, k + 1)
            ax.plot(xs, df[m], **runs_st)
            mean = df.groupby(p)[m].mean()
            mx = mean.index.to_numpy(float) if numeric else np.array([levels.index(v) for v in mean.index], float)
            order = np.argsort(mx)
            ax.plot(mx[order], mean.to_numpy()[order], **mean_st)
            w = 0.8 * panel_width(ax)
            ax.set_xlabel(_wrap_key(quantity_label(p), w))
            ax.set_ylabel(_wrap_key(quantity_label(m), 0.7 * (fig.get_figheight() - 0.9) / rows))
            if not numeric:
                ax.set_xticks(range(len(levels)), [str(v) for v in levels])
        handles = [Line2D([], [], label="runs", **runs_st), Line2D([], [], label="mean per value", **mean_st)]
        figure_legend(fig, handles, ["runs", "mean per value"])
        suptitle(fig, f"{plan.name}: metrics against {p} ({len(df)} runs)")
        out.append((f"experiment-vs-{p.replace('.', '-')}.png", fig))
    return out
