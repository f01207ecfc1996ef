"""Avoidance runs (thesis figs 37-41): the obstacle (initial and final), the robot's outer contour
and the path per strategy; obstacle displacement; error outside the softened region; pressures."""
from __future__ import annotations

import numpy as np
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.patches import Circle

from .base import Plot, heading, md_table, run_labels, slug
from .rundata import fmt
from .style import figure_legend  # noqa: I001
from .style import (CONTOUR, DESIRED, DOUBLE, MAX_HEIGHT, MEASURED, OBSTACLE, OKABE_ITO, SINGLE, new_figure,
                    pressure_style, run_colour, run_style, set_title, shade_region, suptitle)

__all__ = ["SWEPT", "STRATEGY_COLOURS", "STRATEGY_NAMES", "top_figure", "metrics_figure", "pressures_figure",
           "plots", "tables", "avoidance_figure", "compare_plots"]

SWEPT = "#d9f0d3"  # light green: the area the robot's cross-section swept
STRATEGY_COLOURS = {"none": OKABE_ITO["black"], "region": OKABE_ITO["blue"], "full": OKABE_ITO["orange"]}
STRATEGY_STYLES = {"none": ("-", "o"), "region": ("--", "s"), "full": (":", "^")}
STRATEGY_NAMES = {"none": "no regulation (k = 0)", "region": "region-gated softening", "full": "full-path softening"}
STRATEGY_SHORT = {"none": "none (k = 0)", "region": "region-gated", "full": "full path"}


def _runs(run):
    """[(path name, run spec, [(strategy, condition, points df)])] in recorded order."""
    df = run.points
    specs = {((r.get("path") or {}).get("name")): r for r in (run.exp.get("runs") or []) if isinstance(r, dict)}
    groups: dict = {}
    for cond in run.conditions():
        d = df[df["condition"] == cond]
        strat = str(d["strategy"].iloc[0]) if "strategy" in d.columns else cond.rsplit("-", 1)[-1]
        path = cond[: -len(strat) - 1] if cond.endswith("-" + strat) else cond
        groups.setdefault(path, []).append((strat, cond, d))
    return [(p, specs.get(p, {}), g) for p, g in groups.items()]


def _soft(run):
    k = run.exp.get("softening_n_m") or []
    return "(" + ", ".join(f"{v:g}" for v in k) + ") N/m" if k else ""


def _spans(run, d):
    """Contiguous runs of waypoints with in_region = 1: [(first, last)]."""
    i, m = run.col(d, "point"), run.col(d, "in_region") == 1
    out, start, prev = [], None, None
    for k, on in zip(i, m):
        if on and start is None:
            start = k
        if not on and start is not None:
            out.append((start, prev))
            start = None
        prev = k
    if start is not None:
        out.append((start, prev))
    return out


def _shade(run, ax, d, label="softened region"):
    for n, (a, b) in enumerate(_spans(run, d)):
        shade_region(ax, a, b, label=label if n == 0 else None)


def _strategy_text(run, spec, strat):
    reg = spec.get("region_points") or []
    period = spec.get("region_period")
    if strat == "region" and len(reg) == 2:
        every = f" of every {period}" if period else ""
        return f"region-gated softening, K = {_soft(run)} on points {reg[0]}–{reg[1]}{every}"
    if strat == "full":
        return f"full-path softening, K = {_soft(run)}"
    return STRATEGY_NAMES.get(strat, strat)


def _obstacle(run, spec, d):
    ob = spec.get("obstacle") or {}
    c0 = np.asarray(ob.get("centre_m") or [np.nan, np.nan], float) * 1e3
    r = float(ob.get("radius_m") or (run.meta.get("rig") or {}).get("obstacle", {}).get("radius_m") or 0.02) * 1e3
    ox, oy = run.col(d, "obstacle_x") * 1e3, run.col(d, "obstacle_y") * 1e3
    ok = np.isfinite(ox) & np.isfinite(oy)
    track = np.column_stack([ox[ok], oy[ok]])
    if not np.all(np.isfinite(c0)) and len(track):
        c0 = track[0]
    c1 = track[-1] if len(track) else c0
    return c0, c1, r, track


