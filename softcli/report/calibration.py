"""Calibration runs (thesis fig 18): bending angle measured vs model, single and dual; E(p); the loaded
stage (tip deflection under known weights, measured and model) and the absolute stiffness it gave."""
from __future__ import annotations

import math

import numpy as np

from .base import Plot, heading, md_table, run_labels
from .rundata import fmt
from .style import figure_legend  # noqa: I001
from .style import (DOUBLE, OKABE_ITO, P_COLOURS, SINGLE, Z_LABEL, new_figure, run_style, set_title, suptitle,
                    z_down)

__all__ = ["test_colour", "unfold", "angles_figure", "tips_figure", "modulus_figure", "refinement_figure", "plots",
           "tables", "better_worse", "calibration_figure", "compare_plots", "loaded_figure", "loaded_table"]

# dual tests get the mix of their two groups' colours (12: red+blue = purple, ...)
_DUAL = {"12": OKABE_ITO["reddish purple"], "23": OKABE_ITO["sky blue"], "31": OKABE_ITO["orange"],
         "13": OKABE_ITO["orange"]}
_MARK = {"1": "o", "2": "s", "3": "^", "12": "D", "23": "v", "31": "P", "13": "P"}


def test_colour(groups: str) -> str:
    g = str(groups)
    if len(g) == 1 and g.isdigit():
        return P_COLOURS[(int(g) - 1) % len(P_COLOURS)]
    return _DUAL.get(g, "0.3")


def _loaded(run):
    """The loaded stage's rows (known tip weights), or an empty frame."""
    df = run.points
    if not len(df) or "test" not in df.columns:
        return df.iloc[:0] if len(df.columns) else df
    return df[df["test"].astype(str) == "loaded"]


def _tests(run):
    """The bending tests: (condition, single|dual, groups, rows); the loaded stage is not one."""
    df = run.points
    out = []
    for cond in run.conditions():
        d = df[df["condition"] == cond]
        if "test" in d.columns and str(d["test"].iloc[0]) == "loaded":
            continue
        test = str(d["test"].iloc[0]) if "test" in d.columns else ("single" if cond.startswith("single") else "dual")
        groups = str(d["groups"].iloc[0]) if "groups" in d.columns else cond.split("-")[-1]
        groups = groups[:-2] if groups.endswith(".0") else groups
        out.append((cond, test, groups, d))
    return out


def unfold(p, th_model, th):
    """Angles past 180 deg unfolded along a test (softcli.analysis.calibration.unfold_bending_angles,
    which the CLI's summary uses too, so both quote the same angles)."""
    from ..analysis.calibration import unfold_bending_angles

    return unfold_bending_angles(p, th_model, th)


def angles_figure(run):
    tests = _tests(run)
    kinds = [k for k in ("single", "dual") if any(t[1] == k for t in tests)] or ["single"]
    fig = new_figure(DOUBLE if len(kinds) > 1 else SINGLE, 5.2)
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
            mk = _MARK.get(groups, "o")
            ax.plot(p, th, mk, color=col, ms=3.5, mfc="none", mew=0.9)
            ax.plot(p, thm, "-", color=col, lw=1.0, marker=mk, ms=3.5, markevery=[len(p) - 1] if len(p) else None,
                    label=f"{cond}: RMSE {fmt(s.get('angle_rmse_deg'))}°")
            axe.plot(p, th - thm, ls="-", marker=mk, color=col, ms=3, lw=0.8, mfc="none", label=cond)
        ax.set_ylabel("bending angle [deg]" + ("\n(unfolded past 180°)" if any_folded else ""))
        set_title(ax, f"{kind}-chamber actuation")
        ax.legend(loc="upper left")
        ax.tick_params(labelbottom=False)
        axe.axhline(0, color="k", lw=0.6)
        axe.set_xlabel("chamber pressure [bar]")
        axe.set_ylabel("measured − model [deg]")
        axe.set_title(f"{kind}: angle error")
    suptitle(fig, heading(run, "Bending calibration: bending angle against pressure, measured (open markers) and "
                               "model (lines)"))
    return fig


