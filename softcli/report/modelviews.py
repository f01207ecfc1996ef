"""The model beside the data: centreline snapshots and compliance ellipsoids along a trajectory.

Both come from the run's own robot config (run.yaml `robot`) at the commanded pressures that
points.csv recorded, so they are reproducible from the run directory alone.

The ellipsoid drawn is the set of tip displacements C_ff f under a force of magnitude F in every
direction (its semi-axes are F times the eigenvalues of the symmetric C_ff, along the directions
RobotModel.ellipsoid gives); F is a round number picked so the largest ellipsoid is a few mm,
and it is written on the figure. The views show its exact shadows on the x-y and x-z planes.
"""
from __future__ import annotations

import math

import numpy as np

from .style import figure_legend  # noqa: I001
from .style import (DESIRED, DOUBLE, MEASURED, OKABE_ITO, Z_LABEL, equal_3d, new_figure, note, series_colours, set_title,
                    grid_with_3d, suptitle, tidy_3d, z_down)

__all__ = ["N_SNAPSHOTS", "N_ELLIPSOIDS", "pick_indices", "nice_floor", "solve_snapshots", "centreline_figure",
           "ellipsoid_figure"]

N_SNAPSHOTS = 8
N_ELLIPSOIDS = 12


def pick_indices(n: int, k: int) -> list[int]:
    if n <= 0:
        return []
    return sorted(set(np.floor(np.linspace(0, n, min(k, n), endpoint=False)).astype(int).tolist()))


def nice_floor(v: float) -> float:
    if not (v > 0 and math.isfinite(v)):
        return 1.0
    e = math.floor(math.log10(v))
    for m in (5, 2, 1):
        if m * 10**e <= v:
            return m * 10**e
    return 10**e


def solve_snapshots(model, pressures, forces=None):
    """Forward solves (centreline + compliance) along a trajectory, warm-started in order."""
    out = []
    model.reset()
    for k, P in enumerate(pressures):
        F = None if forces is None else forces[k]
        if F is not None and not np.all(np.isfinite(F)):
            F = None
        try:
            r = model.forward(np.asarray(P, float), tip_force=F, centreline=True, compliance=True)
        except Exception:  # noqa: BLE001 - an inadmissible recorded pressure: skip that snapshot
            r = None
        out.append(r if (r is not None and r.converged) else None)
    return out


def centreline_figure(run, title, cases, path_mm=None, measured_mm=None):
    """3D, side (x-z) and top (x-y) views of model centrelines [mm] at recorded pressures.

    cases: list of (label, pressures (k, G), tip forces (k, 3) or None, point indices).
    """
    fig = new_figure(DOUBLE, 3.6)
    gs, c = grid_with_3d(fig, 2)
    ax3 = fig.add_subplot(gs[0, c[0]], projection="3d")
    axs = fig.add_subplot(gs[0, c[1]])
    axt = fig.add_subplot(gs[0, c[2]])
    model = run.model
    if model is None:
        note(axs, "robot config in run.yaml does not load: no model")
        suptitle(fig, title)
        return fig
    styles = ["-", "--", ":", "-."]
    drawn = []
    R_out = run.outer_radius_m * 1e3
    for ci, (label, P, F, idx) in enumerate(cases):
        res = solve_snapshots(model, P, F)
        cols = series_colours(len(res), "viridis", 0.0, 0.85)
        for k, r in enumerate(res):
            if r is None:
                continue
            c = r.centreline[:, 0:3] * 1e3
            drawn.append(c)
            lab = f"{label}: point {idx[k]}" if (k in (0, len(res) - 1)) else None
            kw = dict(color=cols[k], lw=1.2, ls=styles[ci % len(styles)])
            ax3.plot(c[:, 0], c[:, 1], c[:, 2], label=lab, **kw)
            axs.plot(c[:, 0], c[:, 2], label=lab, **kw)
            axt.plot(c[:, 0], c[:, 1], **kw)
            axs.plot(c[-1, 0], c[-1, 2], "o", color=cols[k], ms=3)
            axt.plot(c[-1, 0], c[-1, 1], "o", color=cols[k], ms=3)
    for P, st, lab in ((path_mm, DESIRED, "desired path"),
                       (measured_mm, dict(MEASURED, lw=1.0, alpha=0.7), "measured tip")):
        if P is None or not len(P):
            continue
        ax3.plot(P[:, 0], P[:, 1], P[:, 2], label=lab, **st)
        axs.plot(P[:, 0], P[:, 2], label=lab, **st)
        axt.plot(P[:, 0], P[:, 1], label=lab, **st)
    ax3.set_xlabel("x [mm]")
    ax3.set_ylabel("y [mm]")
    ax3.set_zlabel("z [mm]")
    equal_3d(ax3, drawn + [np.zeros((1, 3))])
    ax3.set_title("3D (clamp at the origin)")
    tidy_3d(ax3)
    axs.axvspan(-R_out, R_out, ymin=0.97, color="0.6")
    axs.set_xlabel("x [mm]")
    axs.set_ylabel(Z_LABEL)
    axs.set_aspect("equal", adjustable="datalim")
    z_down(axs, "y")
    axs.set_title("side view (x-z)")
    axt.set_xlabel("x [mm]")
    axt.set_ylabel("y [mm]")
    axt.set_aspect("equal", adjustable="datalim")
    axt.set_title("top view (x-y)")
    h, lab = axs.get_legend_handles_labels()
    if lab:
        figure_legend(fig, h, lab)
    suptitle(fig, title)
    return fig


