"""Calibration runs (thesis fig 18): bending angle measured vs model, single and dual; E(p)."""
from __future__ import annotations

import math

import numpy as np

from .base import Plot, md_table, run_labels
from .rundata import fmt
from .style import P_COLOURS, Z_LABEL, new_figure, run_colour, z_down

# dual tests get the mix of their two groups' colours (12: red+blue = purple, ...)
_DUAL = {"12": "#7b3294", "23": "#008b8b", "31": "#b8860b", "13": "#b8860b"}


def test_colour(groups: str) -> str:
    g = str(groups)
    if len(g) == 1 and g.isdigit():
        return P_COLOURS[(int(g) - 1) % len(P_COLOURS)]
    return _DUAL.get(g, "0.3")


def _tests(run):
    df = run.points
    out = []
    for cond in run.conditions():
        d = df[df["condition"] == cond]
        test = str(d["test"].iloc[0]) if "test" in d.columns else ("single" if cond.startswith("single") else "dual")
        groups = str(d["groups"].iloc[0]) if "groups" in d.columns else cond.split("-")[-1]
        groups = groups[:-2] if groups.endswith(".0") else groups
        out.append((cond, test, groups, d))
    return out


def unfold(p, th_model, th):
    """Angles past 180 deg: acos(R33) folds them back (a test that keeps bending reads 170, 178,
    175, ...). Along a test at rising pressure, the model's angle is unfolded (360 - theta) from
    the step where it turns back near 180 deg; each measured angle takes the branch nearer the
    model's. Returns (model, measured, whether anything was unfolded)."""
    order = np.argsort(p, kind="stable")
    tm = np.asarray(th_model, float).copy()
    t = np.asarray(th, float).copy()
    folded = np.zeros(len(tm), bool)
    peak = False
    for a, b in zip(order[:-1], order[1:]):
        if not peak and np.isfinite(tm[a]) and np.isfinite(tm[b]) and tm[a] > 150 and tm[b] < tm[a]:
            peak = True
        folded[b] = peak
    tm[folded] = 360.0 - tm[folded]
    alt = 360.0 - t
    use_alt = np.isfinite(tm) & (np.abs(alt - tm) < np.abs(t - tm))
    t[use_alt] = alt[use_alt]
    return tm, t, bool(folded.any())


def angles_figure(run):
    tests = _tests(run)
    kinds = [k for k in ("single", "dual") if any(t[1] == k for t in tests)] or ["single"]
    fig = new_figure(12, 7.5)
    gs = fig.add_gridspec(2, len(kinds), height_ratios=[2, 1])
    any_folded = False
    for j, kind in enumerate(kinds):
        ax = fig.add_subplot(gs[0, j])
        axe = fig.add_subplot(gs[1, j], sharex=ax)
        for cond, test, groups, d in tests:
            if test != kind:
                continue
            col = test_colour(groups)
            p = run.col(d, "pressure_bar")
            thm, th, f = unfold(p, run.col(d, "theta_model_deg"), run.col(d, "theta_deg"))
            any_folded |= f
            s = (run.summary.get("conditions") or {}).get(cond, {})
            ax.plot(p, th, "o", color=col, ms=4, label=f"{cond} measured")
            ax.plot(p, thm, "-", color=col, lw=1.3, label=f"{cond} model (RMSE {fmt(s.get('angle_rmse_deg'))}°)")
            axe.plot(p, th - thm, "o-", color=col, ms=3, lw=0.9, label=cond)
        ax.set_ylabel("bending angle [deg]" + (" (unfolded past 180°)" if any_folded else ""))
        ax.set_title(f"{kind}-chamber actuation: measured (dots) vs model (lines)")
        ax.legend(loc="upper left", fontsize=7)
        ax.tick_params(labelbottom=False)
        axe.axhline(0, color="k", lw=0.7)
        axe.set_xlabel("chamber pressure [bar]")
        axe.set_ylabel("measured − model [deg]")
        axe.set_title(f"{kind}: angle error")
    fig.suptitle(f"Bending calibration — {run.title}: predicted vs measured bending angle")
    fig.tight_layout()
    return fig


