"""`task: atlas`: forward statics with exact compliance over a pressure grid, across designs and loads.

    task: atlas
    name: atlas-demo
    robot: configs/robot.yaml        # optional; default configs/robot.yaml
    pressures:                       # the poses: one axis per group, p1_bar .. pG_bar
      p1_bar: {grid: [0, 2, 41]}
      p2_bar: {grid: [0, 2, 41]}
      p3_bar: {list: [0]}
    axes:                            # optional: any robot config key, and tip loads
      chambers.distance_m: {list: [0.0075, 0.00825, 0.009]}
      load.fx_n: {list: [0, 0.01]}
    chunk_size: 2000                 # poses per task

Every combination of `axes` (a "variant") is solved at every pose. A task is one variant and a
chunk of consecutive poses, solved in one loop of RobotModel.forward(compliance=True) warm-started
along the chunk (the last axis of `pressures` varies fastest, so neighbours are close) and
restarted cold at the chunk's first pose, so a row does not depend on which worker ran what.
Rows: the variant's values, `pose`, p1_bar.., tip x, y, z [m] and quaternion qw..qz, the bending
angle, the eigenvalues c1 >= c2 >= c3 [m/N] of the translational compliance C_ff (symmetric part)
with their unit axes e1x..e3z (base frame), and the solver's convergence.
"""
from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Literal

import numpy as np
from pandas.api.types import is_bool_dtype, is_numeric_dtype
from pydantic import Field

from .. import adapters
from ..spec import SweepModel, expand, parse_axes, set_dotted, validate
from . import Plan, Task, TaskOutput

__all__ = ["AtlasSpec", "load", "run", "figures", "summary", "LOAD_KEYS", "COLUMNS"]

UNIT = "poses"
LOAD_KEYS = {"load.fx_n": ("F", 0), "load.fy_n": ("F", 1), "load.fz_n": ("F", 2),
             "load.mx_nm": ("M", 0), "load.my_nm": ("M", 1), "load.mz_nm": ("M", 2)}
SOLVE_COLUMNS = (["x", "y", "z", "qw", "qx", "qy", "qz", "bending_angle_deg",
                  "c1_m_per_n", "c2_m_per_n", "c3_m_per_n"]
                 + [f"e{k}{a}" for k in (1, 2, 3) for a in "xyz"] + ["converged", "residual", "iterations"])
COLUMNS = SOLVE_COLUMNS  # plus the variant's columns, `pose` and p1_bar..pG_bar


class AtlasSpec(SweepModel):
    task: Literal["atlas"]
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$")
    description: str = ""
    seed: int = Field(0, ge=0, le=2**31 - 1)
    robot: str | None = None
    pressures: dict
    axes: dict = Field(default_factory=dict)
    chunk_size: int = Field(2000, ge=1, le=10**6)
    figures: bool = True


def _resolve(path: str | None, base_dir: Path) -> str | None:
    if path is None:
        return None
    p = Path(path)
    if not p.is_absolute() and not p.exists() and (base_dir / p).exists():
        p = base_dir / p
    return str(p)


