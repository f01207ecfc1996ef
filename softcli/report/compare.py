"""Overlays of runs of one kind (nominal vs calibrated model, law A vs law B, ...).

Figures go into the first run's figures/ as compare-*.png; the comparison section of its report.md
lists the runs (what differs: law, modulus, effects, seed) and their main metrics side by side.
"""
from __future__ import annotations

import numpy as np

from .base import Plot, md_table, slug
from .rundata import fmt
from .style import DESIRED, Z_LABEL, new_figure, run_colour, z_down


def labels(runs) -> list[str]:
    out, seen = [], {}
    for r in runs:
        n = r.name
        seen[n] = seen.get(n, 0) + 1
        out.append(n if seen[n] == 1 else f"{n} #{seen[n]}")
    return out


# ----------------------------------------------------------------------------- metrics side by side
def metrics(run) -> list[tuple[str, dict]]:
    """[(metric name with unit, {row label: value})]: what a comparison puts side by side."""
    s = run.summary
    k = run.kind
    if k == "tracking":
        c = s.get("conditions") or {}
        return [("RMSE [mm]", {n: v.get("rmse_mm") for n, v in c.items()}),
                ("RMSE vs model [mm]", {n: v.get("model_rmse_mm") for n, v in c.items()})]
    if k == "calibration":
        c = s.get("conditions") or {}
        return [("angle RMSE [deg]", {n: v.get("angle_rmse_deg") for n, v in c.items()})]
    if k == "stiffness":
        rows = {}
        for cfg, v in (s.get("configurations") or {}).items():
            for g, r in (v.get("gains") or {}).items():
                rows[f"{cfg} k={g}"] = r.get("compliance_mm_per_g")
        return [("compliance [mm/g]", rows)]
    if k == "interaction":
        c = s.get("stages") or {}
        return [("compliance [mm/N]", {n: v.get("compliance_mm_per_n") for n, v in c.items()}),
                ("max displacement [mm]", {n: v.get("max_displacement_mm") for n, v in c.items()})]
    if k == "holding":
        rows = {}
        for path, loads in (s.get("paths") or {}).items():
            for load, v in (loads or {}).items():
                for g, r in (v.get("rmse_mm") or {}).items():
                    rows[f"{path} {load} {g}"] = r
        return [("RMSE [mm]", rows)]
    if k == "avoidance":
        c = s.get("conditions") or {}
        return [("obstacle moved [mm]", {n: v.get("obstacle_displacement_mm") for n, v in c.items()}),
                ("RMSE outside region [mm]", {n: v.get("rmse_outside_region_mm") for n, v in c.items()})]
    return []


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
    labs = labels(runs)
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
    labs = labels(runs)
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


def _common_conditions(runs):
    common = None
    for r in runs:
        c = r.conditions()
        common = c if common is None else [x for x in common if x in c]
    return common or []


def path_overlay_figure(runs, cond, title):
    """Top and side views of the measured path of `cond` in each run, plus error along the path."""
    labs = labels(runs)
    fig = new_figure(12, 4.6)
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
        kw = dict(color=run_colour(j), lw=1.2, marker="o", ms=2)
        axt.plot(m[:, 0], m[:, 1], label=lab, **kw)
        axs.plot(m[:, 0], m[:, 2], label=lab, **kw)
        e = np.linalg.norm(m - r.xyz(d, "_ref"), axis=1)
        axe.plot(r.col(d, "point"), e, color=run_colour(j), lw=1.2, label=lab)
    axt.set_xlabel("x [mm]")
    axt.set_ylabel("y [mm]")
    axt.set_aspect("equal", adjustable="datalim")
    axt.set_title("top view (x-y)")
    axt.legend(fontsize=7, loc="best")
    axs.set_xlabel("x [mm]")
    axs.set_ylabel(Z_LABEL)
    z_down(axs, "y")
    axs.set_title("side view (x-z)")
    axe.set_xlabel("waypoint index [–]")
    axe.set_ylabel("tip error |measured − desired| [mm]")
    axe.set_ylim(bottom=0)
    axe.set_title("error along the path")
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def interaction_figure(runs):
    from .interaction import _stages

    labs = labels(runs)
    st0 = _stages(runs[0])
    n = max(1, len(st0))
    fig = new_figure(12, 4.2)
    for i, (cond, axis, K, pt, lg) in enumerate(st0):
        ax = fig.add_subplot(1, n, i + 1)
        for j, (r, lab) in enumerate(zip(runs, labs)):
            d = r.log[r.log["condition"] == cond]
            t = r.col(d, "t")
            if len(t):
                ax.plot(t - t[0], (r.col(d, axis) - r.col(d, f"{axis}_ref")) * 1e3, color=run_colour(j), lw=1.0,
                        label=lab)
        ax.set_xlabel("time in the stage [s]")
        ax.set_ylabel(f"tip displacement {axis} − {axis}_ref [mm]")
        ax.set_title(f"{cond}: push ±{axis}", fontsize=8.5)
        ax.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Comparison — active interaction: displacement along the pushed axis, {len(runs)} runs")
    fig.tight_layout()
    return fig