def _circles(centres, r, n=36):
    t = np.linspace(0, 2 * np.pi, n)
    ring = np.column_stack([np.cos(t), np.sin(t)]) * r
    return [c[None, :] + ring for c in centres if np.all(np.isfinite(c))]


def top_figure(run, path, spec, strategies):
    n = len(strategies)
    fig = new_figure(DOUBLE if n > 1 else SINGLE, 3.7 if n > 1 else 4.2)
    R = run.outer_radius_m * 1e3
    legend = {}
    for j, (strat, cond, d) in enumerate(strategies):
        ax = fig.add_subplot(1, n, j + 1)
        ref, meas = run.xyz(d, "_ref"), run.xyz(d, "")
        c0, c1, r, track = _obstacle(run, spec, d)
        ax.add_patch(Circle(c1, r, color=OBSTACLE, alpha=0.45, lw=0, label="obstacle, final", zorder=1))
        ax.add_patch(Circle(c0, r, fill=False, ec="k", ls="--", lw=1.0, label="obstacle, initial", zorder=2))
        if len(track) > 1 and np.ptp(track, axis=0).max() > 0.05:
            ax.plot(track[:, 0], track[:, 1], "-", color="0.3", lw=0.8, label="obstacle centre")
        ok = np.all(np.isfinite(meas), axis=1)
        tips = meas[ok, :2]
        near = np.zeros(len(tips), bool)
        for c in (c0, c1):
            if np.all(np.isfinite(c)):
                near |= np.hypot(*(tips - c).T) < r + R + 3.0
        # the swept cross-section (opaque, so the union is one even band) and, near the obstacle,
        # the outer contour at each measured tip point
        ax.add_collection(PatchCollection([Circle(c, R) for c in tips], facecolor=SWEPT, edgecolor="none",
                                          zorder=0.5, label="swept outer contour"))
        ring_at = tips[near]
        if len(ring_at) > 40:  # a helix passes the obstacle on every turn: 40 rings say it
            ring_at = ring_at[np.linspace(0, len(ring_at) - 1, 40).round().astype(int)]
        ax.add_collection(LineCollection(_circles(ring_at, R), colors=CONTOUR, lw=0.7, alpha=0.8, zorder=1.5,
                                         label=f"outer contour at the tip (r = {R:g} mm)"))
        ax.plot(ref[:, 0], ref[:, 1], label="desired", **DESIRED)
        inr = run.col(d, "in_region") == 1
        if strat != "none" and inr.any() and not inr.all():
            ax.plot(np.where(inr, ref[:, 0], np.nan), np.where(inr, ref[:, 1], np.nan), "-",
                    color=OKABE_ITO["yellow"], lw=4, alpha=0.8, label="softened region", zorder=1)
        ax.plot(meas[:, 0], meas[:, 1], label="measured", **dict(MEASURED, lw=1.2))
        s = (run.summary.get("conditions") or {}).get(cond, {})
        set_title(ax, f"{STRATEGY_NAMES.get(strat, strat)}\nobstacle moved {fmt(s.get('obstacle_displacement_mm'))} mm"
                      f"\nRMSE outside: {fmt(s.get('rmse_outside_region_mm'))} mm")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_aspect("equal", adjustable="box")
        allp = np.vstack([ref[:, :2], meas[ok, :2], (c0 + r)[None], (c0 - r)[None], (c1 + r)[None], (c1 - r)[None]])
        allp = allp[np.all(np.isfinite(allp), axis=1)]
        lo, hi = allp.min(axis=0) - R - 2, allp.max(axis=0) + R + 2
        mid, half = 0.5 * (lo + hi), 0.5 * float((hi - lo).max())
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        for h, lab in zip(*ax.get_legend_handles_labels()):
            legend.setdefault(lab, h)
    suptitle(fig, heading(run, f"Obstacle avoidance, {path}: top view (x-y) per strategy"))
    if legend:
        figure_legend(fig, list(legend.values()), list(legend), max_cols=3)
    return fig


