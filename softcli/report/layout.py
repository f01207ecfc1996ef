"""Checks of a drawn figure's layout: text that overlaps other text or a legend, text cut off by the canvas.

    problems = layout_problems(fig)    # [] when every label, tick label, title and legend stands clear

Used by the tests on every report kind, and usable on a new kind's figures. It draws the figure once
with the Agg renderer and records every text matplotlib actually draws (tick labels outside the view
are not drawn, so they do not count) with its extent on the canvas.
"""
from __future__ import annotations

import contextlib

from matplotlib.legend import Legend
from matplotlib.text import Text

__all__ = ["drawn_texts", "layout_problems", "frame_problems", "figure_problems"]


@contextlib.contextmanager
def _recording(texts: list, legends: list):
    t_draw, l_draw = Text.draw, Legend.draw

    def text_draw(self, renderer):
        t_draw(self, renderer)
        if self.get_visible() and self.get_text().strip():
            try:
                texts.append((self, self.get_window_extent(renderer)))
            except (RuntimeError, ValueError):  # a text with no position yet
                pass

    def legend_draw(self, renderer):
        l_draw(self, renderer)
        if self.get_visible():
            legends.append((self, self.get_window_extent(renderer)))

    Text.draw, Legend.draw = text_draw, legend_draw
    try:
        yield
    finally:
        Text.draw, Legend.draw = t_draw, l_draw


def drawn_texts(fig):
    """Draw `fig`; return ([(Text, Bbox)], [(Legend, Bbox)]) of what was drawn, in display pixels."""
    texts, legends = [], []
    with _recording(texts, legends):
        fig.canvas.draw()
    return texts, legends


def _overlap(a, b, tol: float) -> bool:
    return min(a.x1, b.x1) - max(a.x0, b.x0) > tol and min(a.y1, b.y1) - max(a.y0, b.y0) > tol


def _name(t: Text) -> str:
    return repr(t.get_text()[:40])


def layout_problems(fig, tol_pt: float = 0.5) -> list[str]:
    """What is wrong with the text layout of `fig` (empty: nothing): two drawn texts overlapping by more
    than tol_pt points both ways, a text (outside a legend) on a legend, or a text cut by the canvas."""
    texts, legends = drawn_texts(fig)
    tol = tol_pt * fig.dpi / 72.0
    W, H = fig.bbox.width, fig.bbox.height
    out = []
    inside = {}
    for lg, _ in legends:
        for t in [*lg.get_texts(), lg.get_title()]:
            inside[id(t)] = lg
    for t, bb in texts:
        if bb.x0 < -tol or bb.y0 < -tol or bb.x1 > W + tol or bb.y1 > H + tol:
            out.append(f"{_name(t)} is cut by the canvas (extent {bb.x0:.0f}..{bb.x1:.0f} x {bb.y0:.0f}..{bb.y1:.0f} "
                       f"px of {W:.0f} x {H:.0f})")
    for i, (t, bb) in enumerate(texts):
        for u, cc in texts[i + 1:]:
            if _overlap(bb, cc, tol):
                out.append(f"{_name(t)} overlaps {_name(u)}")
        for lg, lb in legends:
            if inside.get(id(t)) is not lg and _overlap(bb, lb, tol):
                out.append(f"{_name(t)} lies on a legend ({', '.join(x.get_text()[:20] for x in lg.get_texts()[:3])})")
    for i, (la, ba) in enumerate(legends):
        for lb_, bb in legends[i + 1:]:
            if _overlap(ba, bb, tol):
                out.append("two legends overlap")
    return out


def _owners(fig) -> dict:
    """{id(Text): axes} for the texts each axes draws: tick labels, axis labels, titles, its own texts."""
    out = {}
    for ax in fig.axes:
        own = [getattr(ax, n, None) for n in ("title", "_left_title", "_right_title")] + list(ax.texts)
        for axis in [getattr(ax, f"{c}axis", None) for c in "xyz"]:
            if axis is None:
                continue
            own.append(axis.label)
            own.append(getattr(axis, "offsetText", None))
            for tick in axis.get_major_ticks() + axis.get_minor_ticks():
                own += [tick.label1, tick.label2]
        for t in own:
            if t is not None:
                out[id(t)] = ax
    return out


def frame_problems(fig, tol_pt: float = 0.5, drawn=None) -> list[str]:
    """Texts of one axes (tick labels, axis labels, titles, notes) lying on another axes' frame: the right
    panel's "y [mm]" drawn over the left panel, a 3-D panel's tick labels running into its neighbour.
    drawn: drawn_texts(fig) already made (else the figure is drawn here)."""
    texts, _ = drawn if drawn is not None else drawn_texts(fig)
    tol = tol_pt * fig.dpi / 72.0
    owner = _owners(fig)
    frames = [(ax, ax.get_window_extent()) for ax in fig.axes if ax.get_visible() and ax.axison]
    out = []
    for t, bb in texts:
        own = owner.get(id(t))
        if own is None:
            continue
        for ax, fb in frames:
            if ax is own:
                continue
            if _overlap(bb, fb, tol):
                out.append(f"{_name(t)} lies on another panel's frame "
                           f"({ax.get_title()[:30] or ax.get_ylabel()[:30] or type(ax).__name__})")
    return out


def figure_problems(fig, tol_pt: float = 0.5, min_pt: float = 8.0) -> list[str]:
    """Everything layout_problems finds, plus frame_problems, plus drawn text under min_pt points."""
    out = layout_problems(fig, tol_pt)
    drawn = drawn_texts(fig)
    out += frame_problems(fig, tol_pt, drawn)
    small = [t.get_text()[:30] for t, _ in drawn[0] if t.get_fontsize() < min_pt - 1e-9]
    if small:
        out.append(f"text under {min_pt:g} pt: {small[:5]}")
    return out
