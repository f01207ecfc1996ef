"""Stiffness runs (thesis figs 22-24, tables 5-6): deflection-load lines per gain, the compliance
table with variation ratios, pressures under the largest load, tip displacement over time."""
from __future__ import annotations

import math

import numpy as np

from .base import Plot, md_table, run_labels
from .rundata import fmt
from .style import new_figure, pressure_colour, pressure_lw, run_colour, series_colours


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
    cols = 1 if n == 1 else 2 if n in (2, 4) else 3
    rows = math.ceil(n / cols)
    return rows, cols


def deflection_figure(run):
    cfgs = _configs(run)
    r, c = _grid(len(cfgs))
    fig = new_figure(12, min(8, 1.5 + 3.3 * r))
    for i, (name, axis, spec, d) in enumerate(cfgs):
        ax = fig.add_subplot(r, c, i + 1)
        gains = _gains(d)
        cols = series_colours(len(gains))
        for k, col in zip(gains, cols):
            dk = d[d["gain_n_m"].astype(float) == k]
            L, D = run.col(dk, "load_g"), run.col(dk, "deflection_mm")
            ax.plot(L, D, "o", color=col, ms=3.5, alpha=0.6)
            loads = np.unique(L[np.isfinite(L)])
            means = [np.nanmean(D[L == x]) for x in loads]
            ok = np.isfinite(L) & np.isfinite(D)
            slope = _gsum(run, name, k).get("compliance_mm_per_g")
            if ok.sum() >= 2 and np.ptp(L[ok]) > 0:
                b, a = np.polyfit(L[ok], D[ok], 1)
                slope = b if slope is None else slope
                xs = np.array([0.0, loads.max()])
                ax.plot(xs, a + b * xs, "-", color=col, lw=1.4,
                        label=f"k_{axis} = {k:g} N/m: {fmt(slope)} mm/g")
            else:
                ax.plot(loads, means, "-", color=col, lw=1.4, label=f"k_{axis} = {k:g} N/m")
        ax.set_xlabel("load [g]")
        ax.set_ylabel(f"deflection along {axis} [mm]")
        ax.set_title(_cfg_title(name, axis, spec), fontsize=8.5)
        ax.legend(loc="lower right", fontsize=7)  # the lines fan out from the origin upwards
    fig.suptitle(f"Directional stiffness — {run.title}: deflection–load lines per gain "
                 f"(dots: repeats, lines: least-squares fit)")
    fig.tight_layout()
    return fig


