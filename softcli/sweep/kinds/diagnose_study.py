"""`task: diagnose-study`: which effects can the data tell apart, and down to what size?

    task: diagnose-study
    name: diagnose-study
    seed: 0
    datasets: 200                  # per point of `axes`
    effects:                       # the hidden vocabulary: magnitude range of each (see MAGNITUDE)
      tip_mass: {magnitude: [0.2, 6.0]}
      sensor_offset: {magnitude: [0.1, 3.0]}
    scale: log                     # magnitudes drawn log-uniformly (or linear)
    per_dataset: [1, 2]            # how many effects are hidden at once (drawn uniformly)
    none_fraction: 0.1             # datasets with nothing hidden (false alarms)
    axes:
      noise_mm: {list: [0.3]}      # tracker noise [mm RMS per axis]
    data: {bending_step_bar: 0.25, tracking_points: 20, dwell_s: 0.3, average_samples: 5,
           table: points}

A dataset is what a user would record: a bending sweep (calibration) and circle and square
tracking runs on the simulated rig with the drawn effects hidden in it, at the noise of the axis
point; its steady-state points (table: points) or every sample (table: log; slower, but the
time effects can then be found) are given to `softcli diagnose`. Dataset i hides the same
effects at every point of `axes`, so detection against noise is paired. (Datasets under known
tip loads are not offered yet: the tracking protocol has no load.)

Rows (one per dataset): the axis values, `dataset`, `hidden` and `named` (comma-separated),
`hidden_<effect>` (magnitude, NaN if not hidden), `named_<effect>`, `fitted_<effect>` (the named
effect's magnitude) and `error_<effect>` (its relative error when it was hidden), the verdict
and the RMSEs. The summary holds the confusion matrix, detection thresholds and confused pairs.
"""
from __future__ import annotations

import math
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import Field, field_validator

from .. import adapters
from ..spec import SweepModel, expand, parse_axes, validate
from . import Plan, Task, TaskOutput

__all__ = ["DiagnoseStudy", "MAGNITUDE", "load", "run", "confusion", "thresholds", "figures", "summary"]

UNIT = "datasets"
NONE = "none"


class _Magnitudes(Mapping):
    """effect -> (unit of the magnitude, magnitude -> parameters, parameters -> magnitude), read from
    each effect's own declaration (softcli.effects' `magnitude`) at call time, a plugin's included."""

    @staticmethod
    def _effects():
        from ...effects import EFFECTS  # the effect registry (its magnitudes are declarations, not data here)

        return EFFECTS

    def __getitem__(self, name):
        m = getattr(self._effects()[name], "magnitude", None)
        if m is None:
            raise KeyError(name)
        return (m.unit, m.draw, m.size)

    def __iter__(self):
        return iter([n for n, e in self._effects().items() if getattr(e, "magnitude", None) is not None])

    def __len__(self):
        return len(list(iter(self)))


MAGNITUDE = _Magnitudes()


class EffectRange(SweepModel):
    magnitude: list[float] = Field(min_length=2, max_length=2)

    @field_validator("magnitude")
    @classmethod
    def _ordered(cls, v):
        if not (0 < v[0] <= v[1]) or not all(math.isfinite(x) for x in v):
            raise ValueError("must be [low, high] with 0 < low <= high")
        return v


class Data(SweepModel):
    bending_step_bar: float = Field(0.25, gt=0, le=2)
    tracking_points: int = Field(20, ge=4, le=400)
    dwell_s: float = Field(0.3, gt=0, le=30)
    average_samples: int = Field(5, ge=1, le=100)
    table: Literal["points", "log"] = "points"


class DiagnoseStudy(SweepModel):
    task: Literal["diagnose-study"]
    name: str = Field(pattern=r"^[A-Za-z0-9_.-]+$")
    description: str = ""
    seed: int = Field(0, ge=0, le=2**31 - 1)
    datasets: int = Field(ge=1, le=10**6)
    effects: dict[str, EffectRange]
    scale: Literal["log", "linear"] = "log"
    per_dataset: list[int] = Field(default_factory=lambda: [1], min_length=1)
    none_fraction: float = Field(0.1, ge=0, le=1)
    axes: dict = Field(default_factory=lambda: {"noise_mm": {"list": [0.3]}})
    data: Data = Field(default_factory=Data)
    robot: str | None = None
    figures: bool = True

    @field_validator("per_dataset")
    @classmethod
    def _counts(cls, v):
        for n in v:
            if n not in (1, 2, 3):
                raise ValueError(f"{n} effects at once: allowed 1, 2 or 3")
        return v


