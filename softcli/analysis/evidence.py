"""Summary evidence: fit model effects to reported numbers (slopes, RMSEs), not to samples.

A paper reports numbers, not logs: a compliance slope at a pose and an axis, the RMSE of a tracking
run its own model's IK drove. This module takes such numbers (an evidence file, see
softcli.analysis.evidence_schema and data/thesis/measurements.yaml), predicts each by simulating
its experiment at steady state on a candidate robot (softcli.analysis.evidence_sim: the
commanding model's IK and controller, the candidate's statics), and identifies effects of the
robot config's vocabulary by least squares on log(predicted / measured).

    entries = load_evidence("data/thesis/measurements.yaml")
    fit_set = select(entries, groups={"table6-config1", "tracking-circle"})
    held = select(entries, groups={"table6-config2", "table5", "tracking-validation", "holding-k0"})
    result = fit(fit_set, held, effects=["modulus_offset", "tip_mass"])
    print(result.table())

The result names the effects with their parameters and 1-sigma uncertainties (from the Jacobian at
the solution, scaled by the residual variance), the gap before and after (per number, and as the
geometric-mean factor over the rows with a steady state; rows without one are counted apart,
gap_parts), predicted against measured for every held-out number, and what stays unexplained:
numbers whose ratio is outside x/÷ UNEXPLAINED_FACTOR after the fit.

diagnose_evidence fits several candidate sets and chooses one by a stated rule (choose_candidate:
paired-bootstrap ties on the common held-out rows go to the fewest parameters), and predicts every
entry with `unknowns` (contradicted or unstated conditions, evidence_schema.readings) under every
reading, saying which reading each inconsistency's rows support.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from ..config import EFFECT_PARAMETERS, load_robot_config, robot_config_from_dict
from ..errors import InputError, SoftcliError
from ..serialize import plain
from .evidence_schema import CONTEXT, FITTABLE, KINDS, UNITS, load_evidence, parse_evidence, select
from .evidence_sim import Simulator, commanding_config

__all__ = ["CONTEXT", "FITTABLE", "KINDS", "UNITS", "UNEXPLAINED_FACTOR", "DEFAULT_FIT_GROUPS",
           "DEFAULT_HELDOUT_GROUPS", "DEFAULT_CANDIDATES", "FitResult", "Simulator", "commanding_config",
           "diagnose_evidence", "effect_specs", "fit", "is_evidence_file", "load_evidence", "parse_evidence",
           "predict", "select", "text_report"]

UNEXPLAINED_FACTOR = 1.3
FAILED_RESIDUAL = 3.0  # log-ratio given to a number the candidate cannot produce (a loop that runs away)

_SIMULATORS: dict[str, Simulator] = {}


def predict(entry, robot_config, nominal_config=None) -> float:
    """The entry's number (in its unit) on the candidate robot `robot_config` (dict or RobotConfig),
    its experiment commanded by `nominal_config` (None: configs/robot.yaml, the thesis model) with
    the entry's E(p) law. NaN when the experiment has no steady state on that robot."""
    import json

    nominal = (load_robot_config(None) if nominal_config is None else
               nominal_config if hasattr(nominal_config, "to_dict") else robot_config_from_dict(nominal_config))
    key = json.dumps(nominal.to_dict(), sort_keys=True, default=float)
    sim = _SIMULATORS.get(key)
    if sim is None:
        sim = _SIMULATORS[key] = Simulator(nominal)
    return sim.predict(entry, robot_config)


# ----------------------------------------------------------------------------- effect parameters
@dataclass(frozen=True)
class _Spec:
    """How one effect's parameters map to the fitted vector (bounds, typical size)."""

    name: str
    labels: tuple
    lower: tuple
    upper: tuple
    scale: tuple
    to_params: object
    from_params: object
    neutral: tuple
    step: tuple = ()
    starts: tuple = ()


def effect_specs(names) -> list[_Spec]:
    """Fitted-vector descriptions of the named effects, from the effect registry (softcli.effects):
    its labels, bounds, typical sizes, finite-difference steps and neutral point. Refuses names the
    registry does not know and effects that cannot change a steady state (time filters)."""
    from .. import effects as fx

    out = []
    for name in names:
        if name not in fx.EFFECTS:
            raise InputError(f"effects: {name!r} is not an effect the robot config accepts; allowed "
                             f"{', '.join(EFFECT_PARAMETERS)}")
        s = fx.EFFECTS[name]
        if s.kind == "time":
            raise InputError(f"effects: {name!r} is a time filter; summary evidence is steady state and cannot "
                             f"see it (allowed: {', '.join(n for n in fx.NAMES if fx.EFFECTS[n].kind != 'time')})")
        out.append(_Spec(name, tuple(s.labels), tuple(s.lower), tuple(s.upper), tuple(s.scale),
                         (lambda x, s=s: s.parameters_of(x, exact=True)), (lambda p, s=s: s.vector(p)),
                         tuple(s.neutral()), tuple(s.step), tuple(tuple(v) for v in s.starts)))
    return out