def compliance_figure(run):
    cfgs = _configs(run)
    axes = list(dict.fromkeys(a for _, a, _, _ in cfgs))
    fig = new_figure(min(12, 4.2 * len(axes) + 0.5), 4.8)
    for j, axis in enumerate(axes):
        ax = fig.add_subplot(1, len(axes), j + 1)
        mine = [c for c in cfgs if c[1] == axis]
        colours = ["#1f77b4", "#ff7f0e", "#9467bd", "#8c564b", "#17becf"]
        vals = []
        for i, (name, _, spec, d) in enumerate(mine):
            gains = _gains(d)
            comp = [(_gsum(run, name, k).get("compliance_mm_per_g")) for k in gains]
            exp_ = [(_gsum(run, name, k).get("expected_mm_per_g")) for k in gains]
            comp = np.array([np.nan if v is None else v for v in comp], float)
            exp_ = np.array([np.nan if v is None else v for v in exp_], float)
            col = colours[i % len(colours)]
            ax.plot(gains, comp, "o-", color=col, lw=1.5, label=f"{name} measured")
            ax.plot(gains, exp_, "x--", color=col, lw=1.0, alpha=0.8, label=f"{name} expected (K_nat + K_d)⁻¹")
            for k, v in zip(gains, comp):
                vr = _gsum(run, name, k).get("variation_ratio_pct")
                if vr is not None and np.isfinite(v) and k != 0:
                    ax.annotate(f"{vr:+.0f}%", (k, v), xytext=(4, 4), textcoords="offset points", fontsize=7,
                                color="#d62728" if vr > 0 else "#1f77b4")
            vals += [v for v in np.concatenate([comp, exp_]) if np.isfinite(v) and v > 0]
        if vals and max(vals) / min(vals) > 20:
            from matplotlib.ticker import LogFormatter

            ax.set_yscale("log")
            ax.yaxis.set_major_formatter(LogFormatter(labelOnlyBase=False, minor_thresholds=(3, 1)))
            ax.yaxis.set_minor_formatter(LogFormatter(labelOnlyBase=False, minor_thresholds=(3, 1)))
        ax.axvline(0, color="0.5", lw=0.7)
        ax.set_xlabel(f"commanded gain k_{axis} [N/m]")
        ax.set_ylabel(f"compliance along {axis} [mm/g]")
        ax.set_title(f"{axis}-axis loading: compliance vs gain (label: variation vs k = 0)", fontsize=8.5)
        ax.legend(fontsize=6.5, loc="upper right")
    fig.suptitle(f"Directional stiffness — {run.title}: compliance per gain (thesis tables 5–6)")
    fig.tight_layout()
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
    fig = new_figure(12, min(8, 1.5 + 3.2 * r))
    measured = run.log is not None and all(f"p{g + 1}" in run.log.columns for g in range(run.groups)) and \
        np.isfinite(run.col(run.log, "p1")).any()
    suffix = "" if measured else "_cmd"
    for i, (name, axis, spec, d) in enumerate(cfgs):
        ax = fig.add_subplot(r, c, i + 1)
        t0, labelled = 0.0, False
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
                ax.plot(tt, run.col(seg, f"p{g + 1}{suffix}"), color=pressure_colour(g), lw=pressure_lw(g, 1.2),
                        label=None if labelled else f"p{g + 1}")
            labelled = True
            ax.axvline(t0, color="0.5", lw=0.7, ls=":")
            ax.text(t0 + 0.02 * (t[-1] - t[0] + 1e-9), 0.98, f"k={k:g}\n{np.nanmax(loads):.3g} g", transform=ax.get_xaxis_transform(),
                    fontsize=7, va="top")
            t0 = tt[-1] + 0.05 * (t[-1] - t[0] + 1e-9)
        ax.set_xlabel(f"time, one segment per gain k_{axis} [s]")
        ax.set_ylabel("measured pressure [bar]" if measured else "commanded pressure [bar]")
        ax.set_ylim(bottom=0)
        ax.set_title(_cfg_title(name, axis, spec), fontsize=8.5)
        if labelled:
            ax.legend(loc="center right", fontsize=7)
    fig.suptitle(f"Directional stiffness — {run.title}: chamber pressures under the largest load per gain "
                 f"(p1 red, p2 blue, p3 green; first repeat)")
    fig.tight_layout()
    return fig


def settling_figure(run):
    """Tip displacement along the loaded axis over time, every load step, per gain."""
    cfgs = _configs(run)
    r, c = _grid(len(cfgs))
    fig = new_figure(12, min(8, 1.5 + 3.2 * r))
    for i, (name, axis, spec, d) in enumerate(cfgs):
        ax = fig.add_subplot(r, c, i + 1)
        gains = list(_first_repeat_conditions(d).items())
        cols = series_colours(len(gains))
        steps = None
        settled = []  # y range from the settled part: the move into the pose must not squash it
        for (k, cond), col in zip(gains, cols):
            lg = _log_of(run, cond)
            pc = d[d["condition"] == cond]
            base = pc[pc["point"] == pc["point"].min()]
            if not len(lg) or not len(base):
                continue
            b = float(run.col(base, axis)[0])
            t = run.col(lg, "t")
            t = t - t[0]
            y = (run.col(lg, axis) - b) * 1e3
            ax.plot(t, y, color=col, lw=1.0, label=f"k_{axis} = {k:g} N/m")
            p0 = run.col(lg, "point") == pc["point"].min()
            if p0.any():
                t_first = t[p0][-1]
                settled.append(y[(t > 0.5 * t_first) & np.isfinite(y)])
            if steps is None:
                steps = []
                for p, load in zip(run.col(pc, "point"), run.col(pc, "load_g")):
                    tp = t[run.col(lg, "point") == p]
                    if len(tp):
                        steps.append((tp[0], load))
        if settled and sum(map(len, settled)):
            v = np.concatenate(settled)
            lo, hi = float(v.min()), float(v.max())
            pad = 0.12 * max(hi - lo, 1.0)
            ax.set_ylim(lo - pad, hi + 2 * pad)
        for ts, load in steps or []:
            ax.axvline(ts, color="0.5", lw=0.7, ls=":")
            ax.text(ts, 0.02, f" {load:g} g", transform=ax.get_xaxis_transform(), fontsize=7, color="0.3")
        ax.set_xlabel("time since the condition started [s]")
        ax.set_ylabel(f"tip displacement along {axis} [mm]")
        ax.set_title(_cfg_title(name, axis, spec), fontsize=8.5)
        ax.legend(loc="upper left", fontsize=7)
    fig.suptitle(f"Directional stiffness — {run.title}: tip displacement over time (settling), first repeat, "
                 f"loads stepped as marked")
    fig.tight_layout()
    return fig


