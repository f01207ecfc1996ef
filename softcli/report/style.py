"""The house style of every report figure: column widths, fonts, colour-blind-safe colours with
distinct line styles and markers, headless figures (Agg, no pyplot state), and the views every kind shares.

Publication rules (softcli's, for every kind's figures):

- a figure is one journal column wide (SINGLE, 3.5 in) or two (DOUBLE, 7 in), at most MAX_HEIGHT tall;
- text is 8 pt (titles 9 pt) at that size, so it is 8-9 pt in print when the figure is placed at 100 %;
- colours are the Okabe-Ito palette (distinguishable with the common colour-vision deficiencies),
  and every series that could be confused also differs in line style and marker;
- every numeric axis names its quantity and its unit in brackets, "[mm]";
- PDF and SVG are true vectors (nothing rasterised); PNG is written at >= 300 dpi.

Conventions: positions in mm in the robot base frame; the robot hangs, +z points down from the
clamp, so every axis showing z is inverted (the tip is drawn below the clamp, as on the bench).
Pressures: p1 vermillion solid with circles, p2 blue dashed with squares, p3 bluish green dotted with
triangles (the thesis's red, blue, green, in colour-blind-safe shades), wherever they are drawn.
"""
from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

if "matplotlib.pyplot" not in sys.modules:  # headless whatever the environment says
    matplotlib.use("Agg")

import numpy as np  # noqa: E402
from cycler import cycler  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from mpl_toolkits.mplot3d import Axes3D  # noqa: E402,F401  (registers the 3d projection)

from ..serialize import atomic_path  # noqa: E402

__all__ = ["SINGLE", "DOUBLE", "MAX_HEIGHT", "DPI", "MIN_DPI", "FORMATS", "OKABE_ITO", "P_COLOURS", "P_STYLES",
           "P_MARKERS", "P_COLOUR_NAMES", "P_STYLE_NAMES", "PAIR_MARKERS", "group_key", "pair_style", "AXIS_COLOURS", "DESIRED", "MEASURED", "MODEL", "CONTOUR", "OBSTACLE", "Z_LABEL", "STYLE",
           "FONT_PT", "TITLE_PT", "pressure_colour", "pressure_lw", "pressure_style", "series_colours",
           "series_style", "RUN_COLOURS", "RUN_STYLES", "RUN_MARKERS", "run_colour", "run_style", "new_figure", "save",
           "check_formats", "figure_legend", "fit_text", "panel_width", "set_title", "suptitle", "tidy_3d", "grid_with_3d", "z_down", "min_span", "equal_3d", "views", "label_top_and_side", "pressure_lines",
           "shade_region", "ellipse_2d", "note", "quantity_label", "styled"]

SINGLE = 3.5  # in: one journal column
DOUBLE = 7.0  # in: two columns (the page width)
MAX_HEIGHT = 8.5  # in: a page less its caption
DPI = 300  # raster output (PNG): at least MIN_DPI
MIN_DPI = 300
FORMATS = ("png", "pdf", "svg")
FONT_PT = 8
TITLE_PT = 9

# Okabe & Ito (2008), "Color Universal Design": safe for the common colour-vision deficiencies
OKABE_ITO = {"black": "#000000", "orange": "#E69F00", "sky blue": "#56B4E9", "bluish green": "#009E73",
             "yellow": "#F0E442", "blue": "#0072B2", "vermillion": "#D55E00", "reddish purple": "#CC79A7"}