# ----------------------------------------------------------------------------- the fit
@dataclass
class FitResult:
    """What the evidence says the model misses. Ratios are predicted / measured."""

    effects: list                  # [{"name", "parameters", "uncertainty"}]
    rows: list                     # one per number: id, kind, role, unit, measured, before, after, ratios
    gap_before: dict               # {"fit": factor, "heldout": factor}: exp(rms log-ratio)
    gap_after: dict
    unexplained: list              # rows (fit or held out) with ratio_after outside x/÷ UNEXPLAINED_FACTOR
    config: dict                   # the identified robot config (base + fitted effects)
    success: bool
    message: str
    nfev: int
    notes: list = field(default_factory=list)
    gap_parts: dict = field(default_factory=dict)  # {"fit_before", ...: gap_parts()} (finite gap, counts apart)
    cost: float = math.nan                          # sum of squared fit residuals at the solution
    x: list = field(default_factory=list)           # the fitted vector

    def to_json(self) -> dict:
        return plain({"effects": self.effects, "rows": self.rows, "gap_before": self.gap_before,
                      "gap_after": self.gap_after, "unexplained": [r["id"] for r in self.unexplained],
                      "success": self.success, "message": self.message, "nfev": self.nfev,
                      "notes": self.notes, "config": self.config, "gap_parts": self.gap_parts})

    def table(self) -> str:
        """Markdown: effects, then predicted against measured for every number, before and after."""
        lines = []
        for e in self.effects:
            ps = ", ".join(f"{k} = {_fmt(v)} ± {_fmt(self_u)}" for (k, v), self_u in
                           zip(_flat(e["parameters"]), [u for _, u in _flat(e["uncertainty"])]))
            lines.append(f"- {e['name']}: {ps}")
        lines.append(f"- gap (geometric-mean factor): fit {_fmt(self.gap_before['fit'])} -> "
                     f"{_fmt(self.gap_after['fit'])}, held out {_fmt(self.gap_before['heldout'])} -> "
                     f"{_fmt(self.gap_after['heldout'])}")
        lines += ["", "| id | role | measured | before | ratio | after | ratio |", "| --- | --- | --- | --- | --- | --- | --- |"]
        for r in self.rows:
            lines.append(f"| {r['id']} | {r['role']} | {_fmt(r['measured'])} {r['unit']} | {_fmt(r['before'])} | "
                         f"{_fmt(r['ratio_before'])} | {_fmt(r['after'])} | {_fmt(r['ratio_after'])} |")
        return "\n".join(lines)


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return f"{v:.3g}" if isinstance(v, (int, float)) else str(v)


def _flat(params: dict):
    for k, v in params.items():
        if isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                yield f"{k}[{i}]", x
        else:
            yield k, v


COARSE_FRACTIONS = (0.03, 0.1, 0.25, 0.5)


def _coarse_values(x0: float, lo: float, hi: float) -> list:
    """Coarse trial values of one parameter between its bounds, for the starting search."""
    out = []
    for f in COARSE_FRACTIONS:
        for b in (lo, hi):
            if x0 > 0 and lo > 0:  # a positive factor: geometric
                out.append(x0 * (b / x0) ** f)
            else:
                out.append(x0 + f * (b - x0))
    return [v for v in out if lo <= v <= hi and v != x0]


def _log_ratios(pred, meas) -> np.ndarray:
    """log(predicted / measured), within +-FAILED_RESIDUAL: a number the candidate cannot produce
    (NaN) counts as FAILED_RESIDUAL, and so does a ratio beyond x/÷ exp(FAILED_RESIDUAL) (e.g. an
    error of exactly 0 predicted), so that no single row decides a gap on its own."""
    r = np.full(len(meas), FAILED_RESIDUAL)
    ok = np.isfinite(pred) & (pred > 0)
    r[ok] = np.clip(np.log(pred[ok] / meas[ok]), -FAILED_RESIDUAL, FAILED_RESIDUAL)
    return r


def _factor(lr) -> float:
    lr = np.asarray(lr, float)
    return float(math.exp(math.sqrt(np.mean(lr ** 2)))) if lr.size else math.nan


def gap_parts(pred, meas) -> dict:
    """The gap of predictions against measurements, its parts kept apart (no penalty mixes them):
    `gap` the geometric-mean factor exp(rms log(pred / meas)) over the rows with a positive finite
    prediction (`n_finite` of them), `n_no_steady_state` rows whose experiment has no steady state
    on the candidate (NaN) and `n_zero` rows it predicts as 0 (an error of a model against itself)."""
    pred, meas = np.asarray(pred, float), np.asarray(meas, float)
    nan = ~np.isfinite(pred)
    zero = np.isfinite(pred) & (pred <= 1e-9 * np.abs(meas))
    ok = ~nan & ~zero
    lr = np.log(pred[ok] / meas[ok])
    return {"gap": _factor(lr), "n_finite": int(ok.sum()), "n_no_steady_state": int(nan.sum()),
            "n_zero": int(zero.sum())}


TIE_BOOTSTRAP = 2000  # paired bootstrap resamples of the held-out rows for the gaps' uncertainty


def choose_candidate(names_rows: list, n_parameters=None, seed: int = 0) -> dict:
    """Model selection with a stated rule. names_rows: [(effect names, held-out rows)] with the rows
    in the same order for every candidate (dicts with "measured" and "after").

    The gaps are compared on the rows every candidate predicts (finite and positive for all: a
    paired comparison on the same numbers); each candidate's own gap on its finite rows and its
    count of rows without a steady state are reported beside it and never mixed in. The uncertainty
    of a gap difference is the standard deviation of that difference over TIE_BOOTSTRAP paired
    bootstrap resamples of the common rows (numpy default_rng(seed): deterministic). A candidate
    whose gap exceeds the smallest by less than that uncertainty is tied with it; among the tied
    the fewest parameters win (n_parameters[i]; None: the number of effects), then the smaller gap.
    Returns the candidates' figures and `chosen_index`."""
    meas = np.array([r["measured"] for r in names_rows[0][1]], float)
    P = np.array([[r["after"] for r in rows] for _, rows in names_rows], float)
    common = np.all(np.isfinite(P) & (P > 1e-9 * np.abs(meas)), axis=0)
    L = np.log(P[:, common] / meas[common]) if common.any() else np.zeros((len(P), 0))
    n = L.shape[1]
    gaps = np.array([_factor(l) for l in L])
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, size=(TIE_BOOTSTRAP, n)) if n else np.zeros((TIE_BOOTSTRAP, 0), int)
    boot = np.exp(np.sqrt(np.mean(L[:, idx] ** 2, axis=2))) if n else np.full((len(P), TIE_BOOTSTRAP), np.nan)
    best = int(np.nanargmin(gaps))
    out = []
    for i, (names, rows) in enumerate(names_rows):
        diff_sd = float(np.std(boot[i] - boot[best])) if n else math.nan
        own = gap_parts([r["after"] for r in rows], meas)
        out.append({"effects": list(names),
                    "n_parameters": int(n_parameters[i]) if n_parameters is not None else len(names),
                    "gap_common": float(gaps[i]),
                    "gap_common_sd": float(np.std(boot[i])) if n else math.nan,
                    "excess_over_best": float(gaps[i] - gaps[best]), "excess_sd": diff_sd,
                    "tied_with_best": bool(i == best or gaps[i] - gaps[best] < diff_sd),
                    "gap_finite": own["gap"], "n_finite": own["n_finite"],
                    "n_no_steady_state": own["n_no_steady_state"], "n_zero": own["n_zero"]})
    tied = [i for i, c in enumerate(out) if c["tied_with_best"]]
    chosen = min(tied, key=lambda i: (out[i]["n_parameters"], out[i]["gap_common"]))
    return {"n_common": int(n), "common_ids": [r["id"] for r, c in zip(names_rows[0][1], common) if c],
            "best_gap_index": best, "chosen_index": chosen, "candidates": out, "bootstrap": TIE_BOOTSTRAP,
            "seed": seed}