AXIS_KEYS = ("noise_mm",)


def _draw(spec: DiagnoseStudy, i: int) -> dict:
    """The hidden effects of dataset i: {name: parameters} (and their magnitudes)."""
    rng = np.random.default_rng([spec.seed, i])
    names = sorted(spec.effects)
    if rng.random() < spec.none_fraction:
        return {}
    k = int(rng.choice(spec.per_dataset))
    k = min(k, len(names))
    chosen = [names[j] for j in rng.choice(len(names), size=k, replace=False)]
    out = {}
    for name in sorted(chosen):
        lo, hi = spec.effects[name].magnitude
        u = rng.random()
        m = math.exp(math.log(lo) + u * (math.log(hi) - math.log(lo))) if spec.scale == "log" else lo + u * (hi - lo)
        out[name] = {"magnitude": m, "parameters": MAGNITUDE[name][1](m, rng)}
    return out


def _experiments(data: Data, effects: dict, noise_mm: float, seed: int) -> list[dict]:
    rig = {"effects": {k: v["parameters"] for k, v in effects.items()}, "tracker": {"noise_mm": noise_mm}}
    cal = {"kind": "calibration", "name": "bending", "pressure_start_bar": 0.0, "pressure_stop_bar": 2.0,
           "pressure_step_bar": data.bending_step_bar, "dwell_s": max(data.dwell_s, 0.3),
           "average_samples": data.average_samples, "seed": seed, "rig": rig}
    n = data.tracking_points
    trk = {"kind": "tracking", "name": "tracking", "dwell_s": data.dwell_s, "average_samples": data.average_samples,
           "seed": seed + 1, "rig": rig,
           "paths": [{"name": "circle", "shape": "circle", "radius_m": 0.03, "z_m": 0.12, "n": n},
                     {"name": "square", "shape": "square", "half_side_m": 0.03, "z_m": 0.12, "n": n}]}
    return [cal, trk]


def load(data: dict, source: str, base_dir: Path) -> Plan:
    spec = validate(DiagnoseStudy, data, source)
    known = set(adapters.effect_names())
    for name in spec.effects:
        if name not in known or name not in MAGNITUDE:
            allowed = sorted(known & set(MAGNITUDE))
            raise adapters.InputError(f"{source}: effects.{name}: unknown effect; allowed {', '.join(allowed)}")
    axes = parse_axes(f"{source}: axes", spec.axes)
    for a in axes:
        if a.name not in AXIS_KEYS:
            raise adapters.InputError(f"{source}: axes.{a.name}: cannot be swept; allowed {', '.join(AXIS_KEYS)}")
    points = expand(axes, spec.seed)
    for pt in points:
        v = pt.get("noise_mm", 0.3)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (0 <= v <= 20):
            raise adapters.InputError(f"{source}: axes.noise_mm = {v!r}: allowed 0 to 20 mm")
    robot = None
    if spec.robot:
        p = Path(spec.robot)
        p = base_dir / p if not p.is_absolute() and not p.exists() and (base_dir / p).exists() else p
        try:
            robot = adapters.default_robot_dict(str(p))
        except adapters.InputError as e:
            raise adapters.InputError(f"{source}: robot = {spec.robot!r}: {e}") from None
    tasks = []
    draws = [_draw(spec, i) for i in range(spec.datasets)]
    for i, hidden in enumerate(draws):  # every hidden set must be one the simulated rig accepts
        for e in _experiments(spec.data, hidden, 0.3, spec.seed):
            adapters.check_experiment(e, f"{source}: dataset {i} (hidden {', '.join(hidden) or 'none'})")
    for pi, pt in enumerate(points):
        noise = float(pt.get("noise_mm", 0.3))
        for i, hidden in enumerate(draws):
            seed = (spec.seed * 1_000_003 + i * 7919 + pi * 104729) % (2**31 - 2)
            tasks.append(Task(id=f"a{pi:03d}-d{i:05d}", kind="diagnose-study", params={**pt, "dataset": i},
                              payload={"hidden": hidden, "experiments": _experiments(spec.data, hidden, noise, seed),
                                       "table": spec.data.table, "vocabulary": sorted(spec.effects), "robot": robot}))
    return Plan(kind="diagnose-study", name=spec.name, unit=UNIT, spec=spec.model_dump(), tasks=tasks,
                fingerprint_inputs={"robot": robot, "vocabulary": sorted(known)},
                figures=figures if spec.figures else None, summary=summary)


