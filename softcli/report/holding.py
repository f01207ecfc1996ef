"""Holding runs (thesis figs 27-36): desired vs measured paths per gain under load, RMSE per gain
and load with Holm-corrected Welch tests and effect sizes, pressure profiles, centrelines and
compliance ellipsoids.

The statistics are recomputed here from points.csv (per-repeat RMSE of each gain, then
analysis.metrics.welch_pairs), so a run recorded before the correction existed reports it too.
The family of a Holm correction is every pairwise comparison of gains at one path and load.
"""
from __future__ import annotations

import numpy as np

from ..analysis.metrics import MIN_N, rmse_mm, welch_pairs
from .base import Plot, heading, md_table, run_labels, slug
from .modelviews import centreline_figure, ellipsoid_figure, pick_indices
from .rundata import fmt, fmt_p, stars
from .style import figure_legend  # noqa: I001
from .style import group_key
from .style import (DESIRED, DOUBLE, MAX_HEIGHT, OKABE_ITO, grid_with_3d, label_top_and_side, new_figure,
                    pressure_style, run_style, series_colours, series_style, set_title, suptitle, views)

__all__ = ["KCOLS", "summary_label", "Holding", "per_repeat_rmse", "pair_stats", "paths_figure", "rmse_figure", "pressures_figure",
           "centreline_plot", "ellipsoid_plot", "plots", "tables", "holding_figure", "compare_plots"]

KCOLS = ("kx", "ky", "kz")


def _key(row_or_tuple):
    return tuple(float(v) for v in row_or_tuple)


def summary_label(K) -> str:
    """The gain label summary.json uses: k=1.25/0/0."""
    return "k=" + "/".join(f"{k:g}" for k in K)


class Holding:
    """The holding run's points organised by path, load and gain."""

    def __init__(self, run):
        self.run = run
        df = run.points
        self.df = df
        self.paths = list(dict.fromkeys(df["path"].astype(str))) if "path" in df.columns else ["path"]
        Ks = df[list(KCOLS)].to_numpy(float)
        self.varying = [a for i, a in enumerate("xyz") if np.any(Ks[:, i] != 0)]
        self.equal_xy = self.varying == ["x", "y"] and np.allclose(Ks[:, 0], Ks[:, 1])

    def sel(self, path=None, load=None, K=None, repeat=None):
        df = self.df
        m = np.ones(len(df), bool)
        if path is not None and "path" in df.columns:
            m &= (df["path"].astype(str) == path).to_numpy()
        if load is not None:
            m &= self.run.col(df, "load_g") == load
        if K is not None:
            m &= np.all(df[list(KCOLS)].to_numpy(float) == np.asarray(K, float), axis=1)
        if repeat is not None:
            m &= self.run.col(df, "repeat") == repeat
        return df[m]

    def loads(self, path):
        return sorted(set(self.run.col(self.sel(path), "load_g").tolist()))

    def gains(self, path, load=None):
        d = self.sel(path, load)
        return list(dict.fromkeys(_key(r) for r in d[list(KCOLS)].to_numpy(float)))

    def label(self, K) -> str:
        if not self.varying:
            return "k = 0"
        if self.equal_xy:
            return f"k_x = k_y = {K[0]:g} N/m"
        if len(self.varying) == 1:
            i = "xyz".index(self.varying[0])
            return f"k_{self.varying[0]} = {K[i]:g} N/m"
        return "K = diag(" + ", ".join(f"{k:g}" for k in K) + ") N/m"

    def mean_path(self, d):
        """Mean over repeats per waypoint: (points, ref mm, measured mm)."""
        g = d.groupby("point", sort=True)
        ref = g[["x_ref", "y_ref", "z_ref"]].mean().to_numpy(float) * 1e3
        meas = g[["x", "y", "z"]].mean().to_numpy(float) * 1e3
        return g.size().index.to_numpy(), ref, meas

    def load_text(self):
        L = self.run.exp.get("load") or {}
        kind = L.get("kind", "")
        if kind == "hanging":
            return "hanging (+z)"
        if kind == "pulley":
            d = L.get("direction") or [1, 0, 0]
            return "pulley along (" + ", ".join(f"{v:g}" for v in d) + ")"
        if kind == "pulley_point":
            return "string to a fixed point (direction follows the pose)"
        return kind or "load"