class _FitProblem:
    """The least-squares problem of `fit`: the fitted vector (start, bounds, scales, steps) of the
    effects on top of the base config, the residuals of the fit entries and their Jacobian."""

    def __init__(self, base: dict, specs: list, sim, entries_fit: list):
        self.base, self.specs, self.sim, self.entries_fit = base, specs, sim, entries_fit
        self.sizes = [len(s.labels) for s in specs]
        x0 = np.concatenate([np.asarray(s.from_params(base["effects"].get(s.name, {})), float)
                             if s.name in base["effects"] else np.asarray(s.neutral, float) for s in specs]) \
            if specs else np.zeros(0)
        self.lo = np.concatenate([s.lower for s in specs]) if specs else np.zeros(0)
        self.hi = np.concatenate([s.upper for s in specs]) if specs else np.zeros(0)
        scale = np.concatenate([s.scale for s in specs]) if specs else np.zeros(0)
        self.x0 = np.clip(x0, self.lo, self.hi)
        self.meas_fit = np.array([e.value for e in entries_fit])
        # finite-difference steps: the registry's, but not below 1 % of the typical size (the fixed points
        # of the gain rows are solved to FIXED_POINT_ACCEPT_M, which a smaller step would see as noise)
        self.steps = np.maximum(np.concatenate([s.step for s in specs]) if specs else np.zeros(0), 1e-2 * scale)
        # least_squares' x_scale: the typical size, or a twentieth of the bounds' span if larger
        self.span = np.maximum(scale, 0.05 * (self.hi - self.lo))

    def config_of(self, x) -> dict:
        d = copy.deepcopy(self.base)
        k = 0
        for s, n in zip(self.specs, self.sizes):
            d["effects"][s.name] = s.to_params(x[k:k + n])
            k += n
        return d

    def preds(self, entries, x):
        try:
            cfg = self.config_of(x)
            return self.sim.predict_many(entries, cfg)
        except SoftcliError:  # e.g. a modulus made non-positive: nothing this candidate can predict
            return np.full(len(entries), math.nan)

    def residuals(self, x):
        return _log_ratios(self.preds(self.entries_fit, x), self.meas_fit)

    def jac(self, x, r0=None):
        r0 = self.residuals(x) if r0 is None else r0
        J = np.empty((len(r0), len(x)))
        for j in range(len(x)):
            h = self.steps[j] if x[j] + self.steps[j] <= self.hi[j] else -self.steps[j]
            xj = x.copy()
            xj[j] += h
            J[:, j] = (self.residuals(xj) - r0) / h
        return J

    def starts(self) -> list:
        """Neutral, and the result of two passes of a coordinate search over a coarse grid spanning each
        parameter's bounds (COARSE_FRACTIONS of the way to each bound; geometric for a positive
        multiplicative one). An RMSE is |a distance|: its log has a cusp where the distance vanishes
        (e.g. at a nominal start that tracks exactly), and an effect such as a stiffness factor of 3
        lies far from its neutral value in the registry's typical sizes."""
        x0 = self.x0
        out = [x0]
        xc, cc = x0.copy(), float(np.sum(self.residuals(x0) ** 2))
        for _ in range(2):
            for j in range(len(x0)):
                for v in _coarse_values(x0[j], self.lo[j], self.hi[j]):
                    xt = xc.copy()
                    xt[j] = v
                    ct = float(np.sum(self.residuals(xt) ** 2))
                    if ct < cc:
                        xc, cc = xt, ct
        if np.any(xc != x0):
            out.append(xc)
        return out

    def solve(self, max_nfev: int):
        """(x, success, message, nfev): scipy's least_squares (trust region, the bounds) from each start,
        the lowest cost kept."""
        from scipy.optimize import least_squares

        best, nfev = None, 0
        for xs in self.starts():
            sol = least_squares(self.residuals, xs, jac=lambda x: self.jac(x), bounds=(self.lo, self.hi),
                                x_scale=self.span, method="trf", max_nfev=max_nfev)
            nfev += int(sol.nfev)
            if best is None or sol.cost < best.cost:
                best = sol
        return best.x, bool(best.success), str(best.message), nfev

    def uncertainty(self, x, r, notes: list) -> list:
        """1-sigma of each vector entry: sqrt(diag(s^2 (J^T J)^-1)), s^2 = SSR / (m - n); None when m <= n."""
        m, n = len(r), len(x)
        unc = [None] * n
        if n and m > n:
            J = self.jac(x, r)
            s2 = float(np.sum(r ** 2) / (m - n))
            try:
                cov = s2 * np.linalg.pinv(J.T @ J)
                unc = list(np.sqrt(np.clip(np.diag(cov), 0, None)))
            except np.linalg.LinAlgError:
                notes.append("the Jacobian is singular at the solution: no uncertainty")
        elif n:
            notes.append(f"{m} numbers for {n} parameters: no residual variance, no uncertainty")
        return unc

    def effects_out(self, x, unc) -> list:
        """[{"name", "parameters", "uncertainty"}] of the fitted effects, the uncertainty carried into each
        effect's own parameters by the delta method (each parameter's change for a 1-sigma change of each
        vector entry)."""
        out, k = [], 0
        for s, size in zip(self.specs, self.sizes):
            xs = x[k:k + size]
            params = s.to_params(xs)
            flat0 = [v for _, v in _flat(params)]
            var = np.zeros(len(flat0))
            if all(u is not None for u in unc[k:k + size]):
                for j in range(size):
                    xj = xs.copy()
                    xj[j] += unc[k + j] if unc[k + j] > 0 else 0.0
                    d = np.array([v for _, v in _flat(s.to_params(xj))]) - np.array(flat0)
                    var += d ** 2
                u_flat = list(np.sqrt(var))
            else:
                u_flat = [None] * len(flat0)
            u_params, i = {}, 0
            for key, val in params.items():
                if isinstance(val, (list, tuple)):
                    u_params[key] = u_flat[i:i + len(val)]
                    i += len(val)
                else:
                    u_params[key] = u_flat[i]
                    i += 1
            out.append({"name": s.name, "parameters": params, "uncertainty": u_params})
            k += size
        return out


