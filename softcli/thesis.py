"""`softcli thesis`: the thesis's robot, reproduced from the code.

One command regenerates every number docs/thesis.md and the README's thesis section quote:

1. the identification (softcli.analysis.evidence.diagnose_evidence on data/thesis/measurements.yaml
   with its default fit and held-out groups and candidate sets), with the readings of every
   contradicted or unstated condition;
2. the checks of the documents' claims against the code: the softening gains' admissibility for
   each controller model, the reach of the published tracking waypoints, the avoidance
   displacements the data file's own positions give, the hold time against the thesis's settling
   time.

It writes the JSON it used (data/thesis/identification.json), the identified robot config
(configs/robot-thesis.yaml: exactly what `softcli diagnose ... --write-config` writes for that
JSON) and rewrites the marked blocks of the documents:

    <!-- BEGIN GENERATED: <name> (softcli thesis) -->
    ...
    <!-- END GENERATED: <name> -->

`--from-json` re-renders from the committed JSON without fitting; `--check` only says whether the
documents (and the config) equal what the JSON renders (exit 1 if not).
"""
from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np

from .errors import InputError
from .serialize import plain, write_atomic

__all__ = ["DEFAULT_EVIDENCE", "DEFAULT_JSON", "DEFAULT_CONFIG", "DEFAULT_DOCS", "identify", "checks",
           "render_blocks", "apply_blocks", "stale", "json_text", "run"]

DEFAULT_EVIDENCE = "data/thesis/measurements.yaml"
DEFAULT_JSON = "data/thesis/identification.json"
DEFAULT_CONFIG = "configs/robot-thesis.yaml"
DEFAULT_DOCS = ("docs/thesis.md", "README.md")
SCHEMA = "softcli-thesis/1"

_BLOCK = re.compile(r"<!-- BEGIN GENERATED: (?P<name>[\w-]+) \(softcli thesis\) -->\n(?P<body>.*?)"
                    r"<!-- END GENERATED: (?P=name) -->", re.S)


# ----------------------------------------------------------------------------- identification
def identify(evidence=DEFAULT_EVIDENCE, config=None, root=".", progress=None) -> dict:
    """The identification and the checks, as one JSON-able dict (deterministic: no clock, no
    random state but the bootstrap's fixed seed)."""
    from .analysis.evidence import diagnose_evidence

    d = diagnose_evidence(evidence, config, write_config=None, progress=progress)
    d["written"] = None
    out = {"schema": SCHEMA, "command": "softcli thesis", "identification": d, "counts": counts(d),
           "checks": checks(d, root=root, evidence=evidence),
           "reconstruction": reconstruction_variants(d, evidence, root=root, progress=progress),
           "avoidance_run": avoidance_run(d, root=root, progress=progress)}
    out = plain(out)
    for name in SECTIONS:
        out[name] = plain(SECTIONS[name](out, evidence, root, progress))
    out["explained"] = plain(explain(out))
    return out


# the sections computed from the identification (a function of it, the data file and the configs), in
# the JSON's order; `python -m softcli.thesis --sections ...` recomputes some from the committed JSON
SECTIONS = {
    "stiffness_scan": lambda t, ev, root, say: stiffness_scan(t["identification"], t["counts"]["decided_readings"],
                                                              ev, root, progress=say),
    "controller_scan": lambda t, ev, root, say: controller_scan(t["identification"], t["counts"]["decided_readings"],
                                                                ev, root, progress=say),
    "implied_controller": lambda t, ev, root, say: implied_controller(t["identification"], ev, root),
    "bending_scan": lambda t, ev, root, say: bending_scan(t["identification"], ev, root, progress=say),
    "controller_fitted": lambda t, ev, root, say: controller_fitted(t, ev, root, progress=say),
    "family_scan": lambda t, ev, root, say: family_scan(t, ev, root, progress=say),
}


def refresh(sections, json_path=DEFAULT_JSON, evidence=DEFAULT_EVIDENCE, root=".", progress=None) -> dict:
    """Recompute `sections` (names of SECTIONS, or "reconstruction") of the committed JSON from its own
    identification, then `explained`, and write the JSON back (the documents: `softcli thesis
    --from-json`). What a full `softcli thesis` writes for them, as long as the identification it
    reaches is the committed one."""
    root = Path(root)
    jp = root / json_path
    t = json.loads(jp.read_text(encoding="utf-8"))
    allowed = list(SECTIONS) + ["reconstruction"]
    for name in sections:
        if name not in allowed:
            raise InputError(f"--sections: {name!r} is not a section; allowed {', '.join(allowed)}")
    for name in sections:
        if name == "reconstruction":
            t[name] = plain(reconstruction_variants(t["identification"], evidence, root=root, progress=progress))
        else:
            t[name] = plain(SECTIONS[name](t, evidence, root, progress))
    t.pop("explained", None)
    order = ["schema", "command", "identification", "counts", "checks", "reconstruction", "avoidance_run"] + list(SECTIONS)
    t = {k: t[k] for k in order if k in t} | {k: v for k, v in t.items() if k not in order}
    t["explained"] = plain(explain(t))
    write_atomic(jp, json_text(t))
    return t


def avoidance_run(d: dict, root=".", progress=None) -> dict:
    """experiments/thesis/avoidance.yaml's planar paths (circle, square; the helices are many times
    longer) run on the simulated rig whose true robot is the identified one, the controller's model
    configs/robot.yaml, the file's seed: the obstacle's displacement [mm] per path and strategy."""
    import tempfile

    import yaml

    from .analysis.evidence import identified_config_text
    from .experiments.runner import run_experiment
    from .experiments.spec import experiment_from_dict

    say = progress or (lambda m: None)
    root = Path(root).resolve()
    spec = yaml.safe_load((root / "experiments/thesis/avoidance.yaml").read_text())
    spec["runs"] = [r for r in spec["runs"] if r["path"]["shape"] in ("circle", "square")]
    spec["reference_data"] = str(root / "data/thesis/measurements.yaml")
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "robot-identified.yaml"
        cfg.write_text(identified_config_text(d, DEFAULT_EVIDENCE))
        spec["rig"] = {"robot": str(cfg)}
        say("avoidance run (circle and square) on the identified robot")
        exp = experiment_from_dict(spec, "experiments/thesis/avoidance.yaml (planar paths)")
        res = run_experiment(exp, None, robot_cfg_path=root / "configs/robot.yaml", out=str(Path(tmp) / "runs"),
                             progress=False, report=False)
    conds = (res.get("summary") or {}).get("conditions") or {}
    return {"status": res.get("status"), "paths": [r["path"]["name"] for r in spec["runs"]],
            "displacement_mm": {c: v.get("obstacle_displacement_mm") for c, v in conds.items()},
            "strategy": {c: v.get("strategy") for c, v in conds.items()}}


# the reconstruction's unstated values: each other reading within its range (docs/thesis.md says why)
RECONSTRUCTION_VARIANTS = (
    ("chamber offsets ±32°", {"chambers.offsets_deg": [-32.0, 0.0, 32.0]}),
    ("chamber offsets ±35°", {"chambers.offsets_deg": [-35.0, 0.0, 35.0]}),
    ("density 1150 kg/m³", {"robot.density_kg_m3": 1150.0}),
    ("Poisson ratio 0.45", {"robot.poisson_ratio": 0.45}),
    ("E(p) at the mean group pressure", {"modulus.pressure": "mean"}),
    # not one of the four unstated values: the thesis's IK reached its published paths, the
    # reconstruction's does not (it elongates under pressure); a model that elongates a third as much
    ("axial stiffness ×3 (the thesis's model elongating less)", {"effects.axial_stiffness_scale": {"factor": 3.0}}),
)


def _variant(base: dict, changes: dict) -> dict:
    import copy

    d = copy.deepcopy(base)
    for key, v in changes.items():
        if key == "chambers.offsets_deg":
            for g in d["chambers"]["groups"]:
                g["offsets_deg"] = list(v)
            continue
        sec, k = key.split(".")
        d[sec][k] = v
    return d


def reconstruction_variants(d: dict, evidence=DEFAULT_EVIDENCE, root=".", progress=None, variants=None) -> list:
    """The chosen effect set refitted on the fit rows with each unstated value of configs/robot.yaml
    read otherwise (RECONSTRUCTION_VARIANTS): the variant is the thesis's model, so it is the
    controller's model and the base of the candidate robot alike. Its fit gap, parameters and
    held-out figures (the held-out rows' unknowns as stated)."""
    from .analysis.evidence import FITTABLE, Simulator, fit, gap_parts, load_evidence
    from .config import load_robot_config, robot_config_from_dict
    from .errors import SoftcliError

    say = progress or (lambda m: None)
    root = Path(root)
    base = load_robot_config(root / "configs/robot.yaml").to_dict()
    entries = [e for e in load_evidence(root / evidence) if e.kind in FITTABLE]
    by_id = {e.id: e for e in entries}
    fit_rows = [by_id[i] for i in d["fit_ids"]]
    held = [by_id[i] for i in d["heldout_ids"]]
    lim = math.log(d["unexplained_factor"])
    out = [{"variant": "as configs/robot.yaml", "changes": {}, "gap_fit": d["gap_after"]["fit"],
            "parameters": {e["name"]: e["parameters"] for e in d["effects"]},
            "heldout": d["heldout_parts_after"], "within": d["within_heldout"],
            "ratios": {r["id"]: r["ratio_after"] for r in d["rows"] if r["role"] == "heldout"}}]
    for name, changes in (RECONSTRUCTION_VARIANTS if variants is None else variants):
        say(f"reconstruction variant: {name}")
        try:
            v = robot_config_from_dict(_variant(base, changes), f"variant {name}")
            res = fit(fit_rows, held, v, d["chosen"], nominal_config=v, simulator=Simulator(v))
        except SoftcliError as e:  # a variant the config refuses: recorded, not fatal
            out.append({"variant": name, "changes": changes, "error": str(e)})
            continue
        rows = [r for r in res.rows if r["role"] == "heldout"]
        out.append({"variant": name, "changes": changes, "gap_fit": res.gap_after["fit"],
                    "parameters": {e["name"]: e["parameters"] for e in res.effects},
                    "heldout": gap_parts([r["after"] for r in rows], [r["measured"] for r in rows]),
                    "within": sum(1 for r in rows if math.isfinite(r["ratio_after"]) and r["ratio_after"] > 0
                                  and abs(math.log(r["ratio_after"])) <= lim),
                    "ratios": {r["id"]: r["ratio_after"] for r in rows}})
    return out


