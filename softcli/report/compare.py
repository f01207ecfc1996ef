"""Overlays of runs of one kind (nominal vs calibrated model, law A vs law B, ...).

Figures go into the output directory's figures/ as compare-*; the comparison section of its report.md
lists the runs (what differs: law, modulus, effects, seed) and their main metrics side by side.
"""
from __future__ import annotations

import numpy as np

from .base import Plot, md_table, run_labels, slug
from .rundata import fmt, kind_of_run
from .style import DOUBLE, MAX_HEIGHT, new_figure, run_colour

__all__ = ["LOWER_IS_BETTER", "change_text", "distinct_metrics", "metrics", "tables", "summary_figure", "plots"]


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


LOWER_IS_BETTER = ("rmse", "error", "penetration", "moved", "contact")  # metric names where less is better


def change_text(old, new, metric: str = "") -> str:
    """The relative change from `old` to `new` in words: "12.3 % lower (better)", "7.0 % higher (worse)";
    better/worse only for metrics where less is plainly better (errors, RMSE, obstacle moved)."""
    if not (isinstance(old, (int, float)) and isinstance(new, (int, float))) or not old or not np.isfinite(old) \
            or not np.isfinite(new):
        return "–"
    pct = 100.0 * (new - old) / abs(old)
    if abs(pct) < 0.05:
        return "no change"
    word = "higher" if pct > 0 else "lower"
    verdict = ""
    if any(k in metric.lower() for k in LOWER_IS_BETTER):
        verdict = " (worse)" if pct > 0 else " (better)"
    return f"{abs(pct):.1f} % {word}{verdict}"


def distinct_metrics(per_run: list[list[tuple[str, dict]]]) -> list[int]:
    """Indices of the metrics (of the first run's list) worth a chart: one whose values equal an earlier
    metric's in every run (RMSE vs model that is the RMSE) is left out, so no chart is drawn twice."""
    keep = []
    for mi, (_, _) in enumerate(per_run[0]):
        def vals(m):
            return [tuple(sorted((k, None if v is None else round(float(v), 12)) for k, v in p[m][1].items()))
                    if m < len(p) else None for p in per_run]
        if not any(vals(mi) == vals(k) for k in keep):
            keep.append(mi)
    return keep


def tables(run, others) -> str:
    runs = [run] + list(others)
    labs = run_labels(runs)
    d = [_diff(r) for r in runs]
    keys = list(d[0])
    out = [f"{len(runs)} {run.kind} runs overlaid (colours and line styles in the figures in this order).\n",
           md_table(["run", "directory"] + keys,
                    [[f"`{lab}`", f"`{r.name}`"] + [x[k] for k in keys] for lab, r, x in zip(labs, runs, d)],
                    align=["l"] * (len(keys) + 2), name="compare-runs")]
    per = [metrics(r) for r in runs]
    for mi, (name, _) in enumerate(per[0]):
        rows_all = list(dict.fromkeys(k for p in per if mi < len(p) for k in p[mi][1]))
        rows = []
        for row in rows_all:
            vals = [p[mi][1].get(row) if mi < len(p) else None for p in per]
            line = [row] + [fmt(v) for v in vals]
            if len(runs) == 2:
                line.append(change_text(vals[0], vals[1], name))
            rows.append(line)
        head = [name] + [f"`{lab}`" for lab in labs] + ([f"`{labs[1]}` vs `{labs[0]}`"] if len(runs) == 2 else [])
        out.append("\n" + md_table(head, rows, name=f"compare-{slug(name)}"))
    return "\n".join(out) + "\n"


# ----------------------------------------------------------------------------- figures
def summary_figure(run, others):
    runs = [run] + list(others)
    labs = run_labels(runs)
    per = [metrics(r) for r in runs]
    keep = distinct_metrics(per)
    n = max(1, len(keep))
    fig = new_figure(DOUBLE, min(MAX_HEIGHT, 0.9 + 2.3 * n))
    hatches = ["", "//", "..", "xx", "\\\\", "oo", "--"]
    for pos, mi in enumerate(keep):
        name = per[0][mi][0]
        ax = fig.add_subplot(n, 1, pos + 1)
        rows = list(dict.fromkeys(k for p in per if mi < len(p) for k in p[mi][1]))
        x = np.arange(len(rows))
        w = 0.8 / len(runs)
        for j, (p, lab) in enumerate(zip(per, labs)):
            vals = [p[mi][1].get(r) if mi < len(p) else None for r in rows]
            vals = [np.nan if v is None else float(v) for v in vals]
            ax.bar(x - 0.4 + w * (j + 0.5), vals, w, color=run_colour(j), hatch=hatches[j % len(hatches)],
                   edgecolor="white" if j % len(hatches) else None, lw=0.3, label=lab)
        many = len(rows) > 4 or max((len(str(r)) for r in rows), default=0) * len(rows) > 60
        ax.set_xticks(x, rows, rotation=30 if many else 0, ha="right" if many else "center")
        ax.set_ylabel(name)
        ax.set_xlabel("condition")
        ax.legend(loc="lower left", bbox_to_anchor=(0, 1.0), ncol=min(len(runs), 4), frameon=False, borderaxespad=0.2)
    fig.suptitle(f"Comparison of {len(runs)} {run.kind} runs: main metrics per condition")
    return fig


def plots(run, others):
    """The summary figure of every comparison, then the kind's own overlays (its compare_plots)."""
    runs = [run] + list(others)
    per = [metrics(r) for r in runs]
    left = [per[0][i][0] for i in range(len(per[0])) if i not in distinct_metrics(per)]
    extra = f" ({', '.join(left)}: the same values as a metric shown, not drawn again)" if left else ""
    out = [Plot("compare-summary", f"Main metrics of the {len(runs)} runs side by side{extra}.",
                lambda: summary_figure(run, others))]
    return out + kind_of_run(run).compare_plots(runs)