# ------------------------------------------------------------------------------------- the worker
def run(task: Task) -> TaskOutput:
    import pandas as pd

    pl = task.payload
    with tempfile.TemporaryDirectory(prefix="softcli-study-") as tmp:
        robot_path = adapters.write_robot(pl["robot"], tmp)
        frames = []
        for e in pl["experiments"]:
            res = adapters.run_experiment(e, out=str(Path(tmp) / "out"), seed=None, report=False,
                                          robot_path=robot_path)
            if res["status"] != "complete":
                raise RuntimeError(f"data run {e['name']} ended {res['status']}")
            frames.append(pd.read_csv(Path(res["run_dir"]) / f"{pl['table']}.csv"))
        table = pd.concat(frames, ignore_index=True)
        result = adapters.diagnose(table, robot_path)
    hidden = pl["hidden"]
    named = {e["name"]: e["parameters"] for e in result.get("effects", [])}
    row = dict(task.params)
    row.update({"n_hidden": len(hidden), "hidden": ",".join(sorted(hidden)), "named": ",".join(named),
                "verdict": result["verdict"]})
    for k in ("rmse_before_mm", "rmse_after_mm", "heldout_rmse_before_mm", "heldout_rmse_after_mm", "noise_floor_mm"):
        v = result.get(k)
        row[k] = float(v) if v is not None else math.nan
    amb = set()
    for a in result.get("ambiguous", []) or []:
        names = a.get("effects", []) if isinstance(a, dict) else a if isinstance(a, (list, tuple)) else [a]
        amb.update(n for n in names if isinstance(n, str))
    row["ambiguous"] = ",".join(sorted(amb))
    for name in pl["vocabulary"]:
        true_m = hidden.get(name, {}).get("magnitude", math.nan)
        fit_m = math.nan
        if name in named:
            try:
                fit_m = float(MAGNITUDE[name][2](named[name]))
            except (KeyError, TypeError):
                pass
        row[f"hidden_{name}"] = float(true_m)
        row[f"named_{name}"] = name in named
        row[f"fitted_{name}"] = fit_m
        row[f"error_{name}"] = abs(fit_m - true_m) / true_m if (name in hidden and name in named) else math.nan
    return TaskOutput(rows=pd.DataFrame([row]))


# ---------------------------------------------------------------------------------------- results
def _split(s) -> list[str]:
    return [x for x in str(s).split(",") if x] if isinstance(s, str) else []


def confusion(df, vocabulary: list[str]):
    """Rows: hidden effect (and none); columns: named effect (and none); entries: the fraction of
    datasets hiding the row's effect in which the column's was named. An effect named that was
    also hidden in the same dataset is not a confusion of another row's effect."""
    import pandas as pd

    labels = list(vocabulary) + [NONE]
    M = pd.DataFrame(0.0, index=labels, columns=labels)
    count = pd.Series(0, index=labels)
    for _, r in df.iterrows():
        hid, nam = _split(r["hidden"]), _split(r["named"])
        for h in hid or [NONE]:
            count[h] += 1
            others = [n for n in nam if n == h or n not in hid]
            for n in others:
                M.loc[h, n] += 1
            if h != NONE and h not in nam:
                if not [n for n in nam if n not in hid]:
                    M.loc[h, NONE] += 1
            if h == NONE and not nam:
                M.loc[NONE, NONE] += 1
    frac = M.div(count.replace(0, np.nan), axis=0)
    return frac, count