def _fit_rows(entries_fit, entries_heldout, before_fit, after_fit, before_held, after_held) -> list:
    """One row per number: measured, predicted before and after, and their ratios to the measurement."""
    rows = []
    for role, es, b, a in (("fit", entries_fit, before_fit, after_fit),
                           ("heldout", entries_heldout, before_held, after_held)):
        for e, pb, pa in zip(es, b, a):
            rows.append({"id": e.id, "kind": e.kind, "group": e.group, "role": role, "unit": e.unit,
                         "measured": float(e.value), "before": float(pb), "after": float(pa),
                         "ratio_before": float(pb / e.value), "ratio_after": float(pa / e.value)})
    return rows


def _fit_result(rows, eff_out, config, success, message, nfev, notes, r, x) -> FitResult:
    """The FitResult of the rows: the gaps (fit and held out, before and after, their parts apart) and
    the rows left unexplained (ratio after outside x/÷ UNEXPLAINED_FACTOR)."""

    def gap(role, key):
        rr = [r_ for r_ in rows if r_["role"] == role]
        return gap_parts([r_[key] for r_ in rr], [r_["measured"] for r_ in rr])

    lim = math.log(UNEXPLAINED_FACTOR)
    unexplained = [r_ for r_ in rows if not (math.isfinite(r_["ratio_after"]) and r_["ratio_after"] > 0
                                             and abs(math.log(r_["ratio_after"])) <= lim)]
    parts = {(role, key): gap(role, key) for role in ("fit", "heldout") for key in ("before", "after")}
    return FitResult(effects=eff_out, rows=rows,
                     gap_before={"fit": parts["fit", "before"]["gap"], "heldout": parts["heldout", "before"]["gap"]},
                     gap_after={"fit": parts["fit", "after"]["gap"], "heldout": parts["heldout", "after"]["gap"]},
                     unexplained=unexplained, config=config, success=success, message=message,
                     nfev=nfev, notes=notes, gap_parts={f"{role}_{key}": v for (role, key), v in parts.items()},
                     cost=float(np.sum(r ** 2)), x=[float(v) for v in x])


def fit(entries_fit, entries_heldout=(), base_config=None, effects=("modulus_offset",), *,
        nominal_config=None, simulator: Simulator | None = None, max_nfev: int = 60) -> FitResult:
    """Identify `effects` (names of the robot config's vocabulary) on top of `base_config` (None: the
    nominal config) from the fit entries; predict the held-out ones before and after.

    Residuals are log(predicted / measured) of the fit entries; a number the candidate cannot produce
    (no steady state) counts as FAILED_RESIDUAL. scipy's least_squares (trust region, bounds of each
    effect's parameters, forward-difference Jacobian with steps of 1 % of each parameter's typical
    size). Uncertainty: sqrt(diag(s^2 (J^T J)^-1)), s^2 = SSR / (m - n), in the effects' own
    parameters (delta method); None when m <= n. The pieces are _FitProblem's (the vector, residuals,
    starts, solve, uncertainty), _fit_rows and _fit_result.
    """
    entries_fit, entries_heldout = list(entries_fit), list(entries_heldout)
    for e in entries_fit + entries_heldout:
        if e.kind not in FITTABLE:
            raise InputError(f"evidence {e.id!r}: kind {e.kind} is context only and cannot be fitted or predicted")
    if not entries_fit:
        raise InputError("fit: no entries to fit (the fit set is empty)")
    nominal = load_robot_config(None) if nominal_config is None else (
        nominal_config if hasattr(nominal_config, "to_dict") else robot_config_from_dict(nominal_config))
    sim = simulator or Simulator(nominal)
    base = copy.deepcopy(nominal.to_dict() if base_config is None else (
        base_config.to_dict() if hasattr(base_config, "to_dict") else robot_config_from_dict(base_config).to_dict()))
    problem = _FitProblem(base, effect_specs(list(effects)), sim, entries_fit)
    base_x = problem.x0.copy()
    before_fit = problem.preds(entries_fit, base_x)
    notes = []
    if problem.specs:
        x, success, message, nfev = problem.solve(max_nfev)
    else:
        x, success, message, nfev = problem.x0, True, "no effects to fit", 0
    r = problem.residuals(x)
    eff_out = problem.effects_out(x, problem.uncertainty(x, r, notes))
    after_fit = problem.preds(entries_fit, x)
    before_held = problem.preds(entries_heldout, base_x) if entries_heldout else np.zeros(0)
    after_held = problem.preds(entries_heldout, x) if entries_heldout else np.zeros(0)
    rows = _fit_rows(entries_fit, entries_heldout, before_fit, after_fit, before_held, after_held)
    return _fit_result(rows, eff_out, problem.config_of(x), success, message, nfev, notes, r, x)


