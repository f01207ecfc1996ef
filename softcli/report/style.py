"""Headless figures (Agg, no pyplot state), the thesis colours, and the views every kind shares.

Conventions: positions in mm in the robot base frame; the robot hangs, +z points down from the
clamp, so every axis showing z is inverted (the tip is drawn below the clamp, as on the bench).
Pressures: p1 red, p2 blue, p3 green (thesis), wherever they are drawn.
"""
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

if "matplotlib.pyplot" not in sys.modules:  # headless whatever the environment says
    matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from ..serialize import atomic_path  # noqa: E402
from mpl_toolkits.mplot3d import Axes3D  # noqa: E402,F401  (registers the 3d projection)

DPI = 100
MAX_BYTES = 300 * 1024

P_COLOURS = ["#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"]  # p1 red, p2 blue, p3 green
AXIS_COLOURS = {"x": "#7b3294", "y": "#e66101", "z": "#018571"}  # x, y, z components (not pressures)
DESIRED = dict(color="#d62728", ls="--", lw=1.6)  # thesis: desired path red
MEASURED = dict(color="#1f77b4", ls="-", lw=1.4)  # measured blue
MODEL = dict(color="#2ca02c", ls=":", lw=1.8)  # model green
CONTOUR = "#2ca02c"  # the robot's outer contour (thesis: green)
OBSTACLE = "0.45"
Z_LABEL = "z [mm] (down)"  # +z points down from the clamp

STYLE = {
    "font.size": 9,
    "axes.titlesize": 9.5,
    "axes.labelsize": 9,
    "legend.fontsize": 7.5,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "figure.titlesize": 11,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "lines.markersize": 3,
    "savefig.dpi": DPI,
}


def pressure_colour(i: int) -> str:
    return P_COLOURS[i % len(P_COLOURS)]


def pressure_lw(i: int, base: float = 1.3) -> float:
    """Later groups a little thinner, so equal pressures (p2 = p3 on a symmetric path) stay visible."""
    return base + 0.8 - 0.4 * min(i, 2)


def series_colours(n: int, cmap: str = "plasma", lo: float = 0.0, hi: float = 0.82) -> list:
    """n ordered colours (gains, loads, runs): dark to light, never the unreadable yellow end."""
    cm = matplotlib.colormaps[cmap]
    if n <= 1:
        return [cm(lo)]
    return [cm(lo + (hi - lo) * i / (n - 1)) for i in range(n)]


RUN_COLOURS = ["#1f77b4", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf", "#bcbd22"]


def run_colour(i: int) -> str:
    return RUN_COLOURS[i % len(RUN_COLOURS)]


def new_figure(w: float = 12, h: float = 8) -> Figure:
    fig = Figure(figsize=(min(w, 12), min(h, 8)), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path: Path) -> int:
    """PNG at ~100 dpi, no metadata that varies (same data, same bytes); under 300 KB."""
    dpi = DPI
    with atomic_path(path) as tmp:
        for _ in range(4):
            fig.savefig(tmp, dpi=dpi, format="png", metadata={"Software": None})
            size = tmp.stat().st_size
            if size <= MAX_BYTES:
                break
            dpi = int(dpi * 0.8)
    return size


# ----------------------------------------------------------------------------- shared views
def z_down(ax, axis: str = "y") -> None:
    """Invert the axis showing z (z points down from the clamp)."""
    if axis == "z":
        ax.invert_zaxis()
    elif axis == "y":
        if not ax.yaxis_inverted():
            ax.invert_yaxis()
    else:
        if not ax.xaxis_inverted():
            ax.invert_xaxis()


def min_span(ax, which: str, span: float) -> None:
    """Widen an axis to at least `span` (a flat path must not fill the panel with noise)."""
    get, setter = (ax.get_ylim, ax.set_ylim) if which == "y" else (ax.get_xlim, ax.set_xlim)
    a, b = get()
    inv = a > b
    lo, hi = min(a, b), max(a, b)
    if hi - lo < span:
        m = 0.5 * (lo + hi)
        lo, hi = m - span / 2, m + span / 2
        setter((hi, lo) if inv else (lo, hi))


def equal_3d(ax, arrays, pad: float = 2.0, min_half: float = 5.0) -> None:
    """Same scale on x, y and z of a 3D axes around the data (mm), z still pointing down."""
    pts = [np.asarray(a, float).reshape(-1, 3) for a in arrays if a is not None and np.size(a)]
    if not pts:
        return
    P = np.vstack(pts)
    P = P[np.all(np.isfinite(P), axis=1)]
    if not len(P):
        return
    lo, hi = P.min(axis=0), P.max(axis=0)
    mid = 0.5 * (lo + hi)
    half = max(0.5 * float((hi - lo).max()) + pad, min_half)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] + half, mid[2] - half)  # inverted: z down
    ax.set_box_aspect((1, 1, 1), zoom=0.85)  # room for the z label inside the axes


