"""Interaction runs (thesis figs 25-26): force, tip displacement and pressures over time per stage."""
from __future__ import annotations

import numpy as np

from .base import Plot, heading, md_table, run_labels
from .rundata import AXES, fmt
from .style import figure_legend  # noqa: I001
from .style import group_key
from .style import (AXIS_COLOURS, AXIS_STYLES, DESIRED, DOUBLE, SINGLE, new_figure, note, pressure_style, run_style,
                    set_title, suptitle)

__all__ = ["time_figure", "compliance_figure", "plots", "tables", "interaction_figure", "compare_plots"]


def _stages(run):
    out = []
    for cond in run.conditions(run.log) or run.conditions():
        pt = run.points[run.points["condition"] == cond] if len(run.points) else run.points
        lg = run.log[run.log["condition"] == cond]
        axis = str(pt["axis"].iloc[0]) if len(pt) and "axis" in pt.columns else cond.split("-")[-1]
        axis = axis if axis in AXES else "x"
        K = [float(pt[c].iloc[0]) if len(pt) and c in pt.columns else np.nan for c in ("kx", "ky", "kz")]
        if not np.all(np.isfinite(K)) and len(lg):
            K = [float(np.nanmedian(run.col(lg, c))) for c in ("kx", "ky", "kz")]
        out.append((cond, axis, K, pt, lg))
    return out


def _K(K):
    return "K = diag(" + ", ".join(f"{k:g}" for k in K) + ") N/m"


def time_figure(run):
    stages = _stages(run)
    n = max(1, len(stages))
    fig = new_figure(DOUBLE if n > 1 else SINGLE, 6.2)
    gs = fig.add_gridspec(3, n)
    t00 = None
    measured = (all(f"p{g + 1}" in run.log.columns for g in range(run.groups))
                and np.isfinite(run.col(run.log, "p1")).any())
    legends = {}
    for j, (cond, axis, K, pt, lg) in enumerate(stages):
        axf = fig.add_subplot(gs[0, j])
        axd = fig.add_subplot(gs[1, j], sharex=axf)
        axp = fig.add_subplot(gs[2, j], sharex=axf)
        t = run.col(lg, "t")
        if not len(t):
            note(axd, "no samples")
            continue
        t00 = t[0] if t00 is None else t00
        for a in AXES:
            axf.plot(t - t[0], run.col(lg, f"f{a}"), color=AXIS_COLOURS[a], ls=AXIS_STYLES[a], lw=1.0, label=f"f{a}")
            axd.plot(t - t[0], (run.col(lg, a) - run.col(lg, f"{a}_ref")) * 1e3, color=AXIS_COLOURS[a],
                     ls=AXIS_STYLES[a], lw=0.9, label=f"{a} − {a}_ref")
        for g in range(run.groups):
            axp.plot(t - t[0], run.col(lg, f"p{g + 1}" if measured else f"p{g + 1}_cmd"), label=f"p{g + 1}",
                     **pressure_style(g, len(t)))
        s = (run.summary.get("stages") or {}).get(cond, {})
        set_title(axf, f"{cond}: push ±{axis}, k_{axis} = {K['xyz'.index(axis)]:g} N/m")
        set_title(axd, f"{fmt(s.get('compliance_mm_per_n'))} mm/N (expected {fmt(s.get('expected_mm_per_n'))})")
        axf.set_ylabel("tip force [N]")
        axd.set_ylabel("tip displacement [mm]")
        axp.set_ylabel(("measured" if measured else "commanded") + " pressure [bar]")
        axp.set_xlabel("time in the stage [s]")
        axp.set_ylim(bottom=0)
        for ax in (axf, axd):
            ax.tick_params(labelbottom=False)
        for row, ax in enumerate((axf, axd, axp)):
            legends.setdefault(row, ax.get_legend_handles_labels())
    for row, (h, lab) in legends.items():  # one legend per row, right of the last panel
        fig.axes[row + 3 * (len(stages) - 1)].legend(h, lab, loc="center left", bbox_to_anchor=(1.02, 0.5))
    suptitle(fig, heading(run, "Active interaction: pushes at a fixed pose, one axis stiffened at a time"))
    return fig


