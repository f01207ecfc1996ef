"""Holding runs (thesis figs 27-36): desired vs measured paths per gain under load, RMSE per gain
and load with Welch p-values, pressure profiles, centrelines and compliance ellipsoids."""
from __future__ import annotations

import numpy as np

from .base import Plot, md_table, run_labels, slug
from .modelviews import centreline_figure, ellipsoid_figure, pick_indices
from .rundata import fmt, fmt_p, stars
from .style import (DESIRED, Z_LABEL, new_figure, pressure_colour, pressure_lw, run_colour, series_colours, views,
                    z_down)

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
    cols = series_colours(len(gains))
    d0 = H.sel(path, load)
    _, ref, _ = H.mean_path(d0)
    series = [("desired", ref, dict(DESIRED, color="k"), "line")]
    if load > 0 and 0.0 in H.loads(path) and gains:
        base = H.sel(path, 0.0, gains[0])
        if len(base):
            series.append((f"baseline 0 g, {H.label(gains[0])}", H.mean_path(base)[2],
                           dict(color="0.55", lw=1.2, ls="-"), "line"))
    for K, c in zip(gains, cols):
        d = H.sel(path, load, K)
        series.append((H.label(K), H.mean_path(d)[2], dict(color=c, lw=1.3, marker="o", ms=2), "line"))
    fig = new_figure(12, 4.8)
    gs = fig.add_gridspec(1, 3)
    ax3, axt, axs = views(fig, (gs[0, 0], gs[0, 1], gs[0, 2]), series)
    axs.legend(loc="best", fontsize=7)
    reps = len(set(run.col(d0, "repeat").tolist()))
    fig.suptitle(f"Trajectory holding — {path}, {load:g} g ({H.load_text()}): desired vs measured per gain "
                 f"(mean of {reps} repeat{'s' if reps != 1 else ''})")
    fig.tight_layout()
    return fig


def _psum(run, path, load):
    return ((run.summary.get("paths") or {}).get(path) or {}).get(f"{load:g}g") or {}


def rmse_figure(run, H, path):
    loads = H.loads(path)
    n = max(1, len(loads))
    fig = new_figure(12, 7.5)
    gs = fig.add_gridspec(2, n)
    for j, load in enumerate(loads):
        ax = fig.add_subplot(gs[0, j])
        axb = fig.add_subplot(gs[1, j])
        gains = H.gains(path, load)
        cols = series_colours(len(gains))
        s = _psum(run, path, load)
        welch = {(w.get("a"), w.get("b")): w for w in (s.get("welch") or []) if isinstance(w, dict)}
        means, stds, dists = [], [], []
        for i, K in enumerate(gains):
            lab = summary_label(K)
            d = H.sel(path, load, K)
            per_rep = []
            for _, r in d.groupby("repeat"):
                e = run.xyz(r, "") - run.xyz(r, "_ref")
                e = e[np.all(np.isfinite(e), axis=1)]
                per_rep.append(float(np.sqrt((e**2).sum(axis=1).mean())) if len(e) else np.nan)
            m = (s.get("rmse_mm") or {}).get(lab, np.nanmean(per_rep) if per_rep else np.nan)
            sd = (s.get("rmse_std_mm") or {}).get(lab)
            means.append(np.nan if m is None else m)
            stds.append(0.0 if sd is None or not np.isfinite(sd) else sd)
            ax.plot(np.full(len(per_rep), i) + np.linspace(-0.15, 0.15, len(per_rep)), per_rep, "k.", ms=4,
                    label="repeats" if i == 0 else None)
            e = run.col(d, "error_mm")
            dists.append(e[np.isfinite(e)])
        x = np.arange(len(gains))
        ax.bar(x, means, yerr=stds, color=cols, alpha=0.85, capsize=3, label="mean RMSE ± std")
        top = np.nanmax(np.array(means) + np.array(stds)) if means else 1.0
        for i, K in enumerate(gains[1:], start=1):
            w = welch.get((summary_label(gains[0]), summary_label(K)))
            if w:
                ax.annotate(f"p={fmt_p(w.get('p'))}\n{stars(w.get('p'))}", (i, means[i] + stds[i]),
                            xytext=(0, 3), textcoords="offset points", ha="center", fontsize=6.5)
        ax.set_ylim(0, 1.25 * top if np.isfinite(top) and top > 0 else 1)
        ticks = [H.label(K).replace(" N/m", "").replace("k_x = k_y", "k") for K in gains]
        ax.set_xticks(x, ticks, rotation=20, fontsize=7)
        ax.set_ylabel("RMSE [mm]")
        ax.set_title(f"{path}, {load:g} g: RMSE per gain (Welch p vs {H.label(gains[0]) if gains else ''})",
                     fontsize=8.5)
        ax.legend(loc="upper right", fontsize=7)
        if any(len(v) for v in dists):
            axb.boxplot([v if len(v) else [np.nan] for v in dists], positions=x, widths=0.5, showfliers=False)
        axb.set_xticks(x, ticks, rotation=20, fontsize=7)
        axb.set_ylabel("tip error per waypoint [mm]")
        axb.set_ylim(bottom=0)
        axb.set_title(f"{path}, {load:g} g: error distribution (all repeats)", fontsize=8.5)
    fig.suptitle(f"Trajectory holding — {path}: tracking error per stiffness gain and load "
                 f"(* p<0.05, ** p<0.01, *** p<0.001, Welch t-test)")
    fig.tight_layout()
    return fig