def tips_figure(run):
    fig = new_figure(DOUBLE, 3.8)
    axt = fig.add_subplot(1, 2, 1)
    axs = fig.add_subplot(1, 2, 2)
    for cond, test, groups, d in _tests(run):
        col = test_colour(groups)
        m, mm = run.xyz(d, ""), run.xyz(d, "_model")
        ls = "-" if test == "single" else "--"
        for ax, (i, j) in ((axt, (0, 1)), (axs, (0, 2))):
            ax.plot(m[:, i], m[:, j], _MARK.get(groups, "o"), color=col, ms=3, mfc="none", mew=0.8)
            ax.plot(mm[:, i], mm[:, j], ls, color=col, lw=1.0, label=cond)
    axt.set_xlabel("x [mm]")
    axt.set_ylabel("y [mm]")
    axt.set_aspect("equal", adjustable="datalim")
    set_title(axt, "top view (x-y), each test from 0 bar outward")
    axs.set_xlabel("x [mm]")
    axs.set_ylabel(Z_LABEL)
    axs.set_aspect("equal", adjustable="datalim")
    z_down(axs, "y")
    axs.set_title("side view (x-z)")
    h, lab = axt.get_legend_handles_labels()
    if lab:
        fig.legend(h, lab, loc="outside right center", title="test (model line)")
    suptitle(fig, heading(run, "Bending calibration: tip positions, measured (markers) and model (lines)"))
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
    fig = new_figure(SINGLE, 3.4)
    ax = fig.add_subplot(1, 1, 1)
    p = np.linspace(0, run.pressure_max_bar, 200)
    cfg = run.robot_cfg
    if cfg is not None:
        E = np.array([cfg.modulus.e_kpa(x) for x in p])
        mod = cfg.modulus
        lab = (f"config: {mod.a_kpa:g} + {mod.b_kpa:g} tanh({mod.c:g}\n− {mod.d_per_bar:g} p)"
               + (f" {mod.delta_kpa:+g}" if mod.delta_kpa else "") + " kPa" if mod.law == "tanh"
               else f"config: constant {mod.constant_kpa:g} kPa")
        ax.plot(p, E, "k-", lw=1.2, label=lab)
    rows, fit = _identification(run)
    for test, marker in (("single", "o"), ("dual", "s"), (None, "^")):
        sel = [r for r in rows if (r.get("test") == test if test else r.get("test") not in ("single", "dual"))]
        pp = np.array([float(r.get("pressure_bar", np.nan) or np.nan) for r in sel])
        ee = np.array([float(r.get("e_kpa", np.nan) or np.nan) for r in sel])
        if len(sel):
            ax.plot(pp, ee, marker, ls="none", ms=4, mfc="none",
                    color=OKABE_ITO["blue"] if test == "single" else OKABE_ITO["vermillion"],
                    label=f"identified E, {test or 'all'} tests")
    if fit is not None:
        Ef = _tanh(fit, p)
        if Ef is not None:
            ax.plot(p, Ef, "--", color=OKABE_ITO["bluish green"], lw=1.2, label="fit (summary.json identification)")
    ax.set_xlabel("pressure [bar]")
    ax.set_ylabel("Young's modulus E [kPa]")
    set_title(ax, "pressure-dependent modulus E(p)" + ("" if rows else ": the run's model (no identification in "
                                                                      "summary.json)"))
    lo, hi = ax.get_ylim()
    ax.set_ylim(lo, hi + 0.5 * (hi - lo))
    ax.legend(loc="upper right")
    suptitle(fig, heading(run, "Bending calibration"))
    return fig


def _calib(run):
    c = run.summary.get("calibration")
    return c if isinstance(c, dict) else {}