def _variant_robot(base: dict, point: dict, source: str) -> tuple[dict, list, list]:
    d = copy.deepcopy(base)
    F, M = [0.0] * 3, [0.0] * 3
    for key, value in point.items():
        if key in LOAD_KEYS:
            which, i = LOAD_KEYS[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise adapters.InputError(f"{source}: axes.{key} = {value!r}: must be a number")
            (F if which == "F" else M)[i] = float(value)
        elif key.startswith("load."):
            raise adapters.InputError(f"{source}: axes.{key}: unknown load; allowed: {', '.join(LOAD_KEYS)}")
        else:
            set_dotted(d, key, value, f"{source}: axes.{key} = {value!r}")
    where = f"{source}: axes {', '.join(f'{k} = {v!r}' for k, v in point.items() if k not in LOAD_KEYS)}"
    cfg = adapters.robot_config(d, where if point else source)
    return cfg.to_dict(), F, M


def load(data: dict, source: str, base_dir: Path) -> Plan:
    spec = validate(AtlasSpec, data, source)
    robot_path = _resolve(spec.robot, base_dir)
    try:
        base = adapters.default_robot_dict(robot_path)
    except adapters.InputError as e:
        raise adapters.InputError(f"{source}: robot = {spec.robot!r}: {e}") from None
    p_axes = parse_axes(f"{source}: pressures", spec.pressures)
    v_axes = parse_axes(f"{source}: axes", spec.axes)
    n_groups = len(base["chambers"]["groups"])
    want = [f"p{k + 1}_bar" for k in range(n_groups)]
    names = [a.name for a in p_axes]
    for a in p_axes:
        if a.name not in want:
            raise adapters.InputError(f"{source}: pressures.{a.name}: unknown; this robot has {n_groups} groups: "
                                      f"{', '.join(want)}")
    missing = [w for w in want if w not in names]
    if missing:
        raise adapters.InputError(f"{source}: pressures.{missing[0]}: missing; give an axis for each of {', '.join(want)}")
    poses = expand(p_axes, spec.seed)
    P = np.array([[pt[w] for w in want] for pt in poses], dtype=float)
    if not np.all(np.isfinite(P)):
        raise adapters.InputError(f"{source}: pressures: values must be finite numbers")
    variants = expand(v_axes, spec.seed)
    robots = []
    for vi, point in enumerate(variants):
        rd, F, M = _variant_robot(base, point, source)
        pmax = float(rd["robot"]["pressure_max_bar"])
        bad = (P < 0) | (P > pmax + 1e-12)
        if bad.any():
            r, c = np.argwhere(bad)[0]
            raise adapters.InputError(f"{source}: pressures.{want[c]} = {P[r, c]:g}: allowed 0 to {pmax:g} bar")
        robots.append((rd, F, M))
    cs = spec.chunk_size
    tasks = []
    for vi, (point, (rd, F, M)) in enumerate(zip(variants, robots)):
        for ci, lo in enumerate(range(0, len(P), cs)):
            chunk = P[lo:lo + cs]
            tasks.append(Task(id=f"v{vi:04d}-c{ci:05d}", kind="atlas", params=dict(point),
                              payload={"robot": rd, "force": F, "moment": M, "pose0": lo,
                                       "pressures": chunk, "columns": want},
                              items=len(chunk)))
    return Plan(kind="atlas", name=spec.name, unit=UNIT, spec=spec.model_dump(), tasks=tasks,
                fingerprint_inputs={"robots": [r[0] for r in robots], "pressures_sha": _sha(P)},
                figures=figures if spec.figures else None, summary=summary)


def _sha(a: np.ndarray) -> str:
    import hashlib

    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


# ------------------------------------------------------------------------------------- the worker
_MODELS: dict[str, object] = {}


def _model(robot: dict):
    """One RobotModel per design per worker process (building one costs milliseconds)."""
    key = json.dumps(robot, sort_keys=True)
    m = _MODELS.get(key)
    if m is None:
        if len(_MODELS) > 64:
            _MODELS.clear()
        m = _MODELS[key] = adapters.robot_model(adapters.robot_config(robot, "atlas variant"))
    return m


def solve_chunk(model, P: np.ndarray, F, M) -> np.ndarray:
    """(len(P), len(SOLVE_COLUMNS)) float array: the solves of one chunk, warm along it."""
    out = np.full((len(P), len(SOLVE_COLUMNS)), np.nan)
    model.reset()
    F = np.asarray(F, float)
    M = np.asarray(M, float)
    for i, p in enumerate(P):
        r = model.forward(p, F, M, compliance=True)
        out[i, 0:3] = r.tip
        out[i, 3:7] = adapters.rot_to_quat(r.rotation)
        out[i, 7] = r.bending_angle_deg
        if r.compliance is not None:
            Cff = 0.5 * (r.compliance[:3, :3] + r.compliance[:3, :3].T)
            w, V = np.linalg.eigh(Cff)
            order = np.argsort(w)[::-1]
            out[i, 8:11] = w[order]
            out[i, 11:20] = V[:, order].T.reshape(9)  # e1 (x, y, z), e2, e3
        out[i, 20] = 1.0 if r.converged else 0.0
        out[i, 21] = r.residual
        out[i, 22] = r.iterations
    return out


def run(task: Task) -> TaskOutput:
    import pandas as pd

    pl = task.payload
    model = _model(pl["robot"])
    P = np.asarray(pl["pressures"], float)
    vals = solve_chunk(model, P, pl["force"], pl["moment"])
    df = pd.DataFrame(vals, columns=SOLVE_COLUMNS)
    df["converged"] = df["converged"].astype(bool)
    df["iterations"] = df["iterations"].astype("int64")
    head = pd.DataFrame(P, columns=pl["columns"])
    head.insert(0, "pose", np.arange(pl["pose0"], pl["pose0"] + len(P), dtype="int64"))
    for k, v in reversed(list(task.params.items())):
        head.insert(0, k, v)
    return TaskOutput(rows=pd.concat([head, df], axis=1))


# ---------------------------------------------------------------------------------------- results
def summary(df, plan: Plan) -> dict:
    var_cols = [k for k in plan.spec.get("axes", {})]
    out = {"poses": int(len(df)), "converged_fraction": float(df["converged"].mean()) if len(df) else None}
    k = 1.0 / df["c1_m_per_n"]
    out["softest_stiffness_n_per_m"] = {"min": float(np.nanmin(k)), "max": float(np.nanmax(k))} if len(df) else None
    if var_cols:
        g = df.assign(k=k).groupby(var_cols, sort=True)["k"]
        out["variants"] = [dict(zip(var_cols, idx if isinstance(idx, tuple) else (idx,)),
                                k_min_n_per_m=float(s.min()), k_max_n_per_m=float(s.max()))
                           for idx, s in g]
    return adapters.plain(out)


def figures(df, out_dir: Path, plan: Plan) -> list[str]:
    """Workspace slices coloured by c1, ellipsoids on a sub-grid, stiffness range vs design (house style,
    softcli.report.style: journal width, Okabe-Ito, PNG at 300 dpi)."""
    from ...figstyle import save_all

    return save_all(build_figures(df, plan), out_dir)


def _styled(build):
    """`build` under the house style, matplotlib imported only when drawn (softcli.figstyle.styled)."""
    from ...figstyle import styled

    return styled(build)


@_styled
def build_figures(df, plan: Plan) -> list:
    """[(file name, Figure)] of figures(): nothing is written."""
    var_cols = list(plan.spec.get("axes", {}))
    first = df
    title = ""
    if var_cols:
        key = df[var_cols].iloc[0]
        first = df[(df[var_cols] == key.values).all(axis=1)]
        title = " (" + ", ".join(f"{k} = {v:g}" if isinstance(v, float) else f"{k} = {v}" for k, v in key.items()) + ")"
    first = first[first["converged"]]
    out = []
    if len(first):
        out.append(("atlas-slices.png", _slices(first, title)))
        out.append(("atlas-ellipsoids.png", _ellipses(first, title)))
    design = [c for c in var_cols if c not in LOAD_KEYS and is_numeric_dtype(df[c]) and not is_bool_dtype(df[c])]
    for c in design:
        out.append((f"atlas-stiffness-vs-{c.replace('.', '-')}.png", _stiffness_range(df, c, var_cols)))
    return out


def _slab(df, col, width_frac=0.08):
    v = df[col].to_numpy()
    span = max(np.ptp(v), 1e-9)
    if col == "y":
        centre = 0.0
    else:
        centre = float(np.median(v))
    keep = np.abs(v - centre) <= width_frac * span / 2 + 1e-12
    return df[keep], centre


def _slices(df, title):
    from matplotlib.colors import LogNorm

    from ...report.style import DOUBLE, TITLE_PT, Z_LABEL, fit_text, new_figure, set_title, z_down

    fig = new_figure(DOUBLE, 3.4)
    axs = [fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)]
    c = df["c1_m_per_n"].to_numpy()
    norm = LogNorm(vmin=np.nanmin(c), vmax=np.nanmax(c)) if np.nanmin(c) > 0 else None
    s1, _ = _slab(df, "y")
    if len(s1) < 10:
        s1 = df
    sc = axs[0].scatter(s1["x"] * 1e3, s1["z"] * 1e3, c=s1["c1_m_per_n"], s=5, cmap="viridis", norm=norm,
                        linewidths=0)
    axs[0].set(xlabel="x [mm]", ylabel=Z_LABEL)
    set_title(axs[0], "slice near y = 0")
    z_down(axs[0], "y")
    s2, zc = _slab(df, "z")
    axs[1].scatter(s2["x"] * 1e3, s2["y"] * 1e3, c=s2["c1_m_per_n"], s=5, cmap="viridis", norm=norm, linewidths=0)
    axs[1].set(xlabel="x [mm]", ylabel="y [mm]")
    set_title(axs[1], f"slice near z = {zc * 1e3:.0f} mm")
    for ax in axs:
        ax.set_aspect("equal", adjustable="datalim")
    cb = fig.colorbar(sc, ax=axs, shrink=0.9)
    cb.set_label("largest compliance eigenvalue c1 [m/N]")
    fig.suptitle(fit_text("Workspace, coloured by the softest direction's compliance" + title, 0.8 * DOUBLE, TITLE_PT))
    return fig