def compliance_figure(run):
    stages = _stages(run)
    n = max(1, len(stages))
    fig = new_figure(DOUBLE if n > 1 else SINGLE, 2.9)
    for j, (cond, axis, K, pt, lg) in enumerate(stages):
        ax = fig.add_subplot(1, n, j + 1)
        f = run.col(lg, f"f{axis}")
        d = (run.col(lg, axis) - run.col(lg, f"{axis}_ref")) * 1e3
        ax.plot(f, d, ".", color=AXIS_COLOURS[axis], ms=2.0, alpha=0.4, label="samples")
        s = (run.summary.get("stages") or {}).get(cond, {})
        ok = np.isfinite(f) & np.isfinite(d)
        if ok.sum() > 2 and np.ptp(f[ok]) > 0:
            fr = np.array([f[ok].min(), f[ok].max()])
            b, a = np.polyfit(f[ok], d[ok], 1)
            ax.plot(fr, a + b * fr, "k-", lw=1.1, label=f"fit {fmt(b)} mm/N")
            e = s.get("expected_mm_per_n")
            if e is not None:
                ax.plot(fr, a + e * fr, ls="--", color=DESIRED["color"], lw=1.1, label=f"expected {fmt(e)} mm/N")
        from matplotlib.ticker import MaxNLocator

        ax.xaxis.set_major_locator(MaxNLocator(4))  # a narrow panel: few force ticks, none touching
        ax.set_xlabel(f"applied force f{axis} [N]")
        ax.set_ylabel(f"{axis} − {axis}_ref [mm]")
        set_title(ax, f"{cond}: k_{axis} = {K['xyz'.index(axis)]:g} N/m")
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo, hi + 0.45 * (hi - lo))
        ax.legend(loc="upper left")
    suptitle(fig, heading(run, "Active interaction: tip displacement against force along the pushed axis"))
    return fig


def plots(run):
    if not len(run.log):
        return []
    return [
        Plot("interaction-time", "Applied tip force, tip displacement and chamber pressures over time for each "
                                 f"stage ({group_key(run.groups)}).", lambda: time_figure(run)),
        Plot("interaction-compliance", "Tip displacement against applied force along each stage's axis: the slope "
                                       "is the closed-loop compliance.", lambda: compliance_figure(run)),
    ]


def tables(run):
    rows = []
    for cond, axis, K, pt, lg in _stages(run):
        s = (run.summary.get("stages") or {}).get(cond, {})
        amp = fmt(float(pt["amplitude_n"].iloc[0])) if len(pt) and "amplitude_n" in pt.columns else "–"
        c, e = s.get("compliance_mm_per_n"), s.get("expected_mm_per_n")
        ratio = fmt(c / e) if c is not None and e else "–"
        rows.append([cond, _K(K).replace("K = ", ""), axis, amp, fmt(s.get("max_displacement_mm")), fmt(c), fmt(e),
                     ratio, len(lg)])
    return ("Per stage: the gain, the push, and the compliance seen along the pushed axis (one push per stage, "
            "compliance from the least-squares slope over its n samples).\n\n"
            + md_table(["stage", "K", "axis", "push amplitude [N]", "max displacement [mm]",
                        "compliance [mm/N]", "expected [mm/N]", "measured / expected", "n (samples)"], rows,
                       name="interaction-stages"))


# ----------------------------------------------------------------------------- comparison of runs
def interaction_figure(runs):
    labs = run_labels(runs)
    st0 = _stages(runs[0])
    n = max(1, len(st0))
    fig = new_figure(DOUBLE if n > 1 else SINGLE, 3.0)
    for i, (cond, axis, K, pt, lg) in enumerate(st0):
        ax = fig.add_subplot(1, n, i + 1)
        for j, (r, lab) in enumerate(zip(runs, labs)):
            d = r.log[r.log["condition"] == cond]
            t = r.col(d, "t")
            if len(t):
                ax.plot(t - t[0], (r.col(d, axis) - r.col(d, f"{axis}_ref")) * 1e3, lw=0.9, label=lab,
                        **dict(run_style(j), marker=None))
        ax.set_xlabel("time in the stage [s]")
        ax.set_ylabel(f"{axis} − {axis}_ref [mm]")
        set_title(ax, f"{cond}: push ±{axis}")
    h, lab = fig.axes[0].get_legend_handles_labels() if fig.axes else ([], [])
    if lab:
        figure_legend(fig, h, lab)
    suptitle(fig, f"Comparison of {len(runs)} active-interaction runs: displacement along the pushed axis")
    return fig


def compare_plots(runs):
    return [Plot("compare-interaction", "Displacement along the pushed axis over each stage, one line per run.",
                 lambda: interaction_figure(runs))]
