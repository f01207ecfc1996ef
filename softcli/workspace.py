"""The reachable workspace of a robot config: where its tip can go within its pressure bounds.

`softcli workspace [--config FILE]` solves the forward statics over a grid of pressures (every
group from 0 to pressure_max_bar, `RobotModel.forward_batch`), writes the tips as a CSV and
draws them: a top view (x-y), the x-z slice through the axis, the reach per height (radius sqrt(x^2 + y^2)
against z, the envelope an experiment's paths must stay inside) and a 3-D view. At a few poses
(the rest pose, each group alone at half and full pressure, each neighbouring pair at half) it
draws the compliance ellipsoid: the tip displacements {C f : |f| = F} under a tip force of
magnitude F, from the exact compliance C of the model.

Units: pressures in bar, positions in m in the CSV (mm in the figure), compliance in mm/N.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["Workspace", "pressure_grid", "compute_workspace", "ellipsoid_poses", "write_workspace", "MAX_GRID"]

MAX_GRID = 4000  # pressure sets solved at most (the grid's levels per group follow from it)


@dataclass
class Workspace:
    """Tips over a pressure grid and the compliance at a few poses (SI, pressures in bar)."""

    pressures_bar: np.ndarray  # (n, G)
    tips_m: np.ndarray  # (n, 3), converged solves only
    bending_deg: np.ndarray  # (n,)
    poses: list = field(default_factory=list)  # [{"label", "pressures_bar", "tip_m", "compliance_m_n" (3x3)}]
    levels: int = 0
    unconverged: int = 0

    def extents_mm(self) -> dict:
        t = self.tips_m * 1e3
        r = np.hypot(t[:, 0], t[:, 1])
        return {"x": [float(t[:, 0].min()), float(t[:, 0].max())], "y": [float(t[:, 1].min()), float(t[:, 1].max())],
                "z": [float(t[:, 2].min()), float(t[:, 2].max())], "max_radius": float(r.max())}


def pressure_grid(n_groups: int, p_max_bar: float, levels: int | None = None) -> tuple[np.ndarray, int]:
    """Every combination of `levels` pressures 0..p_max per group ((levels^G, G)); levels by
    default as many as keep the grid at most MAX_GRID sets (at most 41, at least 2)."""
    if n_groups == 0:
        return np.zeros((1, 0)), 1
    if levels is None:
        levels = int(max(2, min(41, math.floor(MAX_GRID ** (1.0 / n_groups) + 1e-9))))
    axes = [np.linspace(0.0, p_max_bar, levels)] * n_groups
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, n_groups)
    return grid, levels


def ellipsoid_poses(n_groups: int, p_max_bar: float) -> list[tuple[str, np.ndarray]]:
    """The rest pose, each group alone at half and full pressure, each neighbouring pair at half."""
    out = [("rest", np.zeros(n_groups))]
    for g in range(n_groups):
        for frac in (0.5, 1.0):
            p = np.zeros(n_groups)
            p[g] = frac * p_max_bar
            out.append((f"p{g + 1}={p[g]:g}", p))
    if n_groups > 2:
        for g in range(n_groups):
            p = np.zeros(n_groups)
            h = (g + 1) % n_groups
            p[[g, h]] = 0.5 * p_max_bar
            out.append((f"p{g + 1}=p{h + 1}={0.5 * p_max_bar:g}", p))
    return out


def compute_workspace(model, levels: int | None = None) -> Workspace:
    """Forward statics over the pressure grid (batch, all cores) and the compliance at the poses."""
    G, pmax = model.n_groups, model.pressure_max_bar
    P, levels = pressure_grid(G, pmax, levels)
    if G == 0:
        r = model.forward(np.zeros(0), warm=False)
        tips, R, ok = r.tip[None, :], r.rotation[None, :, :], np.array([r.converged])
    else:
        b = model.forward_batch(P)
        tips, R, ok = b.tips, b.rotations, np.asarray(b.converged, bool) & np.all(np.isfinite(b.tips), axis=1)
    bend = np.degrees(np.arccos(np.clip(R[:, 2, 2], -1.0, 1.0)))
    poses = []
    for label, p in ellipsoid_poses(G, pmax):
        r = model.forward(p, compliance=True, warm=False)
        if r.converged and np.all(np.isfinite(r.compliance)):
            poses.append({"label": label, "pressures_bar": p, "tip_m": r.tip, "compliance_m_n": r.compliance[:3, :3]})
    return Workspace(P[ok], tips[ok], bend[ok], poses, levels, int((~ok).sum()))


def write_workspace(ws: Workspace, out_dir: Path, title: str = "", force_n: float | None = None) -> dict:
    """workspace.csv, workspace-compliance.csv and workspace.png in out_dir; returns their paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    G = ws.pressures_bar.shape[1]
    pcols = [f"p{i + 1}_bar" for i in range(G)]
    csv_path = out_dir / "workspace.csv"
    with csv_path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(pcols + ["x", "y", "z", "bending_angle_deg"])
        for p, t, a in zip(ws.pressures_bar, ws.tips_m, ws.bending_deg):
            w.writerow([f"{v:.6g}" for v in p] + [f"{v:.6e}" for v in t] + [f"{a:.4f}"])
    comp_path = out_dir / "workspace-compliance.csv"
    with comp_path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["pose"] + pcols + ["x", "y", "z", "axis1_mm_per_n", "axis2_mm_per_n", "axis3_mm_per_n"])
        for pose in ws.poses:
            lam = np.sort(np.linalg.eigvalsh(_sym(pose["compliance_m_n"])))[::-1] * 1e3
            w.writerow([pose["label"]] + [f"{v:.6g}" for v in pose["pressures_bar"]]
                       + [f"{v:.6e}" for v in pose["tip_m"]] + [f"{v:.6g}" for v in lam])
    png_path = out_dir / "workspace.png"
    force = _figure(ws, png_path, title, force_n)
    return {"csv": str(csv_path), "compliance_csv": str(comp_path), "figure": str(png_path), "force_n": force}