_O = OKABE_ITO
# p1 red, p2 blue, p3 green as in the thesis, in the palette's shades; more groups: purple, orange, sky blue
P_COLOURS = [_O["vermillion"], _O["blue"], _O["bluish green"], _O["reddish purple"], _O["orange"], _O["sky blue"]]
P_STYLES = ["-", "--", ":", "-.", (0, (5, 1, 1, 1, 1, 1)), (0, (1, 2))]
P_MARKERS = ["o", "s", "^", "D", "v", "P"]
# what a caption calls them (the thesis's names; vermillion is the palette's red)
P_COLOUR_NAMES = ["red", "blue", "green", "purple", "orange", "sky blue"]
P_STYLE_NAMES = ["solid", "dashed", "dotted", "dash-dot", "dash-dot-dot", "dotted sparse"]
# two-group (dual) series, e.g. calibration's dual tests: on three groups 12, 13, 23 as the thesis drew
# them; on more, every pair its own colour and a marker no single group uses (pair_style)
_PAIR_CLASSIC = {(1, 2): (_O["reddish purple"], "D"), (1, 3): (_O["orange"], "P"), (2, 3): (_O["sky blue"], "v")}
PAIR_MARKERS = ["X", "*", "h", "p", "<", ">", "d", "H", "8"]
AXIS_COLOURS = {"x": _O["reddish purple"], "y": _O["orange"], "z": _O["bluish green"]}  # x, y, z components
AXIS_STYLES = {"x": "-", "y": "--", "z": ":"}
DESIRED = dict(color=_O["vermillion"], ls="--", lw=1.2)  # thesis: desired path red
MEASURED = dict(color=_O["blue"], ls="-", lw=1.0)  # measured blue
MODEL = dict(color=_O["bluish green"], ls=":", lw=1.4)  # model green
CONTOUR = _O["bluish green"]  # the robot's outer contour (thesis: green)
OBSTACLE = "0.45"
Z_LABEL = "z [mm] (down)"  # +z points down from the clamp

RUN_COLOURS = [_O["blue"], _O["orange"], _O["reddish purple"], _O["sky blue"], _O["vermillion"], _O["bluish green"],
               _O["black"]]
RUN_STYLES = ["-", "--", "-.", ":", (0, (5, 1)), (0, (3, 1, 1, 1)), (0, (1, 1))]
RUN_MARKERS = ["o", "s", "^", "D", "v", "P", "X"]

STYLE = {
    "font.size": FONT_PT,
    "axes.titlesize": FONT_PT,
    "axes.labelsize": FONT_PT,
    "legend.fontsize": FONT_PT,
    "legend.title_fontsize": FONT_PT,
    "xtick.labelsize": FONT_PT,
    "ytick.labelsize": FONT_PT,
    "figure.titlesize": TITLE_PT,
    "axes.titlepad": 5.0,
    "axes.labelpad": 2.0,
    "axes.linewidth": 0.6,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.4,
    "xtick.major.width": 0.6,
    "ytick.major.width": 0.6,
    "xtick.major.size": 2.5,
    "ytick.major.size": 2.5,
    "lines.linewidth": 1.0,
    "lines.markersize": 3,
    "legend.frameon": True,
    "legend.framealpha": 0.9,
    "legend.borderpad": 0.3,
    "legend.handlelength": 2.2,
    "legend.labelspacing": 0.25,
    "axes.prop_cycle": cycler(color=RUN_COLOURS) + cycler(linestyle=RUN_STYLES),
    "savefig.dpi": DPI,
    "pdf.fonttype": 42,  # TrueType embedded: text stays text in the PDF
    "svg.fonttype": "none",  # text stays text in the SVG
    "svg.hashsalt": "softcli",  # same figure, same SVG ids
    "path.simplify": True,
}


def pressure_colour(i: int) -> str:
    return P_COLOURS[i % len(P_COLOURS)]


def pressure_lw(i: int, base: float = 1.0) -> float:
    """Later groups a little thinner, so equal pressures (p2 = p3 on a symmetric path) stay visible."""
    return base + 0.4 - 0.2 * min(i, 2)


