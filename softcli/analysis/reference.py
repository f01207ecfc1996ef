"""Reference data beside a run: a run's summary metrics matched to an evidence file's numbers, with ratios.

Pure functions: given an experiment (its file as a mapping, e.g. run.yaml's copy), its summary.json
(kind.summarize) and the entries of a reference-data file (softcli.analysis.evidence_schema, e.g.
data/thesis/measurements.yaml), `reference_rows` returns one row per reference number the run
measured the same way:

  stiffness   compliance_slope entries with the configuration's pressures, axis, load (pulley or
              hanging) and gain  <->  summary configurations.<name>.gains.<k>.compliance_mm_per_g
  tracking    tracking_rmse entries with the path's shape, size and height  <->  conditions.<path>.rmse_mm
  holding     holding_rmse entries with the path's shape, size and height, the load's kind, the grams
              and the gains  <->  paths.<path>.<g>g.rmse_mm.k=<kx/ky/kz>

Which matcher reads a kind's summary is the kind's own declaration, `reference_matcher` (a
function, or "module:function"), read from the experiment-kind registry when the rows are asked
for: stiffness_rows, tracking_rows and holding_rows here are the built-in kinds' matchers, and a
kind of a lab's package declares its own (a kind without one has no reference rows).

Each row: quantity (what and where, in words), run value, reference value, unit, ratio (run /
reference), id and source of the reference. A tracking or holding reference number belongs to the
model that commanded it (its E(p) offset delta_e_kpa); with `model_config` (the run's robot config)
only entries whose law is the run model's are matched, otherwise every entry of the same path.
"""
from __future__ import annotations

import math

__all__ = ["reference_rows", "matcher_of", "model_delta_e_kpa", "stiffness_rows", "tracking_rows", "holding_rows"]

_TOL = 1e-9


def _close(a, b, tol=1e-6) -> bool:
    return a is not None and b is not None and abs(float(a) - float(b)) <= tol


def _vec_close(a, b, tol=1e-6) -> bool:
    return len(a) == len(b) and all(_close(x, y, tol) for x, y in zip(a, b))


def _get(obj, key, default=None):
    if isinstance(obj, dict):
        return obj.get(key, default)
    return getattr(obj, key, default)


def _ratio(run, ref):
    if run is None or ref in (None, 0) or not (isinstance(run, (int, float)) and math.isfinite(run)):
        return None
    return float(run) / float(ref)


def model_delta_e_kpa(model_config, e_law) -> float | None:
    """The run model's E(p) as an offset of the reference file's law (None when the laws differ in shape)."""
    if model_config is None or e_law is None:
        return None
    m = _get(model_config, "modulus") or {}
    if _get(m, "law", "tanh") != "tanh":
        return None
    for k in ("b_kpa", "c", "d_per_bar"):
        if not _close(_get(m, k), _get(e_law, k), 1e-6):
            return None
    return float(_get(m, "a_kpa")) + float(_get(m, "delta_kpa", 0.0) or 0.0) - float(_get(e_law, "a_kpa"))


def _law_matches(entry, delta) -> bool:
    return delta is None or _close(_get(entry, "delta_e_kpa", 0.0), delta, 1e-3)


def _same_path(ref_path, path: dict) -> bool:
    """ref_path: an evidence PathSpec; path: the experiment's path mapping."""
    rp = ref_path.model_dump(exclude_none=True) if hasattr(ref_path, "model_dump") else dict(ref_path)
    if rp.get("shape") != path.get("shape"):
        return False
    for k in ("radius_m", "half_side_m", "half_length_m", "width_m", "height_m", "z_m", "n", "axis", "back_and_forth"):
        a, b = rp.get(k), path.get(k)
        if a is None or b is None:
            continue  # a size one side does not state is not a difference
        if isinstance(a, (int, float)) and not isinstance(a, bool):
            if not _close(a, b, 1e-6):
                return False
        elif a != b:
            return False
    return True


def _gain_key(gains) -> str:
    return "k=" + "/".join(f"{float(k):g}" for k in gains)


