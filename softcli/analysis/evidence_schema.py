"""Summary evidence files: the typed entries (one per reported number) and their validation.

A file (e.g. data/thesis/measurements.yaml) holds numbers such as a compliance slope at a pose and
an axis, or the RMSE of a tracking run, each with the conditions needed to predict it, a value, a
unit and a source. `load_evidence` refuses anything it cannot predict or mis-read, with one line
naming the row: an unknown kind, a value without its unit or with another unit, a pose outside
0..p_max of the robot, an unknown axis, a path that is not a path.
"""
from __future__ import annotations

import copy
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, StrictBool

from ..config import ConfigError, ConfigModel, Invalid, list_of, load_robot_config, model_from_dict, number, read_yaml
from ..errors import InputError

__all__ = ["FITTABLE", "CONTEXT", "KINDS", "UNITS", "Entry", "EvidenceFile", "load_evidence",
           "parse_evidence", "readings", "select"]

Real = number()
NonNeg = number(ge=0)
Grams = number(ge=0, unit="grams")
Gain = number(unit="N/m")




def _nonempty(v):
    if len(v) == 0:
        raise Invalid("must list at least one load")
    if all(g == 0 for g in v):
        raise Invalid("needs at least one load > 0 g (a slope over no load is undefined)")
    return v


Vec3 = Annotated[list[Real], list_of(3)]


class ELaw(ConfigModel):
    """E(p) = a + b tanh(c - d p) [kPa, p in bar]: the law the experiment's model offsets by delta_e_kpa."""

    a_kpa: Real
    b_kpa: Real
    c: Real
    d_per_bar: Real


class _Base(ConfigModel):
    id: Annotated[str, Field(min_length=1)]
    group: str = ""
    source: Annotated[str, Field(min_length=1)]
    note: str = ""


class Reading(ConfigModel):
    """One reading of an uncertain condition: its value and where it comes from."""

    value: Any
    source: Annotated[str, Field(min_length=1)]
    name: str = ""  # a short name of the reading (default <field>=<value>), the same on every row of an issue


class Unknown(ConfigModel):
    """A condition the source contradicts or does not state: `field` (dotted for a nested key, e.g.
    path.z_m) has one of `readings` (each with its source), or lies in `range` [low, high]
    (predicted at low, middle and high; `source` says why that range). The entry's own value is
    the stated reading; `stated_source` names where it comes from."""

    issue: Annotated[str, Field(min_length=1)]  # a short name of the inconsistency (shared by its rows)
    field: Annotated[str, Field(min_length=1)]
    stated_source: Annotated[str, Field(min_length=1)]
    readings: list[Reading] = Field(default_factory=list)
    range: Annotated[list[Real], list_of(2)] | None = None
    source: str = ""
    why: str = ""


class _Modelled(_Base):
    """An entry whose experiment the thesis's own model drove (IK, controller)."""

    delta_e_kpa: Real = 0.0  # offset added to the file's e_law_fit in the model that commanded
    e_law: ELaw | None = None  # filled from the file's e_law_fit unless given per entry
    unknowns: list[Unknown] = Field(default_factory=list)  # contradicted or unstated conditions


class ComplianceSlope(_Modelled):
    kind: Literal["compliance_slope"]
    pressures_bar: list[NonNeg]
    axis: Literal["x", "y", "z"]
    gain_n_m: Gain = 0.0
    loads_g: Annotated[list[Grams], AfterValidator(_nonempty)]
    load: Literal["pulley", "hanging"] = "pulley"  # pulley: along +axis; hanging: +z (a weight)
    value: number(gt=0, unit="mm/g")
    unit: Literal["mm/g"]


class PathSpec(ConfigModel):
    shape: Literal["circle", "square", "heart", "line"]
    radius_m: number(gt=0) | None = None
    half_side_m: number(gt=0) | None = None
    half_length_m: number(gt=0) | None = None
    width_m: number(gt=0) | None = None
    height_m: number(gt=0) | None = None
    z_m: Real
    n: Annotated[int, Field(ge=2, le=100000)] = 80
    axis: Literal["x", "y"] | None = None
    back_and_forth: StrictBool | None = None

    def args(self) -> dict:
        return self.model_dump(exclude_none=True)


class TrackingRmse(_Modelled):
    kind: Literal["tracking_rmse"]
    path: PathSpec
    value: number(gt=0, unit="mm")
    unit: Literal["mm"]


class HoldingLoad(ConfigModel):
    kind: Literal["pulley", "pulley_point", "hanging"]
    direction: Vec3 | None = None
    point_m: Vec3 | None = None


class HoldingRmse(_Modelled):
    kind: Literal["holding_rmse"]
    path: PathSpec
    z_assumed: StrictBool = False
    load: HoldingLoad
    point_assumed: StrictBool = False
    load_g: Grams
    gains_n_m: Annotated[list[Gain], list_of(3)] = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    value: number(gt=0, unit="mm")
    unit: Literal["mm"]