def _logistic_threshold(m, y, level):
    """Magnitude (log scale) at which a logistic fit of detection reaches `level`, or None."""
    from scipy.optimize import minimize

    x = np.log(np.asarray(m, float))
    y = np.asarray(y, float)
    if len(x) < 4 or y.min() == y.max():
        return None
    xm, xs = x.mean(), x.std() or 1.0
    z = (x - xm) / xs

    def nll(t):  # negative log-likelihood (a whisper of ridge keeps a separable set finite)
        a, b = t
        s = a + b * z
        p = 0.5 * (1 + np.tanh(0.5 * s))
        r = p - y
        val = float(np.sum(np.logaddexp(0, s) - y * s) + 1e-3 * (a * a + b * b))
        return val, np.array([r.sum() + 2e-3 * a, (r * z).sum() + 2e-3 * b])

    a, b = minimize(nll, [0.0, 1.0], jac=True, method="BFGS").x
    if b <= 0:
        return None
    zt = (math.log(level / (1 - level)) - a) / b
    return float(math.exp(xm + zt * xs))


def thresholds(df, vocabulary, level=0.5) -> dict:
    """Per effect and noise level: the magnitude detected in `level` of the datasets (logistic fit),
    with the observed range; "below range" when all were detected, "above range" when none."""
    out = {}
    noise_levels = sorted(df["noise_mm"].unique()) if "noise_mm" in df else [None]
    for name in vocabulary:
        col = f"hidden_{name}"
        per = {}
        for nz in noise_levels:
            d = df if nz is None else df[df["noise_mm"] == nz]
            d = d[d[col].notna()]
            if not len(d):
                continue
            y = d[f"named_{name}"].astype(float).to_numpy()
            m = d[col].to_numpy()
            thr = _logistic_threshold(m, y, level)
            rate = float(y.mean())
            if thr is None:
                thr = "below range" if rate == 1.0 else "above range" if rate == 0.0 else None
            elif thr < m.min():
                thr = f"below range (< {m.min():.3g})"
            elif thr > m.max():
                thr = f"above range (> {m.max():.3g})"
            per[str(nz)] = {"n": int(len(d)), "detected": rate, "threshold": thr,
                            "unit": MAGNITUDE[name][0], "range": [float(m.min()), float(m.max())],
                            "median_relative_error": (float(np.nanmedian(d[f"error_{name}"]))
                                                      if d[f"error_{name}"].notna().any() else None)}
        out[name] = per
    return out


def summary(df, plan: Plan) -> dict:
    vocab = sorted(plan.spec["effects"])
    frac, count = confusion(df, vocab)
    pairs = []
    for h in vocab:
        for n in vocab:
            if h != n and count[h] and frac.loc[h, n] >= 0.1:
                pairs.append({"hidden": h, "named": n, "fraction": round(float(frac.loc[h, n]), 3)})
    pairs.sort(key=lambda p: -p["fraction"])
    none_rows = df[df["n_hidden"] == 0]
    return adapters.plain({
        "datasets": int(len(df)),
        "counts": {k: int(v) for k, v in count.items()},
        "confusion": {h: {n: (None if math.isnan(v) else round(float(v), 3)) for n, v in frac.loc[h].items()}
                      for h in frac.index},
        "confused_pairs": pairs,
        "false_alarm_rate": float((none_rows["named"].fillna("") != "").mean()) if len(none_rows) else None,
        "thresholds_50": thresholds(df, vocab, 0.5),
    })


def _styled(build):
    """`build` under the house style, matplotlib imported only when drawn (softcli.figstyle.styled)."""
    from ...figstyle import styled

    return styled(build)


def _save_all(built, out_dir: Path) -> list[str]:
    from ...figstyle import save_all

    return save_all(built, out_dir)


def figures(df, out_dir: Path, plan: Plan) -> list[str]:
    """diagnose-confusion.png and diagnose-detection.png in the house style (softcli.report.style)."""
    return _save_all(build_figures(df, plan), out_dir)