# ----------------------------------------------------------------------------- per kind
def stiffness_rows(exp, summary, entries, delta):
    """Matcher of the stiffness kind: compliance_slope entries."""
    rows = []
    cfgs = {c["name"]: c for c in (exp.get("configurations") or [])}
    for name, v in (summary.get("configurations") or {}).items():
        c = cfgs.get(name)
        if c is None:
            continue
        for g, r in (v.get("gains") or {}).items():
            k = float(r.get("gain_n_m", g))
            for e in entries:
                if (e.kind == "compliance_slope" and e.axis == c["axis"] and _close(e.gain_n_m, k)
                        and e.load == c.get("load", "pulley") and _vec_close(e.pressures_bar, c["pressures_bar"])):
                    rows.append(_row(f"compliance {c['axis']} at p = {tuple(c['pressures_bar'])} bar, k = {k:g} N/m "
                                     f"({name})", r.get("compliance_mm_per_g"), e))
    return rows


def tracking_rows(exp, summary, entries, delta):
    """Matcher of the tracking kind: tracking_rmse entries."""
    rows = []
    paths = {p["name"]: p for p in (exp.get("paths") or [])}
    for name, r in (summary.get("conditions") or {}).items():
        p = paths.get(name)
        if p is None:
            continue
        for e in entries:
            if e.kind == "tracking_rmse" and _same_path(e.path, p) and _law_matches(e, delta):
                rows.append(_row(f"tracking RMSE, {name} (z = {p.get('z_m')} m, delta E = "
                                 f"{_get(e, 'delta_e_kpa', 0.0):g} kPa)", r.get("rmse_mm"), e))
    return rows


def holding_rows(exp, summary, entries, delta):
    """Matcher of the holding kind: holding_rmse entries."""
    rows = []
    paths = {p["name"]: p for p in (exp.get("paths") or [])}
    load = exp.get("load") or {}
    for name, loads in (summary.get("paths") or {}).items():
        p = paths.get(name)
        if p is None:
            continue
        for gkey, v in (loads or {}).items():
            for kkey, val in (v.get("rmse_mm") or {}).items():
                for e in entries:
                    if (e.kind == "holding_rmse" and _same_path(e.path, p) and e.load.kind == load.get("kind")
                            and f"{e.load_g:g}g" == gkey and _gain_key(e.gains_n_m) == kkey and _law_matches(e, delta)):
                        rows.append(_row(f"holding RMSE, {name}, {gkey}, {kkey} N/m", val, e))
    return rows


def matcher_of(kind: str | None):
    """The reference matcher the experiment kind `kind` declares (None: none, or no such kind).

    matcher(experiment, summary metrics, entries, delta_e_kpa) -> rows. Read from the kind registry
    (softcli.registry; the kinds are a layer above this one, so by name, never imported)."""
    if not kind:
        return None
    from ..registry import registry, resolve_hook

    spec = registry("softcli.kinds").get(kind)
    return resolve_hook(getattr(spec, "reference_matcher", None), f"experiment kind {kind}: reference_matcher")


def _row(quantity, run_value, e) -> dict:
    rv = None if run_value is None else float(run_value)
    return {"quantity": quantity, "run": rv, "reference": float(e.value), "unit": e.unit,
            "ratio": _ratio(rv, e.value), "id": e.id, "source": e.source}


def reference_rows(experiment: dict, summary: dict, entries, model_config=None, e_law=None) -> list[dict]:
    """Rows (quantity, run, reference, unit, ratio = run / reference, id, source) for every reference
    entry the run's summary measured; [] for a kind without a matcher or nothing in common.

    experiment: the experiment file as a mapping (its `kind`, configurations or paths, load);
    summary: summary.json (its metrics, or the whole file with a "metrics" key);
    entries: the reference file's entries (load_evidence); model_config + e_law: the run's robot
    config and the reference file's e_law_fit, to match tracking and holding numbers of the same
    E(p) law only."""
    fn = matcher_of(experiment.get("kind"))
    if fn is None:
        return []
    s = summary.get("metrics", summary) if isinstance(summary, dict) else {}
    delta = model_delta_e_kpa(model_config, e_law)
    return fn(experiment, s, list(entries), delta)
