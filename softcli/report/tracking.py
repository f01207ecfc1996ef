"""Tracking runs (thesis figs 16, 18c-d, 19): paths, errors, pressures, centrelines, ellipsoids."""
from __future__ import annotations

import numpy as np

from .base import Plot, run_labels, slug
from .modelviews import N_ELLIPSOIDS, N_SNAPSHOTS, centreline_figure, ellipsoid_figure, pick_indices
from .rundata import fmt
from .style import figure_legend  # noqa: I001
from .style import group_key
from .style import (DESIRED, DOUBLE, MAX_HEIGHT, MEASURED, MODEL, label_top_and_side, new_figure, pressure_lines,
                    run_style, set_title, suptitle, views)

__all__ = ["path_figure", "pressures_figure", "errors_figure", "centreline_plot", "ellipsoid_plot", "plots",
           "tables", "common_conditions", "path_overlay_figure", "compare_plots"]


def _cond_stats(run, cond):
    s = (run.summary.get("conditions") or {}).get(cond) or {}
    return s


def path_figure(run, cond):
    df = run.points[run.points["condition"] == cond]
    ref, meas, mod = run.xyz(df, "_ref"), run.xyz(df, ""), run.xyz(df, "_model")
    s = _cond_stats(run, cond)
    fig = new_figure(DOUBLE, 6.0)
    gs = fig.add_gridspec(2, 2)
    series = [("desired", ref, DESIRED, "line"), ("measured", meas, dict(MEASURED, marker="o", ms=2.5), "line"),
              ("model (IK solution)", mod, MODEL, "line")]
    ax3, axt, axs = views(fig, (gs[0, 0], gs[0, 1], gs[1, 0]), series)
    ax = fig.add_subplot(gs[1, 1])
    i = run.col(df, "point")
    ax.plot(i, run.col(df, "error_mm"), color=MEASURED["color"], lw=1.0, marker="o", ms=2, label="measured − desired")
    ax.plot(i, run.col(df, "model_error_mm"), color=MODEL["color"], ls=":", lw=1.4, marker="^", ms=2,
            label="measured − model")
    unr = run.col(df, "reachable") == 0
    if unr.any():
        ax.plot(i[unr], run.col(df, "error_mm")[unr], "x", color="k", ms=6, label="unreachable (IK at bounds)")
    rmse = s.get("rmse_mm")
    if rmse is not None:
        ax.axhline(rmse, color=MEASURED["color"], ls="--", lw=0.8, label=f"RMSE {fmt(rmse)} mm")
    ax.set_xlabel("waypoint index [–]")
    ax.set_ylabel("tip position error [mm]")
    # headroom above the largest error for a one-column legend inside the frame (two columns ran
    # past the panel's right edge)
    ax.set_ylim(bottom=0, top=2.0 * max(np.nanmax(run.col(df, "error_mm")) if len(df) else 1.0, rmse or 0, 1e-3))
    ax.set_title("error along the path")
    ax.legend(loc="upper left", ncol=1)
    h, lab = axt.get_legend_handles_labels()
    figure_legend(fig, h, lab)
    suptitle(fig, f"Tracking, {cond}: {len(df)} points, RMSE {fmt(rmse)} mm, max {fmt(s.get('max_error_mm'))} mm"
             + (f", {int(unr.sum())} unreachable" if unr.any() else ""))
    return fig


def pressures_figure(run):
    conds = run.conditions()
    n = len(conds)
    fig = new_figure(DOUBLE, min(MAX_HEIGHT, 0.8 + 1.7 * n))
    for k, cond in enumerate(conds):
        df = run.points[run.points["condition"] == cond]
        ax = fig.add_subplot(n, 1, k + 1)
        P = np.column_stack([run.col(df, c) for c in run.pcols()])
        pressure_lines(ax, run.col(df, "point"), P)
        ax.set_title(f"{cond}: commanded chamber pressures")
        ax.set_xlabel("waypoint index [–]")
        top = np.nanmax(P) if P.size and np.isfinite(P).any() else 1.0
        ax.set_ylim(0, 1.3 * top if top > 0 else 1.0)
        ax.legend(loc="upper right", ncol=run.groups)
    suptitle(fig, "Tracking: chamber pressure profiles")
    return fig


def errors_figure(run):
    conds = run.conditions()
    fig = new_figure(DOUBLE if len(conds) > 3 else 3.5, 3.0)
    ax = fig.add_subplot(1, 1, 1)
    data = [run.col(run.points[run.points["condition"] == c], "error_mm") for c in conds]
    data = [d[np.isfinite(d)] for d in data]
    ax.boxplot(data, tick_labels=conds, showfliers=True)
    for k, c in enumerate(conds):
        r = _cond_stats(run, c).get("rmse_mm")
        if r is not None:
            ax.plot(k + 1, r, "D", color=DESIRED["color"], ms=4, label="RMSE" if k == 0 else None)
            ax.annotate(f"{fmt(r)} mm", (k + 1, r), xytext=(12, 0), textcoords="offset points", va="center")
    ax.set_xlabel("path")
    ax.set_ylabel("tip position error [mm]")
    top = max([float(np.max(d)) for d in data if len(d)] or [1.0])
    ax.set_ylim(0, 1.25 * top)
    ax.set_xlim(0.5, len(conds) + 0.9)
    set_title(ax, "Tracking: error per path (box: quartiles, diamond: RMSE)")
    if conds:
        ax.legend(loc="upper left")
    return fig