def _ellipses(df, title, n_side=6):
    """Shadows on the x-z plane of the compliance ellipsoids x^T C_ff^-1 x = 1 on a sub-grid."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Ellipse

    from ...report.style import OKABE_ITO, SINGLE, Z_LABEL, fit_text, new_figure, panel_width, z_down

    s, _ = _slab(df, "y")
    if len(s) < 10:
        s = df
    fig = new_figure(SINGLE, 3.9)
    ax = fig.add_subplot(1, 1, 1)
    ax.scatter(s["x"] * 1e3, s["z"] * 1e3, s=2, color="0.75", linewidths=0)
    x, z = s["x"].to_numpy(), s["z"].to_numpy()
    bx = np.linspace(x.min(), x.max() + 1e-12, n_side + 1)
    bz = np.linspace(z.min(), z.max() + 1e-12, n_side + 1)
    picks = []
    for i in range(n_side):
        for j in range(n_side):
            m = np.flatnonzero((x >= bx[i]) & (x < bx[i + 1]) & (z >= bz[j]) & (z < bz[j + 1]))
            if m.size:
                picks.append(m[m.size // 2])
    rows = s.iloc[picks]
    cmax = float(rows["c1_m_per_n"].max())
    cell = min(np.ptp(x), np.ptp(z)) / n_side * 1e3 if len(rows) > 1 else 10.0
    cell = cell if cell > 0 else 10.0
    scale = 0.45 * cell / math.sqrt(cmax)  # mm per sqrt(m/N)
    colour = OKABE_ITO["vermillion"]
    for _, r in rows.iterrows():
        w = r[["c1_m_per_n", "c2_m_per_n", "c3_m_per_n"]].to_numpy(float)
        V = np.array([[r[f"e{k}{a}"] for a in "xyz"] for k in (1, 2, 3)]).T
        C = (V * w) @ V.T
        C2 = C[np.ix_([0, 2], [0, 2])]  # the ellipsoid's shadow on x-z is its 2x2 sub-block
        lam, U = np.linalg.eigh(C2)
        lam = np.clip(lam, 0, None)
        ang = math.degrees(math.atan2(U[1, 1], U[0, 1]))
        e = Ellipse((r["x"] * 1e3, r["z"] * 1e3), 2 * scale * math.sqrt(lam[1]), 2 * scale * math.sqrt(lam[0]),
                    angle=ang, fill=False, color=colour, lw=1.0)
        ax.add_patch(e)
    ax.set(xlabel="x [mm]", ylabel=Z_LABEL)
    head = f"Compliance ellipsoids (x-z shadow)\nsemi-axis ∝ √c: {scale:.1f} mm per √(m/N)"
    ax.set_title(head + ("\n" + fit_text(title.strip()[1:-1], 0.7 * panel_width(ax)) if title else ""))
    ax.set_aspect("equal", adjustable="datalim")
    ax.update_datalim(np.c_[x, z] * 1e3)
    ax.autoscale_view()
    z_down(ax, "y")
    handles = [Line2D([], [], ls="none", marker="o", ms=3, color="0.75", label="poses (slice near y = 0)"),
               Line2D([], [], color=colour, lw=1.0, label="compliance ellipsoid (shadow)")]
    fig.legend(handles=handles, loc="outside lower center", ncol=1)
    return fig


def _stiffness_range(df, col, var_cols):
    from ...report.style import DOUBLE, figure_legend, new_figure, quantity_label, run_style, set_title

    d = df[df["converged"]].assign(k=1.0 / df["c1_m_per_n"])
    others = [c for c in var_cols if c != col]
    fig = new_figure(DOUBLE, 3.0)
    ax = fig.add_subplot(1, 1, 1)
    groups = d.groupby(others, sort=True) if others else [((), d)]
    for i, (key, g) in enumerate(groups):
        st = run_style(i)
        s = g.groupby(col)["k"].agg(["min", "median", "max"]).sort_index()
        label = ", ".join(f"{k} = {v}" for k, v in zip(others, key if isinstance(key, tuple) else (key,))) or None
        ax.fill_between(s.index, s["min"], s["max"], alpha=0.15, color=st["color"], lw=0)
        ax.plot(s.index, s["median"], color=st["color"], ls=st["ls"], marker=st["marker"],
                label=(label + " (median)") if label else "median")
        ax.plot(s.index, s["min"], color=st["color"], ls=":", lw=0.7)
        ax.plot(s.index, s["max"], color=st["color"], ls=":", lw=0.7)
    ax.set_yscale("log")
    ax.set(xlabel=quantity_label(col), ylabel="1 / c1 [N/m] (softest direction)")
    set_title(ax, "Stiffness range over the workspace (band and dotted: min to max)")
    h, lab = ax.get_legend_handles_labels()
    figure_legend(fig, h, lab)
    return fig