# ----------------------------------------------------------------------------- the workflow
DEFAULT_FIT_GROUPS = ("table6-config1", "tracking-circle")
DEFAULT_HELDOUT_GROUPS = ("table6-config2", "table5", "tracking-validation", "holding-k0", "holding-gain", "bending")
# candidate effect sets, by physics (docs/thesis.md): a known tip load sees absolute stiffness
# (stiffness_scale); the circle at z = 0.11 m sees the elongation under pressure (axial_stiffness_scale);
# then one more static effect that moves sag, bending per bar or the tracked point
DEFAULT_CANDIDATES = (
    ("stiffness_scale",),
    ("stiffness_scale", "axial_stiffness_scale"),
    ("stiffness_scale", "axial_stiffness_scale", "tip_mass"),
    ("stiffness_scale", "axial_stiffness_scale", "modulus_offset"),
    ("stiffness_scale", "axial_stiffness_scale", "regulator_gain"),
)


def is_evidence_file(path) -> bool:
    """True when `path` is a summary-evidence YAML (schema softcli-evidence/1 or a top-level evidence: list),
    so `softcli diagnose` should fit it with diagnose_evidence instead of reading it as a CSV of samples."""
    from pathlib import Path

    p = Path(path)
    if p.suffix.lower() not in (".yaml", ".yml") or not p.is_file():
        return False
    import yaml

    try:
        with open(p, encoding="utf-8") as f:
            data = yaml.safe_load(f)
    except (OSError, yaml.YAMLError):
        return False
    return isinstance(data, dict) and (data.get("schema") == "softcli-evidence/1" or isinstance(data.get("evidence"), list))


def _has_gain(e) -> bool:
    g = getattr(e, "gain_n_m", None)
    if g is not None:
        return g != 0
    return any(getattr(e, "gains_n_m", None) or [])


def _effects_list(effects) -> list:
    if effects is None:
        return [list(c) for c in DEFAULT_CANDIDATES]
    if isinstance(effects, str):
        effects = [effects]
    out = []
    for item in effects:  # "a,b" one candidate set; "a+b;c" (CLI) several
        for cand in str(item).split(";") if isinstance(item, str) else [item]:
            names = [n.strip() for n in (cand.replace("+", ",").split(",") if isinstance(cand, str) else cand)
                     if n and n.strip()]
            if names:
                out.append(names)
    if not out:
        raise InputError("--effects: give at least one effect name (e.g. stiffness_scale,axial_stiffness_scale)")
    return out


def _groups(arg, default, what) -> list:
    if arg is None:
        return list(default)
    if isinstance(arg, str):
        arg = arg.split(",")
    out = [g.strip() for g in arg if g and g.strip()]
    if not out:
        raise InputError(f"{what}: give at least one group name")
    return out


def _fit_and_heldout(fittable, fit_groups, heldout_groups, fit_gains, path):
    """The fit and held-out groups (checked against the file's) and their rows: (fit groups, held-out
    groups, fit rows, held-out rows). A fit group's rows with a controller gain are held out unless
    fit_gains."""
    known = sorted({e.group for e in fittable})
    fg = _groups(fit_groups, DEFAULT_FIT_GROUPS, "--fit-groups")
    hg = _groups(heldout_groups, DEFAULT_HELDOUT_GROUPS, "--heldout-groups")
    for what, gs in (("--fit-groups", fg), ("--heldout-groups", hg)):
        for g in gs:
            if g not in known:
                raise InputError(f"{what}: group {g!r} has no fittable entry in {path}; allowed {', '.join(known)}")
    both = set(fg) & set(hg)
    if both:
        raise InputError(f"--heldout-groups: {', '.join(sorted(both))} also in --fit-groups; a number is fitted or held out, not both")
    in_fit = select(fittable, groups=set(fg))
    fit_rows = [e for e in in_fit if fit_gains or not _has_gain(e)]
    fit_ids = {e.id for e in fit_rows}
    held_rows = [e for e in in_fit if e.id not in fit_ids] + select(fittable, groups=set(hg))
    if not fit_rows:
        raise InputError(f"--fit-groups {','.join(fg)}: no row without a controller gain to fit (use fit_gains)")
    return fg, hg, fit_rows, held_rows


