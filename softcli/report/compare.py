"""Overlays of runs of one kind (nominal vs calibrated model, law A vs law B, ...).

Figures go into the first run's figures/ as compare-*.png; the comparison section of its report.md
lists the runs (what differs: law, modulus, effects, seed) and their main metrics side by side.
"""
from __future__ import annotations

import numpy as np

from .base import Plot, md_table, run_labels
from .rundata import fmt, kind_of_run
from .style import new_figure, run_colour

__all__ = ["metrics", "tables", "summary_figure", "plots"]


# ----------------------------------------------------------------------------- metrics side by side
def metrics(run) -> list[tuple[str, dict]]:
    """[(metric name with unit, {row label: value})]: what a comparison puts side by side (the kind's)."""
    return kind_of_run(run).compare_metrics(run)


def _diff(run) -> dict:
    m = (run.meta.get("robot") or {}).get("modulus") or {}
    eff = (run.meta.get("robot") or {}).get("effects") or {}
    return {"law": run.exp.get("law", "–"), "seed": run.meta.get("seed", "–"),
            "modulus ΔE [kPa]": fmt(m.get("delta_kpa")) if m else "–",
            "model effects": ", ".join(sorted(eff)) or "none",
            "rig effects": ", ".join(sorted(((run.meta.get("rig") or {}).get("effects") or {}))) or "none",
            "status": run.status}


def tables(run, others) -> str:
    runs = [run] + list(others)
    labs = run_labels(runs)
    d = [_diff(r) for r in runs]
    keys = list(d[0])
    out = [f"{len(runs)} {run.kind} runs overlaid (colours in the figures in this order).\n",
           md_table(["run"] + keys, [[f"`{lab}`"] + [x[k] for k in keys] for lab, x in zip(labs, d)],
                    align=["l"] * (len(keys) + 1))]
    per = [metrics(r) for r in runs]
    for mi, (name, _) in enumerate(per[0]):
        rows_all = list(dict.fromkeys(k for p in per if mi < len(p) for k in p[mi][1]))
        rows = []
        for row in rows_all:
            vals = [p[mi][1].get(row) if mi < len(p) else None for p in per]
            line = [row] + [fmt(v) for v in vals]
            if len(runs) == 2 and all(isinstance(v, (int, float)) for v in vals) and vals[0]:
                line.append(f"{100 * (vals[1] - vals[0]) / abs(vals[0]):+.1f} %")
            rows.append(line)
        head = [name] + [f"`{lab}`" for lab in labs] + (["change"] if len(runs) == 2 else [])
        out.append("\n" + md_table(head, rows))
    return "\n".join(out) + "\n"


# ----------------------------------------------------------------------------- figures
def summary_figure(run, others):
    runs = [run] + list(others)
    labs = run_labels(runs)
    per = [metrics(r) for r in runs]
    n = len(per[0])
    fig = new_figure(12, 3.6 * max(1, n) + 0.6)
    for mi, (name, _) in enumerate(per[0]):
        ax = fig.add_subplot(max(1, n), 1, mi + 1)
        rows = list(dict.fromkeys(k for p in per if mi < len(p) for k in p[mi][1]))
        x = np.arange(len(rows))
        w = 0.8 / len(runs)
        for j, (p, lab) in enumerate(zip(per, labs)):
            vals = [p[mi][1].get(r) if mi < len(p) else None for r in rows]
            vals = [np.nan if v is None else float(v) for v in vals]
            ax.bar(x - 0.4 + w * (j + 0.5), vals, w, color=run_colour(j), label=lab)
        ax.set_xticks(x, rows, rotation=30 if len(rows) > 6 else 0, ha="right" if len(rows) > 6 else "center",
                      fontsize=7)
        top = np.nanmax([v for p in per if mi < len(p) for v in (p[mi][1].values()) if v is not None] or [1.0])
        if np.isfinite(top) and top > 0:
            ax.set_ylim(0, 1.3 * top)  # room for the legend above the bars
        ax.set_ylabel(name)
        ax.set_title(f"{name} per condition, per run")
        ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Comparison of {len(runs)} {run.kind} runs")
    fig.tight_layout()
    return fig


def plots(run, others):
    """The summary figure of every comparison, then the kind's own overlays (its compare_plots)."""
    runs = [run] + list(others)
    out = [Plot("compare-summary", f"Main metrics of the {len(runs)} runs side by side.",
                lambda: summary_figure(run, others))]
    return out + kind_of_run(run).compare_plots(runs)