@_styled
def build_figures(df, plan: Plan) -> list:
    """[(file name, Figure)] of figures(): nothing is written."""
    from matplotlib.ticker import NullFormatter

    from ...report.style import (DOUBLE, SINGLE, fit_text, figure_legend, new_figure, panel_width, run_style,
                                 set_title, suptitle)

    vocab = sorted(plan.spec["effects"])
    frac, count = confusion(df, vocab)
    out = []
    nc, nr = len(frac.columns), len(frac.index)
    fig = new_figure(DOUBLE if nc > 4 else SINGLE, 1.9 + 0.3 * nr)
    ax = fig.add_subplot(1, 1, 1)
    im = ax.imshow(frac.to_numpy(float), vmin=0, vmax=1, cmap="Blues", aspect="auto")  # cells fill the width
    ax.set_xticks(range(nc), frac.columns, rotation=90)  # upright boxes: neighbours never touch
    ax.set_yticks(range(nr), [f"{h} ({count[h]})" for h in frac.index])
    ax.grid(False)
    for i in range(frac.shape[0]):
        for j in range(frac.shape[1]):
            v = frac.iat[i, j]
            if np.isfinite(v) and v > 0:
                ax.text(j, i, f"{v:.2f}", ha="center", va="center", color="white" if v > 0.6 else "black")
    ax.set(xlabel="named by diagnose", ylabel="hidden in the data (datasets)")
    noise = ", ".join(f"{v:g}" for v in sorted(df["noise_mm"].unique())) if "noise_mm" in df else "?"
    set_title(ax, f"Confusion: {len(df)} datasets, noise {noise} mm")
    fig.colorbar(im, ax=ax, shrink=0.8, label=fit_text("fraction of the row's datasets", 1.2))
    out.append(("diagnose-confusion.png", fig))

    n = len(vocab)
    cols = min(3, n)
    rows = (n + cols - 1) // cols
    fig = new_figure(DOUBLE if cols > 1 else SINGLE, 0.9 + 1.9 * rows)
    levels = sorted(df["noise_mm"].unique()) if "noise_mm" in df else [None]
    axs = [fig.add_subplot(rows, cols, k + 1) for k in range(n)]
    for ax, name in zip(axs, vocab):
        col = f"hidden_{name}"
        lo, hi = plan.spec["effects"][name]["magnitude"]
        edges = np.geomspace(lo, hi * 1.0001, 6) if plan.spec.get("scale") == "log" else np.linspace(lo, hi * 1.0001, 6)
        for k, nz in enumerate(levels):
            st = run_style(k)
            d = df if nz is None else df[df["noise_mm"] == nz]
            d = d[d[col].notna()]
            if not len(d):
                continue
            y = d[f"named_{name}"].astype(float)
            ax.plot(d[col], y + (k - len(levels) / 2) * 0.02, ls="none", marker=st["marker"], ms=2.5, alpha=0.4,
                    color=st["color"])
            idx = np.digitize(d[col], edges) - 1
            centres, rates = [], []
            for b in range(len(edges) - 1):
                sel = idx == b
                if sel.any():
                    centres.append(math.sqrt(edges[b] * edges[b + 1]) if plan.spec.get("scale") == "log"
                                   else 0.5 * (edges[b] + edges[b + 1]))
                    rates.append(float(y[sel].mean()))
            ax.plot(centres, rates, color=st["color"], ls=st["ls"], marker=st["marker"], ms=3.5,
                    label=f"noise {nz:g} mm (binned rate)" if nz is not None else "binned rate")
        if plan.spec.get("scale") == "log":
            ax.set_xscale("log")
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.set_xlim(lo / 1.15, hi * 1.15)
        else:
            ax.set_xlim(lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))
        ax.set_ylim(-0.08, 1.08)
        set_title(ax, name)
        ax.set_xlabel(fit_text(f"hidden magnitude [{MAGNITUDE[name][0]}]", 0.8 * panel_width(ax)))
        ax.set_ylabel("detected (named)")
    h, lab = axs[0].get_legend_handles_labels()
    figure_legend(fig, h, lab)
    suptitle(fig, "Detection against magnitude (lines: binned rate; dots: datasets)")
    out.append(("diagnose-detection.png", fig))
    return out