def metrics_figure(run, path, spec, strategies):
    fig = new_figure(DOUBLE, 5.6)
    axo = fig.add_subplot(2, 2, 1)
    axe = fig.add_subplot(2, 2, 2, sharex=axo)
    axc = fig.add_subplot(2, 2, 3, sharex=axo)
    axb = fig.add_subplot(2, 2, 4)
    for strat, cond, d in strategies:
        col = STRATEGY_COLOURS.get(strat, "0.3")
        ls, mk = STRATEGY_STYLES.get(strat, ("-", "o"))
        i = run.col(d, "point")
        kw = dict(color=col, ls=ls, marker=mk, ms=2.5, markevery=max(1, len(i) // 12), lw=1.0,
                  label=STRATEGY_NAMES.get(strat, strat))
        axo.plot(i, run.col(d, "obstacle_shift_mm"), **kw)
        axe.plot(i, run.col(d, "error_mm"), **kw)
        axc.plot(i, run.col(d, "contact_n"), **kw)
    d_reg = next((d for s, _, d in strategies if s == "region"), None)
    if d_reg is not None:
        for ax in (axo, axe, axc):
            _shade(run, ax, d_reg, label="region of region-gated softening")
    axo.set_ylabel("obstacle displacement [mm]")
    axo.set_title("obstacle pushed from its initial position")
    axe.set_ylabel("tip error |measured − desired| [mm]")
    axe.set_title("tracking error along the path")
    axe.set_ylim(bottom=0)
    axc.set_ylabel("contact force [N]")
    axc.set_title("contact force on the robot (simulated rig)")
    for ax in (axe, axc, axo):
        ax.set_xlabel("waypoint index [–]")
    sums = [(s, (run.summary.get("conditions") or {}).get(c, {})) for s, c, _ in strategies]
    x = np.arange(len(sums))
    w = 0.38
    v_out = [np.nan if q.get("rmse_outside_region_mm") is None else q["rmse_outside_region_mm"] for _, q in sums]
    v_all = [np.nan if q.get("rmse_mm") is None else q["rmse_mm"] for _, q in sums]
    cols = [STRATEGY_COLOURS.get(s, "0.3") for s, _ in sums]
    b1 = axb.bar(x - w / 2, v_out, w, color=cols, label="outside the region")
    b2 = axb.bar(x + w / 2, v_all, w, color=cols, alpha=0.45, hatch="//", label="whole path")
    axb.bar_label(b1, fmt="%.2f", padding=1)
    axb.bar_label(b2, fmt="%.2f", padding=1)
    top = np.nanmax(v_out + v_all) if np.isfinite(v_out + v_all).any() else 1.0
    axb.set_ylim(0, 1.45 * top)
    axb.set_xticks(x, [STRATEGY_SHORT.get(s, s) for s, _ in sums])
    axb.set_xlabel("strategy")
    axb.set_ylabel("RMSE [mm]")
    set_title(axb, "RMSE outside the softened region (solid) and over the whole path (hatched)")
    axb.legend(loc="upper left", ncol=2)
    h, lab = axo.get_legend_handles_labels()
    figure_legend(fig, h, lab)
    suptitle(fig, heading(run, f"Obstacle avoidance, {path}: obstacle displacement, error and contact per strategy"))
    return fig


def pressures_figure(run, path, spec, strategies):
    n = len(strategies)
    fig = new_figure(DOUBLE, min(MAX_HEIGHT, 1.0 + 1.6 * n))
    axes = []
    top = 0.0
    for j, (strat, cond, d) in enumerate(strategies):
        ax = fig.add_subplot(n, 1, j + 1, sharex=axes[0] if axes else None)
        axes.append(ax)
        i = run.col(d, "point")
        lw = 1.0 if len(d) < 200 else 0.6  # hundreds of waypoints: thin lines stay readable
        for g in range(run.groups):
            y = run.col(d, f"p{g + 1}_cmd")
            top = max(top, float(np.nanmax(y)) if np.isfinite(y).any() else 0.0)
            ax.plot(i, y, label=f"p{g + 1}", **pressure_style(g, len(i), lw))
        if strat == "region":
            _shade(run, ax, d)
        set_title(ax, _strategy_text(run, spec, strat) + (" (softened everywhere)" if strat == "full" else ""))
        ax.set_ylabel("commanded\npressure [bar]")
        if j < n - 1:
            ax.tick_params(labelbottom=False)
    for ax in axes:
        ax.set_ylim(0, 1.1 * top if top > 0 else 1.0)
    axes[-1].set_xlabel("waypoint index [–]")
    handles = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    figure_legend(fig, list(handles.values()), list(handles), max_cols=6)
    suptitle(fig, heading(run, f"Obstacle avoidance, {path}: chamber pressure profiles per strategy"))
    return fig


def plots(run):
    out = []
    for path, spec, strategies in _runs(run):
        sp = slug(path)
        out += [
            Plot(f"avoidance-{sp}", f"{path}: desired (red) and measured (blue) paths, the robot's outer contour "
                                    f"(green) and the obstacle before (dashed) and after (grey), per strategy.",
                 lambda p=path, s=spec, st=strategies: top_figure(run, p, s, st)),
            Plot(f"avoidance-{sp}-metrics", f"{path}: obstacle displacement, tracking error and contact force along "
                                            f"the path, and the RMSE outside the softened region, per strategy.",
                 lambda p=path, s=spec, st=strategies: metrics_figure(run, p, s, st)),
            Plot(f"avoidance-{sp}-pressures", f"{path}: chamber pressure profiles per strategy, the softened region "
                                              f"shaded.",
                 lambda p=path, s=spec, st=strategies: pressures_figure(run, p, s, st)),
        ]
    return out


def tables(run):
    rows = []
    for path, spec, strategies in _runs(run):
        ob = spec.get("obstacle") or {}
        for strat, cond, d in strategies:
            s = (run.summary.get("conditions") or {}).get(cond, {})
            _, c1, _, _ = _obstacle(run, spec, d)
            rows.append([cond, _strategy_text(run, spec, strat), fmt(s.get("obstacle_displacement_mm")),
                         f"({fmt(c1[0])}, {fmt(c1[1])})", fmt(s.get("max_contact_n")), fmt(s.get("max_penetration_mm")),
                         fmt(s.get("rmse_outside_region_mm")), fmt(s.get("rmse_mm")), len(d)])
    return ("Per path and strategy (one run each): how far the obstacle was pushed, the contact, and how well the "
            "path was kept outside the softened region; n = waypoints.\n\n"
            + md_table(["condition", "strategy", "obstacle moved [mm]", "obstacle final (x, y) [mm]",
                        "max contact [N]", "max penetration [mm]", "RMSE outside region [mm]", "RMSE [mm]",
                        "n (waypoints)"], rows, name="avoidance-strategies"))


# ----------------------------------------------------------------------------- comparison of runs
def avoidance_figure(runs, path, strategies):
    labs = run_labels(runs)
    n = len(strategies)
    fig = new_figure(DOUBLE if n > 1 else SINGLE, 3.6)
    for i, strat in enumerate(strategies):
        ax = fig.add_subplot(1, n, i + 1)
        first = True
        for j, (r, lab) in enumerate(zip(runs, labs)):
            for p, spec, sts in _runs(r):
                if p != path:
                    continue
                for s, cond, d in sts:
                    if s != strat:
                        continue
                    ref, m = r.xyz(d, "_ref"), r.xyz(d, "")
                    c0, c1, rad, _ = _obstacle(r, spec, d)
                    if first:
                        ax.plot(ref[:, 0], ref[:, 1], label="desired", **DESIRED)
                        ax.add_patch(Circle(c0, rad, fill=False, ec="k", ls="--", lw=0.8, label="obstacle, initial"))
                        first = False
                    st = run_style(j)
                    ax.add_patch(Circle(c1, rad, fill=False, ec=st["color"], ls=st["ls"], lw=1.0))
                    ax.plot(m[:, 0], m[:, 1], lw=1.0, ms=2.5, markevery=max(1, len(m) // 12),
                            label=f"{lab} (its final obstacle: same line)", **st)
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
        set_title(ax, STRATEGY_NAMES.get(strat, strat))
    handles = {}
    for ax in fig.axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    figure_legend(fig, list(handles.values()), list(handles), max_cols=3)
    suptitle(fig, f"Comparison of {len(runs)} obstacle-avoidance runs, {path}: measured paths and the final obstacle")
    return fig


def compare_plots(runs):
    out = []
    for p, spec, sts in _runs(runs[0]):
        strategies = [s for s, _, _ in sts]
        out.append(Plot(f"compare-avoidance-{slug(p)}", f"{p}: measured paths and the obstacle's final position, "
                                                        f"per strategy, one colour per run.",
                        lambda p=p, s=strategies: avoidance_figure(runs, p, s)))
    return out