def tips_figure(run):
    fig = new_figure(12, 5)
    axt = fig.add_subplot(1, 2, 1)
    axs = fig.add_subplot(1, 2, 2)
    for cond, test, groups, d in _tests(run):
        col = test_colour(groups)
        m, mm = run.xyz(d, ""), run.xyz(d, "_model")
        ls = "-" if test == "single" else "--"
        for ax, (i, j) in ((axt, (0, 1)), (axs, (0, 2))):
            ax.plot(m[:, i], m[:, j], "o", color=col, ms=3, label=f"{cond} measured")
            ax.plot(mm[:, i], mm[:, j], ls, color=col, lw=1.1, label=f"{cond} model")
    axt.set_xlabel("x [mm]")
    axt.set_ylabel("y [mm]")
    axt.set_aspect("equal", adjustable="datalim")
    axt.set_title("top view (x-y) of the tip, each test from 0 bar outward")
    axt.legend(fontsize=6.5, ncol=2, loc="best")
    axs.set_xlabel("x [mm]")
    axs.set_ylabel(Z_LABEL)
    axs.set_aspect("equal", adjustable="datalim")
    z_down(axs, "y")
    axs.set_title("side view (x-z)")
    fig.suptitle(f"Bending calibration — {run.title}: tip positions, measured (dots) and model (lines)")
    fig.tight_layout()
    return fig


def _identification(run):
    """E(p) points and fit from summary.json `identification`, in whatever shape it came."""
    ident = run.summary.get("identification")
    if not isinstance(ident, dict):
        return [], None
    pts = ident.get("points") or ident.get("per_pressure") or []
    rows = []
    if isinstance(pts, dict):  # columns
        n = len(pts.get("pressure_bar") or [])
        rows = [{k: (v[i] if isinstance(v, list) and i < len(v) else None) for k, v in pts.items()} for i in range(n)]
    elif isinstance(pts, list):
        rows = [r for r in pts if isinstance(r, dict)]
    fit = ident.get("fit") if isinstance(ident.get("fit"), dict) else None
    return rows, fit


def _tanh(fit, p):
    try:
        return (float(fit["a_kpa"]) + float(fit["b_kpa"]) * np.tanh(float(fit["c"]) - float(fit["d_per_bar"]) * p)
                + float(fit.get("delta_kpa") or 0.0))
    except (KeyError, TypeError, ValueError):
        return None


def modulus_figure(run):
    fig = new_figure(8, 5)
    ax = fig.add_subplot(1, 1, 1)
    p = np.linspace(0, run.pressure_max_bar, 200)
    cfg = run.robot_cfg
    if cfg is not None:
        E = np.array([cfg.modulus.e_kpa(x) for x in p])
        mod = cfg.modulus
        lab = (f"robot config: {mod.a_kpa:g} + {mod.b_kpa:g} tanh({mod.c:g} − {mod.d_per_bar:g} p)"
               + (f" {mod.delta_kpa:+g}" if mod.delta_kpa else "") if mod.law == "tanh"
               else f"robot config: constant {mod.constant_kpa:g} kPa")
        ax.plot(p, E, "k-", lw=1.5, label=lab + " kPa")
    rows, fit = _identification(run)
    for test, marker in (("single", "o"), ("dual", "s"), (None, "^")):
        sel = [r for r in rows if (r.get("test") == test if test else r.get("test") not in ("single", "dual"))]
        pp = np.array([float(r.get("pressure_bar", np.nan) or np.nan) for r in sel])
        ee = np.array([float(r.get("e_kpa", np.nan) or np.nan) for r in sel])
        if len(sel):
            ax.plot(pp, ee, marker, ls="none", ms=5, color="#1f77b4" if test == "single" else "#d62728",
                    label=f"identified E, {test or 'all'} tests")
    if fit is not None:
        Ef = _tanh(fit, p)
        if Ef is not None:
            ax.plot(p, Ef, "--", color="#2ca02c", lw=1.5, label="fit (summary.json identification)")
    if not rows:
        ax.text(0.98, 0.04, "no per-pressure identification in summary.json: the curve is the run's model",
                transform=ax.transAxes, ha="right", fontsize=7.5, color="0.4")
    ax.set_xlabel("pressure [bar]")
    ax.set_ylabel("Young's modulus E [kPa]")
    ax.set_title(f"Bending calibration — {run.title}: pressure-dependent modulus E(p)")
    ax.legend(loc="upper right")
    fig.tight_layout()
    return fig


