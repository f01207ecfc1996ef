"""Stiffness runs (thesis figs 22-24, tables 5-6): deflection-load lines per gain, the compliance
table with variation ratios, pressures under the largest load, tip displacement over time."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .base import Plot, heading, md_table, run_labels
from .rundata import fmt
from .style import figure_legend  # noqa: I001
from .style import group_key
from .style import (DOUBLE, MAX_HEIGHT, RUN_MARKERS, SINGLE, new_figure, pressure_style, run_colour, run_style,
                    series_style, set_title, suptitle)

__all__ = ["deflection_figure", "compliance_figure", "pressures_figure", "settling_figure", "plots", "tables",
           "stiffness_figure", "compare_plots"]


def _configs(run):
    """[(name, axis, spec dict, points DataFrame)] in recorded order."""
    df = run.points
    specs = {c.get("name"): c for c in (run.exp.get("configurations") or []) if isinstance(c, dict)}
    out = []
    for name in dict.fromkeys(df["configuration"].astype(str).tolist()):
        d = df[df["configuration"].astype(str) == name]
        axis = str(d["axis"].iloc[0]) if "axis" in d.columns else (specs.get(name, {}).get("axis") or "z")
        out.append((name, axis, specs.get(name, {}), d))
    return out


def _gains(d):
    return sorted(dict.fromkeys(d["gain_n_m"].astype(float).tolist()))


def _gsum(run, cfg, k):
    rows = ((run.summary.get("configurations") or {}).get(cfg) or {}).get("gains") or {}
    return rows.get(f"{k:g}") or {}


def _cfg_title(name, axis, spec):
    p = spec.get("pressures_bar")
    ps = f"p = ({', '.join(f'{x:g}' for x in p)}) bar" if p else ""
    load = spec.get("load", "")
    how = "hanging weights (+z)" if load == "hanging" else f"pulley along +{axis}" if load else ""
    return f"{name}: {ps}, {how}".strip(", ")


def _grid(n):
    cols = 1 if n == 1 else 2
    rows = math.ceil(n / cols)
    return rows, cols


def _height(rows, per=2.1, extra=0.8):
    return min(MAX_HEIGHT, extra + per * rows)


def _loads_of(d, k):
    dk = d[d["gain_n_m"].astype(float) == k]
    L = pd.to_numeric(dk["load_g"], errors="coerce").to_numpy(float) if "load_g" in dk.columns else np.array([])
    return sorted(set(np.round(L[np.isfinite(L)], 6).tolist()))


def _g(v):
    return ", ".join(f"{x:.3g}" for x in v)


def deflection_figure(run):
    cfgs = _configs(run)
    r, c = _grid(len(cfgs))
    fig = new_figure(DOUBLE if c > 1 else SINGLE, _height(r, 2.3 if c > 1 else 2.6))
    for i, (name, axis, spec, d) in enumerate(cfgs):
        ax = fig.add_subplot(r, c, i + 1)
        gains = _gains(d)
        for j, k in enumerate(gains):
            st = series_style(j, len(gains))
            dk = d[d["gain_n_m"].astype(float) == k]
            L, D = run.col(dk, "load_g"), run.col(dk, "deflection_mm")
            ax.plot(L, D, st["marker"], color=st["color"], ms=3.5, alpha=0.7, mfc="none")
            loads = np.unique(L[np.isfinite(L)])
            means = [np.nanmean(D[L == x]) for x in loads]
            ok = np.isfinite(L) & np.isfinite(D)
            slope = _gsum(run, name, k).get("compliance_mm_per_g")
            if ok.sum() >= 2 and np.ptp(L[ok]) > 0:
                b, a = np.polyfit(L[ok], D[ok], 1)
                slope = b if slope is None else slope
                xs = np.array([0.0, loads.max()])
                ax.plot(xs, a + b * xs, ls=st["ls"], color=st["color"], lw=1.1, marker=st["marker"], ms=3,
                        mfc="none", label=f"{k:g}: {fmt(slope)}")
            else:
                ax.plot(loads, means, ls=st["ls"], color=st["color"], lw=1.1, label=f"{k:g}")
        ax.set_xlabel("load [g]")
        ax.set_ylabel(f"deflection along {axis} [mm]")
        set_title(ax, _cfg_title(name, axis, spec))
        lo, hi = ax.get_ylim()
        ax.set_ylim(lo, hi + 0.6 * (hi - lo))  # the legend above the lines that fan out from the origin
        ax.legend(loc="upper left", ncol=1 if len(gains) <= 2 else 2, handlelength=1.6, columnspacing=0.8,
                  title=f"k_{axis} [N/m]: slope [mm/g]")
    suptitle(fig, heading(run, "Directional stiffness: deflection against load per gain (markers: repeats, "
                               "lines: least-squares fits)"))
    return fig


def compliance_figure(run):
    """Top row: compliance per gain, measured and expected, per loaded axis; bottom row: the variation ratio
    against k = 0 as bars (numbers in report.md's table, not printed on the bars where they would collide)."""
    cfgs = _configs(run)
    axes = list(dict.fromkeys(a for _, a, _, _ in cfgs))
    n = len(axes)
    fig = new_figure(SINGLE if n == 1 else DOUBLE, 4.6)
    gs = fig.add_gridspec(2, n, height_ratios=[1.25, 1])
    for j, axis in enumerate(axes):
        ax = fig.add_subplot(gs[0, j])
        axv = fig.add_subplot(gs[1, j], sharex=ax)
        mine = [c for c in cfgs if c[1] == axis]
        vals = []
        allg = sorted(set(g for c in mine for g in _gains(c[3])))
        span = (max(allg) - min(allg)) if len(allg) > 1 else 1.0
        w = 0.07 * (span if span > 0 else 1.0) / max(1, len(mine)) * 2
        for i, (name, _, spec, d) in enumerate(mine):
            gains = _gains(d)
            comp = [(_gsum(run, name, k).get("compliance_mm_per_g")) for k in gains]
            exp_ = [(_gsum(run, name, k).get("expected_mm_per_g")) for k in gains]
            comp = np.array([np.nan if v is None else v for v in comp], float)
            exp_ = np.array([np.nan if v is None else v for v in exp_], float)
            col = run_colour(i)
            ax.plot(gains, comp, marker=RUN_MARKERS[i % len(RUN_MARKERS)], ls="-", color=col, lw=1.1,
                    label=name)
            ax.plot(gains, exp_, marker="x", ls="--", color=col, lw=0.9, alpha=0.9)
            vr = [_gsum(run, name, k).get("variation_ratio_pct") for k in gains]
            vr = np.array([np.nan if v is None else v for v in vr], float)
            off = (i - (len(mine) - 1) / 2) * w
            axv.bar(np.asarray(gains, float) + off, vr, w, color=col, hatch=["", "//", "..", "xx"][i % 4],
                    edgecolor="white", lw=0.3, label=name)
            vals += [v for v in np.concatenate([comp, exp_]) if np.isfinite(v) and v > 0]
        if vals and max(vals) / min(vals) > 20:
            from matplotlib.ticker import FormatStrFormatter, LogLocator

            ax.set_yscale("log")
            ax.yaxis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            ax.yaxis.set_major_formatter(FormatStrFormatter("%g"))
            ax.yaxis.set_minor_formatter(FormatStrFormatter(""))
        ax.axvline(0, color="0.5", lw=0.6)
        ax.tick_params(labelbottom=False)
        ax.set_ylabel(f"compliance along {axis} [mm/g]")
        set_title(ax, f"load along {axis}")
        ax.legend(loc="upper right", handlelength=1.8)
        axv.axhline(0, color="k", lw=0.6)
        axv.set_xlabel(f"commanded gain k_{axis} [N/m]")
        axv.set_ylabel("vs k = 0 [%]\n(+ softer, − stiffer)")
        axv.set_xlim(min(allg) - 0.12 * span, max(allg) + 0.12 * span)
    suptitle(fig, heading(run, "Directional stiffness: compliance per gain, measured (solid) and expected "
                               "(K_nat + K_d)⁻¹ (dashed); below, the change against k = 0"))
    return fig


def _log_of(run, cond):
    lg = run.log
    return lg[lg["condition"] == cond] if len(lg) else lg


def _first_repeat_conditions(d):
    """{gain: condition id} of the first repeat of each gain."""
    out = {}
    for k in _gains(d):
        dk = d[d["gain_n_m"].astype(float) == k]
        rep = dk["repeat"].min() if "repeat" in dk.columns else None
        dk = dk[dk["repeat"] == rep] if rep is not None else dk
        out[k] = str(dk["condition"].iloc[0])
    return out


def pressures_figure(run):
    """Pressures under the largest load, per gain (segments side by side), per configuration."""
    cfgs = _configs(run)
    r, c = _grid(len(cfgs))
    fig = new_figure(DOUBLE if c > 1 else SINGLE, _height(r, 2.0, 1.0))
    measured = run.log is not None and all(f"p{g + 1}" in run.log.columns for g in range(run.groups)) and \
        np.isfinite(run.col(run.log, "p1")).any()
    suffix = "" if measured else "_cmd"
    handles = None
    for i, (name, axis, spec, d) in enumerate(cfgs):
        ax = fig.add_subplot(r, c, i + 1)
        t0, labelled, top = 0.0, False, 0.0
        marks = []
        for k, cond in _first_repeat_conditions(d).items():
            lg = _log_of(run, cond)
            pts = d[d["condition"] == cond]
            if not len(lg) or not len(pts):
                continue
            loads = run.col(pts, "load_g")  # per gain: its loads may be scaled with the gain
            pts = pts[loads == np.nanmax(loads)]
            seg = lg[lg["point"] == int(pts["point"].iloc[0])]
            t = run.col(seg, "t")
            if not len(t):
                continue
            tt = t - t[0] + t0
            for g in range(run.groups):
                y = run.col(seg, f"p{g + 1}{suffix}")
                top = max(top, float(np.nanmax(y)) if np.isfinite(y).any() else 0.0)
                ax.plot(tt, y, label=None if labelled else f"p{g + 1}", **pressure_style(g, len(tt)))
            labelled = True
            ax.axvline(t0, color="0.5", lw=0.6, ls=":")
            marks.append((t0, f"k={k:g}\n{np.nanmax(loads):.3g} g"))
            t0 = tt[-1] + 0.05 * (t[-1] - t[0] + 1e-9)
        for x, text in marks:
            ax.text(x, 0.97, " " + text.replace("\n", "\n "), transform=ax.get_xaxis_transform(), va="top",
                    ha="left", linespacing=1.0)
        ax.set_xlabel(f"time, one segment per gain k_{axis} [s]")
        ax.set_ylabel(("measured" if measured else "commanded") + " pressure [bar]")
        ax.set_ylim(0, 1.6 * top if top > 0 else 1.0)  # the segment labels above the lines
        set_title(ax, _cfg_title(name, axis, spec))
        if labelled and handles is None:
            handles = ax.get_legend_handles_labels()
    if handles:
        figure_legend(fig, *handles)
    suptitle(fig, heading(run, "Directional stiffness: chamber pressures under each gain's largest load "
                               "(first repeat)"))
    return fig


def settling_figure(run):
    """Tip displacement along the loaded axis over time, every load step, per gain. Each gain carries its own
    loads (they may scale with the gain): the legend lists them and a marker sits on its line at each step."""
    cfgs = _configs(run)
    r, c = _grid(len(cfgs))
    fig = new_figure(DOUBLE if c > 1 else SINGLE, _height(r, 2.3, 0.8))
    for i, (name, axis, spec, d) in enumerate(cfgs):
        ax = fig.add_subplot(r, c, i + 1)
        gains = list(_first_repeat_conditions(d).items())
        settled = []  # y range from the settled part: the move into the pose must not squash it
        for j, (k, cond) in enumerate(gains):
            st = series_style(j, len(gains))
            lg = _log_of(run, cond)
            pc = d[d["condition"] == cond]
            base = pc[pc["point"] == pc["point"].min()]
            if not len(lg) or not len(base):
                continue
            b = float(run.col(base, axis)[0])
            t = run.col(lg, "t")
            t = t - t[0]
            y = (run.col(lg, axis) - b) * 1e3
            steps = []
            for p, load in zip(run.col(pc, "point"), run.col(pc, "load_g")):
                at = np.flatnonzero(run.col(lg, "point") == p)
                if len(at):
                    steps.append((int(at[0]), load))
            loads = "0, " * (not any(L == 0 for _, L in steps)) + _g([L for _, L in steps])
            ax.plot(t, y, color=st["color"], ls=st["ls"], lw=0.9, label=f"{k:g}: {loads}")
            if steps:
                at = [a for a, _ in steps]
                ax.plot(t[at], y[at], st["marker"], color=st["color"], ms=4, mfc="white", mew=0.9)
            p0 = run.col(lg, "point") == pc["point"].min()
            if p0.any():
                t_first = t[p0][-1]
                settled.append(y[(t > 0.5 * t_first) & np.isfinite(y)])
        if settled and sum(map(len, settled)):
            v = np.concatenate(settled)
            lo, hi = float(v.min()), float(v.max())
            pad = 0.12 * max(hi - lo, 1.0)
            ax.set_ylim(lo - pad, hi + pad + 0.55 * (hi - lo + 2 * pad))  # the legend above the traces
        ax.set_xlabel("time since the condition started [s]")
        ax.set_ylabel(f"tip displacement along {axis} [mm]")
        set_title(ax, _cfg_title(name, axis, spec))
        ax.legend(loc="upper left", ncol=2 if len(gains) > 2 else 1, handlelength=1.6, columnspacing=0.8,
                  title=f"k_{axis} [N/m]: loads stepped [g]")
    suptitle(fig, heading(run, "Directional stiffness: tip displacement over time while the loads are stepped "
                               "(first repeat; markers: each step, loads per gain in the legend)"))
    return fig


def plots(run):
    if "configuration" not in run.points.columns:
        return []
    return [
        Plot("stiffness-deflection", "Deflection along the loaded axis against load, per gain and configuration; the "
                                     "slope is the compliance.", lambda: deflection_figure(run)),
        Plot("stiffness-compliance", "Measured compliance per gain beside the expected (K_nat + K_d)⁻¹, with the "
                                     "variation ratio against k = 0.", lambda: compliance_figure(run)),
        Plot("stiffness-pressures", "Chamber pressures under the largest load for each gain "
                                    f"({group_key(run.groups)}).", lambda: pressures_figure(run)),
        Plot("stiffness-settling", "Tip displacement over time while the loads are stepped: how fast each gain "
                                   "settles.", lambda: settling_figure(run)),
    ]


def tables(run):
    if "configuration" not in run.points.columns:
        return ""
    cfgs = _configs(run)
    out = []
    for axis in dict.fromkeys(a for _, a, _, _ in cfgs):
        mine = [c for c in cfgs if c[1] == axis]
        gains = sorted(set(g for c in mine for g in _gains(c[3])))
        head = [f"k_{axis} [N/m]"]
        for name, _, spec, _ in mine:
            head += [f"{name} compliance [mm/g]", f"{name} variation"]
        rows = []
        for k in gains:
            row = [f"{k:g}"]
            for name, _, _, _ in mine:
                s = _gsum(run, name, k)
                vr = s.get("variation_ratio_pct")
                word = "" if vr is None or abs(vr) < 0.005 else " (softer)" if vr > 0 else " (stiffer)"
                row += [fmt(s.get("compliance_mm_per_g")), "–" if vr is None else f"{vr:+.2f} %{word}"]
            rows.append(row + [_n_repeats(run, mine, k)])
        head.append("n (repeats)")
        out.append(f"Compliance along the {axis}-axis under different gains (variation ratio vs k = 0: "
                   f"positive = softer, negative = stiffer; n repeats per gain).\n\n"
                   + md_table(head, rows, name=f"stiffness-compliance-{axis}"))
    rows = []
    for name, axis, spec, d in cfgs:
        mono = ((run.summary.get("configurations") or {}).get(name) or {}).get("monotonic")
        for k in _gains(d):
            s = _gsum(run, name, k)
            rows.append([name, axis, f"{k:g}", _g(_loads_of(d, k)), _n_repeats(run, [(name, axis, spec, d)], k),
                         fmt(s.get("compliance_mm_per_g")), fmt(s.get("expected_mm_per_g")),
                         fmt(s.get("achieved_over_expected")), fmt(s.get("r2")), fmt(s.get("repeat_std_mm_per_g")),
                         fmt(mono) if mono is not None else "–"])
    out.append("Per configuration and gain: the loads it carried, measured against the compliance the controller "
               "aims at, fit quality, spread over the n repeats.\n\n" + md_table(
                   ["configuration", "axis", "gain [N/m]", "loads [g]", "n (repeats)", "compliance [mm/g]",
                    "expected [mm/g]", "achieved / expected", "r²", "repeat std [mm/g]", "monotonic in k"], rows,
                   name="stiffness-per-configuration"))
    return "\n".join(out)


def _n_repeats(run, cfgs, k) -> str:
    """Repeats per gain (the same for every configuration of one table, else listed)."""
    ns = []
    for _, _, _, d in cfgs:
        dk = d[d["gain_n_m"].astype(float) == k]
        ns.append(len(set(dk["repeat"].tolist())) if "repeat" in dk.columns and len(dk) else (1 if len(dk) else 0))
    ns = list(dict.fromkeys(ns))
    return str(ns[0]) if len(ns) == 1 else "/".join(map(str, ns))


# ----------------------------------------------------------------------------- comparison of runs
def stiffness_figure(runs):
    labs = run_labels(runs)
    cfgs = _configs(runs[0])
    n = max(1, len(cfgs))
    r, c = _grid(n)
    fig = new_figure(DOUBLE if c > 1 else SINGLE, _height(r, 2.0, 1.0))
    for i, (name, axis, spec, d) in enumerate(cfgs):
        ax = fig.add_subplot(r, c, i + 1)
        for j, (run, lab) in enumerate(zip(runs, labs)):
            if "configuration" not in run.points.columns:
                continue
            dd = run.points[run.points["configuration"].astype(str) == name]
            g = _gains(dd) if len(dd) else []
            v = [_gsum(run, name, k).get("compliance_mm_per_g") for k in g]
            ax.plot(g, [np.nan if x is None else x for x in v], lw=1.0, label=lab, **run_style(j))
        ax.set_xlabel(f"gain k_{axis} [N/m]")
        ax.set_ylabel(f"compliance along {axis} [mm/g]")
        set_title(ax, name)
    h, lab = fig.axes[0].get_legend_handles_labels() if fig.axes else ([], [])
    if lab:
        figure_legend(fig, h, lab)
    suptitle(fig, f"Comparison of {len(runs)} directional-stiffness runs: compliance per gain")
    return fig


def compare_plots(runs):
    return [Plot("compare-stiffness", "Compliance per gain for every configuration, one line per run.",
                 lambda: stiffness_figure(runs))]