# ----------------------------------------------------------------------------- what each row needs
# stiffness factors tried on every row without a gain (the chosen set's factor replaced, its other
# effects kept): which factor would put each row on the thesis's number
SCAN_FACTORS = (1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.5, 8.0, 10.0, 13.0, 16.0)
# the controller's model for the rows with a gain: configs/robot.yaml with its stiffness times these
# (1 is configs/robot.yaml itself; the identified robot's factor is the "controller = identified" column)
CONTROLLER_FACTORS = (1.0, 1.5, 2.0, 2.5, 3.0, 4.0)


def _fittable(root, evidence) -> dict:
    from .analysis.evidence import FITTABLE, load_evidence

    return {e.id: e for e in load_evidence(Path(root) / evidence) if e.kind in FITTABLE}


def _gain(e) -> bool:
    g = getattr(e, "gain_n_m", None)
    return (g != 0) if g is not None else any(getattr(e, "gains_n_m", None) or [])


def _decided_variants(e, decided: dict) -> list:
    """[(reading label, entry)]: the stated entry, and its reading under each decided inconsistency
    whose rows support a reading other than the stated one."""
    from .analysis.evidence_schema import readings

    out = [("stated", e)]
    for label, _src, variant, choice in readings(e, with_choice=True):
        ch = {i: lab for i, lab in choice.items() if lab != "stated"}
        if len(ch) == 1 and all(decided.get(i) == lab for i, lab in ch.items()):
            out.append((label, variant))
    return out


def _with_factor(cfg: dict, factor: float) -> dict:
    import copy

    c = copy.deepcopy(cfg)
    c.setdefault("effects", {})["stiffness_scale"] = {"factor": float(factor)}
    return c


def _needed(factors, ratios):
    """The factor at which log(ratio) crosses 0 (linear in log factor between grid points), or None."""
    pts = [(math.log(f), math.log(r)) for f, r in zip(factors, ratios)
           if isinstance(r, float) and math.isfinite(r) and r > 0]
    for (x0, y0), (x1, y1) in zip(pts, pts[1:]):
        if y0 == 0:
            return math.exp(x0)
        if y0 * y1 < 0:
            return math.exp(x0 - y0 * (x1 - x0) / (y1 - y0))
    return math.exp(pts[-1][0]) if pts and pts[-1][1] == 0 else None


def _closest(factors, ratios):
    ok = [(f, r) for f, r in zip(factors, ratios) if isinstance(r, float) and math.isfinite(r) and r > 0]
    if not ok:
        return None
    f, r = min(ok, key=lambda fr: abs(math.log(fr[1])))
    return {"factor": f, "ratio": r}


def stiffness_scan(d: dict, decided: dict, evidence=DEFAULT_EVIDENCE, root=".", factors=SCAN_FACTORS,
                   progress=None) -> dict:
    """Every row without a controller gain (fit and held out) predicted on the identified robot with its
    stiffness factor replaced by each of `factors` (commanded by configs/robot.yaml, as the rows are),
    under the stated reading and each decided one: the ratio to the thesis at each factor, the factor at
    which the row would equal the thesis (None: no factor in the range reaches it) and the closest."""
    from .analysis.evidence import Simulator
    from .config import load_robot_config

    say = progress or (lambda m: None)
    sim = Simulator(load_robot_config(Path(root) / "configs/robot.yaml"))
    by_id = _fittable(root, evidence)
    ids = [i for i in d["fit_ids"] + d["heldout_ids"] if not _gain(by_id[i])]
    rows = []
    say(f"stiffness scan: {len(ids)} rows without a gain x {len(factors)} factors")
    for i in ids:
        for label, e in _decided_variants(by_id[i], decided):
            ratios = [float(sim.predict(e, _with_factor(d["identified_config"], f))) / float(e.value) for f in factors]
            rows.append({"id": i, "reading": label, "ratios": ratios, "needed_factor": _needed(factors, ratios),
                         "closest": _closest(factors, ratios)})
    eff = {x["name"]: x for x in d["effects"]}
    s = eff.get("stiffness_scale")
    return {"factors": list(factors), "rows": rows,
            "chosen_factor": s["parameters"]["factor"] if s else 1.0,
            "chosen_factor_sd": s["uncertainty"]["factor"] if s else None}


def controller_scan(d: dict, decided: dict, evidence=DEFAULT_EVIDENCE, root=".", factors=CONTROLLER_FACTORS,
                    kinds=("compliance_slope",), progress=None) -> dict:
    """The rows with a controller gain (of `kinds`) on the identified robot, with the thesis's controller's
    model taken as configs/robot.yaml with its stiffness times each of `factors` (its compliance divided
    by about that factor), under the stated reading and each decided one. The thesis states its
    controller used its own model; these are the readings in which that model's compliance was off."""
    from .analysis.evidence import Simulator
    from .config import load_robot_config

    say = progress or (lambda m: None)
    base = load_robot_config(Path(root) / "configs/robot.yaml").to_dict()
    sims = [Simulator(_with_factor(base, f)) for f in factors]
    by_id = _fittable(root, evidence)
    ids = [i for i in d["fit_ids"] + d["heldout_ids"] if _gain(by_id[i]) and by_id[i].kind in kinds]
    say(f"controller scan: {len(ids)} rows with a gain x {len(factors)} controller models")
    rows = []
    for i in ids:
        for label, e in _decided_variants(by_id[i], decided):
            ratios = [float(s.predict(e, d["identified_config"])) / float(e.value) for s in sims]
            rows.append({"id": i, "reading": label, "ratios": ratios, "needed_factor": _needed(factors, ratios),
                         "closest": _closest(factors, ratios)})
    return {"factors": list(factors), "kinds": list(kinds), "rows": rows}


# the bending-angle errors compare the commanding model's E(p) with the robot's: the two effects of
# the registry that change E(p), each tried on the identified robot on those rows
BENDING_SCANS = (("modulus_offset", "delta_kpa", (-30.0, -15.0, 0.0, 15.0, 30.0, 45.0, 60.0, 90.0)),
                 ("modulus_shape", "high_kpa", (-90.0, -60.0, -30.0, 0.0, 30.0, 60.0, 90.0)))


def bending_scan(d: dict, evidence=DEFAULT_EVIDENCE, root=".", scans=BENDING_SCANS, progress=None) -> dict:
    """The bending-angle error rows on the identified robot with each effect of `scans` added at each
    value (commanded by configs/robot.yaml): the ratio to the thesis at each value."""
    import copy

    from .analysis.evidence import Simulator
    from .config import load_robot_config

    sim = Simulator(load_robot_config(Path(root) / "configs/robot.yaml"))
    by_id = _fittable(root, evidence)
    ids = [i for i in d["heldout_ids"] if by_id[i].kind == "bending_angle_error"]
    out = []
    for name, param, values in scans:
        rows = []
        for i in ids:
            ratios = []
            for v in values:
                c = copy.deepcopy(d["identified_config"])
                c.setdefault("effects", {})[name] = {param: float(v)}
                ratios.append(float(sim.predict(by_id[i], c)) / float(by_id[i].value))
            rows.append({"id": i, "ratios": ratios})
        out.append({"effect": name, "parameter": param, "values": list(values), "rows": rows})
    return {"scans": out}


def controller_fitted(t: dict, evidence=DEFAULT_EVIDENCE, root=".", progress=None) -> dict:
    """One model for every row with a gain: the controller's model configs/robot.yaml stiffened by the
    factor that Table 6 configuration 1's gain rows choose in the controller scan (the fit group's
    rows; _scan_fit), the holding rows with a gain predicted with it too, every row under its decided
    reading. Counted on all held-out rows, and apart on those not used to choose the factor."""
    fitted = _scan_fit(t, "controller_scan")
    if fitted is None:
        return {}
    f, j = fitted
    d = t["identification"]
    hold = controller_scan(d, t["counts"]["decided_readings"], evidence, root, factors=(f,), kinds=("holding_rmse",),
                           progress=progress)
    ratios = {}
    for key, rows, col in (("controller_scan", t["controller_scan"]["rows"], j), ("holding", hold["rows"], 0)):
        want = {i: c["reading"] for i, c in t["counts"]["ids"].items()}
        for r in rows:
            if r["reading"] == want.get(r["id"], "stated") or (r["reading"] == "stated" and r["id"] not in ratios):
                ratios[r["id"]] = r["ratios"][col]
    lim = d["unexplained_factor"]
    group = {r["id"]: r["group"] for r in d["rows"]}
    held = [r for r in d["rows"] if r["role"] == "heldout"]
    per = {r["id"]: ratios.get(r["id"], t["counts"]["ids"][r["id"]]["ratio"]) for r in held}
    used = [r["id"] for r in held if group[r["id"]] in d["fit_groups"]]
    return {"factor": f, "ratios": per, "used_to_fit": used,
            "within": sum(_within(v, lim) for v in per.values()),
            "within_not_used": sum(_within(v, lim) for i, v in per.items() if i not in used),
            "n_not_used": len(per) - len(used)}


# two effects at once on the rows without a gain: whether a pressure-dependent stiffness (modulus_shape:
# E changed at p_max, not at 0 bar) with a stiffness factor serves the fit rows and the holding rows together
FAMILY_SCAN = (("stiffness_scale", "factor", (2.0, 2.5, 3.0, 3.5, 4.0)),
               ("modulus_shape", "high_kpa", (-90.0, -60.0, -30.0, 0.0, 30.0, 60.0)))