def plots(run):
    if "configuration" not in run.points.columns:
        return []
    return [
        Plot("stiffness-deflection", "Deflection along the loaded axis against load, per gain and configuration; the "
                                     "slope is the compliance.", lambda: deflection_figure(run)),
        Plot("stiffness-compliance", "Measured compliance per gain beside the expected (K_nat + K_d)⁻¹, with the "
                                     "variation ratio against k = 0.", lambda: compliance_figure(run)),
        Plot("stiffness-pressures", "Chamber pressures under the largest load for each gain (p1 red, p2 blue, "
                                    "p3 green).", lambda: pressures_figure(run)),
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
                row += [fmt(s.get("compliance_mm_per_g")), "–" if vr is None else f"{vr:+.2f} %"]
            rows.append(row)
        out.append(f"Compliance along the {axis}-axis under different gains (variation ratio vs k = 0: "
                   f"positive = softer, negative = stiffer).\n\n" + md_table(head, rows))
    rows = []
    for name, axis, spec, d in cfgs:
        mono = ((run.summary.get("configurations") or {}).get(name) or {}).get("monotonic")
        for k in _gains(d):
            s = _gsum(run, name, k)
            rows.append([name, axis, f"{k:g}", fmt(s.get("compliance_mm_per_g")), fmt(s.get("expected_mm_per_g")),
                         fmt(s.get("achieved_over_expected")), fmt(s.get("r2")), fmt(s.get("repeat_std_mm_per_g")),
                         fmt(mono) if mono is not None else "–"])
    out.append("Per configuration and gain: measured against the compliance the controller aims at, fit quality, "
               "spread over repeats.\n\n" + md_table(
                   ["configuration", "axis", "gain [N/m]", "compliance [mm/g]", "expected [mm/g]",
                    "achieved / expected", "r²", "repeat std [mm/g]", "monotonic in k"], rows))
    return "\n".join(out)


# ----------------------------------------------------------------------------- comparison of runs
def stiffness_figure(runs):
    labs = run_labels(runs)
    cfgs = _configs(runs[0])
    n = max(1, len(cfgs))
    cols = 3 if n > 4 else n
    rows = int(np.ceil(n / cols))
    fig = new_figure(12, min(8, 1.2 + 3.2 * rows))
    for i, (name, axis, spec, d) in enumerate(cfgs):
        ax = fig.add_subplot(rows, cols, i + 1)
        for j, (r, lab) in enumerate(zip(runs, labs)):
            if "configuration" not in r.points.columns:
                continue
            dd = r.points[r.points["configuration"].astype(str) == name]
            g = _gains(dd) if len(dd) else []
            v = [_gsum(r, name, k).get("compliance_mm_per_g") for k in g]
            ax.plot(g, [np.nan if x is None else x for x in v], "o-", color=run_colour(j), lw=1.3, label=lab)
        ax.set_xlabel(f"gain k_{axis} [N/m]")
        ax.set_ylabel(f"compliance along {axis} [mm/g]")
        ax.set_title(name, fontsize=8.5)
        ax.legend(fontsize=6.5)
    fig.suptitle(f"Comparison — directional stiffness: compliance per gain, {len(runs)} runs")
    fig.tight_layout()
    return fig


def compare_plots(runs):
    return [Plot("compare-stiffness", "Compliance per gain for every configuration, one line per run.",
                 lambda: stiffness_figure(runs))]
