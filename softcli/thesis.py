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
    return plain(out)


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
    ("chamber offsets ±35°", {"chambers.offsets_deg": [-35.0, 0.0, 35.0]}),
    ("density 1150 kg/m³", {"robot.density_kg_m3": 1150.0}),
    ("Poisson ratio 0.45", {"robot.poisson_ratio": 0.45}),
    ("E(p) at the mean group pressure", {"modulus.pressure": "mean"}),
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


def reconstruction_variants(d: dict, evidence=DEFAULT_EVIDENCE, root=".", progress=None) -> list:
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
            "heldout": d["heldout_parts_after"], "within": d["within_heldout"]}]
    for name, changes in RECONSTRUCTION_VARIANTS:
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
                                  and abs(math.log(r["ratio_after"])) <= lim)})
    return out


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
    B["readme"] = _readme_block(d, c, hb, ha, lim)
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


def _reconstruction_block(rows, d) -> str:
    if not rows:
        return "Not evaluated.\n"
    nh = d["n_heldout"]
    L = ["| reconstruction | fit gap | held-out gap (rows with a steady state) | without a steady state | "
         "within ×/÷%g | fitted values |" % d["unexplained_factor"], "| --- | ---: | ---: | ---: | ---: | --- |"]
    for r in rows:
        if "error" in r:
            L.append(f"| {r['variant']} | refused: {r['error']} | | | | |")
            continue
        L.append(f"| {r['variant']} | {_f(r['gap_fit'])} | {_f(r['heldout']['gap'])} | "
                 f"{r['heldout']['n_no_steady_state']} | {r['within']}/{nh} | {_params(r['parameters'])} |")
    return "\n".join(L) + "\n"


def _readme_block(d, c, hb, ha, lim) -> str:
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
                        for name, s in soft.items()) + ". " + _issues_sentence(d) + "\n")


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