def family_scan(t: dict, evidence=DEFAULT_EVIDENCE, root=".", grid=FAMILY_SCAN, progress=None) -> dict:
    """Every row without a gain (its decided reading) on configs/robot.yaml with the two effects of `grid`
    at every pair of values (commanded by configs/robot.yaml): per pair, the ratio of each row. The fit
    rows choose the pair (the smallest sum of squared log-ratios); the held-out rows are its figure."""
    import copy

    from .analysis.evidence import Simulator
    from .config import load_robot_config

    say = progress or (lambda m: None)
    d = t["identification"]
    base = load_robot_config(Path(root) / "configs/robot.yaml").to_dict()
    sim = Simulator(base)
    by_id = _fittable(root, evidence)
    decided = t["counts"]["decided_readings"]
    entries = []
    for i in d["fit_ids"] + d["heldout_ids"]:
        if not _gain(by_id[i]):
            vs = _decided_variants(by_id[i], decided)
            entries.append((i, vs[-1][0], vs[-1][1]))  # the decided reading where there is one
    (n1, p1, v1), (n2, p2, v2) = grid
    say(f"family scan: {len(entries)} rows without a gain x {len(v1)} x {len(v2)} ({n1}, {n2})")
    points = []
    for a in v1:
        for b in v2:
            c = copy.deepcopy(base)
            c["effects"] = {n1: {p1: float(a)}, n2: {p2: float(b)}}
            points.append({n1: a, n2: b, "ratios": {i: float(sim.predict(e, c)) / float(e.value) for i, _, e in entries}})
    return {"effects": [[n1, p1, list(v1)], [n2, p2, list(v2)]], "readings": {i: lab for i, lab, _ in entries},
            "points": points}


def implied_controller(d: dict, evidence=DEFAULT_EVIDENCE, root=".") -> dict:
    """Closed form, from the thesis's own numbers: under the virtual-spring law with a controller whose
    kinematics match the robot's (S = I), the slope at gain k is C / (1 + c k), C the robot's slope at
    k = 0 and c the controller model's compliance on that axis [m/N]. So each row with a gain says which
    controller compliance c = (C / C_k - 1) / k the thesis's controller acted with; beside it, the
    compliance on that axis of configs/robot.yaml and of the identified robot at that configuration, and
    whether the row's gain is stable (1 + c k > 0) with each."""
    from .config import load_robot_config, robot_config_from_dict
    from .model import RobotModel

    by_id = _fittable(root, evidence)
    models = {"configs/robot.yaml": RobotModel(load_robot_config(Path(root) / "configs/robot.yaml")),
              "identified": RobotModel(robot_config_from_dict(d["identified_config"], "identified robot"))}
    k0 = {(tuple(e.pressures_bar), e.axis): e for e in by_id.values()
          if e.kind == "compliance_slope" and e.gain_n_m == 0}
    cache, rows = {}, []
    for i in d["fit_ids"] + d["heldout_ids"]:
        e = by_id[i]
        if e.kind != "compliance_slope" or e.gain_n_m == 0 or (tuple(e.pressures_bar), e.axis) not in k0:
            continue
        ref = k0[(tuple(e.pressures_bar), e.axis)]
        a = "xyz".index(e.axis)
        model_c = {}
        for name, m in models.items():
            key = (name, tuple(e.pressures_bar))
            if key not in cache:
                m.reset()
                cache[key] = np.asarray(m.forward(list(e.pressures_bar), compliance=True, warm=False).compliance)
            model_c[name] = float(cache[key][a, a])
        c = (float(ref.value) / float(e.value) - 1.0) / float(e.gain_n_m)  # [m/N], k in N/m
        rows.append({"id": i, "k0_id": ref.id, "gain_n_m": float(e.gain_n_m), "implied_m_per_n": c,
                     "model_m_per_n": model_c,
                     "stable": {n: bool(1.0 + cm * e.gain_n_m > 0) for n, cm in model_c.items()}})
    return {"rows": rows}


def _pos(r) -> bool:
    return isinstance(r, (int, float)) and not isinstance(r, bool) and math.isfinite(r) and r > 0


def _alternatives(t: dict) -> list:
    """Every tested alternative to the chosen model's prediction, as [(label, {row id: ratio}, whole)]
    (whole: it gives every row it changes, so it can be counted as one model): the
    identified controller, the other candidate sets, every reading of an unknown (with either
    controller), each reconstruction variant, each controller model of the controller scan and each
    stiffness factor of the stiffness scan (with its decided readings)."""
    d = t["identification"]
    alts: dict = {}

    partial = set()  # the scans cover only the rows of their kind: not single models

    def put(label, rid, r, whole=True):
        alts.setdefault(label, {})[rid] = r
        if not whole:
            partial.add(label)

    for r in d["rows"]:
        if "after_identified_controller" in r:
            put("controller = identified", r["id"], r["ratio_after_identified_controller"])
    for c in d["candidates"]:
        if c["effects"] != d["chosen"]:
            for rid, r in c["ratios"].items():
                put(" + ".join(c["effects"]), rid, r)
    for row in (d.get("unknowns") or {}).get("rows", []):
        for x in row["readings"][1:]:
            put(x["reading"], row["id"], x["ratio"])
            if "ratio_identified_controller" in x:
                put(x["reading"] + ", controller = identified", row["id"], x["ratio_identified_controller"], whole=False)
    for v in t.get("reconstruction") or []:
        if v.get("changes") and v.get("ratios"):
            for rid, r in v["ratios"].items():
                put("reconstruction: " + v["variant"], rid, r)
    for key, what in (("controller_scan", "controller = configs/robot.yaml, stiffness ×"), ("stiffness_scan", "stiffness ×")):
        s = t.get(key)
        for row in (s or {}).get("rows", []):
            for f, r in zip(s["factors"], row["ratios"]):
                put(f"{what}{f:g}" + ("" if row["reading"] == "stated" else f", {row['reading']}"), row["id"], r, whole=False)
    cf = t.get("controller_fitted") or {}
    if cf.get("ratios"):
        for rid, r in cf["ratios"].items():
            put(f"controller = configs/robot.yaml, stiffness ×{cf['factor']:g} (chosen by Table 6 configuration 1's "
                f"gain rows), decided readings", rid, r)
    for s in (t.get("bending_scan") or {}).get("scans", []):
        for row in s["rows"]:
            for v, r in zip(s["values"], row["ratios"]):
                put(f"{s['effect']} {s['parameter']} = {v:g}", row["id"], r, whole=False)
    return [(lab, rs, lab not in partial) for lab, rs in alts.items()]


def _row_class(r) -> str:
    """A row's class of number (as the by-class table names them), from its kind and whether it has a gain."""
    gain = "with a gain" if "after_identified_controller" in r else "k = 0"
    return {"compliance_slope": f"compliance, {gain}", "tracking_rmse": "tracking RMSE",
            "holding_rmse": f"holding RMSE, {gain}", "bending_angle_error": "bending-angle error"}.get(r["kind"], r["kind"])


def explain(t: dict) -> dict:
    """Every held-out row: the thesis's number, the chosen model's ratio (the held-out figure), the
    ratio with the decided readings and the identified controller, the stiffness factor (rows without
    a gain) or the controller's stiffness factor (rows with one) at which it would equal the thesis,
    which tested alternatives put it within x/÷ the factor and the closest one. A function of the rest of
    the JSON only. `single` ranks the alternatives as single models: each row it does not change keeps
    the chosen model's ratio."""
    d = t["identification"]
    lim = d["unexplained_factor"]
    cnt = t["counts"]["ids"]
    alts = _alternatives(t)
    held = [r for r in d["rows"] if r["role"] == "heldout"]
    whole = {lab for lab, _, w in alts if w}
    scans = {k: {(x["id"], x["reading"]): x for x in (t.get(k) or {}).get("rows", [])}
             for k in ("stiffness_scan", "controller_scan")}
    rows = []
    for r in held:
        rid, c = r["id"], cnt[r["id"]]
        fin = [(lab, rs[rid]) for lab, rs, _ in alts if rid in rs and _pos(rs[rid])]
        best = min(fin, key=lambda lx: abs(math.log(lx[1]))) if fin else None
        need = {}
        for k, sc in scans.items():
            x = sc.get((rid, c["reading"])) or sc.get((rid, "stated"))
            if x:
                need[k] = {"reading": x["reading"], "needed_factor": x["needed_factor"], "closest": x["closest"]}
                st = sc.get((rid, "stated"))
                if st is not x and st is not None:
                    need[k]["stated_needed_factor"] = st["needed_factor"]
                    need[k]["stated_closest"] = st["closest"]
        within_under = [lab for lab, x in fin if _within(x, lim)]
        whole_under = [lab for lab in within_under if lab in whole]
        rows.append({"id": rid, "class": _row_class(r), "measured": r["measured"], "unit": r["unit"],
                     "ratio": r["ratio_after"],
                     "within": _within(r["ratio_after"], lim), "reading": c["reading"],
                     "ratio_decided_identified": c["ratio_identified_controller"],
                     "within_decided_identified": c["supported_readings_identified_controller"],
                     "needs": need, "n_tested": len(fin) + 1, "within_under": within_under,
                     "within_under_single_models": whole_under,
                     "closest": {"label": best[0], "ratio": best[1]} if best else None})
    single = []
    for lab, rs, whole in alts:
        if not whole:
            continue
        n = sum(1 for r in held if _within(rs[r["id"]] if r["id"] in rs else r["ratio_after"], lim))
        single.append({"label": lab, "within": n, "rows_changed": sum(1 for r in held if r["id"] in rs)})
    single.sort(key=lambda s: (-s["within"], s["label"]))
    return {"n": len(held), "n_alternatives": len(alts), "rows": rows,
            "within": sum(x["within"] for x in rows),
            "within_decided_identified": sum(bool(x["within_decided_identified"]) for x in rows),
            "within_some_tested": sum(1 for x in rows if x["within"] or x["within_under"]),
            "within_some_single_model": sum(1 for x in rows if x["within"] or x["within_under_single_models"]),
            "outside_every_tested": [x["id"] for x in rows if not x["within"] and not x["within_under"]],
            "single": single[:8]}