def diagnose_evidence(path, config=None, write_config=None, effects=None, fit_groups=None, heldout_groups=None,
                      fit_gains: bool = False, max_nfev: int = 40, readings_of_unknowns: bool = True,
                      progress=None) -> dict:
    """What the evidence file at `path` says the robot config `config` (None: configs/robot.yaml, the
    thesis model) misses: identify effects on the fit groups, predict the held-out ones, and write the
    identified robot config (`config` + the chosen effects) to `write_config` if given.

    effects: candidate effect sets (None: DEFAULT_CANDIDATES; a list of names is one set, strings
    "a,b;c" several). Each set is fitted on the fit rows (the stated readings); one is chosen by the
    rule of choose_candidate: held-out gaps on the rows every set predicts, sets within the
    uncertainty of the smallest gap tied, the tie to the fewest parameters. So the held-out rows
    choose between a handful of physically motivated sets; they never move a parameter.
    fit_gains: fit rows with a controller gain (k != 0) too. By default they are predicted and
    reported, not fitted: with k != 0 a number measures the thesis's controller (its model's
    compliance) as much as the robot, and that controller is given, not identified.
    Rows with a gain get one more prediction: with the identified robot also as the controller's
    model (what the numbers would be had the thesis's controller used the identified compliance).
    readings_of_unknowns: entries with `unknowns` (contradicted or unstated conditions) are also
    predicted under every reading: a fit row's readings by refitting the chosen set under each,
    a held-out row's on the identified robot; `unknowns` in the result says which reading each
    inconsistency's rows support and by how much.

    Returns a JSON-able dict (text_report renders it). InputError (one line) on bad evidence, unknown
    groups or effects.
    """
    from .. import effects as fx
    from .evidence_schema import readings

    say = progress or (lambda msg: None)
    nominal = load_robot_config(config)
    entries = load_evidence(path, nominal)
    fittable = [e for e in entries if e.kind in FITTABLE]
    fg, hg, fit_rows, held_rows = _fit_and_heldout(fittable, fit_groups, heldout_groups, fit_gains, path)
    candidates = _effects_list(effects)
    sim = Simulator(nominal)
    results = []
    for names in candidates:
        say(f"fitting {' + '.join(names)}")
        res = fit(fit_rows, held_rows, nominal, names, nominal_config=nominal, simulator=sim, max_nfev=max_nfev)
        results.append((names, res))
    sel = choose_candidate([(n, [r for r in res.rows if r["role"] == "heldout"]) for n, res in results],
                           [sum(len(fx.EFFECTS[x].labels) for x in n) for n, _ in results])
    chosen_i = sel["chosen_index"]
    best_names, best = results[chosen_i]
    cfg_out = _rounded_config(best)
    identified = robot_config_from_dict(cfg_out, "identified robot")
    by_id = {e.id: e for e in fit_rows + held_rows}
    # rows with a controller gain, also with the identified robot as the controller's model
    gain_rows = [r for r in best.rows if _has_gain(by_id[r["id"]])]
    sim_id = Simulator(identified)
    if gain_rows:
        say("rows with a gain, controller = identified")
        for r in gain_rows:
            v = float(sim_id.predict(by_id[r["id"]], identified))
            r["after_identified_controller"] = v
            r["ratio_after_identified_controller"] = v / r["measured"]
    lim = math.log(UNEXPLAINED_FACTOR)

    def off(ratio):
        return not (ratio is not None and math.isfinite(ratio) and ratio > 0 and abs(math.log(ratio)) <= lim)

    unknowns = None
    if readings_of_unknowns:
        say("readings of the unknown conditions")
        unknowns = _readings_report(fit_rows, held_rows, best, best_names, nominal, sim, max_nfev, say,
                                    identified=identified, sim_id=sim_id)
    held_best = [r for r in best.rows if r["role"] == "heldout"]
    hp = gap_parts([r["after"] for r in held_best], [r["measured"] for r in held_best])
    out = {
        "evidence": str(path),
        "config": str(config) if config is not None else "configs/robot.yaml",
        "fit_groups": fg, "heldout_groups": hg, "fit_gains": bool(fit_gains),
        "fit_ids": [e.id for e in fit_rows], "heldout_ids": [e.id for e in held_rows],
        "unexplained_factor": UNEXPLAINED_FACTOR,
        "candidates": [{**c, "gap_fit": r.gap_after["fit"], "gap_heldout": r.gap_after["heldout"],
                        "within": sum(1 for x in r.rows if x["role"] == "heldout" and not off(x["ratio_after"])),
                        "parameters": {e["name"]: e["parameters"] for e in r.effects},
                        "uncertainty": {e["name"]: e["uncertainty"] for e in r.effects},
                        "fit_parts": r.gap_parts.get("fit_after"), "success": r.success,
                        "ratios": {x["id"]: x["ratio_after"] for x in r.rows}}
                       for c, (n, r) in zip(sel["candidates"], results)],
        "selection": {k: v for k, v in sel.items() if k != "candidates"},
        "chosen": best_names,
        "effects": best.effects,
        "gap_before": best.gap_before, "gap_after": best.gap_after, "gap_parts": best.gap_parts,
        "rows": best.rows,
        "within_heldout": sum(1 for r in held_best if not off(r["ratio_after"])),
        "within_heldout_identified_controller": sum(
            1 for r in held_best if not off(r.get("ratio_after_identified_controller", r["ratio_after"]))),
        "n_heldout": len(held_best), "heldout_parts_after": hp,
        "unexplained": [{"id": r["id"], "role": r["role"], "measured": r["measured"], "unit": r["unit"],
                         "after": r["after"], "ratio_after": r["ratio_after"]}
                        for r in best.rows if off(r["ratio_after"])],
        "unknowns": unknowns,
        "notes": list(best.notes) + [
            "rows with a controller gain are " + ("fitted" if fit_gains else "predicted, not fitted") +
            "; the controller's model is " + (str(config) if config is not None else "configs/robot.yaml"),
            "the candidate effect set was chosen by the held-out gap on the rows every set predicts (tied "
            "within the paired-bootstrap uncertainty of the difference: the fewest parameters); its "
            "parameters were fitted on the fit rows only",
            "gaps are over the rows with a steady state; rows without one are counted apart"],
        "by_class": _by_class(best.rows, fit_rows + held_rows, off),
        "identified_config": plain(cfg_out),
        "written": None,
    }
    if write_config is not None:
        write_identified_config(write_config, out, path)
    return plain(out)


def _rounded_config(res) -> dict:
    """The fitted config with the effects' parameters as the registry rounds them for output."""
    from .. import effects as fx

    cfg_out = copy.deepcopy(res.config)
    for e in res.effects:
        s = fx.EFFECTS[e["name"]]
        cfg_out["effects"][e["name"]] = s.parameters_of(s.vector(e["parameters"]))
    return cfg_out


def identified_config_text(d: dict, path=None) -> str:
    """The text `--write-config` writes: a comment head (how it was made, the effects with their 1-sigma)
    and the identified robot config as YAML. A function of the diagnose dict only, so that the
    committed config can be checked against a committed result."""
    import yaml

    path = d["evidence"] if path is None else path
    head = (f"# The robot identified by `softcli diagnose {path}` from summary evidence: the thesis model\n"
            f"# ({d['config']}) plus the effects below, fitted on the groups {', '.join(d['fit_groups'])}.\n"
            f"# Held-out gap (geometric-mean factor of predicted / measured, over the rows with a steady state): "
            f"{_fmt(d['gap_before']['heldout'])} before, {_fmt(d['gap_after']['heldout'])} after.\n")
    for e in d["effects"]:
        head += f"#   {e['name']}: " + ", ".join(
            f"{k} = {_fmt(v)} ± {_fmt(u)}" for (k, v), (_, u) in zip(_flat(e["parameters"]), _flat(e["uncertainty"]))) + "\n"
    return head + yaml.safe_dump(plain(d["identified_config"]), sort_keys=False)