class BendingAngleError(_Modelled):
    kind: Literal["bending_angle_error"]
    actuation: Literal["single", "dual"]
    pressures_max_bar: number(gt=0, unit="bar") = 2.0
    step_bar: number(gt=0, unit="bar") = 0.1
    value: number(gt=0, unit="deg")
    unit: Literal["deg"]


FITTABLE = {"compliance_slope": ComplianceSlope, "tracking_rmse": TrackingRmse,
            "holding_rmse": HoldingRmse, "bending_angle_error": BendingAngleError}


# ----------------------------------------------------------------------------- context only
class _Context(BaseModel):
    """Numbers carried beside the fit (timings, obstacle positions, ...): conditions are free keys."""

    model_config = ConfigDict(extra="allow")
    id: Annotated[str, Field(min_length=1)]
    kind: str
    group: str = ""
    source: Annotated[str, Field(min_length=1)]
    note: str = ""
    value: Union[Real, Annotated[list[Real], Field(min_length=1)]]
    unit: str


def _context(kind: str, unit: str):
    return type(f"Context_{kind}", (_Context,), {
        "__annotations__": {"kind": Literal[kind], "unit": Literal[unit]}})


UNITS = {"compliance_slope": "mm/g", "tracking_rmse": "mm", "holding_rmse": "mm", "bending_angle_error": "deg",
         "compliance_variation": "percent", "solver_time": "ms", "obstacle_position": "m", "p_value": "1",
         "pressure_level": "bar", "settling_time": "s", "control_rate": "Hz"}
CONTEXT = {k: _context(k, u) for k, u in UNITS.items() if k not in FITTABLE}
KINDS = {**FITTABLE, **CONTEXT}

Entry = Union[ComplianceSlope, TrackingRmse, HoldingRmse, BendingAngleError, _Context]


class EvidenceFile(ConfigModel):
    """The file: a description, the E(p) law the entries' delta_e_kpa offsets, notes, the entries.
    (Its `schema:` key is checked before validation.)"""

    description: str = ""
    e_law_fit: ELaw | None = None
    notes: list[str] = Field(default_factory=list)
    evidence: list[Any]


SCHEMA = "softcli-evidence/1"


def _row_name(i: int, row: Any) -> str:
    rid = row.get("id") if isinstance(row, dict) else None
    return f"evidence[{i}]" + (f" (id {rid!r})" if isinstance(rid, str) and rid else "")


def parse_evidence(data: dict, source: str = "<evidence>", robot_config=None) -> list:
    """Validate a parsed evidence mapping; entries are typed models. One-line InputError on any fault."""
    if not isinstance(data, dict):
        raise InputError(f"{source}: expected a mapping with keys schema, e_law_fit, notes, evidence")
    data = dict(data)
    schema = data.pop("schema", SCHEMA)
    if schema != SCHEMA:
        raise InputError(f"{source}: schema = {schema!r}: allowed {SCHEMA!r}")
    try:
        head = model_from_dict(EvidenceFile, data, source)
    except ConfigError as e:
        raise InputError(str(e)) from None
    cfg = robot_config if robot_config is not None else load_robot_config(None)
    if not hasattr(cfg, "robot"):
        from ..config import robot_config_from_dict

        cfg = robot_config_from_dict(cfg)
    p_max, n_groups = float(cfg.robot.pressure_max_bar), len(cfg.chambers.groups)
    out, seen = [], {}
    for i, row in enumerate(head.evidence):
        where = f"{source}: {_row_name(i, row)}"
        if not isinstance(row, dict):
            raise InputError(f"{where}: must be a mapping with id, kind, value, unit, source")
        kind = row.get("kind")
        if kind not in KINDS:
            raise InputError(f"{where}: kind = {kind!r}: allowed {', '.join(KINDS)}")
        if "value" in row and "unit" not in row:
            raise InputError(f"{where}: value = {row['value']!r} has no unit: give unit: {UNITS[kind]}")
        row = dict(row)
        if kind in FITTABLE and row.get("e_law") is None and head.e_law_fit is not None:
            row["e_law"] = head.e_law_fit.model_dump()
        try:
            entry = model_from_dict(KINDS[kind], row, where)
        except ConfigError as e:
            raise InputError(str(e)) from None
        if entry.id in seen:
            raise InputError(f"{where}: id = {entry.id!r}: already used by evidence[{seen[entry.id]}]; ids must be unique")
        seen[entry.id] = i
        _check_pose(entry, where, p_max, n_groups)
        for u in getattr(entry, "unknowns", None) or []:
            try:
                _get(entry.model_dump(), u.field)
            except (KeyError, TypeError):
                raise InputError(f"{where}: unknowns: field = {u.field!r} is not a condition of this entry") from None
            if not u.readings and u.range is None:
                raise InputError(f"{where}: unknowns: field {u.field!r} needs readings or a range")
        for label, _, variant in readings(entry)[1:]:
            _check_pose(variant, f"{where} reading {label}", p_max, n_groups)
        out.append(entry)
    return out