def _ok(r, lim):
    return isinstance(r, (int, float)) and not isinstance(r, bool) and math.isfinite(r) and r > 0 \
        and abs(math.log(r)) <= math.log(lim)


def counts(d: dict) -> dict:
    """Held-out numbers within x/÷ the factor: as stated (the held-out figure), and, NOT held-out
    figures (chosen on these same rows), with the rows with a gain commanded by the identified
    robot, with each inconsistency read as its rows support where that is decided, and both."""
    lim = d["unexplained_factor"]
    held = [r for r in d["rows"] if r["role"] == "heldout"]
    u = d.get("unknowns") or {"rows": [], "issues": []}
    decided = {it["issue"]: it["supported"] for it in u["issues"] if it.get("decided") and it["supported"] != "stated"}
    readings = {row["id"]: row["readings"] for row in u["rows"]}

    def reading_of(rid):
        rs = readings.get(rid) or []
        want = {i: lab for i, lab in decided.items() if any(i in x["choice"] for x in rs)}
        if not want:
            return None
        for x in rs:
            if all(x["choice"].get(i) == lab for i, lab in want.items()) and all(
                    lab == "stated" for i, lab in x["choice"].items() if i not in want):
                return x
        return None

    out = {"n": len(held), "stated": 0, "identified_controller": 0, "supported_readings": 0,
           "supported_readings_identified_controller": 0, "decided_readings": decided, "ids": {}}
    for r in held:
        ic = r.get("ratio_after_identified_controller", r["ratio_after"]) if "after_identified_controller" in r \
            else r["ratio_after"]
        x = reading_of(r["id"])
        sr = x["ratio"] if x else r["ratio_after"]
        sri = (x.get("ratio_identified_controller", sr) if x else ic) if "after_identified_controller" in r else sr
        flags = {"stated": _ok(r["ratio_after"], lim), "identified_controller": _ok(ic, lim),
                 "supported_readings": _ok(sr, lim), "supported_readings_identified_controller": _ok(sri, lim)}
        for k, v in flags.items():
            out[k] += int(v)
        out["ids"][r["id"]] = {"reading": x["reading"] if x else "stated", "ratio": sr,
                               "ratio_identified_controller": sri, **flags}
    return out


def json_text(d: dict) -> str:
    """The JSON as written: keys in the order the code builds them (deterministic), so that the
    identified config read back from it has the sections in a robot config's order."""
    return json.dumps(plain(d), indent=1, allow_nan=False) + "\n"


# ----------------------------------------------------------------------------- checks of claims
def _cfg(d):
    from .config import robot_config_from_dict

    return robot_config_from_dict(d, "identified robot")


def checks(d: dict, root=".", evidence=DEFAULT_EVIDENCE) -> dict:
    root = Path(root)
    return {"softening": _softening(d, root), "reach": _reach(root), "avoidance": _avoidance(root, evidence),
            "settling": _settling(root, evidence), "unstated": _unstated(root)}


def _softening(d: dict, root: Path) -> dict:
    """For experiments/thesis/stiffness-softening.yaml: at each configuration, is every gain
    admissible (K_nat + K_d positive definite) for each controller model, and the smallest
    admissible gain on the loaded axis."""
    import yaml

    from .config import load_robot_config
    from .control import natural_stiffness, smallest_admissible_gain
    from .model import RobotModel

    spec = yaml.safe_load((root / "experiments/thesis/stiffness-softening.yaml").read_text())
    models = {"configs/robot.yaml": load_robot_config(root / "configs/robot.yaml"),
              "identified (configs/robot-thesis.yaml)": _cfg(d["identified_config"])}
    out = {}
    for name, cfg in models.items():
        m = RobotModel(cfg)
        rows = []
        for c in spec["configurations"]:
            a = "xyz".index(c["axis"])
            fr = m.forward(c["pressures_bar"], compliance=True, warm=False)
            K_nat = natural_stiffness(fr.compliance)
            for k in c["gains_n_m"]:
                if k >= 0:
                    continue
                K = np.zeros((3, 3))
                K[a, a] = k
                lam = float(np.linalg.eigvalsh(0.5 * (K_nat + K_nat.T) + K).min())
                rows.append({"configuration": c["name"], "axis": c["axis"], "gain_n_m": float(k),
                             "admissible": lam > 0, "smallest_admissible_n_m":
                             float(smallest_admissible_gain(K_nat, K, a))})
        out[name] = {"rows": rows, "refused": any(not r["admissible"] for r in rows)}
    return out


def _reach(root: Path) -> dict:
    """The published tracking waypoints (experiments/thesis/tracking.yaml) against the controller's
    model (configs/robot.yaml): IK error of every waypoint, how many are out of reach (> 0.1 mm)."""
    import yaml

    from .config import load_robot_config
    from .experiments.paths import make_path
    from .model import RobotModel

    spec = yaml.safe_load((root / "experiments/thesis/tracking.yaml").read_text())
    m = RobotModel(load_robot_config(root / "configs/robot.yaml"))
    paths, allerr = [], []
    for p in spec["paths"]:
        args = {k: v for k, v in p.items() if k != "name"}
        pts = make_path(args)
        m.reset()
        err = []
        for q in pts:
            r = m.inverse(q)
            if not r.converged and r.error_m > 1e-3:
                r2 = m.inverse(q, warm=False)
                r = r2 if r2.error_m < r.error_m else r
            err.append(r.error_m * 1e3)
        err = np.array(err)
        allerr += list(err)
        paths.append({"name": p["name"], "n": int(len(pts)), "unreachable": int((err > 0.1).sum()),
                      "ik_error_min_mm": float(err.min()), "ik_error_max_mm": float(err.max())})
    allerr = np.array(allerr)
    return {"threshold_mm": 0.1, "paths": paths, "n": int(len(allerr)), "unreachable": int((allerr > 0.1).sum()),
            "ik_error_min_mm": float(allerr.min()), "ik_error_max_mm": float(allerr.max())}


def _avoidance(root: Path, evidence) -> dict:
    """Obstacle displacements [mm] from the data file's own positions: |displaced - initial| per
    trial, per path; 0 where the thesis reports the obstacle unmoved (region softening)."""
    from .analysis.evidence_schema import load_evidence

    es = [e for e in load_evidence(root / evidence) if e.kind == "obstacle_position"]
    out = {}
    for e in es:
        out.setdefault(e.path_shape, {"initial_m": None, "displaced_mm": [], "softened_mm": None})
    for e in es:
        if e.state == "initial":
            out[e.path_shape]["initial_m"] = list(e.value)
    for e in es:
        o = out[e.path_shape]
        p0 = np.asarray(o["initial_m"], float)
        dmm = float(np.linalg.norm(np.asarray(e.value, float) - p0) * 1e3)
        if e.state == "displaced":
            o["displaced_mm"].append(dmm)
        elif e.state == "unmoved":
            o["softened_mm"] = dmm
    import yaml

    spec = yaml.safe_load((root / "experiments/thesis/avoidance.yaml").read_text())
    in_file = [r["path"]["shape"] for r in spec["runs"]]
    for shape, o in out.items():
        o["min_mm"], o["max_mm"] = min(o["displaced_mm"]), max(o["displaced_mm"])
        o["in_avoidance_yaml"] = shape in in_file
    return out


def _settling(root: Path, evidence) -> dict:
    import yaml

    from .analysis.evidence_schema import load_evidence

    e = next(e for e in load_evidence(root / evidence) if e.kind == "settling_time")
    files = {}
    for name in ("stiffness.yaml", "stiffness-softening.yaml"):
        spec = yaml.safe_load((root / "experiments/thesis" / name).read_text())
        hold, frac = float(spec["hold_s"]), float(spec.get("settle_fraction", 0.5))
        files[name] = {"hold_s": hold, "settle_fraction": frac, "averaged_from_s": hold * (1 - frac),
                       "averages_after_settling": hold * (1 - frac) >= float(e.value)}
    return {"thesis_settling_s": float(e.value), "source": e.source, "files": files}


def _unstated(root: Path) -> dict:
    """The values of configs/robot.yaml that the thesis does not state (the reconstruction's)."""
    from .config import load_robot_config

    c = load_robot_config(root / "configs/robot.yaml")
    return {"chamber_offsets_deg": [list(g.offsets_deg) for g in c.chambers.groups],
            "density_kg_m3": float(c.robot.density_kg_m3), "poisson_ratio": float(c.robot.poisson_ratio),
            "modulus_pressure": str(c.modulus.pressure), "solver_steps": int(c.solver.steps)}