def pressures_figure(run, H, path):
    load = max(H.loads(path))
    gains = H.gains(path, load)
    pick = [gains[0]] + ([gains[-1]] if len(gains) > 1 else [])
    fig = new_figure(12, 4.8)
    ax = fig.add_subplot(1, 1, 1)
    for K, ls in zip(pick, ("-", "--")):
        d = H.sel(path, load, K)
        rep = run.col(d, "repeat")
        d = d[rep == np.nanmin(rep)] if len(d) else d
        i = run.col(d, "point")
        for g in range(run.groups):
            ax.plot(i, run.col(d, f"p{g + 1}_cmd"), color=pressure_colour(g), ls=ls, lw=pressure_lw(g, 1.4),
                    label=f"p{g + 1}, {H.label(K)}")
    ax.set_xlabel("waypoint index [–]")
    ax.set_ylabel("commanded pressure [bar]")
    ax.set_ylim(bottom=0)
    ax.legend(loc="upper right", ncol=2, fontsize=7)
    ax.set_title(f"Trajectory holding — {path}, {load:g} g: chamber pressure profiles, "
                 f"{H.label(pick[0])} (solid) vs {H.label(pick[-1])} (dashed); p1 red, p2 blue, p3 green")
    fig.tight_layout()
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
    return centreline_figure(run, f"Trajectory holding — {path}, {load:g} g: model centrelines at the commanded "
                                  f"pressures under the logged load ({' vs '.join(c[0] for c in cases)})",
                             cases, path_mm=ref, measured_mm=meas)


def ellipsoid_plot(run, H, path, k=10):
    load = max(H.loads(path))
    K = H.gains(path, load)[-1]
    d = _first_rep(run, H.sel(path, load, K))
    sub = d.iloc[pick_indices(len(d), k)]
    P = np.column_stack([run.col(sub, c) for c in run.pcols()])
    G = np.column_stack([run.col(sub, c) for c in KCOLS])
    return ellipsoid_figure(run, f"Trajectory holding — {path}, {load:g} g, {H.label(K)}: natural vs commanded "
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
            Plot(f"holding-{sp}-rmse", f"{path}: RMSE per gain and load (bars, repeats as dots) with Welch p-values "
                                       f"against the first gain, and the per-waypoint error distributions.",
                 lambda p=path: rmse_figure(run, H, p)),
            Plot(f"holding-{sp}-pressures", f"{path}: chamber pressure profiles at the largest load, lowest vs highest "
                                            f"gain (p1 red, p2 blue, p3 green).",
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
        loads = H.loads(path)
        gains = list(dict.fromkeys(K for L in loads for K in H.gains(path, L)))
        rows = []
        for K in gains:
            row = [H.label(K)]
            for L in loads:
                s = _psum(run, path, L)
                m = (s.get("rmse_mm") or {}).get(summary_label(K))
                sd = (s.get("rmse_std_mm") or {}).get(summary_label(K))
                n = len(set(run.col(H.sel(path, L, K), "repeat").tolist()))
                if m is None:
                    row.append("–")
                else:
                    row.append(f"{fmt(m)} ± {fmt(sd)} (n={n})" if sd is not None else f"{fmt(m)} (n={n})")
            rows.append(row)
        out.append(f"**{path}** ({H.load_text()}): RMSE [mm] per gain and load, mean ± std over repeats.\n\n"
                   + md_table(["gain"] + [f"{L:g} g" for L in loads], rows))
        wrows = []
        for L in loads:
            for w in _psum(run, path, L).get("welch") or []:
                if isinstance(w, dict):
                    wrows.append([f"{L:g} g", w.get("a"), w.get("b"), fmt(w.get("mean_a")), fmt(w.get("mean_b")),
                                  fmt(w.get("t")), fmt(w.get("df")), fmt_p(w.get("p")), stars(w.get("p")) or "–"])
        if wrows:
            out.append(f"Pairwise Welch t-tests on the per-repeat RMSE ({path}):\n\n" + md_table(
                ["load", "a", "b", "mean a [mm]", "mean b [mm]", "t", "df", "p", ""], wrows,
                align=["l", "l", "l", "r", "r", "r", "r", "r", "c"]))
    return "\n".join(out)


# ----------------------------------------------------------------------------- comparison of runs
def holding_figure(runs, path):
    labs = run_labels(runs)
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


def compare_plots(runs):
    out = []
    for p in Holding(runs[0]).paths:
        out.append(Plot(f"compare-holding-{slug(p)}", f"{p}: measured paths of every run at the largest load.",
                        lambda p=p: holding_figure(runs, p)))
    return out
