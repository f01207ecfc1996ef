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
geometric-mean factor), predicted against measured for every held-out number, and what stays
unexplained: numbers whose ratio is outside x/÷ UNEXPLAINED_FACTOR after the fit.
"""
from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from ..config import EFFECT_PARAMETERS, load_robot_config, robot_config_from_dict
from ..errors import InputError, SoftcliError
from ..serialize import plain
from .evidence_schema import CONTEXT, FITTABLE, KINDS, UNITS, load_evidence, parse_evidence, select
from .evidence_sim import Simulator, commanding_config

__all__ = ["CONTEXT", "FITTABLE", "KINDS", "UNITS", "UNEXPLAINED_FACTOR", "FitResult", "Simulator",
           "commanding_config", "effect_specs", "fit", "load_evidence", "parse_evidence", "predict", "select"]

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


# effects the config may accept before softcli.analysis.effects describes them
_FALLBACK = {
    "stiffness_scale": (("factor",), (0.05,), (50.0,), (0.1,), (1.0,),
                        lambda x: {"factor": float(x[0])}, lambda p: [p.get("factor", 1.0)]),
    "axial_stiffness_scale": (("factor",), (0.05,), (50.0,), (0.1,), (1.0,),
                              lambda x: {"factor": float(x[0])}, lambda p: [p.get("factor", 1.0)]),
    "tip_offset": (("dx_mm", "dy_mm", "dz_mm"), (-50.0,) * 3, (50.0,) * 3, (1.0,) * 3, (0.0,) * 3,
                   lambda x: {"offset_mm": [float(v) for v in x]}, lambda p: list(p.get("offset_mm", [0, 0, 0]))),
}


def effect_specs(names) -> list[_Spec]:
    """Fitted-vector descriptions of the named effects; refuses names the robot config does not accept."""
    from . import effects as fx

    out = []
    for name in names:
        if name not in EFFECT_PARAMETERS:
            raise InputError(f"effects: {name!r} is not an effect the robot config accepts; allowed "
                             f"{', '.join(EFFECT_PARAMETERS)}")
        s = fx.SPECS.get(name)
        if s is not None:
            out.append(_Spec(name, s.labels, s.lower, s.upper, s.scale,
                             (lambda x, s=s: s.parameters(x, exact=True)), (lambda p, s=s: s.vector(p)),
                             tuple(s.neutral())))
        elif name in _FALLBACK:
            labels, lo, hi, sc, neu, to, frm = _FALLBACK[name]
            out.append(_Spec(name, labels, lo, hi, sc, to, frm, neu))
        else:
            raise InputError(f"effects: {name!r}: no parameter description to fit it with (known: "
                             f"{', '.join(sorted(set(fx.SPECS) | set(_FALLBACK)))})")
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

    def to_json(self) -> dict:
        return plain({"effects": self.effects, "rows": self.rows, "gap_before": self.gap_before,
                      "gap_after": self.gap_after, "unexplained": [r["id"] for r in self.unexplained],
                      "success": self.success, "message": self.message, "nfev": self.nfev,
                      "notes": self.notes, "config": self.config})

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


def _log_ratios(pred, meas) -> np.ndarray:
    r = np.full(len(meas), FAILED_RESIDUAL)
    ok = np.isfinite(pred) & (pred > 0)
    r[ok] = np.log(pred[ok] / meas[ok])
    return r


def _factor(lr) -> float:
    lr = np.asarray(lr, float)
    return float(math.exp(math.sqrt(np.mean(lr ** 2)))) if lr.size else math.nan


def fit(entries_fit, entries_heldout=(), base_config=None, effects=("modulus_offset",), *,
        nominal_config=None, simulator: Simulator | None = None, max_nfev: int = 60) -> FitResult:
    """Identify `effects` (names of the robot config's vocabulary) on top of `base_config` (None: the
    nominal config) from the fit entries; predict the held-out ones before and after.

    Residuals are log(predicted / measured) of the fit entries; a number the candidate cannot produce
    (no steady state) counts as FAILED_RESIDUAL. scipy's least_squares (trust region, bounds of each
    effect's parameters, forward-difference Jacobian with steps of 1 % of each parameter's typical
    size). Uncertainty: sqrt(diag(s^2 (J^T J)^-1)), s^2 = SSR / (m - n), in the effects' own
    parameters (delta method); None when m <= n.
    """
    from scipy.optimize import least_squares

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
    specs = effect_specs(list(effects))
    sizes = [len(s.labels) for s in specs]
    x0 = np.concatenate([np.asarray(s.from_params(base["effects"].get(s.name, {})), float)
                         if s.name in base["effects"] else np.asarray(s.neutral, float) for s in specs]) \
        if specs else np.zeros(0)
    lo = np.concatenate([s.lower for s in specs]) if specs else np.zeros(0)
    hi = np.concatenate([s.upper for s in specs]) if specs else np.zeros(0)
    scale = np.concatenate([s.scale for s in specs]) if specs else np.zeros(0)
    x0 = np.clip(x0, lo, hi)
    n_x = len(x0)

    def config_of(x) -> dict:
        d = copy.deepcopy(base)
        k = 0
        for s, n in zip(specs, sizes):
            d["effects"][s.name] = s.to_params(x[k:k + n])
            k += n
        return d

    meas_fit = np.array([e.value for e in entries_fit])

    def preds(entries, x):
        try:
            cfg = config_of(x)
            return sim.predict_many(entries, cfg)
        except SoftcliError:  # e.g. a modulus made non-positive: nothing this candidate can predict
            return np.full(len(entries), math.nan)

    def residuals(x):
        return _log_ratios(preds(entries_fit, x), meas_fit)

    steps = 1e-2 * scale

    def jac(x, r0=None):
        r0 = residuals(x) if r0 is None else r0
        J = np.empty((len(r0), len(x)))
        for j in range(len(x)):
            h = steps[j] if x[j] + steps[j] <= hi[j] else -steps[j]
            xj = x.copy()
            xj[j] += h
            J[:, j] = (residuals(xj) - r0) / h
        return J

    before_fit = preds(entries_fit, base_x := x0.copy())
    notes = []
    if specs:
        # an RMSE is |a distance|: its log has a cusp where the distance vanishes, e.g. at a nominal
        # start that tracks exactly. So start from the best two of a coarse grid (neutral +- 2
        # typical sizes per parameter, all combinations up to 3 parameters, else one at a time)
        starts = [x0]
        offsets = ([np.array(o) for o in itertools.product((-2.0, 0.0, 2.0), repeat=n_x)]
                   if n_x <= 3 else [s_ * np.eye(n_x)[j] for j in range(n_x) for s_ in (-2.0, 2.0)])
        for o in offsets:
            if np.any(o):
                starts.append(np.clip(x0 + o * scale, lo, hi))
        costs = [float(np.sum(residuals(xs) ** 2)) for xs in starts]
        best = None
        nfev = 0
        for i in np.argsort(costs)[:2]:
            sol = least_squares(residuals, starts[i], jac=lambda x: jac(x), bounds=(lo, hi), x_scale=scale,
                                method="trf", max_nfev=max_nfev)
            nfev += int(sol.nfev)
            if best is None or sol.cost < best.cost:
                best = sol
        x, success, message = best.x, bool(best.success), str(best.message)
    else:
        x, success, message, nfev = x0, True, "no effects to fit", 0
    r = residuals(x)
    m, n = len(r), len(x)
    unc = [None] * n
    if n and m > n:
        J = jac(x, r)
        s2 = float(np.sum(r ** 2) / (m - n))
        try:
            cov = s2 * np.linalg.pinv(J.T @ J)
            unc = list(np.sqrt(np.clip(np.diag(cov), 0, None)))
        except np.linalg.LinAlgError:
            notes.append("the Jacobian is singular at the solution: no uncertainty")
    elif n:
        notes.append(f"{m} numbers for {n} parameters: no residual variance, no uncertainty")
    eff_out, k = [], 0
    for s, size in zip(specs, sizes):
        xs = x[k:k + size]
        params = s.to_params(xs)
        # delta method: each parameter's change for a 1-sigma change of each vector entry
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
        eff_out.append({"name": s.name, "parameters": params, "uncertainty": u_params})
        k += size
    after_fit = preds(entries_fit, x)
    before_held = preds(entries_heldout, base_x) if entries_heldout else np.zeros(0)
    after_held = preds(entries_heldout, x) if entries_heldout else np.zeros(0)
    rows = []
    for role, es, b, a in (("fit", entries_fit, before_fit, after_fit),
                           ("heldout", entries_heldout, before_held, after_held)):
        for e, pb, pa in zip(es, b, a):
            rows.append({"id": e.id, "kind": e.kind, "group": e.group, "role": role, "unit": e.unit,
                         "measured": float(e.value), "before": float(pb), "after": float(pa),
                         "ratio_before": float(pb / e.value), "ratio_after": float(pa / e.value)})

    def gap(role, key):
        rr = [r_ for r_ in rows if r_["role"] == role]
        return _factor(_log_ratios(np.array([r_[key] for r_ in rr]), np.array([r_["measured"] for r_ in rr])))

    lim = math.log(UNEXPLAINED_FACTOR)
    unexplained = [r_ for r_ in rows if not (math.isfinite(r_["ratio_after"]) and r_["ratio_after"] > 0
                                             and abs(math.log(r_["ratio_after"])) <= lim)]
    return FitResult(effects=eff_out, rows=rows,
                     gap_before={"fit": gap("fit", "before"), "heldout": gap("heldout", "before")},
                     gap_after={"fit": gap("fit", "after"), "heldout": gap("heldout", "after")},
                     unexplained=unexplained, config=config_of(x), success=success, message=message,
                     nfev=nfev, notes=notes)
