"""Figures from solver results (`softcli fk --plot`), in the house style of softcli.report.style
(headless Agg figures, journal width, 8-9 pt text, Okabe-Ito colours, PNG at >= 300 dpi)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["centreline_figure", "build_centreline_figure"]


def _arrow_2d(ax, end, vec, colour, label=None):
    """An arrow of (already scaled) length vec [mm] ending at the rod's end: the load pulls the tip along vec."""
    if float(np.hypot(*vec)) < 1e-9:  # the force has no component in this view: a cross at the end
        ax.plot(end[0], end[1], marker="x", ms=5, mew=1.2, color=colour, ls="none", label=label)
        return
    start = np.asarray(end) - np.asarray(vec)
    ax.annotate("", xy=tuple(end), xytext=tuple(start),
                arrowprops=dict(arrowstyle="-|>", color=colour, lw=1.4, mutation_scale=9, shrinkA=0, shrinkB=0))
    ax.plot([start[0], end[0]], [start[1], end[1]], color=colour, ls="none")  # the arrow inside the axes' limits
    if label:
        ax.plot([], [], color=colour, ls="-", lw=1.4, marker=">", ms=4, label=label)  # the legend's handle


def _styled(build):
    """`build` under the house style, matplotlib imported only when drawn (softcli.figstyle.styled)."""
    from .figstyle import styled

    return styled(build)