# ----------------------------------------------------------------------------- rendering
def _f(v, nd=3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if v == 0:
        return "0"
    if abs(v) < 1e-3:
        return f"{v:.2g}"
    return f"{v:.{nd}g}"


def _params(p: dict, u: dict | None = None) -> str:
    out = []
    for name, ps in p.items():
        for k, v in ps.items():
            s = f"{name}: {k} = {_f(v)}"
            if u and u.get(name) and u[name].get(k) is not None:
                s += f" ± {_f(u[name][k], 2)}"
            out.append(s)
    return "; ".join(out)


def _ratio(r):
    return _f(r)


def _within(r, lim=1.3):
    return r is not None and isinstance(r, float) and math.isfinite(r) and r > 0 and abs(math.log(r)) <= math.log(lim)


def render_blocks(t: dict) -> dict:
    """Every generated block's text, a function of the JSON only."""
    d, c = t["identification"], t["checks"]
    lim = d["unexplained_factor"]
    B = {}
    sel = d["selection"]
    ch = d["candidates"][sel["chosen_index"]]
    nh = d["n_heldout"]
    hb = _parts_before(d)
    ha = d["heldout_parts_after"]
    # ---- headline
    B["headline"] = "\n".join([
        f"- Chosen effect set: **{' + '.join(d['chosen'])}** ({ch['n_parameters']} parameter"
        f"{'s' if ch['n_parameters'] != 1 else ''}): {_params({e['name']: e['parameters'] for e in d['effects']}, {e['name']: e['uncertainty'] for e in d['effects']})} (± 1σ from the fit's Jacobian and residual).",
        f"- Fit rows ({len(d['fit_ids'])} numbers): gap {_f(d['gap_before']['fit'])} → {_f(d['gap_after']['fit'])}.",
        f"- Held-out rows ({nh} numbers): gap {_f(hb['gap'])} → {_f(ha['gap'])} on the rows with a steady state "
        f"({hb['n_finite']} → {ha['n_finite']} of them); rows without a steady state: {hb['n_no_steady_state']} → "
        f"{ha['n_no_steady_state']}; rows predicted as exactly 0: {hb['n_zero']} → {ha['n_zero']}.",
        f"- Held-out numbers within ×/÷{lim:g} of the thesis: **{d['within_heldout']} of {nh}** with "
        f"`configs/robot.yaml` as the controller's model; {d['within_heldout_identified_controller']} of {nh} "
        f"when the rows with a gain are commanded by the identified robot instead.",
        f"- Not held-out figures (the readings and the controller are chosen on these same rows): with each "
        f"inconsistency read as its rows decidedly support ({_decided(t)}), {t['counts']['supported_readings']} of "
        f"{nh}; with that and the identified controller, "
        f"{t['counts']['supported_readings_identified_controller']} of {nh}.",
    ]) + "\n"
    # ---- candidates
    L = ["| effect set | parameters | fit gap | held-out gap on the common rows | excess over the smallest (± sd) | tied | own finite rows: gap | without a steady state | within ×/÷%g | fitted values |" % lim,
         "| --- | ---: | ---: | ---: | ---: | --- | ---: | ---: | ---: | --- |"]
    for i, cc in enumerate(d["candidates"]):
        name = " + ".join(cc["effects"]) + (" (chosen)" if i == sel["chosen_index"] else "")
        L.append(f"| {name} | {cc['n_parameters']} | {_f(cc['gap_fit'])} | {_f(cc['gap_common'])} | "
                 f"{_f(cc['excess_over_best'], 2)} ± {_f(cc['excess_sd'], 2)} | {_f(cc['tied_with_best'])} | "
                 f"{_f(cc['gap_finite'])} | {cc['n_no_steady_state']} | {cc['within']}/{nh} | "
                 f"{_params(cc['parameters'])} |")
    L.append("")
    L.append(f"The common rows are the {sel['n_common']} held-out numbers that every set predicts with a steady "
             f"state; the sd is over {sel['bootstrap']} paired bootstrap resamples of them (seed {sel['seed']}).")
    B["candidates"] = "\n".join(L) + "\n"
    # ---- every row
    L = ["| id | role | thesis | unit | before | ratio | after | ratio | after, controller = identified | ratio |",
         "| --- | --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in d["rows"]:
        has = "after_identified_controller" in r
        L.append(f"| {r['id']} | {r['role']} | {_f(r['measured'])} | {r['unit']} | {_f(r['before'])} | "
                 f"{_ratio(r['ratio_before'])} | {_f(r['after'])} | {_ratio(r['ratio_after'])} | "
                 f"{_f(r['after_identified_controller']) if has else ''} | "
                 f"{_ratio(r['ratio_after_identified_controller']) if has else ''} |")
    B["rows"] = "\n".join(L) + "\n"
    # ---- by class
    L = [f"| role | numbers | within ×/÷{lim:g} before | after | after, controller = identified |",
         "| --- | --- | ---: | ---: | ---: |"]
    for k in d["by_class"]:
        L.append(f"| {k['role']} | {k['class']} ({k['n']}) | {k['within_before']} | {k['within_after']} | "
                 f"{k['within_after_identified_controller']} |")
    B["by-class"] = "\n".join(L) + "\n"
    # ---- off rows
    B["off"] = _off_block(d, lim)
    # ---- unknowns
    B["unknowns"] = _unknowns_block(d, lim)
    # ---- checks
    B["checks"] = _checks_block(c)
    B["avoidance-run"] = _avoidance_run_block(t.get("avoidance_run"), c)
    B["unstated"] = _unstated_block(c["unstated"])
    B["reconstruction"] = _reconstruction_block(t.get("reconstruction") or [], d)
    B["per-row"] = _per_row_block(t)
    B["stiffness-scan"] = _stiffness_scan_block(t)
    B["controller"] = _controller_block(t)
    B["open-conditions"] = _open_conditions_block(t)
    B["bending-scan"] = _bending_scan_block(t)
    B["family-scan"] = _family_scan_block(t)
    B["readme"] = _readme_block(d, c, hb, ha, lim, t.get("explained"), t.get("controller_fitted"))
    return B


def _decided(t) -> str:
    dd = t["counts"]["decided_readings"]
    return "; ".join(f"{i}: {lab}" for i, lab in dd.items()) or "none"


def _parts_before(d):
    from .analysis.evidence import gap_parts

    held = [r for r in d["rows"] if r["role"] == "heldout"]
    return gap_parts([r["before"] for r in held], [r["measured"] for r in held])


def _best_reading(d, rid):
    u = d.get("unknowns") or {}
    for row in u.get("rows", []):
        if row["id"] == rid:
            ok = [x for x in row["readings"][1:] if isinstance(x["ratio"], float) and math.isfinite(x["ratio"]) and x["ratio"] > 0]
            if ok:
                best = min(ok, key=lambda x: abs(math.log(x["ratio"])))
                return best
    return None


def _off_block(d, lim) -> str:
    L = ["| id | thesis | after / thesis | controller = identified | closest other reading of its conditions | "
         "closest candidate set |", "| --- | ---: | ---: | ---: | --- | --- |"]
    for r in d["rows"]:
        if r["role"] != "heldout" or _within(r["ratio_after"], lim):
            continue
        has = "after_identified_controller" in r
        ci = r.get("ratio_after_identified_controller")
        b = _best_reading(d, r["id"])
        cs = [(c["ratios"].get(r["id"]), " + ".join(c["effects"])) for c in d["candidates"]]
        cs = [(x, n) for x, n in cs if isinstance(x, float) and math.isfinite(x) and x > 0]
        best_c = min(cs, key=lambda xn: abs(math.log(xn[0]))) if cs else None
        L.append(f"| {r['id']} | {_f(r['measured'])} {r['unit']} | {_ratio(r['ratio_after'])} | "
                 f"{_ratio(ci) if has else ''} | "
                 f"{(b['reading'] + ': ' + _ratio(b['ratio'])) if b else ''} | "
                 f"{(best_c[1] + ': ' + _ratio(best_c[0])) if best_c else 'none has a steady state'} |")
    return "\n".join(L) + "\n"


def _unknowns_block(d, lim) -> str:
    u = d.get("unknowns")
    if not u:
        return "No unknowns were evaluated.\n"
    L = [f"σ (rms log-ratio of the chosen set on the held-out rows without unknowns) = {_f(u['sigma_log'])}.", "",
         "| inconsistency | reading | rows | without a steady state | gap | within ×/÷%g | supported |" % lim,
         "| --- | --- | ---: | ---: | ---: | ---: | --- |"]
    for it in u["issues"]:
        for rd in it["readings"]:
            sup = ""
            if rd["reading"] == it["supported"]:
                sup = "**yes**, decided" if it.get("decided") else "yes, not decided (within the noise)"
            L.append(f"| {it['issue']} | {rd['reading']} | {rd['n']} | {rd['n_no_steady_state']} | {_f(rd['gap'])} | "
                     f"{rd['within']} | {sup} |")
    fr = u.get("fit_readings") or []
    if fr:
        L += ["", "Fit rows read otherwise (the chosen set refitted with that row under the other reading):", ""]
        for x in fr:
            L.append(f"- {x['id']} read as {x['reading']}: fit gap {_f(x['gap_fit'])} (stated: "
                     f"{_f(d['gap_after']['fit'])}), that row {_f(x['ratio'])} × the thesis, "
                     f"{_params(x['parameters'])}.")
    return "\n".join(L) + "\n"


def _checks_block(c) -> str:
    L = ["**The softening gains** (`experiments/thesis/stiffness-softening.yaml`): is K_nat + K_d positive definite?", "",
         "| controller's model | configuration | axis | gain [N/m] | admissible | smallest admissible [N/m] |",
         "| --- | --- | --- | ---: | --- | ---: |"]
    for name, s in c["softening"].items():
        for r in s["rows"]:
            L.append(f"| {name} | {r['configuration']} | {r['axis']} | {_f(r['gain_n_m'])} | {_f(r['admissible'])} | "
                     f"{_f(r['smallest_admissible_n_m'])} |")
    L += ["", "So the file is " + "; ".join(
        f"{'refused' if s['refused'] else 'admitted'} with {name} as the controller's model"
        for name, s in c["softening"].items()) + ".", ""]
    r = c["reach"]
    L += [f"**Reach** (`experiments/thesis/tracking.yaml` against `configs/robot.yaml`'s IK): {r['unreachable']} of "
          f"{r['n']} waypoints are out of reach (IK error above {_f(r['threshold_mm'])} mm); the IK error is "
          f"{_f(r['ik_error_min_mm'])}–{_f(r['ik_error_max_mm'])} mm."]
    for p in r["paths"]:
        L.append(f"- {p['name']}: {p['unreachable']} of {p['n']}, {_f(p['ik_error_min_mm'])}–{_f(p['ik_error_max_mm'])} mm")
    L += ["", "**Avoidance** (the data file's obstacle positions, Section 4.4.3, Figs. 37, 39, 40): displacement of "
          "the obstacle from its initial position [mm].", "",
          "| path | no regulation, three trials | region softening | in `avoidance.yaml` |", "| --- | --- | ---: | --- |"]
    for shape, o in c["avoidance"].items():
        L.append(f"| {shape} | {' / '.join(_f(x) for x in o['displaced_mm'])} | "
                 f"{_f(o['softened_mm']) if o['softened_mm'] is not None else 'not reported'} | {_f(o['in_avoidance_yaml'])} |")
    s = c["settling"]
    L += ["", f"**Hold time**: the thesis's deflection settles within about {_f(s['thesis_settling_s'])} s "
          f"({s['source']})."]
    for name, f in s["files"].items():
        L.append(f"- `{name}`: hold_s = {_f(f['hold_s'])}, the deflection is the mean from {_f(f['averaged_from_s'])} s on "
                 f"({'after' if f['averages_after_settling'] else 'before'} the thesis's settling time).")
    return "\n".join(L) + "\n"


def _avoidance_run_block(a, c) -> str:
    if not a:
        return "Not run.\n"
    L = [f"The planar paths of `avoidance.yaml` run on the identified robot (status {a['status']}): the obstacle's "
         "displacement [mm], against the thesis's from its positions.", "",
         "| path | strategy | softcli [mm] | thesis [mm] |", "| --- | --- | ---: | --- |"]
    for cond, v in a["displacement_mm"].items():
        path, strat = cond.rsplit("-", 1)
        o = c["avoidance"].get(path, {})
        th = (f"{_f(o['min_mm'])}–{_f(o['max_mm'])}" if strat == "none" else
              (_f(o["softened_mm"]) if strat == "region" and o.get("softened_mm") is not None else "not reported"))
        L.append(f"| {path} | {a['strategy'][cond]} | {_f(v)} | {th} |")
    return "\n".join(L) + "\n"


def _unstated_block(u) -> str:
    return "\n".join([
        f"| chamber angular offsets in each group | {', '.join(str(o) for o in u['chamber_offsets_deg'][0])} deg |",
        f"| density | {_f(u['density_kg_m3'])} kg/m³ |",
        f"| Poisson ratio | {_f(u['poisson_ratio'])} |",
        f"| the pressure E(p) depends on | `{u['modulus_pressure']}` of the group pressures |",
    ]) + "\n"


def _flip_text(r, flips, base) -> str:
    if r is base:
        return ""
    return ", ".join(f"{i} ({_ratio(r['ratios'][i])})" for i in flips) or "none"


def _reconstruction_block(rows, d) -> str:
    if not rows:
        return "Not evaluated.\n"
    nh = d["n_heldout"]
    lim = d["unexplained_factor"]
    base = rows[0]
    L = ["| reconstruction | fit gap | held-out gap (rows with a steady state) | without a steady state | "
         "within ×/÷%g | rows that change side of ×/÷%g | fitted values |" % (lim, lim),
         "| --- | ---: | ---: | ---: | ---: | --- | --- |"]
    for r in rows:
        if "error" in r:
            L.append(f"| {r['variant']} | refused: {r['error']} | | | | | |")
            continue
        flips = [i for i, q in (r.get("ratios") or {}).items() if r is not base and
                 _within(q, lim) != _within((base.get("ratios") or {}).get(i), lim)]
        L.append(f"| {r['variant']} | {_f(r['gap_fit'])} | {_f(r['heldout']['gap'])} | "
                 f"{r['heldout']['n_no_steady_state']} | {r['within']}/{nh} | "
                 f"{_flip_text(r, flips, base)} | "
                 f"{_params(r['parameters'])} |")
    # each unstated value fitted within its range: the reading with the smallest fit gap (the fit rows
    # decide, as they decide the effects); the held-out rows are then its figure
    groups: dict = {}
    for r in rows[1:]:
        if "error" not in r:
            groups.setdefault(next(iter(r["changes"])), []).append(r)
    if groups:
        L += ["", "Each value fitted within its range (the smallest fit gap over the configs/robot.yaml value and the "
              "values tried; the fit rows decide, as they decide the effects):", ""]
        for key, rs in groups.items():
            best = min([base] + rs, key=lambda r: r["gap_fit"])
            tie = " (within 1 % of configs/robot.yaml's: not told apart)" if best is not base and \
                best["gap_fit"] > 0.99 * base["gap_fit"] else ""
            L.append(f"- `{key}`: **{best['variant']}**{tie} (fit gap {_f(best['gap_fit'])}; "
                     + ", ".join(f"{r['variant']}: {_f(r['gap_fit'])}" for r in [base] + rs if r is not best)
                     + f"); held out {best['within']}/{nh} within ×/÷{lim:g}.")
    return "\n".join(L) + "\n"


def _need_text(x, factors, counts=None, what="fit rows") -> str:
    """What a row needs from a scan: the factor (and, at the grid's nearest factor, how many of the
    rows in the fit groups stay within), or that no factor in the range reaches it; under a decided
    reading, also what the stated reading needs."""
    if not x:
        return ""
    rd = "" if x["reading"] == "stated" else f" ({x['reading']})"
    if x["needed_factor"] is not None:
        s = f"×{_f(x['needed_factor'])}{rd}"
        if counts:
            j = min(range(len(factors)), key=lambda i: abs(math.log(factors[i] / x["needed_factor"])))
            f, _, _, n1, m1 = counts[j]
            if m1:
                s += f"; at ×{f:g} {n1}/{m1} {what} within"
    else:
        c = x["closest"]
        s = (f"none in ×{factors[0]:g}–{factors[-1]:g}{rd}" +
             (f"; closest ×{c['factor']:g}: {_f(c['ratio'])}" if c else "; no steady state at any"))
    if "stated_needed_factor" in x:
        sn = x["stated_needed_factor"]
        c = x.get("stated_closest")
        s += (f"; stated reading: ×{_f(sn)}" if sn is not None else
              f"; stated reading: none" + (f" (closest ×{c['factor']:g}: {_f(c['ratio'])})" if c else ""))
    return s


def _range_text(vals) -> str:
    vals = [v for v in vals if v is not None]
    if not vals:
        return ""
    lo, hi = min(vals), max(vals)
    return f"×{_f(lo)}" if abs(hi - lo) < 1e-9 else f"×{_f(lo)}–{_f(hi)}"


def _class_block(t) -> list:
    """Per class of held-out row: how many are within, and the factors its rows need from each scan; and
    the factors the fit rows need (what one stiffness factor would have to serve)."""
    x = t["explained"]
    classes: dict = {}
    for r in x["rows"]:
        classes.setdefault(r["class"], []).append(r)

    def need(rs, key):
        return [r["needs"][key]["needed_factor"] for r in rs if key in r["needs"]]

    def none(rs):
        return [r["id"] for r in rs for k in ("stiffness_scan", "controller_scan")
                if k in r["needs"] and r["needs"][k]["needed_factor"] is None]

    L = ["| class | rows | within as held out | decided readings, controller = identified | stiffness factor "
         "its rows need | controller stiffness factor its rows need | no factor in the scan reaches |",
         "| --- | ---: | ---: | ---: | --- | --- | --- |"]
    for cls, rs in classes.items():
        L.append(f"| {cls} | {len(rs)} | {sum(r['within'] for r in rs)} | "
                 f"{sum(bool(r['within_decided_identified']) for r in rs)} | {_range_text(need(rs, 'stiffness_scan'))} | "
                 f"{_range_text(need(rs, 'controller_scan'))} | {', '.join(none(rs))} |")
    fit = [r for r in (t.get("stiffness_scan") or {}).get("rows", [])
           if r["id"] in t["identification"]["fit_ids"] and r["reading"] == "stated"]
    if fit:
        L += ["", "The fit rows need " + "; ".join(
            f"{r['id']} {('×' + _f(r['needed_factor'])) if r['needed_factor'] is not None else 'no factor in the scan'}"
            for r in fit) + f" (the fit's least squares: ×{_f(t['stiffness_scan']['chosen_factor'])})."]
    return L


def _controller_fitted_line(t) -> list:
    c = t.get("controller_fitted") or {}
    if not c.get("ratios"):
        return []
    lim = t["identification"]["unexplained_factor"]
    return [f"- With the decided readings and, for every row with a gain, the controller's model `configs/robot.yaml` "
            f"stiffened ×{c['factor']:g} (the factor Table 6 configuration 1's gain rows choose; below): "
            f"**{c['within']} of {len(c['ratios'])}** within ×/÷{lim:g}, {c['within_not_used']} of the "
            f"{c['n_not_used']} rows not used to choose it."]


def _per_row_block(t) -> str:
    x = t.get("explained")
    if not x:
        return "Not evaluated.\n"
    d = t["identification"]
    lim = d["unexplained_factor"]
    ss, cs = t.get("stiffness_scan") or {}, t.get("controller_scan") or {}
    sf, cf = ss.get("factors") or [1.0], cs.get("factors") or [1.0]
    sc, cc = _scan_counts(t, "stiffness_scan"), _scan_counts(t, "controller_scan")
    out = x["outside_every_tested"]
    L = [f"- As held out (the chosen model, the stated readings, `configs/robot.yaml` as the controller's model): "
         f"**{x['within']} of {x['n']}** within ×/÷{lim:g} of the thesis.",
         f"- With the decided readings and the identified robot as the controller's model: "
         f"{x['within_decided_identified']} of {x['n']} (not a held-out figure: the readings are decided on these rows).",
         *_controller_fitted_line(t),
         f"- Within under at least one of the {x['n_alternatives']} tested alternatives (each row under its own "
         f"alternative: an upper bound, not one model): {x['within_some_tested']} of {x['n']}. Outside under every "
         f"one: {len(out)} ({', '.join(out) or 'none'}).",
         f"- Within under at least one tested alternative that is a single model (a candidate set, a reading, the identified "
         f"controller, a reconstruction: the scans leave out rows they would change too): "
         f"{x['within_some_single_model']} of {x['n']}.",
         "- The best single alternatives (a row an alternative does not change keeps the chosen model's ratio): "
         + "; ".join(f"{s['label']}: {s['within']} of {x['n']}" for s in x["single"][:5]) + ".", "",
         *_class_block(t), "",
         f"| id | thesis | chosen model | decided readings, controller = identified | stiffness factor it needs "
         f"(fit: {_f(ss.get('chosen_factor'))} ± {_f(ss.get('chosen_factor_sd'), 2)}) | controller stiffness factor it "
         f"needs (configs/robot.yaml: 1) | within under | closest tested alternative |",
         "| --- | ---: | ---: | ---: | --- | --- | ---: | --- |"]
    for r in x["rows"]:
        rd = "" if r["reading"] == "stated" else f" ({r['reading']})"
        cl = r["closest"]
        L.append(f"| {r['id']} | {_f(r['measured'])} {r['unit']} | {_ratio(r['ratio'])}{' ✓' if r['within'] else ''} | "
                 f"{_ratio(r['ratio_decided_identified'])}{' ✓' if r['within_decided_identified'] else ''}{rd} | "
                 f"{_need_text(r['needs'].get('stiffness_scan'), sf, sc, 'fit rows')} | "
                 f"{_need_text(r['needs'].get('controller_scan'), cf, cc, 'configuration-1 gain rows')} | "
                 f"{len(r['within_under'])} of {r['n_tested'] - 1} | "
                 f"{(cl['label'] + ': ' + _ratio(cl['ratio'])) if cl else 'none has a steady state'} |")
    return "\n".join(L) + "\n"


def _scan_rows(t, key):
    """A scan's rows, each held-out row under its decided reading: (rows outside the fit groups, rows
    in them): a row of a fit group with a gain is held out of the identification, but its group is
    the fit rows' (configuration 1 of Table 6)."""
    s = t.get(key) or {}
    d = t["identification"]
    group = {r["id"]: r["group"] for r in d["rows"]}
    want = {i: c["reading"] for i, c in t["counts"]["ids"].items()}
    rows = {}
    for r in s.get("rows", []):
        if r["reading"] == want.get(r["id"], "stated") or (r["reading"] == "stated" and r["id"] not in rows):
            rows[r["id"]] = r
    out = [r for i, r in rows.items() if group[i] not in d["fit_groups"]]
    ins = [r for i, r in rows.items() if group[i] in d["fit_groups"]]
    return out, ins


def _scan_counts(t, key) -> list:
    """Per factor of a scan: (factor, rows outside the fit groups within, of, rows in them within, of)."""
    s = t.get(key) or {}
    lim = t["identification"]["unexplained_factor"]
    out, ins = _scan_rows(t, key)
    return [(f, sum(_within(r["ratios"][j], lim) for r in out), len(out),
             sum(_within(r["ratios"][j], lim) for r in ins), len(ins)) for j, f in enumerate(s.get("factors", []))]


def _scan_fit(t, key):
    """The scan's factor that the rows in the fit groups choose: the smallest sum of squared
    log-ratios (a row without a steady state counts as FAILED_RESIDUAL, as in the fit)."""
    from .analysis.evidence import FAILED_RESIDUAL

    s = t.get(key) or {}
    _, ins = _scan_rows(t, key)
    if not ins:
        return None
    cost = [sum(min(_lr_abs(r["ratios"][j]), FAILED_RESIDUAL) ** 2 for r in ins) for j in range(len(s["factors"]))]
    j = min(range(len(cost)), key=lambda i: cost[i])
    return s["factors"][j], j


def _lr_abs(r) -> float:
    return abs(math.log(r)) if _pos(r) else math.inf


def _stiffness_scan_block(t) -> str:
    s = t.get("stiffness_scan")
    if not s:
        return "Not evaluated.\n"
    lim = t["identification"]["unexplained_factor"]
    c = _scan_counts(t, "stiffness_scan")
    L = ["| stiffness factor | " + " | ".join(f"{f:g}" for f, *_ in c) + " |",
         "| --- | " + " | ".join("---:" for _ in c) + " |",
         f"| held-out rows without a gain within ×/÷{lim:g} (decided readings) | " + " | ".join(f"{n}/{m}" for _, n, m, _, _ in c) + " |",
         f"| fit rows within ×/÷{lim:g} | " + " | ".join(f"{n}/{m}" for _, _, _, n, m in c) + " |"]
    return "\n".join(L) + "\n"


def _controller_block(t) -> str:
    ic, cs = t.get("implied_controller"), t.get("controller_scan")
    if not ic:
        return "Not evaluated.\n"
    L = ["| row | gain [N/m] | implied controller compliance [mm/N] | configs/robot.yaml [mm/N] | identified [mm/N] | "
         "gain stable (1 + c k > 0) with configs/robot.yaml | with the identified |", "| --- | ---: | ---: | ---: | ---: | --- | --- |"]
    for r in ic["rows"]:
        m = r["model_m_per_n"]
        L.append(f"| {r['id']} | {_f(r['gain_n_m'])} | {_f(r['implied_m_per_n'] * 1e3)} | {_f(m['configs/robot.yaml'] * 1e3)} | "
                 f"{_f(m['identified'] * 1e3)} | {_f(r['stable']['configs/robot.yaml'])} | {_f(r['stable']['identified'])} |")
    imp = [r["implied_m_per_n"] * 1e3 for r in ic["rows"]]
    if imp:
        L += ["", f"The implied compliances range over {_f(min(imp))}–{_f(max(imp))} mm/N (a factor "
              f"{_f(max(imp) / min(imp))} between rows); one controller model has one compliance per pose and axis."]
    if cs:
        lim = t["identification"]["unexplained_factor"]
        c = _scan_counts(t, "controller_scan")
        L += ["", "The rows with a gain (" + ", ".join(cs["kinds"]) + ") on the identified robot, the controller's model "
              "`configs/robot.yaml` with its stiffness times a factor:", "",
              "| controller stiffness factor | " + " | ".join(f"{f:g}" for f, *_ in c) + " |",
              "| --- | " + " | ".join("---:" for _ in c) + " |",
              f"| other held-out rows with a gain within ×/÷{lim:g} (decided readings) | " + " | ".join(f"{n}/{m}" for _, n, m, _, _ in c) + " |",
              "| Table 6 configuration 1's gain rows within | " + " | ".join(f"{n}/{m}" for _, _, _, n, m in c) + " |"]
        fitted = _scan_fit(t, "controller_scan")
        if fitted:
            f, j = fitted
            _, n, m, n1, m1 = c[j]
            L += ["", f"Fitted on Table 6 configuration 1's gain rows (the fit group's; the smallest sum of squared "
                  f"log-ratios over the factors tried): **×{f:g}**, which puts {n1} of those {m1} and {n} of the other "
                  f"{m} rows with a gain within ×/÷{lim:g}."]
        cfit = t.get("controller_fitted") or {}
        if cfit.get("ratios"):
            L += ["", f"That controller model for every row with a gain (the holding rows too), and every row under its "
                  f"decided reading: **{cfit['within']} of {len(cfit['ratios'])}** held-out rows within ×/÷{lim:g}; "
                  f"{cfit['within_not_used']} of the {cfit['n_not_used']} not used to choose the factor."]
    return "\n".join(L) + "\n"


def _bending_scan_block(t) -> str:
    b = t.get("bending_scan")
    if not b:
        return "Not evaluated.\n"
    lim = t["identification"]["unexplained_factor"]
    L = []
    for s in b["scans"]:
        L += [f"| {s['effect']}: {s['parameter']} | " + " | ".join(f"{v:g}" for v in s["values"]) + " |",
              "| --- | " + " | ".join("---:" for _ in s["values"]) + " |"]
        for r in s["rows"]:
            L.append(f"| {r['id']} | " + " | ".join(_ratio(q) + (" ✓" if _within(q, lim) else "") for q in r["ratios"]) + " |")
        both = [j for j in range(len(s["values"])) if all(_within(r["ratios"][j], lim) for r in s["rows"])]
        L += ["", f"Both within ×/÷{lim:g} at {s['parameter']} = " + ", ".join(f"{s['values'][j]:g}" for j in both) + "."
              if both else f"No value tried puts both within ×/÷{lim:g}.", ""]
    return "\n".join(L)


def _family_scan_block(t) -> str:
    s = t.get("family_scan")
    if not s:
        return "Not evaluated.\n"
    d = t["identification"]
    lim = d["unexplained_factor"]
    (n1, p1, v1), (n2, p2, v2) = s["effects"]
    fit = [i for i in d["fit_ids"] if i in s["readings"]]
    held = [i for i in d["heldout_ids"] if i in s["readings"]]

    def score(pt, ids):
        return sum(_within(pt["ratios"][i], lim) for i in ids)

    L = [f"| {n1} {p1} \\ {n2} {p2} | " + " | ".join(f"{b:g}" for b in v2) + " |",
         "| --- | " + " | ".join("---:" for _ in v2) + " |"]
    for a in v1:
        pts = [p for p in s["points"] if p[n1] == a]
        L.append(f"| {a:g} | " + " | ".join(f"{score(p, fit)}/{len(fit)}, {score(p, held)}/{len(held)}" for p in pts) + " |")
    best = min(s["points"], key=lambda p: sum(min(_lr_abs(p["ratios"][i]), 3.0) ** 2 for i in fit))
    top = max(score(p, held) for p in s["points"])
    L += ["", f"Each cell: fit rows within ×/÷{lim:g}, then held-out rows without a gain within (each under its decided "
          f"reading). The fit rows choose {n1} {p1} = {best[n1]:g}, {n2} {p2} = {best[n2]:g}: held out "
          f"{score(best, held)}/{len(held)} (" + ", ".join(i for i in held if _within(best["ratios"][i], lim))
          + f"); the most any pair puts within is {top}/{len(held)}."]
    return "\n".join(L) + "\n"


def _open_conditions_block(t) -> str:
    d = t["identification"]
    u = d.get("unknowns") or {}
    lim = d["unexplained_factor"]
    rows = {r["id"]: r for r in u.get("rows", [])}
    L = []
    for it in u.get("issues", []):
        if it.get("decided"):
            continue
        labs = [rd["reading"] for rd in it["readings"]]
        L += [f"**{it['issue']}**: rows {', '.join(it['ids'])}; compared on {len(it['common_ids'])} rows every reading "
              f"predicts ({', '.join(it['common_ids'])}). The data support **{it['supported']}** by "
              f"{_f(it.get('advantage_ssq'))} in the sum of squared log-ratios, against a noise of "
              f"{_f(it.get('noise_ssq'))} (σ² × rows): not decided.", "",
              "| row | " + " | ".join(labs) + " | " + " | ".join(f"{lab}, controller = identified" for lab in labs) + " |",
              "| --- | " + " | ".join("---:" for _ in labs * 2) + " |"]
        spread = []
        for rid in it["ids"]:
            by = {}
            for x in rows[rid]["readings"]:
                ch = x["choice"]
                if ch.get(it["issue"]) is not None and all(v == "stated" for k, v in ch.items() if k != it["issue"]):
                    by[ch[it["issue"]]] = x

            def cell(lab, key):
                x = by.get(lab)
                return _ratio(x.get(key)) if x and key in x else ""
            L.append(f"| {rid} | " + " | ".join(cell(lab, "ratio") for lab in labs) + " | "
                     + " | ".join(cell(lab, "ratio_identified_controller") for lab in labs) + " |")
            for key in ("ratio", "ratio_identified_controller"):
                vals = [by[lab][key] for lab in labs if lab in by and _pos(by[lab].get(key))]
                if len(vals) > 1:
                    spread.append(max(abs(math.log(a / b)) for a in vals for b in vals))
                got = [by[lab].get(key) for lab in labs if lab in by and key in by[lab]]
                if len({_within(v, lim) for v in got if _pos(v)}) > 1:
                    spread.append(math.inf)  # changes side of the factor
                elif any(_pos(v) for v in got) and not all(_pos(v) for v in got):
                    spread.append(-1.0)  # a steady state under some readings only
        fl = sum(1 for s in spread if s == math.inf)
        ns = sum(1 for s in spread if s == -1.0)
        fin = [s for s in spread if 0 <= s < math.inf]
        L += ["", f"Between its readings a row's ratio moves by at most a factor {_f(math.exp(max(fin)) if fin else None)}; "
              f"{fl} row-and-controller pair{'s' if fl != 1 else ''} change{'s' if fl == 1 else ''} side of ×/÷{lim:g}"
              f" between readings with a steady state; {ns} ha{'s' if ns == 1 else 've'} a steady state under some readings only.", ""]
    return ("\n".join(L) + "\n") if L else "Every inconsistency is decided.\n"


def _readme_block(d, c, hb, ha, lim, x=None, cf=None) -> str:
    eff = "; ".join(f"{e['name']} " + ", ".join(f"{k} = {_f(v)} ± {_f(e['uncertainty'].get(k), 2)}"
                                                for k, v in e["parameters"].items()) for e in d["effects"])
    soft = c["softening"]
    r = c["reach"]
    return (f"Fitted on Table 6 configuration 1 (k = 0) and the circle's two RMSEs ({len(d['fit_ids'])} numbers), "
            f"the rule of docs/thesis.md chooses **{' + '.join(d['chosen'])}** ({eff}). On the {d['n_heldout']} "
            f"held-out numbers the gap (geometric-mean factor, rows with a steady state) goes from {_f(hb['gap'])} to "
            f"{_f(ha['gap'])}, with {hb['n_no_steady_state']} → {ha['n_no_steady_state']} rows without a steady "
            f"state counted apart; **{d['within_heldout']} of {d['n_heldout']}** are within ×/÷{lim:g} of the "
            f"thesis ({d['within_heldout_identified_controller']} if the thesis's controller used the identified "
            f"compliance). {r['unreachable']} of the {r['n']} published tracking waypoints are out of the thesis "
            f"model's reach (IK error {_f(r['ik_error_min_mm'])}–{_f(r['ik_error_max_mm'])} mm), and "
            f"`stiffness-softening.yaml` is "
            + "; ".join(f"{'refused' if s['refused'] else 'admitted'} with {name} as the controller's model"
                        for name, s in soft.items()) + ". " + _issues_sentence(d) + _explained_sentence(x, lim, cf) + "\n")


def _cf_sentence(cf, lim) -> str:
    if not cf or not cf.get("ratios"):
        return ""
    return (f" With one controller model for every row with a gain, `configs/robot.yaml` stiffened "
            f"×{cf['factor']:g} (chosen by Table 6 configuration 1's gain rows), and the decided readings: "
            f"{cf['within']} of {len(cf['ratios'])} ({cf['within_not_used']} of the {cf['n_not_used']} rows not used "
            f"to choose it).")


def _explained_sentence(x, lim, cf=None) -> str:
    if not x:
        return ""
    return (f" Row by row (docs/thesis.md, \"Every held-out row, explained\"): {x['within_some_single_model']} of "
            f"{x['n']} come within ×/÷{lim:g} under at least one tested model or reading, each row under its own (an "
            f"upper bound, not one model), {x['within_some_tested']} with the one-parameter scans, and "
            f"{len(x['outside_every_tested'])} under none." + _cf_sentence(cf, lim))


def _issues_sentence(d) -> str:
    its = (d.get("unknowns") or {}).get("issues") or []
    dec = [f"{it['issue']}: {it['supported']}" for it in its if it.get("decided")]
    und = [it["issue"] for it in its if not it.get("decided")]
    return (f"Of the {len(its)} contradicted or unstated conditions, the rows decide {len(dec)} "
            f"({'; '.join(dec) or 'none'}) and cannot tell the readings of the others apart "
            f"({', '.join(und) or 'none'}).")


# ----------------------------------------------------------------------------- documents
def apply_blocks(text: str, blocks: dict, source: str = "<doc>") -> str:
    """`text` with each marked block's body replaced by blocks[name]; a marked block whose name is
    not rendered is an error (InputError naming it)."""
    def sub(m):
        name = m.group("name")
        if name not in blocks:
            raise InputError(f"{source}: generated block {name!r} is not one softcli thesis renders; "
                             f"allowed {', '.join(sorted(blocks))}")
        return f"<!-- BEGIN GENERATED: {name} (softcli thesis) -->\n{blocks[name]}<!-- END GENERATED: {name} -->"

    return _BLOCK.sub(sub, text)


def blocks_in(text: str) -> dict:
    return {m.group("name"): m.group("body") for m in _BLOCK.finditer(text)}


def stale(t: dict, docs=DEFAULT_DOCS, config_path=DEFAULT_CONFIG, root=".") -> list:
    """What differs from what the JSON renders: documents' blocks and the identified config."""
    from .analysis.evidence import identified_config_text

    root = Path(root)
    B = render_blocks(t)
    out = []
    for doc in docs:
        text = (root / doc).read_text(encoding="utf-8")
        for name, body in blocks_in(text).items():
            if B.get(name) != body:
                out.append(f"{doc}: block {name}")
    if config_path is not None:
        want = identified_config_text(t["identification"], DEFAULT_EVIDENCE)
        p = root / config_path
        if not p.is_file() or p.read_text(encoding="utf-8") != want:
            out.append(f"{config_path}")
    return out


def run(evidence=DEFAULT_EVIDENCE, json_path=DEFAULT_JSON, config_path=DEFAULT_CONFIG, docs=DEFAULT_DOCS,
        from_json: bool = False, check: bool = False, root=".", progress=None) -> dict:
    """Identify (or read the JSON), write the JSON, the config and the documents' blocks; with
    check, write nothing and return what is stale."""
    from .analysis.evidence import identified_config_text

    root = Path(root)
    jp = root / json_path
    if from_json or check:
        if not jp.is_file():
            raise InputError(f"--json {json_path}: file not found (run `softcli thesis` without --from-json first)")
        t = json.loads(jp.read_text(encoding="utf-8"))
        if t.get("schema") != SCHEMA:
            raise InputError(f"{json_path}: schema = {t.get('schema')!r}: allowed {SCHEMA!r}")
    else:
        t = identify(evidence, None, root=root, progress=progress)
        jp.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(jp, json_text(t))
        t = json.loads(jp.read_text(encoding="utf-8"))  # render from exactly what was written
    if check:
        return {"stale": stale(t, docs, config_path, root), "json": str(json_path)}
    B = render_blocks(t)
    written = [str(json_path)] if not from_json else []
    for doc in docs:
        p = root / doc
        text = p.read_text(encoding="utf-8")
        new = apply_blocks(text, B, doc)
        if new != text:
            write_atomic(p, new)
            written.append(doc)
    if config_path is not None:
        want = identified_config_text(t["identification"], DEFAULT_EVIDENCE)
        p = root / config_path
        if not p.is_file() or p.read_text(encoding="utf-8") != want:
            p.parent.mkdir(parents=True, exist_ok=True)
            write_atomic(p, want)
            written.append(str(config_path))
    return {"written": written, "json": str(json_path), "stale": []}


def main(argv=None) -> int:
    """python -m softcli.thesis --sections a,b: recompute those sections of the committed JSON (refresh)."""
    import argparse
    import sys

    p = argparse.ArgumentParser(prog="python -m softcli.thesis",
                                description="Recompute sections of data/thesis/identification.json from its own "
                                            "identification (then `softcli thesis --from-json` renders them).")
    p.add_argument("--sections", required=True, help="comma-separated: " + ", ".join(list(SECTIONS) + ["reconstruction"]))
    p.add_argument("--json", default=DEFAULT_JSON, help="the JSON read and written")
    a = p.parse_args(argv)
    try:
        refresh([s.strip() for s in a.sections.split(",") if s.strip()], a.json,
                progress=lambda m: print(f"  {m}", file=sys.stderr, flush=True))
    except InputError as e:
        print(f"softcli: error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {a.json} (render the documents with `softcli thesis --from-json`)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