def _cases(run, cond, k):
    df = run.points[run.points["condition"] == cond]
    idx = pick_indices(len(df), k)
    sub = df.iloc[idx]
    P = np.column_stack([run.col(sub, c) for c in run.pcols()])
    return df, sub, P, run.col(sub, "point").astype(int).tolist()


def centreline_plot(run, cond):
    df, sub, P, idx = _cases(run, cond, N_SNAPSHOTS)
    return centreline_figure(run, f"Tracking — {cond}: model centrelines at the commanded pressures "
                                  f"({len(idx)} of {len(df)} points)",
                             [(cond, P, None, idx)], path_mm=run.xyz(df, "_ref"), measured_mm=run.xyz(df, ""))


def ellipsoid_plot(run, cond):
    df, sub, P, idx = _cases(run, cond, N_ELLIPSOIDS)
    return ellipsoid_figure(run, f"Tracking — {cond}: tip compliance ellipsoids along the path",
                            P, run.xyz(sub, ""), idx, path_mm=run.xyz(df, "_ref"))


def plots(run):
    out = []
    conds = run.conditions()
    for c in conds:
        out.append(Plot(f"tracking-{slug(c)}", f"{c}: desired, measured and model tip paths in 3D, top and side "
                                                f"views, and the error along the path.",
                        lambda c=c: path_figure(run, c)))
    if conds:
        out.append(Plot("tracking-pressures",
                        f"Commanded chamber pressures along each path ({group_key(run.groups)}).",
                        lambda: pressures_figure(run)))
        out.append(Plot("tracking-errors", "Distribution of the tip position error per path, with the RMSE.",
                        lambda: errors_figure(run)))
        c0 = conds[0]
        out.append(Plot("tracking-centreline", f"{c0}: the model's centreline at the commanded pressures of "
                                               f"{N_SNAPSHOTS} waypoints.", lambda: centreline_plot(run, c0)))
        out.append(Plot("tracking-ellipsoids", f"{c0}: the model's tip compliance ellipsoids along the path "
                                               f"(displacement under a force of the stated size in every direction).",
                        lambda: ellipsoid_plot(run, c0)))
    return out


def tables(run):
    from .base import md_table

    rows = []
    for c in run.conditions():
        s = _cond_stats(run, c)
        rows.append([c, s.get("points", "–"), fmt(s.get("rmse_mm")), fmt(s.get("model_rmse_mm")),
                     fmt(s.get("max_error_mm")), s.get("unreachable_points", "–")])
    return ("Tip position error per path (measured vs desired; model = the IK solution the pressures came from).\n\n"
            + md_table(["path", "n (points)", "RMSE [mm]", "RMSE vs model [mm]", "max error [mm]",
                        "unreachable points"], rows, name="tracking-paths"))


# ----------------------------------------------------------------------------- comparison of runs
def common_conditions(runs):
    common = None
    for r in runs:
        c = r.conditions()
        common = c if common is None else [x for x in common if x in c]
    return common or []


def path_overlay_figure(runs, cond, title):
    """Top and side views of the measured path of `cond` in each run, plus error along the path."""
    labs = run_labels(runs)
    fig = new_figure(DOUBLE, 3.4)
    axt = fig.add_subplot(1, 3, 1)
    axs = fig.add_subplot(1, 3, 2)
    axe = fig.add_subplot(1, 3, 3)
    r0 = runs[0]
    d0 = r0.points[r0.points["condition"] == cond]
    ref = r0.xyz(d0, "_ref")
    axt.plot(ref[:, 0], ref[:, 1], label="desired", **DESIRED)
    axs.plot(ref[:, 0], ref[:, 2], label="desired", **DESIRED)
    for j, (r, lab) in enumerate(zip(runs, labs)):
        d = r.points[r.points["condition"] == cond]
        m = r.xyz(d, "")
        kw = dict(run_style(j), lw=1.0, ms=2.5, markevery=max(1, len(m) // 12))
        axt.plot(m[:, 0], m[:, 1], label=lab, **kw)
        axs.plot(m[:, 0], m[:, 2], label=lab, **kw)
        e = np.linalg.norm(m - r.xyz(d, "_ref"), axis=1)
        axe.plot(r.col(d, "point"), e, label=lab, **kw)
    label_top_and_side(axt, axs, legend=False)
    axe.set_xlabel("waypoint index [–]")
    axe.set_ylabel("tip error |measured − desired| [mm]")
    axe.set_ylim(bottom=0)
    axe.set_title("error along the path")
    h, lab = axt.get_legend_handles_labels()
    figure_legend(fig, h, lab)
    suptitle(fig, title)
    return fig


def compare_plots(runs):
    """Overlays of every run's measured path, per condition all runs share."""
    out = []
    for c in common_conditions(runs):
        out.append(Plot(f"compare-tracking-{slug(c)}",
                        f"{c}: measured paths of every run over the desired one, and the error along the path.",
                        lambda c=c: path_overlay_figure(runs, c, f"Comparison of {len(runs)} tracking runs: {c}")))
    return out