def _shadow(A: np.ndarray, ij) -> np.ndarray:
    """2x2 L with {L v : |v| = 1} the shadow of the ellipsoid {A u : |u| = 1} on plane ij."""
    S = (A @ A.T)[np.ix_(ij, ij)]
    w, V = np.linalg.eigh(0.5 * (S + S.T))
    return V @ np.diag(np.sqrt(np.clip(w, 0, None))) @ V.T


def ellipsoid_figure(run, title, pressures, centres_mm, idx, path_mm=None, forces=None, gains=None,
                     gain_label=None):
    """Compliance ellipsoids along a trajectory: 3D, top (x-y) and side (x-z).

    pressures: (k, G) recorded commanded pressures; centres_mm: (k, 3) where to draw them (the
    measured tips). gains: (k, 3) diagonal K_d [N/m] to also draw the commanded closed-loop
    compliance (K_nat + K_d)^-1 of the compliance controller beside the natural one.

    One function (~90 lines) because the three views draw the same ellipsoids with shared
    scaling, colours and legend; split, each part would need all of them passed in.
    """
    from ..model import RobotModel

    fig = new_figure(DOUBLE, 3.6)
    gs, c = grid_with_3d(fig, 2)
    ax3 = fig.add_subplot(gs[0, c[0]], projection="3d")
    axt = fig.add_subplot(gs[0, c[1]])
    axs = fig.add_subplot(gs[0, c[2]])
    model = run.model
    if model is None:
        note(axt, "robot config in run.yaml does not load: no model")
        suptitle(fig, title)
        return fig
    res = solve_snapshots(model, pressures, forces)
    mats = []  # (centre, natural Cff, commanded Cff or None)
    for k, r in enumerate(res):
        if r is None or r.compliance is None or not np.all(np.isfinite(centres_mm[k])):
            continue
        C = r.compliance
        lengths, dirs = RobotModel.ellipsoid(C)
        Cn = dirs @ np.diag(lengths**2) @ dirs.T  # the symmetric C_ff [m/N]
        Cc = None
        if gains is not None and np.all(np.isfinite(gains[k])) and np.any(gains[k] != 0):
            Kt = np.linalg.inv(Cn) + np.diag(gains[k])
            if np.all(np.linalg.eigvalsh(0.5 * (Kt + Kt.T)) > 0):
                Cc = np.linalg.inv(Kt)
        mats.append((centres_mm[k], Cn, Cc, idx[k]))
    if not mats:
        note(axt, "no converged model solution at the recorded pressures")
        suptitle(fig, title)
        return fig
    lam = max(max(np.linalg.eigvalsh(m[1]).max(), np.linalg.eigvalsh(m[2]).max() if m[2] is not None else 0)
              for m in mats)
    span = 40.0
    if path_mm is not None and len(path_mm):
        span = float(np.nanmax(np.ptp(path_mm[:, :2], axis=0))) or 40.0
    target_mm = float(np.clip(0.18 * span, 3.0, 12.0))
    F = nice_floor(target_mm * 1e-3 / lam)
    if path_mm is not None and len(path_mm):
        for ax, (i, j) in ((axt, (0, 1)), (axs, (0, 2))):
            ax.plot(path_mm[:, i], path_mm[:, j], label="desired path", **DESIRED)
        ax3.plot(path_mm[:, 0], path_mm[:, 1], path_mm[:, 2], label="desired path", **DESIRED)
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 16), np.linspace(0, np.pi, 9))
    sphere = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)])
    first = True
    for c, Cn, Cc, i_pt in mats:
        for M, colour, ls, lab in ((Cn, OKABE_ITO["blue"], "-", "natural (model at the commanded pressures)"),
                                   (Cc, OKABE_ITO["vermillion"], "--", f"commanded {gain_label or '(K_nat + K_d)^-1'}")):
            if M is None:
                continue
            A = M * F * 1e3  # mm per unit direction
            for ax, ij in ((axt, [0, 1]), (axs, [0, 2])):
                L = _shadow(A, ij)
                t = np.linspace(0, 2 * np.pi, 60)
                e = c[ij][:, None] + L @ np.vstack([np.cos(t), np.sin(t)])
                ax.plot(e[0], e[1], color=colour, ls=ls, lw=1.1, label=lab if first else None)
            if ls == "-":
                X = np.einsum("ij,jkl->ikl", A, sphere) + c[:, None, None]
                ax3.plot_wireframe(X[0], X[1], X[2], color=colour, lw=0.4, alpha=0.6)
        axt.plot(c[0], c[1], "k.", ms=3)
        axs.plot(c[0], c[2], "k.", ms=3)
        first = False
    ax3.set_xlabel("x [mm]")
    ax3.set_ylabel("y [mm]")
    ax3.set_zlabel("z [mm]")
    equal_3d(ax3, [m[0] for m in mats] + ([path_mm] if path_mm is not None else []), pad=6.0)
    set_title(ax3, f"3D: natural compliance, F = {F:g} N")
    tidy_3d(ax3)
    axt.set_xlabel("x [mm]")
    axt.set_ylabel("y [mm]")
    axt.set_aspect("equal", adjustable="datalim")
    set_title(axt, f"top view (x-y), |F| = {F:g} N")
    axs.set_xlabel("x [mm]")
    axs.set_ylabel(Z_LABEL)
    axs.set_aspect("equal", adjustable="datalim")
    z_down(axs, "y")
    set_title(axs, f"side view (x-z), {len(mats)} points")
    h, lab = axt.get_legend_handles_labels()
    if lab:
        figure_legend(fig, h, lab)
    suptitle(fig, title)
    return fig