def _check_pose(entry, where: str, p_max: float, n_groups: int) -> None:
    if isinstance(entry, ComplianceSlope):
        P = entry.pressures_bar
        if len(P) != n_groups:
            raise InputError(f"{where}: pressures_bar = {P}: this robot has {n_groups} pressure groups")
        for j, p in enumerate(P):
            if p > p_max:
                raise InputError(f"{where}: pressures_bar[{j}] = {p:g} bar: allowed 0 to {p_max:g} bar "
                                 f"(the robot's pressure_max_bar)")
    if isinstance(entry, BendingAngleError) and entry.pressures_max_bar > p_max:
        raise InputError(f"{where}: pressures_max_bar = {entry.pressures_max_bar:g} bar: allowed up to "
                         f"{p_max:g} bar (the robot's pressure_max_bar)")
    if isinstance(entry, (TrackingRmse, HoldingRmse)):
        from ..paths import make_path

        try:
            make_path(entry.path.args())
        except InputError as e:
            raise InputError(f"{where}: {e}") from None
    if isinstance(entry, HoldingRmse):
        L = entry.load
        if L.kind == "pulley" and (L.direction is None or not any(L.direction)):
            raise InputError(f"{where}: load.direction = {L.direction}: a pulley load needs a non-zero direction")
        if L.kind == "pulley_point" and L.point_m is None:
            raise InputError(f"{where}: load.point_m: a pulley_point load needs the pulley's position [m]")


def load_evidence(path: str | Path, robot_config=None) -> list:
    """Read and validate an evidence file; robot_config (RobotConfig or dict; None: configs/robot.yaml)
    gives the admissible pressures. Returns the typed entries in file order."""
    try:
        data = read_yaml(path)
    except ConfigError as e:
        raise InputError(str(e)) from None
    if data is None:
        raise InputError(f"{path}: the file is empty; expected a mapping with an evidence: list")
    return parse_evidence(data, str(path), robot_config)


def select(entries, groups=None, ids=None, kinds=None) -> list:
    """The entries whose group, id or kind is among those given (None: no condition on that)."""
    out = []
    for e in entries:
        if groups is not None and e.group not in groups:
            continue
        if ids is not None and e.id not in ids:
            continue
        if kinds is not None and e.kind not in kinds:
            continue
        out.append(e)
    return out


def _get(d: dict, dotted: str):
    for k in dotted.split(".")[:-1]:
        d = d[k]
    return d[dotted.split(".")[-1]]


def _set(d: dict, dotted: str, value) -> None:
    for k in dotted.split(".")[:-1]:
        d = d[k]
    d[dotted.split(".")[-1]] = value


def _unknown_values(u: Unknown, stated) -> list:
    """(label, value, source) of every reading of one unknown, the stated one first."""
    out = [("stated", stated, u.stated_source)]
    for r in u.readings:
        out.append((r.name or f"{u.field}={_label(r.value)}", r.value, r.source))
    if u.range is not None:
        lo, hi = float(u.range[0]), float(u.range[1])
        for v in (lo, 0.5 * (lo + hi), hi):
            if not (isinstance(stated, (int, float)) and abs(float(stated) - v) < 1e-12):
                out.append((f"{u.field}={_label(v)}", v, u.source or u.stated_source))
    return out


def _label(v) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ",".join(_label(x) for x in v) + "]"
    return f"{v:g}" if isinstance(v, (int, float)) else str(v)


def readings(entry, with_choice: bool = False) -> list:
    """Every reading of an entry with unknowns: [(label, sources, entry)], the stated reading first
    (label "stated", the entry itself), then each combination of the unknowns' readings, each a
    re-validated entry whose id is `<id>[<label>]` (so that caches keyed by id keep them apart).
    An entry without unknowns has one reading, itself. with_choice: a fourth item, {issue: label of
    that unknown's reading ("stated" or "<field>=<value>")}."""
    import itertools

    us = list(getattr(entry, "unknowns", None) or [])
    if not us:
        return [("stated", (entry.source,), entry, {})] if with_choice else [("stated", (entry.source,), entry)]
    base = entry.model_dump()
    base.pop("unknowns", None)
    options = [_unknown_values(u, _get(base, u.field)) for u in us]
    out = []
    for combo in itertools.product(*options):
        choice = {u.issue: lab for u, (lab, _, _) in zip(us, combo)}
        if all(lab == "stated" for lab, _, _ in combo):
            out.append(("stated", tuple(src for _, _, src in combo), entry) + ((choice,) if with_choice else ()))
            continue
        d = copy.deepcopy(base)
        for u, (lab, v, _) in zip(us, combo):
            _set(d, u.field, v)
        label = "; ".join(lab for lab, _, _ in combo if lab != "stated")
        d["id"] = f"{entry.id}[{label}]"
        try:
            variant = model_from_dict(type(entry), d, f"evidence {entry.id!r} reading {label}")
        except ConfigError as e:
            raise InputError(str(e)) from None
        out.append((label, tuple(src for _, _, src in combo), variant) + ((choice,) if with_choice else ()))
    return out