def _calib(run):
    c = run.summary.get("calibration")
    return c if isinstance(c, dict) else {}


def refinement_figure(run):
    c = _calib(run)
    before, after = c.get("rmse_before_mm") or {}, c.get("rmse_after_mm") or {}
    paths = list(dict.fromkeys(list(before) + list(after)))
    fig = new_figure(8, 4.8)
    ax = fig.add_subplot(1, 1, 1)
    x = np.arange(len(paths))
    vb = [np.nan if before.get(k) is None else before[k] for k in paths]
    va = [np.nan if after.get(k) is None else after[k] for k in paths]
    b1 = ax.bar(x - 0.2, vb, 0.4, color="#999999", label="nominal E(p) (before)")
    b2 = ax.bar(x + 0.2, va, 0.4, color="#1f77b4", label="calibrated E(p) (after)")
    ax.bar_label(b1, fmt="%.2f", fontsize=7)
    ax.bar_label(b2, fmt="%.2f", fontsize=7)
    floor = c.get("noise_floor_mm")
    if floor:
        ax.axhline(floor, color="k", ls=":", lw=1, label=f"noise floor {fmt(floor)} mm")
    ax.set_xticks(x, paths)
    ax.set_ylabel("tracking RMSE [mm]")
    red = c.get("reduction_pct") or {}
    ax.set_title(f"Calibration — {run.title}: tracking before and after "
                 + ", ".join(f"{k} {v:+.0f} %" for k, v in red.items() if v is not None)[:90])
    ax.legend(loc="upper right")
    fig.tight_layout()
    return fig


def plots(run):
    extra = []
    if _calib(run).get("rmse_before_mm") or _calib(run).get("rmse_after_mm"):
        extra.append(Plot("calibration-tracking", "Tracking RMSE per path with the nominal and the calibrated "
                                                  "modulus law.", lambda: refinement_figure(run)))
    return extra + [
        Plot("calibration-angles", "Bending angle against chamber pressure, measured (dots) and model (lines), for "
                                   "single- and dual-chamber tests, with the error below.", lambda: angles_figure(run)),
        Plot("calibration-tips", "Tip positions of every bending test, measured and model, top and side views.",
             lambda: tips_figure(run)),
        Plot("calibration-modulus", "The modulus law E(p) of the run's robot config (and identified points, if the "
                                    "summary has them).", lambda: modulus_figure(run)),
    ]