def stiffness_figure(runs):
    from .stiffness import _configs, _gains, _gsum

    labs = labels(runs)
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


def calibration_figure(runs):
    from .calibration import _tests

    labs = labels(runs)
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


def avoidance_figure(runs, path, strategies):
    from .avoidance import _obstacle, _runs
    from matplotlib.patches import Circle

    labs = labels(runs)
    n = len(strategies)
    fig = new_figure(min(12, 4.1 * n + 0.4), 4.8)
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
                        ax.add_patch(Circle(c0, rad, fill=False, ec="k", ls="--", lw=1.0, label="obstacle, initial"))
                        first = False
                    ax.add_patch(Circle(c1, rad, fill=False, ec=run_colour(j), lw=1.2))
                    ax.plot(m[:, 0], m[:, 1], color=run_colour(j), lw=1.2, label=f"{lab} (obstacle final: same colour)")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
        ax.set_title(f"{path} — {strat}", fontsize=8.5)
        ax.legend(fontsize=6.5, loc="lower left")
    fig.suptitle(f"Comparison — obstacle avoidance, {path}: measured paths and final obstacle per run")
    fig.tight_layout()
    return fig


def holding_figure(runs, path):
    from .holding import Holding

    labs = labels(runs)
    fig = new_figure(12, 4.6)
    axt = fig.add_subplot(1, 2, 1)
    axs = fig.add_subplot(1, 2, 2)
    first = True
    for j, (r, lab) in enumerate(zip(runs, labs)):
        H = Holding(r)
        if path not in H.paths:
            continue
        load = max(H.loads(path))
        gains = H.gains(path, load)
        for K, ls in zip([gains[0], gains[-1]] if len(gains) > 1 else gains, ("-", "--")):
            _, ref, m = H.mean_path(H.sel(path, load, K))
            if first:
                axt.plot(ref[:, 0], ref[:, 1], label="desired", **dict(DESIRED, color="k"))
                axs.plot(ref[:, 0], ref[:, 2], label="desired", **dict(DESIRED, color="k"))
                first = False
            axt.plot(m[:, 0], m[:, 1], color=run_colour(j), ls=ls, lw=1.2, label=f"{lab}, {load:g} g, {H.label(K)}")
            axs.plot(m[:, 0], m[:, 2], color=run_colour(j), ls=ls, lw=1.2)
    axt.set_xlabel("x [mm]")
    axt.set_ylabel("y [mm]")
    axt.set_aspect("equal", adjustable="datalim")
    axt.set_title("top view (x-y), largest load: lowest (solid) and highest (dashed) gain")
    axt.legend(fontsize=6.5, loc="best")
    axs.set_xlabel("x [mm]")
    axs.set_ylabel(Z_LABEL)
    z_down(axs, "y")
    axs.set_title("side view (x-z)")
    fig.suptitle(f"Comparison — trajectory holding, {path}: {len(runs)} runs")
    fig.tight_layout()
    return fig


def plots(run, others):
    runs = [run] + list(others)
    out = [Plot("compare-summary", f"Main metrics of the {len(runs)} runs side by side.",
                lambda: summary_figure(run, others))]
    k = run.kind
    if k == "tracking":
        for c in _common_conditions(runs):
            out.append(Plot(f"compare-tracking-{slug(c)}",
                            f"{c}: measured paths of every run over the desired one, and the error along the path.",
                            lambda c=c: path_overlay_figure(runs, c, f"Comparison — tracking {c}: {len(runs)} runs")))
    elif k == "calibration":
        out.append(Plot("compare-calibration", "Bending angle error (measured − each run's model) per pressure.",
                        lambda: calibration_figure(runs)))
    elif k == "stiffness":
        out.append(Plot("compare-stiffness", "Compliance per gain for every configuration, one line per run.",
                        lambda: stiffness_figure(runs)))
    elif k == "interaction":
        out.append(Plot("compare-interaction", "Displacement along the pushed axis over each stage, one line per run.",
                        lambda: interaction_figure(runs)))
    elif k == "holding":
        from .holding import Holding

        for p in Holding(run).paths:
            out.append(Plot(f"compare-holding-{slug(p)}", f"{p}: measured paths of every run at the largest load.",
                            lambda p=p: holding_figure(runs, p)))
    elif k == "avoidance":
        from .avoidance import _runs

        for p, spec, sts in _runs(run):
            strategies = [s for s, _, _ in sts]
            out.append(Plot(f"compare-avoidance-{slug(p)}", f"{p}: measured paths and the obstacle's final position, "
                                                            f"per strategy, one colour per run.",
                            lambda p=p, s=strategies: avoidance_figure(runs, p, s)))
    return out