def write_identified_config(dest, d: dict, path=None) -> None:
    from ..serialize import write_atomic

    write_atomic(dest, identified_config_text(d, path))
    d["written"] = str(dest)


READINGS_MAX_FIT_COMBOS = 8


def _readings_report(fit_rows, held_rows, best, best_names, nominal, sim, max_nfev, say, identified=None,
                     sim_id=None) -> dict:
    """Every reading of every entry with unknowns, and which reading the rows of each inconsistency
    support.

    A fit row's readings: the chosen set refitted with that row under each reading (the others
    stated); the fit gap and the parameters under each. A held-out row's readings: predicted on the
    identified robot (controller: the nominal model). Per inconsistency (`issue`) and reading: the
    geometric-mean factor over its rows (the other unknowns stated). The reading supported is the
    one with the smaller gap; it is `decided` only when its squared-log advantage over the next
    exceeds the noise sigma^2 * n_rows, sigma the rms log-ratio of the chosen set on its finite
    held-out rows without unknowns (how far the model is off where nothing is in doubt). The readings
    are compared on the rows each predicts with a steady state (`common_ids`); a reading's rows
    without one are counted apart."""
    from .evidence_schema import readings

    by_id = {r["id"]: r for r in best.rows}
    clean = [r for r in best.rows if r["role"] == "heldout" and not _entry_unknowns(r["id"], fit_rows + held_rows)]
    lr = [math.log(r["ratio_after"]) for r in clean if math.isfinite(r["ratio_after"]) and r["ratio_after"] > 1e-9]
    sigma = float(math.sqrt(np.mean(np.square(lr)))) if lr else math.nan
    rows_out, fit_readings = [], []
    for e in fit_rows:
        rs = _single(readings(e, with_choice=True))
        if len(rs) == 1:
            continue
        for label, sources, variant, choice in rs[1:READINGS_MAX_FIT_COMBOS]:
            say(f"refitting {' + '.join(best_names)} with {e.id} read as {label}")
            alt_fit = [variant if x.id == e.id else x for x in fit_rows]
            res = fit(alt_fit, (), nominal, best_names, nominal_config=nominal, simulator=sim, max_nfev=max_nfev)
            row = next(r for r in res.rows if r["id"] == variant.id)
            fit_readings.append({"id": e.id, "reading": label, "sources": list(sources), "choice": choice,
                                 "gap_fit": res.gap_after["fit"], "cost": res.cost, "stated_cost": best.cost,
                                 "parameters": {x["name"]: x["parameters"] for x in res.effects},
                                 "value": row["after"], "ratio": row["ratio_after"]})
        rows_out.append({"id": e.id, "role": "fit", "readings": [
            {"reading": "stated", "sources": list(rs[0][1]), "choice": rs[0][3], "value": by_id[e.id]["after"],
             "ratio": by_id[e.id]["ratio_after"]}] + [
            {k: v for k, v in fr.items() if k in ("reading", "sources", "choice", "value", "ratio", "gap_fit", "cost")}
            for fr in fit_readings if fr["id"] == e.id]})
    cand = best.config
    for e in held_rows:
        rs = _single(readings(e, with_choice=True))
        if len(rs) == 1:
            continue
        say(f"readings of {e.id}")
        rd = [{"reading": "stated", "sources": list(rs[0][1]), "choice": rs[0][3], "value": by_id[e.id]["after"],
               "ratio": by_id[e.id]["ratio_after"]}]
        gain = _has_gain(e) and sim_id is not None
        if gain:
            rd[0]["ratio_identified_controller"] = by_id[e.id].get("ratio_after_identified_controller")
        for label, sources, variant, choice in rs[1:]:
            v = float(sim.predict(variant, cand))
            rd.append({"reading": label, "sources": list(sources), "choice": choice, "value": v,
                       "ratio": v / e.value})
            if gain:  # the same reading with the identified robot as the controller's model too
                rd[-1]["ratio_identified_controller"] = float(sim_id.predict(variant, identified)) / e.value
        rows_out.append({"id": e.id, "role": "heldout", "readings": rd})
    # per inconsistency: every reading over the rows that carry it (the other unknowns stated); the
    # comparison on the rows every reading of that issue predicts with a steady state
    issues = {}
    for row in rows_out:
        for rd in row["readings"]:
            for issue, lab in rd["choice"].items():
                if all(l2 == "stated" for i2, l2 in rd["choice"].items() if i2 != issue):
                    issues.setdefault(issue, {}).setdefault(lab, {})[row["id"]] = rd["ratio"]
    summary = []
    lim = math.log(UNEXPLAINED_FACTOR)

    def fin(r):
        return r is not None and math.isfinite(r) and r > 1e-9

    for issue, by_reading in issues.items():
        ids = sorted({i for v in by_reading.values() for i in v})
        common = [i for i in ids if all(fin(v.get(i)) for v in by_reading.values())]
        entry = {"issue": issue, "ids": ids, "common_ids": common, "readings": []}
        for lab, ratios in by_reading.items():
            lrs = [math.log(r) for r in ratios.values() if fin(r)]
            lc = [math.log(ratios[i]) for i in common]
            entry["readings"].append({"reading": lab, "n": len(ratios), "n_no_steady_state": len(ratios) - len(lrs),
                                      "gap": _factor(lrs), "gap_common": _factor(lc),
                                      "ssq_common": float(np.sum(np.square(lc))) if lc else math.nan,
                                      "within": sum(1 for x in lrs if abs(x) <= lim), "ratios": ratios})
        ranked = sorted(entry["readings"], key=lambda r: r["ssq_common"]) if common else []
        entry["supported"] = ranked[0]["reading"] if ranked else None
        if len(ranked) > 1:
            entry["advantage_ssq"] = ranked[1]["ssq_common"] - ranked[0]["ssq_common"]
            entry["noise_ssq"] = sigma ** 2 * len(common)
            entry["decided"] = bool(entry["advantage_ssq"] > entry["noise_ssq"])
        else:
            entry["decided"] = False
        summary.append(entry)
    return {"sigma_log": sigma, "rows": rows_out, "fit_readings": fit_readings, "issues": summary}