def tables(run):
    rows = []
    for cond, test, groups, d in _tests(run):
        s = (run.summary.get("conditions") or {}).get(cond, {})
        tm, th, _ = unfold(run.col(d, "pressure_bar"), run.col(d, "theta_model_deg"), run.col(d, "theta_deg"))
        e = (th - tm)[np.isfinite(th - tm)]
        mx = float(np.nanmax(th)) if np.isfinite(th).any() else math.nan
        rows.append([cond, test, groups, len(d), fmt(s.get("angle_rmse_deg")),
                     fmt(float(np.mean(e)) if len(e) else math.nan), fmt(mx)])
    out = ("Bending angle: measured against the model of the run's robot config (angles past 180° unfolded).\n\n"
           + md_table(["test", "kind", "groups", "pressures", "angle RMSE [deg]", "mean error [deg]",
                       "max angle [deg]"], rows))
    for kind in ("single", "dual"):
        errs = [r for r in _tests(run) if r[1] == kind]
        if errs:
            e = np.concatenate([np.subtract(*unfold(run.col(d, "pressure_bar"), run.col(d, "theta_model_deg"),
                                                    run.col(d, "theta_deg"))[1::-1]) for *_, d in errs])
            e = e[np.isfinite(e)]
            if len(e):
                out += f"\nMean absolute angle error, {kind}-chamber tests: {fmt(float(np.mean(np.abs(e))))}°."
    c = _calib(run)
    if c:
        u = c.get("uncertainty") or {}
        law = [[k, fmt(c.get(k), 5), fmt(u.get(k)) if u.get(k) is not None else "–"]
               for k in ("a_kpa", "b_kpa", "c", "d_per_bar", "delta_kpa") if k in c]
        out += ("\n\nCalibrated law E(p) = a + b tanh(c − d p) + ΔE (summary.json `calibration`):\n\n"
                + md_table(["parameter", "value", "1σ"], law))
        if c.get("fit_rms_kpa") is not None:
            out += f"\nFit residual: {fmt(c['fit_rms_kpa'])} kPa RMS."
        before, after, red = c.get("rmse_before_mm") or {}, c.get("rmse_after_mm") or {}, c.get("reduction_pct") or {}
        if before or after:
            out += "\n\nTracking with the nominal and the calibrated law:\n\n" + md_table(
                ["path", "RMSE before [mm]", "RMSE after [mm]", "reduction"],
                [[k, fmt(before.get(k)), fmt(after.get(k)), "–" if red.get(k) is None else f"{red[k]:+.1f} %"]
                 for k in dict.fromkeys(list(before) + list(after))])
        if c.get("noise_floor_mm") is not None:
            out += f"\nTracker noise floor on the refinement path: {fmt(c['noise_floor_mm'])} mm."
    rows_i, fit = _identification(run)
    if rows_i:
        by_p: dict = {}
        for r in rows_i:
            try:
                pk, e = round(float(r.get("pressure_bar")), 6), float(r.get("e_kpa"))
            except (TypeError, ValueError):
                continue
            by_p.setdefault(pk, {}).setdefault(r.get("test") or "all", []).append(e)
        tests = sorted({t for v in by_p.values() for t in v}, key=lambda t: ({"single": 0, "dual": 1}.get(t, 2), t))
        out += ("\n\nIdentified modulus E* per pressure, mean over the tests of each kind (summary.json "
                "`identification`):\n\n" + md_table(
                    ["pressure [bar]"] + [f"E* {t} [kPa]" for t in tests] + ["steps"],
                    [[fmt(pk)] + [fmt(float(np.mean(v[t]))) if t in v else "–" for t in tests]
                     + [sum(len(x) for x in v.values())] for pk, v in sorted(by_p.items())]))
    if fit:
        out += "\nFit: " + ", ".join(f"{k} = {fmt(v, 5)}" for k, v in fit.items()
                                     if not isinstance(v, (list, dict))) + "\n"
    return out + "\n"


# ----------------------------------------------------------------------------- comparison of runs
def calibration_figure(runs):
    labs = run_labels(runs)
    fig = new_figure(12, 4.8)
    kinds = ("single", "dual")
    for i, kind in enumerate(kinds):
        ax = fig.add_subplot(1, 2, i + 1)
        for j, (r, lab) in enumerate(zip(runs, labs)):
            for n, (cond, test, groups, d) in enumerate(t for t in _tests(r) if t[1] == kind):
                e = r.col(d, "theta_deg") - r.col(d, "theta_model_deg")
                ax.plot(r.col(d, "pressure_bar"), e, "o-", color=run_colour(j), lw=0.9, ms=2.5,
                        alpha=0.8, label=lab if n == 0 else None)
        ax.axhline(0, color="k", lw=0.7)
        ax.set_xlabel("chamber pressure [bar]")
        ax.set_ylabel("bending angle, measured − model [deg]")
        ax.set_title(f"{kind}-chamber tests (every test of a run in its colour)")
        ax.legend(fontsize=7)
    fig.suptitle(f"Comparison — bending calibration: model error, {len(runs)} runs")
    fig.tight_layout()
    return fig


def compare_plots(runs):
    return [Plot("compare-calibration", "Bending angle error (measured − each run's model) per pressure.",
                 lambda: calibration_figure(runs))]