def refinement_figure(run):
    c = _calib(run)
    before, after = c.get("rmse_before_mm") or {}, c.get("rmse_after_mm") or {}
    paths = list(dict.fromkeys(list(before) + list(after)))
    fig = new_figure(SINGLE, 3.2)
    ax = fig.add_subplot(1, 1, 1)
    x = np.arange(len(paths))
    vb = [np.nan if before.get(k) is None else before[k] for k in paths]
    va = [np.nan if after.get(k) is None else after[k] for k in paths]
    b1 = ax.bar(x - 0.2, vb, 0.4, color="0.6", label="nominal E(p) (before)")
    b2 = ax.bar(x + 0.2, va, 0.4, color=OKABE_ITO["blue"], hatch="//", edgecolor="white", lw=0.3,
                label="calibrated E(p) (after)")
    ax.bar_label(b1, fmt="%.2f", padding=1)
    ax.bar_label(b2, fmt="%.2f", padding=1)
    floor = c.get("noise_floor_mm")
    if floor:
        ax.axhline(floor, color="k", ls=":", lw=1, label=f"noise floor {fmt(floor)} mm")
    ax.set_xticks(x, paths)
    ax.set_xlabel("path")
    ax.set_ylabel("tracking RMSE [mm]")
    top = np.nanmax(vb + va) if np.isfinite(vb + va).any() else 1.0
    ax.set_ylim(0, 1.6 * top)
    red = c.get("reduction_pct") or {}
    set_title(ax, "tracking before and after: " + ", ".join(f"{k} {better_worse(v)}" for k, v in red.items()
                                                             if v is not None))
    ax.legend(loc="upper right")
    suptitle(fig, heading(run, "Calibration"))
    return fig


def better_worse(reduction_pct) -> str:
    """A reduction of the RMSE in words: "43.6 % better" (RMSE down), "7.0 % worse" (RMSE up)."""
    if reduction_pct is None or not np.isfinite(reduction_pct):
        return "–"
    if abs(reduction_pct) < 0.05:
        return "no change"
    return f"{abs(reduction_pct):.1f} % {'better' if reduction_pct > 0 else 'worse'}"


def plots(run):
    extra = []
    if _calib(run).get("rmse_before_mm") or _calib(run).get("rmse_after_mm"):
        extra.append(Plot("calibration-tracking", "Tracking RMSE per path with the nominal and the calibrated "
                                                  "modulus law.", lambda: refinement_figure(run)))
    if len(_loaded(run)) and _loaded_measured(run):
        extra.append(Plot("calibration-loaded", "Loaded stage: tip deflection along each known load against the "
                                                "weight, measured and the run's (nominal) model, per pose.",
                          lambda: loaded_figure(run)))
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
           + md_table(["test", "kind", "groups", "n (pressures)", "angle RMSE [deg]", "mean error [deg]",
                       "max angle [deg]"], rows, name="calibration-angles"))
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
                + md_table(["parameter", "value", "1σ"], law, name="calibration-law"))
        if c.get("fit_rms_kpa") is not None:
            out += f"\nFit residual: {fmt(c['fit_rms_kpa'])} kPa RMS."
        before, after, red = c.get("rmse_before_mm") or {}, c.get("rmse_after_mm") or {}, c.get("reduction_pct") or {}
        if before or after:
            out += "\n\nTracking with the nominal and the calibrated law:\n\n" + md_table(
                ["path", "RMSE before [mm]", "RMSE after [mm]", "after vs before"],
                [[k, fmt(before.get(k)), fmt(after.get(k)), better_worse(red.get(k))]
                 for k in dict.fromkeys(list(before) + list(after))], name="calibration-tracking")
        if c.get("noise_floor_mm") is not None:
            out += f"\nTracker noise floor on the refinement path: {fmt(c['noise_floor_mm'])} mm."
    out += loaded_table(run)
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
                    ["pressure [bar]"] + [f"E* {t} [kPa]" for t in tests] + ["n (steps)"],
                    [[fmt(pk)] + [fmt(float(np.mean(v[t]))) if t in v else "–" for t in tests]
                     + [sum(len(x) for x in v.values())] for pk, v in sorted(by_p.items())],
                    name="calibration-identification"))
    if fit:
        out += "\nFit: " + ", ".join(f"{k} = {fmt(v, 5)}" for k, v in fit.items()
                                     if not isinstance(v, (list, dict))) + "\n"
    return out + "\n"


# ----------------------------------------------------------------------------- the loaded stage
def _loaded_measured(run) -> bool:
    d = _loaded(run)
    return bool(len(d)) and "load_source" in d.columns and bool((d["load_source"].astype(float) == 1).any())


def _deflections(d, suffix):
    """Deflection [mm] along the load's direction from each condition's unloaded tip."""
    from ..experiments.kinds.calibration import load_direction

    d = d.sort_values("point")
    u = load_direction(str(d["direction"].iloc[0])).force(np.zeros(3), 0.0, 1.0)
    u = u / np.linalg.norm(u)
    xyz = d[[f"x{suffix}", f"y{suffix}", f"z{suffix}"]].to_numpy(float)
    return d["load_g"].to_numpy(float), (xyz - xyz[0]) @ u * 1e3