def _single(rs) -> list:
    """The readings that differ from the stated one in at most one unknown (each inconsistency is
    judged with the others as stated)."""
    return [r for r in rs if sum(lab != "stated" for lab in r[3].values()) <= 1]


def _entry_unknowns(rid, entries) -> bool:
    e = next((x for x in entries if x.id == rid), None)
    return bool(e is not None and getattr(e, "unknowns", None))


def _row_class(e) -> str:
    gain = "with a gain" if _has_gain(e) else "k = 0"
    return {"compliance_slope": f"compliance, {gain}", "tracking_rmse": "tracking RMSE",
            "holding_rmse": f"holding RMSE, {gain}", "bending_angle_error": "bending-angle error"}[e.kind]


def _by_class(rows, entries, off) -> list:
    """Per class of number and role: how many, how many within x/÷ UNEXPLAINED_FACTOR before and after."""
    cls = {e.id: _row_class(e) for e in entries}
    out = {}
    for r in rows:
        k = (r["role"], cls[r["id"]])
        c = out.setdefault(k, {"role": k[0], "class": k[1], "n": 0, "within_before": 0, "within_after": 0,
                               "within_after_identified_controller": 0})
        c["n"] += 1
        c["within_before"] += 0 if off(r["ratio_before"]) else 1
        c["within_after"] += 0 if off(r["ratio_after"]) else 1
        c["within_after_identified_controller"] += 0 if off(r.get("ratio_after_identified_controller",
                                                                   r["ratio_after"])) else 1
    return list(out.values())


def text_report(d: dict) -> str:
    """The dict of diagnose_evidence as text: effects, candidates, every number before and after, unexplained."""
    L = [f"evidence {d['evidence']} against {d['config']}",
         f"fit on {', '.join(d['fit_groups'])} ({len(d['fit_ids'])} numbers"
         + ("" if d["fit_gains"] else ", rows with a controller gain held out") + f"); held out "
         f"{', '.join(d['heldout_groups'])} ({len(d['heldout_ids'])} numbers)", "", "candidate effect sets (gap = geometric-mean factor):"]
    sel = d.get("selection", {})
    L.append(f"  (held out: the gap on the {sel.get('n_common', '?')} rows every set predicts, ± the paired-bootstrap "
             f"sd of its excess over the smallest; sets within it are tied and the fewest parameters win; "
             f"rows without a steady state are counted apart)")
    for c in d["candidates"]:
        mark = "*" if c["effects"] == d["chosen"] else " "
        tie = ", tied with the smallest" if c.get("tied_with_best") else ""
        L.append(f" {mark} {' + '.join(c['effects'])} ({c.get('n_parameters')} p.): fit {_fmt(c['gap_fit'])}, held out "
                 f"{_fmt(c.get('gap_common'))} (+{_fmt(c.get('excess_over_best'))} ± {_fmt(c.get('excess_sd'))}{tie}); "
                 f"own finite rows {_fmt(c.get('gap_finite'))}, {c.get('n_no_steady_state')} without a steady state; "
                 f"{c['within']}/{len(d['heldout_ids'])} held-out numbers within x/÷{d['unexplained_factor']:g}")
    L += ["", "identified:"]
    for e in d["effects"]:
        L.append(f"  {e['name']}: " + ", ".join(f"{k} = {_fmt(v)} ± {_fmt(u)}" for (k, v), (_, u) in
                                               zip(_flat(e["parameters"]), _flat(e["uncertainty"]))))
    L.append(f"  gap: fit {_fmt(d['gap_before']['fit'])} -> {_fmt(d['gap_after']['fit'])}, held out "
             f"{_fmt(d['gap_before']['heldout'])} -> {_fmt(d['gap_after']['heldout'])}")
    L += ["", f"{'id':28s} {'role':8s} {'measured':>12s} {'before':>9s} {'ratio':>6s} {'after':>9s} {'ratio':>6s} {'ctl=id':>7s}"]
    for r in d["rows"]:
        ci = r.get("ratio_after_identified_controller")
        L.append(f"{r['id']:28s} {r['role']:8s} {_fmt(r['measured']):>7s} {r['unit']:4s} {_fmt(r['before']):>9s} "
                 f"{_fmt(r['ratio_before']):>6s} {_fmt(r['after']):>9s} {_fmt(r['ratio_after']):>6s} "
                 f"{_fmt(ci) if ci is not None else '':>7s}")
    L += ["", "within x/÷%g of the measured value (before / after / after with the identified controller):"
          % d["unexplained_factor"]]
    for c in d.get("by_class", []):
        L.append(f"  {c['role']:8s} {c['class']:26s} {c['within_before']:3d} / {c['within_after']:3d} / "
                 f"{c['within_after_identified_controller']:3d} of {c['n']}")
    L += ["", f"unexplained (outside x/÷{d['unexplained_factor']:g} after): "
          + (", ".join(f"{u['id']} ({_fmt(u['ratio_after'])})" for u in d["unexplained"]) or "none")]
    u = d.get("unknowns")
    if u:
        L += ["", f"unknown conditions (sigma = {_fmt(u['sigma_log'])} in log on the held-out rows without unknowns):"]
        for it in u["issues"]:
            L.append(f"  {it['issue']}: supported {it['supported']}" + (" (decided)" if it.get("decided") else " (not decided)"))
            for rd in it["readings"]:
                L.append(f"    {rd['reading']:32s} gap {_fmt(rd['gap_common'])} on the {len(it['common_ids'])} common rows; "
                         f"{_fmt(rd['gap'])} over its {rd['n'] - rd['n_no_steady_state']} finite rows, "
                         f"{rd['n_no_steady_state']} without a steady state, {rd['within']} within")
    L += [f"note: {n}" for n in d["notes"]]
    if d.get("written"):
        L.append(f"wrote {d['written']}")
    return "\n".join(L)