def views(fig, slots, series, title_3d="3D", title_top="top view (x-y)", title_side="side view (x-z)",
          equal_top=True, side_plane="xz"):
    """3D + top + side views of paths [mm]. `slots`: three subplot specs (or None to skip one).

    series: list of (label, (n, 3) array in mm, style dict, kind) with kind 'line' or 'points'.
    Returns the three axes (or None for a skipped one).
    """
    s3, st, ss = slots
    ax3 = fig.add_subplot(s3, projection="3d") if s3 is not None else None
    axt = fig.add_subplot(st) if st is not None else None
    axs = fig.add_subplot(ss) if ss is not None else None
    i, j = ("xz".index(side_plane[0]) if side_plane[0] != "y" else 1), 2
    for label, P, st_, kind in series:
        P = np.asarray(P, float)
        if P.size == 0:
            continue
        kw = dict(st_)
        if kind == "points":
            kw.setdefault("marker", "o")
            kw["ls"] = "none"
        if ax3 is not None:
            ax3.plot(P[:, 0], P[:, 1], P[:, 2], label=label, **kw)
        if axt is not None:
            axt.plot(P[:, 0], P[:, 1], label=label, **kw)
        if axs is not None:
            axs.plot(P[:, i], P[:, j], label=label, **kw)
    if ax3 is not None:
        ax3.set_xlabel("x [mm]")
        ax3.set_ylabel("y [mm]")
        ax3.set_zlabel("z [mm]")
        equal_3d(ax3, [P for _, P, _, _ in series])
        ax3.set_title(title_3d)
        ax3.tick_params(labelsize=7)
    if axt is not None:
        axt.set_xlabel("x [mm]")
        axt.set_ylabel("y [mm]")
        spans = [np.nanmax(np.ptp(np.asarray(P, float)[:, :2], axis=0)) if np.size(P) else 0 for _, P, _, _ in series]
        allxy = np.vstack([np.asarray(P, float)[:, :2] for _, P, _, _ in series if np.size(P)] or [np.zeros((1, 2))])
        rng = np.ptp(allxy[np.all(np.isfinite(allxy), axis=1)], axis=0) if np.isfinite(allxy).any() else np.ones(2)
        if equal_top and max(spans or [0]) > 0 and rng.min() > 0.15 * rng.max():
            axt.set_aspect("equal", adjustable="datalim")
        else:  # a line: equal axes would leave a thin stripe; widen the flat axis instead
            min_span(axt, "y", 10.0)
            min_span(axt, "x", 10.0)
        axt.set_title(title_top)
    if axs is not None:
        axs.set_xlabel(f"{'xyz'[i]} [mm]")
        axs.set_ylabel(Z_LABEL)
        min_span(axs, "y", 10.0)
        z_down(axs, "y")
        axs.set_title(title_side)
    return ax3, axt, axs


def pressure_lines(ax, x, P, labels=None, ls="-", lw=1.3, alpha=1.0, suffix=""):
    """One line per chamber group, thesis colours. P: (n, G) in bar."""
    P = np.atleast_2d(np.asarray(P, float))
    out = []
    for g in range(P.shape[1]):
        lab = labels[g] if labels else f"p{g + 1}{suffix}"
        out += ax.plot(x, P[:, g], color=pressure_colour(g), ls=ls, lw=pressure_lw(g, lw), alpha=alpha, label=lab)
    ax.set_ylabel("pressure [bar]")
    return out


def shade_region(ax, first, last, label="softened region", color="#ffbf00", alpha=0.15):
    ax.axvspan(first - 0.5, last + 0.5, color=color, alpha=alpha, lw=0, label=label)


def ellipse_2d(M2: np.ndarray, centre, n: int = 60) -> np.ndarray:
    """Boundary of {M2 f : |f| = 1} (the image of the unit circle) around `centre`, (n, 2)."""
    t = np.linspace(0, 2 * np.pi, n)
    return np.asarray(centre)[None, :] + (M2 @ np.vstack([np.cos(t), np.sin(t)])).T


def note(ax, text: str) -> None:
    """A centred message in an empty panel (no data of that kind in this run)."""
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, fontsize=9, color="0.4")
    ax.set_xticks([])
    ax.set_yticks([])