def paths_figure(run, H, path, load):
    gains = H.gains(path, load)
    d0 = H.sel(path, load)
    _, ref, _ = H.mean_path(d0)
    series = [("desired", ref, dict(DESIRED, color="k"), "line")]
    if load > 0 and 0.0 in H.loads(path) and gains:
        base = H.sel(path, 0.0, gains[0])
        if len(base):
            series.append((f"baseline 0 g, {H.label(gains[0])}", H.mean_path(base)[2],
                           dict(color="0.55", lw=1.0, ls="-"), "line"))
    for i, K in enumerate(gains):
        d = H.sel(path, load, K)
        P = H.mean_path(d)[2]
        series.append((H.label(K), P, dict(series_style(i, len(gains)), lw=1.0, ms=2.5,
                                           markevery=max(1, len(P) // 10)), "line"))
    fig = new_figure(DOUBLE, 3.9)
    gs, c = grid_with_3d(fig, 2)
    views(fig, (gs[0, c[0]], gs[0, c[1]], gs[0, c[2]]), series)
    h, lab = fig.axes[1].get_legend_handles_labels()
    figure_legend(fig, h, lab)
    reps = len(set(run.col(d0, "repeat").tolist()))
    suptitle(fig, f"Trajectory holding, {path} under {load:g} g ({H.load_text()}): desired and measured paths per "
                  f"gain (mean of n = {reps} repeat{'s' if reps != 1 else ''})")
    return fig


def _psum(run, path, load):
    return ((run.summary.get("paths") or {}).get(path) or {}).get(f"{load:g}g") or {}


def per_repeat_rmse(run, H, path, load) -> dict:
    """{gain label (summary.json's k=a/b/c): [RMSE of each repeat, mm]} from points.csv."""
    out = {}
    for K in H.gains(path, load):
        d = H.sel(path, load, K)
        out[summary_label(K)] = [rmse_mm(run.xyz(r, "", 1.0), run.xyz(r, "_ref", 1.0))
                                 for _, r in d.groupby("repeat", sort=True)]
    return out


def pair_stats(run, H, path, load) -> list[dict]:
    """Pairwise Welch tests of the per-repeat RMSE between the gains at one path and load, Holm-corrected over
    that family, with the difference of the means and its 95 % Welch CI (analysis.metrics.welch_pairs)."""
    return welch_pairs(per_repeat_rmse(run, H, path, load))


def p_text(w) -> str:
    """The Holm-corrected p of a comparison as a paper prints it, or why there is no test."""
    if not w.get("tested"):
        return f"not tested ({w.get('why') or 'n < ' + str(MIN_N)})"
    p = w.get("p_holm")
    t = fmt_p(p)
    return t if t.startswith("<") else f"{t}"


def rmse_figure(run, H, path):
    loads = H.loads(path)
    n = max(1, len(loads))
    fig = new_figure(DOUBLE, min(MAX_HEIGHT, 1.0 + 2.0 * n))
    gs = fig.add_gridspec(n, 2)
    for j, load in enumerate(loads):
        ax = fig.add_subplot(gs[j, 0])
        axb = fig.add_subplot(gs[j, 1])
        gains = H.gains(path, load)
        cols = series_colours(len(gains))
        reps = per_repeat_rmse(run, H, path, load)
        stats = {(w["a"], w["b"]): w for w in welch_pairs(reps)}
        means, stds, dists = [], [], []
        for i, K in enumerate(gains):
            v = np.asarray(reps[summary_label(K)], float)
            v = v[np.isfinite(v)]
            means.append(float(v.mean()) if len(v) else np.nan)
            stds.append(float(v.std(ddof=1)) if len(v) > 1 else 0.0)
            ax.plot(np.full(len(v), i) + np.linspace(-0.15, 0.15, len(v)), v, "k.", ms=3,
                    label="repeats" if i == 0 else None, zorder=3)
            d = H.sel(path, load, K)
            e = run.col(d, "error_mm")
            dists.append(e[np.isfinite(e)])
        x = np.arange(len(gains))
        ax.bar(x, means, yerr=stds, color=cols, alpha=0.85, capsize=2, error_kw=dict(lw=0.7),
               label="mean ± std")
        top = np.nanmax(np.array(means) + np.array(stds)) if means else 1.0
        top = top if np.isfinite(top) and top > 0 else 1.0
        for i, K in enumerate(gains[1:], start=1):
            w = stats.get((summary_label(gains[0]), summary_label(K)))
            if w:
                mark = (stars(w.get("p_holm")) if w.get("tested") else "n<3") or "–"
                ax.annotate(mark, (i, means[i] + stds[i]), xytext=(0, 2), textcoords="offset points", ha="center",
                            va="bottom")
        ax.set_ylim(0, 1.5 * top)
        ticks = [f"{H.label(K).split('=')[-1].replace(' N/m', '').strip()}" for K in gains]
        ax.set_xticks(x, ticks)
        axb.set_xticks(x, ticks)
        ax.set_xlabel(_gain_axis(H))
        axb.set_xlabel(_gain_axis(H))
        ax.set_ylabel("RMSE [mm]")
        set_title(ax, f"{load:g} g: RMSE per repeat, vs {H.label(gains[0]) if gains else ''}")
        ax.legend(loc="upper right", ncol=2)
        if any(len(v) for v in dists):
            axb.boxplot([v if len(v) else [np.nan] for v in dists], positions=x, widths=0.5, showfliers=False,
                        medianprops=dict(color=OKABE_ITO["vermillion"]))
        axb.set_xticks(x, ticks)
        axb.set_ylabel("error per waypoint [mm]")
        axb.set_ylim(bottom=0)
        set_title(axb, f"{load:g} g: error distribution, all repeats")
    suptitle(fig, f"Trajectory holding, {path}: RMSE per gain and load. Marks: Welch t-test against the first gain, "
                  f"Holm-corrected (* p < 0.05, ** p < 0.01, *** p < 0.001, n.s.; n<3: too few repeats to test)")
    return fig


def _gain_axis(H) -> str:
    if not H.varying:
        return "gain [N/m]"
    if H.equal_xy:
        return "gain k_x = k_y [N/m]"
    if len(H.varying) == 1:
        return f"gain k_{H.varying[0]} [N/m]"
    return "gain K [N/m]"


def pressures_figure(run, H, path):
    load = max(H.loads(path))
    gains = H.gains(path, load)
    pick = [gains[0]] + ([gains[-1]] if len(gains) > 1 else [])
    fig = new_figure(DOUBLE, 1.0 + 1.7 * len(pick))
    top = 0.0
    axes = []
    for row, K in enumerate(pick):
        ax = fig.add_subplot(len(pick), 1, row + 1, sharex=axes[0] if axes else None)
        axes.append(ax)
        d = H.sel(path, load, K)
        rep = run.col(d, "repeat")
        d = d[rep == np.nanmin(rep)] if len(d) else d
        i = run.col(d, "point")
        for g in range(run.groups):
            y = run.col(d, f"p{g + 1}_cmd")
            top = max(top, float(np.nanmax(y)) if np.isfinite(y).any() else 0.0)
            ax.plot(i, y, label=f"p{g + 1}", **pressure_style(g, len(i)))
        ax.set_ylabel("commanded pressure [bar]")
        set_title(ax, f"{H.label(K)}")
        if row < len(pick) - 1:
            ax.tick_params(labelbottom=False)
    for ax in axes:
        ax.set_ylim(0, 1.3 * top if top > 0 else 1.0)
    axes[-1].set_xlabel("waypoint index [–]")
    axes[0].legend(loc="upper right", ncol=run.groups)
    suptitle(fig, f"Trajectory holding, {path} under {load:g} g: chamber pressures at the lowest and the highest gain "
                  f"(first repeat)")
    return fig


def _forces(run, d):
    """Mean known tip force [N] per (condition, point) of d, from log.csv (None if not logged)."""
    lg = run.log
    if not len(lg) or not all(c in lg.columns for c in ("fx", "fy", "fz")):
        return None
    sub = lg[lg["condition"].isin(set(d["condition"]))]
    m = sub.groupby(["condition", "point"])[["fx", "fy", "fz"]].mean()
    out = []
    for c, p in zip(d["condition"], run.col(d, "point")):
        try:
            out.append(m.loc[(c, int(p))].to_numpy(float))
        except KeyError:
            out.append(np.full(3, np.nan))
    return np.array(out)


def _first_rep(run, d):
    rep = run.col(d, "repeat")
    return d[rep == np.nanmin(rep)] if len(d) else d


def centreline_plot(run, H, path, k=6):
    load = max(H.loads(path))
    gains = H.gains(path, load)
    pick = [gains[0]] + ([gains[-1]] if len(gains) > 1 else [])
    cases = []
    ref = meas = None
    for K in pick:
        d = _first_rep(run, H.sel(path, load, K))
        idx = pick_indices(len(d), k)
        sub = d.iloc[idx]
        cases.append((H.label(K), np.column_stack([run.col(sub, c) for c in run.pcols()]), _forces(run, sub),
                      run.col(sub, "point").astype(int).tolist()))
        if ref is None:
            ref = run.xyz(d, "_ref")
        meas = run.xyz(d, "")
    return centreline_figure(run, f"Trajectory holding, {path} under {load:g} g: model centrelines at the commanded "
                                  f"pressures under the logged load ({' vs '.join(c[0] for c in cases)})",
                             cases, path_mm=ref, measured_mm=meas)


def ellipsoid_plot(run, H, path, k=10):
    load = max(H.loads(path))
    K = H.gains(path, load)[-1]
    d = _first_rep(run, H.sel(path, load, K))
    sub = d.iloc[pick_indices(len(d), k)]
    P = np.column_stack([run.col(sub, c) for c in run.pcols()])
    G = np.column_stack([run.col(sub, c) for c in KCOLS])
    return ellipsoid_figure(run, f"Trajectory holding, {path} under {load:g} g, {H.label(K)}: natural vs commanded "
                                 f"tip compliance along the path", P, run.xyz(sub, ""),
                            run.col(sub, "point").astype(int).tolist(), path_mm=run.xyz(d, "_ref"),
                            forces=_forces(run, sub), gains=G, gain_label=H.label(K))


def plots(run):
    if not all(c in run.points.columns for c in KCOLS + ("load_g",)):
        return []
    H = Holding(run)
    out = []
    for path in H.paths:
        sp = slug(path)
        for load in H.loads(path):
            out.append(Plot(f"holding-{sp}-{load:g}g", f"{path} under {load:g} g: desired and measured paths per gain "
                                                      f"in 3D, top and side views.",
                            lambda p=path, L=load: paths_figure(run, H, p, L)))
        out += [
            Plot(f"holding-{sp}-rmse", f"{path}: RMSE per gain and load (bars: mean ± std over the repeats, dots: "
                                       f"each repeat) marked with the Holm-corrected Welch test against the first "
                                       f"gain, and the per-waypoint error distributions.",
                 lambda p=path: rmse_figure(run, H, p)),
            Plot(f"holding-{sp}-pressures", f"{path}: chamber pressure profiles at the largest load, lowest and highest "
                                            f"gain in two panels ({group_key(run.groups, styles=True)}, each with "
                                            f"its own markers).",
                 lambda p=path: pressures_figure(run, H, p)),
            Plot(f"holding-{sp}-centreline", f"{path}: the model's centreline at the commanded pressures under the "
                                             f"logged load, lowest vs highest gain.",
                 lambda p=path: centreline_plot(run, H, p)),
            Plot(f"holding-{sp}-ellipsoids", f"{path}: natural compliance ellipsoids of the model vs the commanded "
                                             f"closed-loop compliance (K_nat + K_d)⁻¹ at the highest gain.",
                 lambda p=path: ellipsoid_plot(run, H, p)),
        ]
    return out


def tables(run):
    if not all(c in run.points.columns for c in KCOLS + ("load_g",)):
        return ""
    H = Holding(run)
    out = []
    for path in H.paths:
        sp = slug(path)
        loads = H.loads(path)
        gains = list(dict.fromkeys(K for L in loads for K in H.gains(path, L)))
        rows = []
        for K in gains:
            row = [H.label(K)]
            for L in loads:
                v = np.asarray(per_repeat_rmse(run, H, path, L).get(summary_label(K), []), float)
                v = v[np.isfinite(v)]
                if not len(v):
                    row += ["–", "–", "0"]
                else:
                    row += [fmt(float(v.mean())), fmt(float(v.std(ddof=1))) if len(v) > 1 else "–", str(len(v))]
            rows.append(row)
        head = ["gain"] + [h for L in loads for h in (f"{L:g} g: RMSE [mm]", f"{L:g} g: std [mm]", f"{L:g} g: n")]
        out.append(f"**{path}** ({H.load_text()}): RMSE [mm] per gain and load, mean and standard deviation over "
                   f"the n repeats.\n\n" + md_table(head, rows, name=f"holding-{sp}-rmse"))
        wrows, untested, families = [], 0, []
        for L in loads:
            st = pair_stats(run, H, path, L)
            families.append(sum(w["tested"] for w in st))
            for w in st:
                untested += not w["tested"]
                ci = (f"[{fmt(w['ci_low'])}, {fmt(w['ci_high'])}]" if w["tested"] else "–")
                wrows.append([f"{L:g} g", w["a"], w["b"], f"{w['n_a']}, {w['n_b']}", fmt(w["mean_a"]),
                              fmt(w["mean_b"]), fmt(w["diff"]), ci,
                              fmt(w["t"]) if w["tested"] else "–", fmt(w["df"]) if w["tested"] else "–",
                              p_text(w), (stars(w["p_holm"]) or "–") if w["tested"] else "–"])
        if wrows:
            m = sorted(set(families))
            out.append(
                f"Pairwise comparisons of the per-repeat RMSE ({path}): Welch's t-test (unequal variances), p "
                f"Holm-corrected for the {'/'.join(map(str, m))} tests at each load (the family: every pair of gains "
                f"at one load); effect size: difference of the means b − a with its 95 % Welch confidence interval "
                f"(negative: b tracks better). A pair is tested only with n ≥ {MIN_N} repeats in each group"
                + (f"; {untested} pair(s) had fewer and are not tested." if untested else ".")
                + "\n\n" + md_table(
                    ["load", "a", "b", "n (a, b)", "mean a [mm]", "mean b [mm]", "b − a [mm]", "95 % CI [mm]", "t",
                     "df", "p (Holm)", ""], wrows,
                    align=["l", "l", "l", "r", "r", "r", "r", "r", "r", "r", "r", "c"], name=f"holding-{sp}-tests"))
    return "\n".join(out)


# ----------------------------------------------------------------------------- comparison of runs
def holding_figure(runs, path):
    labs = run_labels(runs)
    fig = new_figure(DOUBLE, 3.4)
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
                axs.plot(ref[:, 0], ref[:, 2], **dict(DESIRED, color="k"))
                first = False
            st = dict(run_style(j), ls=ls, lw=1.0, ms=2.5, markevery=max(1, len(m) // 10))
            axt.plot(m[:, 0], m[:, 1], label=f"{lab}, {load:g} g, {H.label(K)}", **st)
            axs.plot(m[:, 0], m[:, 2], **st)
    label_top_and_side(axt, axs, "top view (x-y)", legend=False)
    h, lab = axt.get_legend_handles_labels()
    figure_legend(fig, h, lab)
    suptitle(fig, f"Comparison of {len(runs)} trajectory-holding runs, {path} at the largest load: lowest gain "
                  f"(solid) and highest gain (dashed)")
    return fig


def compare_plots(runs):
    out = []
    for p in Holding(runs[0]).paths:
        out.append(Plot(f"compare-holding-{slug(p)}", f"{p}: measured paths of every run at the largest load.",
                        lambda p=p: holding_figure(runs, p)))
    return out