@_styled
def build_centreline_figure(model, results, title: str = "Centreline", forces=None):
    """The Figure of centreline_figure: 3D, side (x-z) and top (x-y) views [mm] of solved centrelines, each
    tip's compliance ellipse (scaled) and, when a result has a non-zero tip force (forces[k], N, base
    frame), that force as an arrow onto the rod's end, its length in proportion to |F|."""
    from .report.style import (DOUBLE, OKABE_ITO, Z_LABEL, equal_3d, figure_legend, grid_with_3d, new_figure,
                               run_style, set_title, suptitle, tidy_3d, z_down)

    fig = new_figure(DOUBLE, 3.3)
    gs, cols = grid_with_3d(fig, 2)
    ax3 = fig.add_subplot(gs[0, cols[0]], projection="3d")
    axs = fig.add_subplot(gs[0, cols[1]])
    axt = fig.add_subplot(gs[0, cols[2]])
    R_out = model.cfg.robot.outer_radius_m * 1e3
    forces = list(forces) if forces is not None else [None] * len(results)
    forces += [None] * (len(results) - len(forces))
    pts, solved = [], []
    for k, r in enumerate(results):
        F = None if forces[k] is None else np.asarray(forces[k], float).reshape(3)
        if r.centreline is None:
            r = model.forward(r.pressures_bar, F, centreline=True, compliance=True)
        c = r.centreline[:, 0:3] * 1e3
        end = (r.end if r.end is not None else r.centreline[-1, 0:3]) * 1e3
        solved.append((r, c, np.asarray(end, float), F))
        pts.append(c)
    allp = np.vstack(pts + [np.zeros((1, 3))])
    span = float(max(np.ptp(allp, axis=0).max(), 20.0))
    fmax = max((float(np.linalg.norm(F)) for _, _, _, F in solved if F is not None), default=0.0)
    t = np.linspace(0, 2 * np.pi, 100)
    arrow_colour = OKABE_ITO["vermillion"]
    for k, (r, c, end, F) in enumerate(solved):
        st = run_style(k)
        col, ls = st["color"], st["ls"]
        lab = "p = (" + ", ".join(f"{x:g}" for x in r.pressures_bar) + ") bar"
        ax3.plot(c[:, 0], c[:, 1], c[:, 2], lw=1.4, color=col, ls=ls)
        axs.plot(c[:, 0], c[:, 2], lw=1.4, color=col, ls=ls, label=lab)
        axt.plot(c[:, 0], c[:, 1], lw=1.4, color=col, ls=ls)
        for ax, (i, j) in ((axs, (0, 2)), (axt, (0, 1))):
            ax.plot(c[-1, i], c[-1, j], marker=st["marker"], color=col, ms=4, ls="none")
        if r.compliance is not None:
            # the compliance ellipsoid's shadow on each view plane is the ellipse of the 2x2
            # block of C_ff; drawn scaled so that the largest semi-axis is 10 % of the span
            Cff = 0.5 * (r.compliance[:3, :3] + r.compliance[:3, :3].T)
            lam = float(np.linalg.eigvalsh(Cff).max())
            scale = 0.1 * span / np.sqrt(lam) if lam > 0 else 0.0
            for ax, (i, j) in ((axs, (0, 2)), (axt, (0, 1))):
                w, V = np.linalg.eigh(Cff[np.ix_([i, j], [i, j])])
                e = V @ (np.sqrt(np.clip(w, 0, None))[:, None] * np.vstack([np.cos(t), np.sin(t)])) * scale
                ax.plot(c[-1, i] + e[0], c[-1, j] + e[1], color=col, lw=0.8, ls=":",
                        label="tip compliance ellipse (scaled)" if k == 0 and ax is axs else None)
        if F is not None and fmax > 0 and np.linalg.norm(F) > 0:
            v = F / fmax * 0.25 * span  # the largest force drawn a quarter of the span long
            flab = "tip force F = (" + ", ".join(f"{x:.3g}" for x in F) + f") N, |F| = {np.linalg.norm(F):.3g} N"
            _arrow_2d(axs, end[[0, 2]], v[[0, 2]], arrow_colour, label=flab)
            _arrow_2d(axt, end[[0, 1]], v[[0, 1]], arrow_colour)
            s = end - v
            ax3.quiver(s[0], s[1], s[2], v[0], v[1], v[2], color=arrow_colour, lw=1.4, arrow_length_ratio=0.3)
            pts.append(np.vstack([end, s]))
    ax3.set_xlabel("x [mm]")
    ax3.set_ylabel("y [mm]")
    ax3.set_zlabel("z [mm]")
    equal_3d(ax3, pts + [np.zeros((1, 3))])
    set_title(ax3, "3D view")
    tidy_3d(ax3)
    for axis in (ax3.xaxis, ax3.yaxis):
        axis.labelpad = 17  # clear of the tick labels at the box's near corner
    axs.axvspan(-R_out, R_out, ymin=0.97, color="0.6")  # the clamp
    axs.set_xlabel("x [mm]")
    axs.set_ylabel(Z_LABEL)
    axs.set_aspect("equal", adjustable="datalim")
    z_down(axs, "y")
    set_title(axs, "side view (x-z)")
    axt.set_xlabel("x [mm]")
    axt.set_ylabel("y [mm]")
    axt.set_aspect("equal", adjustable="datalim")
    set_title(axt, "top view (x-y)")
    h, lab = axs.get_legend_handles_labels()
    if lab:
        figure_legend(fig, h, lab, max_cols=2)
    suptitle(fig, title)
    return fig


def centreline_figure(model, results, path, title: str = "Centreline", forces=None, formats=("png",)):
    """3D view plus side (x-z) and top (x-y) views of one or more solved centrelines [mm], written to
    `path` (PNG at 300 dpi by default; formats as softcli.report.style.save).

    The robot hangs: +z points down from the clamp, so the z axes are inverted to show it
    the way it looks on the bench. Each result also gets its compliance ellipsoid's shadows at the
    tip when it carries a compliance, and its tip force (forces[k], N) as an arrow.
    """
    from .report.style import save

    fig = build_centreline_figure(model, results, title, forces)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() not in (".png", ".pdf", ".svg"):
        save_to = path.with_name(path.name + ".png")
        save(fig, save_to, formats)
        save_to.replace(path)  # the name the user gave, PNG inside
    else:
        save(fig, path, (path.suffix.lower().lstrip("."),) if formats == ("png",) else formats)
    return path