def loaded_figure(run):
    d = _loaded(run)
    d = d[d["load_source"].astype(float) == 1]
    dirs = list(dict.fromkeys(d["direction"].astype(str)))
    fig = new_figure(DOUBLE, 3.2)
    for j, dr in enumerate(dirs):
        ax = fig.add_subplot(1, len(dirs), j + 1)
        for k, (cond, dc) in enumerate(d[d["direction"].astype(str) == dr].groupby("condition", sort=False)):
            col = list(OKABE_ITO.values())[k % len(OKABE_ITO)]
            g, m = _deflections(dc, "")
            _, mm = _deflections(dc, "_model")
            pose = [round(float(dc[f"p{i + 1}_cmd"].iloc[0]), 2) for i in range(3) if f"p{i + 1}_cmd" in dc.columns]
            ax.plot(g, m, "o", color=col, ms=4, mfc="none", label=f"p = {pose} bar")
            ax.plot(g, mm, "--", color=col, lw=1.0)
        ax.set_xlabel("load [g]")
        ax.set_ylabel("deflection along the load [mm]")
        set_title(ax, {"z": "hanging (+z)"}.get(dr, f"pulley along {dr}"))
        ax.legend(loc="upper left")
    suptitle(fig, heading(run, "Loaded stage: measured (markers) and nominal model (dashed)"))
    return fig


def loaded_table(run) -> str:
    """The loaded stage's compliances (summary.json `loaded`) and the absolute stiffness identified."""
    out = ""
    loaded = run.summary.get("loaded") or {}
    if loaded:
        out += ("\n\nLoaded stage: compliance along each load (slope of the deflection against the weight):\n\n"
                + md_table(["condition", "measured [mm/g]", "nominal model [mm/g]", "measured / model"],
                           [[c, fmt(v.get("compliance_mm_per_g")), fmt(v.get("model_mm_per_g")), fmt(v.get("ratio"))]
                            for c, v in loaded.items()], name="calibration-loaded"))
    a = _calib(run).get("absolute_stiffness")
    if isinstance(a, dict):
        if a.get("calibrated"):
            rows = [[n, fmt(v.get("factor"), 5), fmt(v.get("sigma")) if v.get("sigma") is not None else "–",
                     "yes" if v.get("written") else f"no ({v.get('why_not')})"]
                    for n, v in a.items() if isinstance(v, dict)]
            out += ("\n\nAbsolute stiffness from the loaded stage, given E(p) (summary.json `calibration`):\n\n"
                    + md_table(["effect", "factor", "1σ", "written"], rows, name="calibration-absolute"))
        else:
            out += f"\n\n{a.get('reason') or 'absolute stiffness was not calibrated'}."
    return out


# ----------------------------------------------------------------------------- comparison of runs
def calibration_figure(runs):
    labs = run_labels(runs)
    fig = new_figure(DOUBLE, 3.2)
    kinds = ("single", "dual")
    for i, kind in enumerate(kinds):
        ax = fig.add_subplot(1, 2, i + 1)
        for j, (r, lab) in enumerate(zip(runs, labs)):
            for n, (cond, test, groups, d) in enumerate(t for t in _tests(r) if t[1] == kind):
                e = r.col(d, "theta_deg") - r.col(d, "theta_model_deg")
                ax.plot(r.col(d, "pressure_bar"), e, lw=0.8, ms=2.5, alpha=0.9, label=lab if n == 0 else None,
                        **run_style(j))
        ax.axhline(0, color="k", lw=0.6)
        ax.set_xlabel("chamber pressure [bar]")
        ax.set_ylabel("measured − model [deg]")
        set_title(ax, f"{kind}-chamber tests (every test of a run in its style)")
    h, lab = fig.axes[0].get_legend_handles_labels()
    if lab:
        figure_legend(fig, h, lab)
    suptitle(fig, f"Comparison of {len(runs)} bending-calibration runs: bending angle error")
    return fig


def compare_plots(runs):
    return [Plot("compare-calibration", "Bending angle error (measured − each run's model) per pressure.",
                 lambda: calibration_figure(runs))]
