"""Figures from solver results (headless, Agg). Reports of runs live in softcli.report later."""
from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["centreline_figure"]


def _mpl():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def centreline_figure(model, results, path, title: str = "Centreline"):
    """3D view plus side (x-z) and top (x-y) views of one or more solved centrelines [mm].

    The robot hangs: +z points down from the clamp, so the z axes are inverted to show it
    the way it looks on the bench. Each result also gets its compliance ellipsoid's axes at the
    tip when it carries a compliance.
    """
    plt = _mpl()
    fig = plt.figure(figsize=(11, 4.2), dpi=110)
    ax3 = fig.add_subplot(1, 3, 1, projection="3d")
    axs = fig.add_subplot(1, 3, 2)
    axt = fig.add_subplot(1, 3, 3)
    R_out = model.cfg.robot.outer_radius_m * 1e3
    pts = []
    for k, r in enumerate(results):
        if r.centreline is None:
            r = model.forward(r.pressures_bar, centreline=True, compliance=True)
        c = r.centreline[:, 0:3] * 1e3
        lab = "p = (" + ", ".join(f"{x:g}" for x in r.pressures_bar) + ") bar"
        line, = ax3.plot(c[:, 0], c[:, 1], c[:, 2], lw=2, label=lab)
        col = line.get_color()
        axs.plot(c[:, 0], c[:, 2], lw=2, color=col, label=lab)
        axt.plot(c[:, 0], c[:, 1], lw=2, color=col)
        axs.plot(c[-1, 0], c[-1, 2], "o", color=col)
        axt.plot(c[-1, 0], c[-1, 1], "o", color=col)
        if r.compliance is not None:
            # the compliance ellipsoid's shadow on each view plane is the ellipse of the 2x2
            # block of C_ff; drawn scaled so that the largest semi-axis is 10 mm
            Cff = 0.5 * (r.compliance[:3, :3] + r.compliance[:3, :3].T)
            scale = 10.0 / np.sqrt(np.linalg.eigvalsh(Cff).max())
            t = np.linspace(0, 2 * np.pi, 100)
            for ax, (i, j) in ((axs, (0, 2)), (axt, (0, 1))):
                w, V = np.linalg.eigh(Cff[np.ix_([i, j], [i, j])])
                e = V @ (np.sqrt(np.clip(w, 0, None))[:, None] * np.vstack([np.cos(t), np.sin(t)])) * scale
                ax.plot(c[-1, i] + e[0], c[-1, j] + e[1], color=col, lw=1, alpha=0.7)
        pts.append(c)
    allp = np.vstack(pts)
    mid = 0.5 * (allp.max(axis=0) + allp.min(axis=0))
    half = 0.5 * (allp.max(axis=0) - allp.min(axis=0)).max() + 5
    ax3.set_xlim(mid[0] - half, mid[0] + half)
    ax3.set_ylim(mid[1] - half, mid[1] + half)
    ax3.set_zlim(mid[2] - half, mid[2] + half)
    ax3.set_box_aspect((1, 1, 1))
    ax3.set_xlabel("x [mm]")
    ax3.set_ylabel("y [mm]")
    ax3.set_zlabel("z [mm]", labelpad=-2)
    ax3.invert_zaxis()
    ax3.set_title("3D (base at origin)")
    axs.set_xlabel("x [mm]")
    axs.set_ylabel("z [mm] (down from the clamp)")
    axs.invert_yaxis()
    axs.set_aspect("equal", adjustable="datalim")
    axs.axvspan(-R_out, R_out, ymin=0.97, color="0.6")  # the clamp
    axs.set_title("side view x-z (ellipse: tip compliance, scaled)")
    axs.grid(alpha=0.3)
    axs.legend(fontsize=7, loc="upper left")
    axt.set_xlabel("x [mm]")
    axt.set_ylabel("y [mm]")
    axt.set_aspect("equal", adjustable="datalim")
    axt.set_title("top view x-y")
    axt.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