def pressure_style(i: int, n: int = 0, base: float = 1.0) -> dict:
    """Line keywords of chamber group i (0-based) for a series of n samples: colour, line style, a few
    markers (about 12 along the line), so p2 on top of p3 is still told apart."""
    kw = dict(color=pressure_colour(i), ls=P_STYLES[i % len(P_STYLES)], lw=pressure_lw(i, base),
              marker=P_MARKERS[i % len(P_MARKERS)], ms=3.0, mfc="none" if i % 2 else None, mew=0.8)
    if n:
        step = max(1, n // 12)
        kw["markevery"] = (i * max(1, step // 3) % step, step)  # staggered: coincident lines keep both markers
    return {k: v for k, v in kw.items() if v is not None}


def group_key(n_groups: int, styles: bool = False) -> str:
    """How a caption names the groups' lines, for any number of groups: "p1 red, p2 blue, p3 green"
    (styles: "p1 red solid, p2 blue dashed, ..."); "" for none."""
    parts = []
    for i in range(max(0, int(n_groups))):
        name = P_COLOUR_NAMES[i % len(P_COLOUR_NAMES)]
        parts.append(f"p{i + 1} {name}" + (f" {P_STYLE_NAMES[i % len(P_STYLE_NAMES)]}" if styles else ""))
    return ", ".join(parts)


def pair_style(a: int, b: int, n_groups: int = 3) -> dict:
    """Colour and marker of the series of groups a and b together (1-based, either order) on a robot
    of n_groups groups: on three groups the thesis's (1-2, 1-3, 2-3); on more, every pair a (colour,
    marker) of its own whose marker no single group uses (pressure_style's markers)."""
    a, b = sorted((int(a), int(b)))
    if n_groups <= 3 and (a, b) in _PAIR_CLASSIC:
        colour, marker = _PAIR_CLASSIC[(a, b)]
        return dict(color=colour, marker=marker)
    k = (b - 1) * (b - 2) // 2 + (a - 1)  # rank of the pair among all pairs: 12, 13, 23, 14, 24, 34, 15, ...
    return dict(color=RUN_COLOURS[k % len(RUN_COLOURS)], marker=PAIR_MARKERS[k % len(PAIR_MARKERS)])


def series_colours(n: int, cmap: str = "viridis", lo: float = 0.0, hi: float = 0.85) -> list:
    """n ordered colours (gains, loads, snapshots): dark to light along viridis (perceptually uniform, colour-blind
    safe), never its pale yellow end."""
    cm = matplotlib.colormaps[cmap]
    if n <= 1:
        return [cm(lo)]
    return [cm(lo + (hi - lo) * i / (n - 1)) for i in range(n)]


def series_style(i: int, n: int) -> dict:
    """Line keywords of the i-th of n ordered series (gains, loads): its colour, a line style and a marker."""
    return dict(color=series_colours(n)[i], ls=RUN_STYLES[i % len(RUN_STYLES)], marker=RUN_MARKERS[i % len(RUN_MARKERS)])


def run_colour(i: int) -> str:
    return RUN_COLOURS[i % len(RUN_COLOURS)]


def run_style(i: int) -> dict:
    """Line keywords of the i-th run of an overlay: colour, line style and marker all differ."""
    return dict(color=run_colour(i), ls=RUN_STYLES[i % len(RUN_STYLES)], marker=RUN_MARKERS[i % len(RUN_MARKERS)])


def new_figure(width: float = DOUBLE, height: float = 3.0) -> Figure:
    """An empty figure one column (width <= SINGLE) or two columns wide, `height` inches tall (at most
    MAX_HEIGHT), laid out by matplotlib's constrained layout (titles, labels and legends kept apart)."""
    w = SINGLE if width <= SINGLE else DOUBLE
    fig = Figure(figsize=(w, min(float(height), MAX_HEIGHT)), dpi=100, layout="constrained")
    fig.get_layout_engine().set(w_pad=2 / 72, h_pad=2 / 72, wspace=0.03, hspace=0.03)
    FigureCanvasAgg(fig)
    return fig


def fit_text(text: str, width_in: float, pt: float = FONT_PT) -> str:
    """`text` wrapped to lines that fit `width_in` inches at `pt` points (at most about 0.6 em a character in DejaVu Sans)."""
    import textwrap

    import re

    n = max(12, int(width_in * 72.0 / (0.6 * pt)))
    nb = "\u00a0"  # "k = 5 N/m", "|F| = 0.02 N", "20 g" are not broken across lines
    glued = re.sub(r"(\S+) = (\S+)", lambda m: f"{m.group(1)}{nb}={nb}{m.group(2)}", str(text))
    glued = re.sub(r"(\d) (N/m|N|mm|g|bar|mm/g|mm/N|s|%)\b", rf"\1{nb}\2", glued)
    out = "\n".join(textwrap.fill(part, n, break_on_hyphens=False) for part in glued.split("\n"))
    return out.replace(nb, " ")


def panel_width(ax) -> float:
    """The width [in] of the grid cell(s) an axes occupies (before layout), for wrapping its title."""
    fig = ax.figure
    try:
        ss = ax.get_subplotspec()
        ncols = ss.get_gridspec().ncols
        cols = ss.colspan
        frac = (cols.stop - cols.start) / ncols
    except (AttributeError, TypeError):
        frac = 1.0
    return fig.get_figwidth() * frac * 0.92


def set_title(ax, text: str, **kw) -> None:
    """An axes title wrapped to its panel's width."""
    ax.set_title(fit_text(text, panel_width(ax)), **kw)


def suptitle(fig, text: str) -> None:
    """The figure title wrapped to the figure's width."""
    fig.suptitle(fit_text(text, fig.get_figwidth() * 0.95, TITLE_PT))


def figure_legend(fig, handles, labels, loc: str = "outside lower center", max_cols: int = 4, **kw):
    """One legend for the whole figure, outside the panels, in as many columns as fit its width."""
    if not labels:
        return None
    longest = max(len(str(x)) for x in labels) + 5  # the handle and the gap, in characters
    fits = int(fig.get_figwidth() * 72.0 / (0.6 * FONT_PT) / longest)
    ncol = max(1, min(len(labels), max_cols, fits))
    return fig.legend(handles, labels, loc=loc, ncol=ncol, **kw)


_METADATA = {"png": {"Software": None}, "pdf": {"Creator": None, "Producer": None, "CreationDate": None},
             "svg": {"Creator": None, "Date": None}}


def check_formats(formats) -> tuple[str, ...]:
    """The figure formats asked for, checked: a tuple of 'png', 'pdf', 'svg' (ValueError names a bad one)."""
    if isinstance(formats, str):
        formats = [f for f in formats.replace(",", " ").split() if f]
    out = tuple(dict.fromkeys(str(f).lower().lstrip(".") for f in formats))
    bad = [f for f in out if f not in FORMATS]
    if bad or not out:
        raise ValueError(f"figure format {', '.join(bad) or '(none)'}: allowed {', '.join(FORMATS)}")
    return out


def save(fig: Figure, path: Path, formats=("png",), dpi: int = DPI) -> dict:
    """Write `fig` to path with each format's suffix (path's own suffix is replaced): PNG at `dpi` (>= MIN_DPI),
    PDF and SVG as vectors. No metadata that varies (same data, same bytes). Returns {format: bytes written}."""
    if dpi < MIN_DPI:
        raise ValueError(f"dpi = {dpi}: a raster figure for print needs at least {MIN_DPI}")
    out = {}
    with matplotlib.rc_context(STYLE):
        for f in check_formats(formats):
            target = Path(path).with_suffix("." + f)
            with atomic_path(target) as tmp:
                fig.savefig(tmp, dpi=dpi, format=f, metadata=_METADATA[f])
                out[f] = tmp.stat().st_size
    return out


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
    ax.set_box_aspect((1, 1, 1), zoom=0.72)  # room for the tick and axis labels inside the panel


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
        set_title(ax3, title_3d)
        tidy_3d(ax3)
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
        set_title(axt, title_top)
    if axs is not None:
        axs.set_xlabel(f"{'xyz'[i]} [mm]")
        axs.set_ylabel(Z_LABEL)
        min_span(axs, "y", 10.0)
        z_down(axs, "y")
        set_title(axs, title_side)
    return ax3, axt, axs


def tidy_3d(ax3, nbins: int = 3) -> None:
    """A 3D axes at the house style's size: few ticks (their labels must not run into each other) and the box
    drawn a little smaller than its panel, so tick and axis labels stay inside it."""
    from matplotlib.ticker import MaxNLocator

    for axis in (ax3.xaxis, ax3.yaxis, ax3.zaxis):
        axis.set_major_locator(MaxNLocator(nbins, steps=[1, 2, 2.5, 5, 10]))
        axis.labelpad = 13
        axis.set_rotate_label(False)  # fixed labels: they read, and their extents are their boxes
    ax3.zaxis.label.set_rotation(90)  # vertical z label: clear of the z tick labels beside it
    ax3.set_box_aspect(ax3.get_box_aspect(), zoom=0.72)


def grid_with_3d(fig, n_flat: int, ratio_3d: float = 1.15, height_ratios=None, rows: int = 1):
    """A gridspec of one 3D panel and n_flat flat panels in a row, with a spacer column after the 3D one:
    constrained layout does not see a 3D axes' z labels, the spacer keeps them off the next panel.
    Returns (gridspec, [column indices of the 3D panel and of each flat panel])."""
    gs = fig.add_gridspec(rows, n_flat + 2, width_ratios=[ratio_3d, 0.3] + [1.0] * n_flat,
                          height_ratios=height_ratios)
    return gs, [0] + list(range(2, n_flat + 2))


def label_top_and_side(axt, axs, title_top: str = "top view (x-y)", legend: bool = True) -> None:
    """Labels, equal aspect, legend and titles of a top (x-y) and a side (x-z) view drawn by hand."""
    axt.set_xlabel("x [mm]")
    axt.set_ylabel("y [mm]")
    axt.set_aspect("equal", adjustable="datalim")
    set_title(axt, title_top)
    if legend:
        axt.legend(loc="best")
    axs.set_xlabel("x [mm]")
    axs.set_ylabel(Z_LABEL)
    z_down(axs, "y")
    set_title(axs, "side view (x-z)")


def pressure_lines(ax, x, P, labels=None, lw=1.0, alpha=1.0, suffix=""):
    """One line per chamber group in its house style (colour, line style, markers). P: (n, G) in bar."""
    P = np.atleast_2d(np.asarray(P, float))
    out = []
    for g in range(P.shape[1]):
        lab = labels[g] if labels else f"p{g + 1}{suffix}"
        out += ax.plot(x, P[:, g], alpha=alpha, label=lab, **pressure_style(g, len(P), lw))
    ax.set_ylabel("pressure [bar]")
    return out


def shade_region(ax, first, last, label="softened region", color=OKABE_ITO["yellow"], alpha=0.3):
    ax.axvspan(first - 0.5, last + 0.5, color=color, alpha=alpha, lw=0, label=label)


def ellipse_2d(M2: np.ndarray, centre, n: int = 60) -> np.ndarray:
    """Boundary of {M2 f : |f| = 1} (the image of the unit circle) around `centre`, (n, 2)."""
    t = np.linspace(0, 2 * np.pi, n)
    return np.asarray(centre)[None, :] + (M2 @ np.vstack([np.cos(t), np.sin(t)])).T


def note(ax, text: str) -> None:
    """A centred message in an empty panel (no data of that kind in this run)."""
    ax.text(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="0.4", wrap=True)
    ax.set_xticks([])
    ax.set_yticks([])


_UNIT_SUFFIXES = (("_mm_per_n", "mm/N"), ("_m_per_n", "m/N"), ("_n_per_m", "N/m"), ("_n_m", "N/m"), ("_kpa", "kPa"),
                  ("_mpa", "MPa"), ("_pa", "Pa"), ("_bar", "bar"), ("_deg", "deg"), ("_rad", "rad"), ("_mm", "mm"),
                  ("_m", "m"), ("_s", "s"), ("_g", "g"), ("_n", "N"), ("_hz", "Hz"))


def quantity_label(name: str, default_unit: str = "") -> str:
    """An axis label from a (dotted) key with its unit suffix: "chambers.distance_m" -> "chambers.distance [m]",
    "rmse_mm" -> "rmse [mm]"; a key without a known suffix keeps its name, with [default_unit] if given
    ("seed" -> "seed", or "seed [-]")."""
    s = str(name)
    low = s.lower()
    for suf, unit in _UNIT_SUFFIXES:
        if low.endswith(suf) and len(s) > len(suf):
            return f"{s[: -len(suf)]} [{unit}]"
    return f"{s} [{default_unit}]" if default_unit else s


def styled(build):
    """Decorator: `build` (a function returning a Figure) runs under the house style's rcParams (STYLE), so its
    texts, lines and markers take the style's sizes when they are made (a Text keeps the font size it was
    created with; `save` alone cannot change it)."""
    import functools

    @functools.wraps(build)
    def wrapper(*args, **kwargs):
        with matplotlib.rc_context(STYLE):
            return build(*args, **kwargs)

    return wrapper