def _sym(C):
    return 0.5 * (C + C.T)


def _displacement_map(C, force_n):
    """A with {A u : |u| = 1} = {C f : |f| = F}: the tip displacements [mm] under a force of size F."""
    w, V = np.linalg.eigh(_sym(C))
    return V @ np.diag(np.clip(w, 0.0, None) * force_n * 1e3) @ V.T


def _figure(ws: Workspace, path: Path, title: str, force_n: float | None) -> float:
    """Top, side, reach-per-height and 3-D views, saved in the house style; returns the force F the
    ellipsoids are drawn for."""
    from .report.style import save

    fig, force_n = workspace_figure(ws, title, force_n)
    save(fig, path)
    return force_n


def _styled(build):
    """`build` under the house style, matplotlib imported only when drawn (softcli.figstyle.styled)."""
    from .figstyle import styled

    return styled(build)


@_styled
def workspace_figure(ws: Workspace, title: str = "", force_n: float | None = None):
    """The Figure of workspace.png (two columns wide, softcli.report.style) and the force F [N] its
    compliance ellipsoids are drawn for: top view (x-y, colour z), the x-z slice, the reach per height and
    a 3-D view."""
    from matplotlib.lines import Line2D
    from matplotlib.ticker import FixedLocator, MaxNLocator

    from .report.style import (DOUBLE, MEASURED, OKABE_ITO, Z_LABEL, ellipse_2d, figure_legend, new_figure,
                               set_title, suptitle, tidy_3d, z_down)

    t = ws.tips_m * 1e3
    r = np.hypot(t[:, 0], t[:, 1])
    span = float(max(np.ptp(t[:, 0]) if len(t) else 0, np.ptp(t[:, 2]) if len(t) else 0, 10.0))
    lam_max = max((float(np.linalg.eigvalsh(_sym(p["compliance_m_n"])).max()) for p in ws.poses), default=0.0)
    if force_n is None:  # the largest ellipsoid about 12 % of the workspace's span, at a round force
        force_n = 0.12 * span / (lam_max * 1e3) if lam_max > 0 else 0.0
        force_n = float(f"{force_n:.1g}") if force_n > 0 else 0.0
    ell = OKABE_ITO["vermillion"]
    fig = new_figure(DOUBLE, 6.4)
    gs = fig.add_gridspec(2, 2)
    ax_top = fig.add_subplot(gs[0, 0])
    ax_side = fig.add_subplot(gs[0, 1])
    ax_r = fig.add_subplot(gs[1, 0])
    ax3 = fig.add_subplot(gs[1, 1], projection="3d")
    sc = ax_top.scatter(t[:, 0], t[:, 1], c=t[:, 2], s=3, cmap="viridis", linewidths=0, rasterized=True)
    fig.colorbar(sc, ax=ax_top, label="z [mm] (down)", shrink=0.85)
    slab = max(2.0, 0.03 * span)  # the x-z slice: tips within this of the plane y = 0
    near = np.abs(t[:, 1]) <= slab
    ax_side.scatter(t[:, 0], t[:, 2], s=2, color="0.8", linewidths=0, rasterized=True)
    ax_side.scatter(t[near, 0], t[near, 2], s=4, color=MEASURED["color"], linewidths=0, rasterized=True)
    ax_r.scatter(r, t[:, 2], s=3, color="0.55", linewidths=0, rasterized=True)
    handles = [Line2D([], [], ls="none", marker="o", ms=3, color="0.75", label="all tips on the pressure grid (projection)"),
               Line2D([], [], ls="none", marker="o", ms=3, color=MEASURED["color"],
                      label=f"tips of the x-z slice |y| ≤ {slab:.0f} mm"),
               Line2D([], [], color=ell, lw=1.0, label=f"compliance ellipsoid (shadow), |F| = {force_n:g} N")]
    # the reach envelope: the largest radius in each height band
    if len(t) > 1:
        edges = np.linspace(t[:, 2].min(), t[:, 2].max(), 25)
        band = np.clip(np.digitize(t[:, 2], edges) - 1, 0, len(edges) - 2)
        env = [(r[band == k].max(), t[band == k, 2].mean()) for k in range(len(edges) - 1) if np.any(band == k)]
        env = np.array(env)
        ax_r.plot(env[:, 0], env[:, 1], ls="--", color=OKABE_ITO["bluish green"], lw=1.4, marker="s", ms=2.5)
        handles.append(Line2D([], [], ls="--", color=OKABE_ITO["bluish green"], lw=1.4, marker="s", ms=2.5,
                              label="reach: the largest radius per height"))
    ax3.scatter(t[:, 0], t[:, 1], t[:, 2], c=t[:, 2], s=1, cmap="viridis", alpha=0.35, linewidths=0, rasterized=True)
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 16), np.linspace(0, np.pi, 9))
    sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)])
    for k, pose in enumerate(ws.poses):
        c = pose["tip_m"] * 1e3
        A = _displacement_map(pose["compliance_m_n"], force_n)
        for ax, (i, j) in ((ax_top, (0, 1)), (ax_side, (0, 2))):
            M = A[[i, j], :]
            L = np.linalg.cholesky(M @ M.T + 1e-12 * np.eye(2))  # the shadow of the ellipsoid on plane ij
            e = ellipse_2d(L, c[[i, j]])
            ax.plot(e[:, 0], e[:, 1], color=ell, ls="-", lw=1.0)
            ax.plot(*c[[i, j]], "k.", ms=3)
        s = np.tensordot(A, sphere, axes=1) + c[:, None, None]
        ax3.plot_wireframe(s[0], s[1], s[2], color=ell, lw=0.4, alpha=0.8)
    ax_top.set(xlabel="x [mm]", ylabel="y [mm]")
    set_title(ax_top, "top view (x-y), colour: z")
    ax_side.set(xlabel="x [mm]", ylabel=Z_LABEL)
    set_title(ax_side, "side view (x-z), slice y ≈ 0")
    ax_r.set(xlabel="radius √(x² + y²) [mm]", ylabel=Z_LABEL)
    set_title(ax_r, "reach per height (any azimuth)")
    for ax in (ax_top, ax_side):
        ax.set_aspect("equal", adjustable="datalim")
    for ax in (ax_side, ax_r):
        z_down(ax, "y")  # z points down from the clamp
    for ax in (ax_top, ax_side, ax_r):
        ax.xaxis.set_major_locator(MaxNLocator(5))
    ax3.set_xlabel("x [mm]")
    ax3.set_ylabel("y [mm]")
    ax3.set_zlabel("z [mm]")
    if len(t):
        mid = 0.5 * (t.min(axis=0) + t.max(axis=0))
        half = 0.5 * max(float(np.ptp(t, axis=0).max()), 10.0)
        ax3.set_xlim(mid[0] - half, mid[0] + half)
        ax3.set_ylim(mid[1] - half, mid[1] + half)
        ax3.set_zlim(mid[2] + half, mid[2] - half)  # z down
    ax3.set_box_aspect((1, 1, 1))
    tidy_3d(ax3)
    for axis, lim, drop in ((ax3.xaxis, ax3.get_xlim(), max), (ax3.yaxis, ax3.get_ylim(), min)):
        # no tick label at the corner the x and y axes share (the default view's: x's largest, y's smallest),
        # where "100" beside "-100" read as "100-100"
        lo, hi = sorted(lim)
        ticks = [v for v in MaxNLocator(3, steps=[1, 2, 2.5, 5, 10]).tick_values(lo, hi) if lo <= v <= hi]
        if len(ticks) > 2:
            ticks.remove(drop(ticks))
        axis.set_major_locator(FixedLocator(ticks))
    for axis in (ax3.xaxis, ax3.yaxis):
        axis.labelpad = 17  # clear of the tick labels at the box's near corner
    set_title(ax3, "3-D view")
    figure_legend(fig, handles, [h.get_label() for h in handles], max_cols=2)
    suptitle(fig, title or "Reachable workspace")
    return fig, force_n
