"""The robot configuration (`configs/robot.yaml`): load, validate, expose.

Every quantity and default comes from docs/model.md; the names of `effects:` from
docs/interfaces.md. Any mistake in a config becomes a `ConfigError` whose message is one line:
``FILE: dotted.field = value: what is allowed``.
"""

import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import (AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, StrictBool,
                      ValidationError, create_model, field_validator, model_serializer, model_validator)

from .shipped import PACKAGE_ROOT  # the repository, or the defaults an installed wheel ships
from .effects import EFFECTS, Parameter
from .units import G_ACC

__all__ = ["ConfigError", "Invalid", "ConfigModel", "number", "integer", "list_of", "Finite",
           "Angle", "Length", "NonNegLength", "Vec3", "Robot", "Group", "Chambers", "Modulus", "Solver",
           "EFFECT_MODELS", "EffectsModel", "EFFECT_PARAMETERS", "validate_effects", "RobotConfig",
           "model_from_dict", "read_yaml", "load_config", "robot_config_from_dict", "load_robot_config",
           "default_robot_dict", "RIG_SIM_PATH", "Tracker", "Regulator", "Obstacle", "RigSimConfig",
           "load_rig_sim_config", "RIG_SERIAL_PATH", "AuroraPort", "TeensyPort", "RigSerialConfig",
           "load_rig_serial_config", "DEFAULT_PATH", "E_GRID_POINTS"]

DEFAULT_PATH = PACKAGE_ROOT / "configs" / "robot.yaml"
E_GRID_POINTS = 401  # pressures (endpoints included) at which E(p) > 0 is checked
_EPS_M = 1e-12       # geometric tolerance: chambers that just touch are allowed


class ConfigError(Exception):
    """A bad robot config. The message is one human line naming file, field, value and rule."""


_NO_VALUE = object()


class Invalid(ValueError):
    """A broken rule. Raised by a field's own check (no path): the user's input is shown. Raised by a
    model check: `path` is relative to that model and `value` is shown if given."""

    def __init__(self, rule: str, path: tuple = (), value: Any = _NO_VALUE):
        super().__init__(rule)
        self.rule, self.path, self.value = rule, tuple(path), value


# ----------------------------------------------------------------------------- field types
def _not_bool(v: Any) -> Any:
    if isinstance(v, bool):
        raise Invalid("must be a number, not true/false")
    return v


def _bounds_text(gt=None, ge=None, lt=None, le=None) -> str:
    lo = (gt, "(", ">") if gt is not None else (ge, "[", ">=") if ge is not None else None
    hi = (lt, ")", "<") if lt is not None else (le, "]", "<=") if le is not None else None
    if lo and hi:
        return f"in {lo[1]}{lo[0]:g}, {hi[0]:g}{hi[1]}"
    return f"{lo[2]} {lo[0]:g}" if lo else f"{hi[2]} {hi[0]:g}" if hi else "finite"


def number(gt=None, ge=None, lt=None, le=None, unit: str | None = None):
    """A finite float within the given bounds (bools are refused)."""
    rule = "must be " + _bounds_text(gt, ge, lt, le) + (f" ({unit})" if unit else "")

    def check(v: float) -> float:
        if not math.isfinite(v):
            raise Invalid("must be a finite number" + (f" ({unit})" if unit else ""))
        if not ((gt is None or v > gt) and (ge is None or v >= ge)
                and (lt is None or v < lt) and (le is None or v <= le)):
            raise Invalid(rule)
        return v

    return Annotated[float, BeforeValidator(_not_bool), AfterValidator(check)]


def integer(lo: int, hi: int):
    def check(v: int) -> int:
        if not lo <= v <= hi:
            raise Invalid(f"must be an integer in [{lo}, {hi}]")
        return v

    return Annotated[int, BeforeValidator(_not_bool), AfterValidator(check)]


def list_of(n: int):
    """A validator: the list has exactly n items (experiment files, evidence files, configs)."""
    def check(v):
        if len(v) != n:
            raise Invalid(f"must be a list of {n} numbers")
        return v
    return AfterValidator(check)


def _three(v: list) -> list:
    if len(v) != 3:
        raise Invalid("must be a list of 3 numbers")
    return v


Finite = number()
Angle = number(unit="degrees")
Length = number(gt=0, unit="metres")
NonNegLength = number(ge=0, unit="metres")
Vec3 = Annotated[list[Finite], AfterValidator(_three)]


class ConfigModel(BaseModel):
    """Base of every config section softcli reads (robot, rigs, experiment files): unknown keys are
    errors that list the allowed keys, so every YAML file is validated and worded one way."""

    model_config = ConfigDict(extra="forbid", defer_build=True)

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        if isinstance(data, dict):
            for key in data:
                if key not in cls.model_fields:
                    raise Invalid(f"unknown key; allowed keys: {', '.join(cls.model_fields)}", (key,))
        return data


# ----------------------------------------------------------------------------- sections
class Robot(ConfigModel):
    length_m: Length = 0.115
    outer_radius_m: Length = 0.0115
    lumen_radius_m: NonNegLength = 0.005
    density_kg_m3: number(gt=0, unit="kg/m^3") = 1070.0
    poisson_ratio: number(ge=0, le=0.5) = 0.5
    gravity_m_s2: Vec3 = Field(default_factory=lambda: [0.0, 0.0, G_ACC])  # the robot's one gravity (softcli.units)
    pressure_max_bar: number(gt=0, le=10, unit="bar, gauge") = 2.0

    @model_validator(mode="after")
    def _lumen_inside(self) -> "Robot":
        if self.lumen_radius_m >= self.outer_radius_m:
            raise Invalid(f"must be >= 0 and < robot.outer_radius_m = {self.outer_radius_m:g} (metres)",
                           ("lumen_radius_m",), self.lumen_radius_m)
        return self


class Group(ConfigModel):
    """One pressure group: its chambers sit at angle_deg + each offset (from +x towards +y)."""

    angle_deg: Angle
    offsets_deg: Annotated[list[Angle], Field(min_length=1)]
    radius_m: Length | None = None        # None: chambers.radius_m
    distance_m: NonNegLength | None = None  # None: chambers.distance_m

    @model_serializer(mode="wrap")
    def _omit_unset_overrides(self, handler) -> dict:
        return {k: v for k, v in handler(self).items() if v is not None}


class Chambers(ConfigModel):
    radius_m: Length = 0.00225
    distance_m: NonNegLength = 0.00825
    groups: list[Group] = Field(default_factory=lambda: [
        Group(angle_deg=a, offsets_deg=[-40.0, 0.0, 40.0]) for a in (0.0, 120.0, 240.0)])


class Modulus(ConfigModel):
    """E(p) = a + b*tanh(c - d*p) + delta [kPa, p in bar], or constant_kpa + delta."""

    law: Literal["tanh", "constant"] = "tanh"
    a_kpa: Finite = 216.83
    b_kpa: Finite = 44.13
    c: Finite = 1.414
    d_per_bar: Finite = 1.113
    delta_kpa: Finite = 0.0
    constant_kpa: number(gt=0, unit="kPa") | None = None
    pressure: Literal["max", "mean"] = "max"

    @model_validator(mode="after")
    def _constant_given(self) -> "Modulus":
        if self.law == "constant" and self.constant_kpa is None:
            raise Invalid("must be > 0 (kPa) when modulus.law is constant", ("constant_kpa",), None)
        return self

    def e_kpa(self, p_bar: float) -> float:
        """Young's modulus [kPa] at the scalar pressure p_bar [bar]."""
        if self.law == "constant":
            return float(self.constant_kpa + self.delta_kpa)
        return self.a_kpa + self.b_kpa * math.tanh(self.c - self.d_per_bar * p_bar) + self.delta_kpa

    def e_kpa_for(self, pressures_bar) -> float:
        """E [kPa] for a pressure vector (p1..pn), using its max or mean as `pressure` says."""
        p = np.asarray(pressures_bar, dtype=float)
        return self.e_kpa(0.0 if p.size == 0 else float(p.max() if self.pressure == "max" else p.mean()))


class Solver(ConfigModel):
    steps: integer(4, 10000) = 24
    tol: number(gt=0, le=1e-3) = 1e-9
    max_iter: integer(1, 1000) = 50
    shearable: StrictBool = True
    extensible: StrictBool = True


# ----------------------------------------------------------------------------- effects
def _parameter_type(p: Parameter):
    """The field type of one effect parameter, from its rule in the registry (softcli.effects)."""
    one = number(**p.rule, unit=p.unit)
    if p.size == 1:
        return one
    if p.size == 3:
        return Annotated[list[one], AfterValidator(_three)]
    raise TypeError(f"parameter {p.name}: size {p.size} has no config type")


_EFFECT_MODELS: dict = {}  # the registry's state (names and entries) -> (EFFECT_MODELS, EffectsModel)


def _effect_models():
    """(name -> the pydantic model of its parameters, the model of a whole `effects:` mapping), built
    from the effect registry as it stands now (an effect registered later, a plugin's, included)."""
    state = tuple((name, id(spec)) for name, spec in EFFECTS.items())
    hit = _EFFECT_MODELS.get(state)
    if hit is None:
        models = {name: create_model("".join(w.title() for w in name.split("_")), __base__=ConfigModel,
                                     **{p.name: (_parameter_type(p), ...) for p in spec.parameters})
                  for name, spec in EFFECTS.items()}
        whole = create_model("Effects", __base__=ConfigModel,
                             __doc__="The vocabulary of docs/interfaces.md, \"Names of model effects\".",
                             **{name: (model | None, None) for name, model in models.items()})
        _EFFECT_MODELS.clear()
        _EFFECT_MODELS[state] = hit = (models, whole)
    return hit


def __getattr__(name):  # read from the effect registry when asked for, never a snapshot taken at import
    if name == "EFFECT_MODELS":
        return dict(_effect_models()[0])
    if name == "EffectsModel":
        return _effect_models()[1]
    if name == "EFFECT_PARAMETERS":
        return {n: tuple(p.name for p in spec.parameters) for n, spec in EFFECTS.items()}
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def validate_effects(v: Any) -> dict:
    """An `effects:` mapping checked against the registry, as plain dicts (absent effects left out)."""
    return _effect_models()[1].model_validate({} if v is None else v).model_dump(exclude_none=True)


# ----------------------------------------------------------------------------- the config
class RobotConfig(ConfigModel):
    robot: Robot = Field(default_factory=Robot)
    chambers: Chambers = Field(default_factory=Chambers)
    modulus: Modulus = Field(default_factory=Modulus)
    solver: Solver = Field(default_factory=Solver)
    effects: dict[str, dict] = Field(default_factory=dict)

    @model_validator(mode="before")
    @classmethod
    def _not_multisegment(cls, data: Any) -> Any:
        """A multi-segment file (configs/robot-2seg.yaml) is said to be one, not an unknown key."""
        if isinstance(data, dict) and "segments" in data:
            raise Invalid("a multi-segment robot: softcli's commands take a single-segment robot so far; "
                          "use softcli.multiseg from Python or python -m softcli.multiseg "
                          "(docs/multisegment.md)", ("segments",))
        return data

    @field_validator("effects", mode="before")
    @classmethod
    def _known_effects(cls, v: Any) -> Any:
        return validate_effects(v)

    def _group_geometry(self, group: Group) -> tuple[float, float]:
        """(distance_m, radius_m) of the chambers of `group`."""
        d = self.chambers.distance_m if group.distance_m is None else group.distance_m
        return d, self.chambers.radius_m if group.radius_m is None else group.radius_m

    def chamber_layout(self) -> list[list[tuple[float, float, float]]]:
        """Per group, per chamber: (x_m, y_m, radius_m); angle = group angle + offset, +x towards +y."""
        layout = []
        for group in self.chambers.groups:
            d, r = self._group_geometry(group)
            angles = np.radians([group.angle_deg + o for o in group.offsets_deg])
            layout.append([(float(d * math.cos(a)), float(d * math.sin(a)), r) for a in angles])
        return layout

    @model_validator(mode="after")
    def _chambers_fit(self) -> "RobotConfig":
        outer, lumen = self.robot.outer_radius_m, self.robot.lumen_radius_m
        placed = []  # (group index, chamber index, angle_deg, x, y, r)
        for gi, (group, chambers) in enumerate(zip(self.chambers.groups, self.chamber_layout())):
            d, _ = self._group_geometry(group)
            d_key, r_key = (f"chambers.groups[{gi}].{k}" if getattr(group, k) is not None else f"chambers.{k}"
                            for k in ("distance_m", "radius_m"))
            for ci, (x, y, r) in enumerate(chambers):
                where = ("chambers", "groups", gi, "offsets_deg", ci)
                angle = group.angle_deg + group.offsets_deg[ci]
                # a solid section (lumen 0) only needs the chamber inside the outer circle
                if d + r > outer + _EPS_M or (lumen > 0 and d - r < lumen - _EPS_M):
                    raise Invalid(
                        f"the chamber ({d_key} = {d * 1e3:g} mm, {r_key} = {r * 1e3:g} mm, spanning "
                        f"{(d - r) * 1e3:g}..{(d + r) * 1e3:g} mm) must lie inside the solid annulus "
                        f"robot.lumen_radius_m..robot.outer_radius_m = {lumen * 1e3:g}..{outer * 1e3:g} mm",
                        where, group.offsets_deg[ci])
                for gj, cj, angle_j, xj, yj, rj in placed:
                    gap = math.hypot(x - xj, y - yj)
                    if gap < r + rj - _EPS_M:
                        raise Invalid(
                            f"the chamber at {angle:g} deg overlaps chamber {cj} of chambers.groups[{gj}] at "
                            f"{angle_j:g} deg (centres {gap * 1e3:.3g} mm apart, radii sum "
                            f"{(r + rj) * 1e3:.3g} mm); chambers must not overlap", where, group.offsets_deg[ci])
                placed.append((gi, ci, angle, x, y, r))
        return self

    @model_validator(mode="after")
    def _modulus_positive(self) -> "RobotConfig":
        p_max = self.robot.pressure_max_bar
        for p in np.linspace(0.0, p_max, E_GRID_POINTS):
            e = self.modulus.e_kpa(float(p))
            if not e > 0:
                raise Invalid(f"E(p) must be > 0 kPa for every p in 0..{p_max:g} bar (robot.pressure_max_bar), "
                               f"but E({p:.4g} bar) = {e:.4g} kPa", ("modulus",))
        return self

    def to_dict(self) -> dict:
        """A plain dict (lists, floats, str, None) that `robot_config_from_dict` accepts back."""
        return self.model_dump(mode="python")


# ----------------------------------------------------------------------------- errors, loading
_RULES = {
    "float_type": "must be a number", "float_parsing": "must be a number",
    "int_type": "must be an integer", "int_parsing": "must be an integer",
    "int_from_float": "must be an integer", "bool_type": "must be true or false",
    "bool_parsing": "must be true or false", "list_type": "must be a list",
    "dict_type": "must be a mapping", "model_type": "must be a mapping",
    "model_attributes_type": "must be a mapping", "missing": "is required",
    "literal_error": "must be one of {expected}",
    "too_short": "must have at least {min_length} item(s)",
    "too_long": "must have at most {max_length} item(s)",
}


def _dotted(loc) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else f".{part}" if out else str(part)
    return out or "top level"


def _show(v: Any) -> str:
    text = "null" if v is None else str(v).lower() if isinstance(v, bool) else repr(v)
    return text if len(text) <= 80 else text[:77] + "..."


def _render(err: dict) -> str:
    """One ValidationError line as `dotted.field = value: rule`."""
    cause = err.get("ctx", {}).get("error")
    if isinstance(cause, Invalid):
        loc, rule = tuple(err["loc"]) + cause.path, cause.rule
        value = cause.value if cause.path else err.get("input", _NO_VALUE)
    else:
        value = _NO_VALUE if err["type"] == "missing" else err.get("input", _NO_VALUE)
        loc, rule = err["loc"], _RULES.get(err["type"], err["msg"]).format(**err.get("ctx", {}))
    shown = "" if value is _NO_VALUE else f" = {_show(value)}"
    return f"{_dotted(loc)}{shown}: {rule}".replace("\n", " ")


MAX_YAML_NODES = 100_000  # a config or experiment file has hundreds; aliases may not expand past this


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys (the later one would silently win) and documents
    whose aliases expand past MAX_YAML_NODES (a "billion laughs" file would otherwise take minutes
    and gigabytes in whatever walks the data next)."""

    def compose_document(self):
        node = super().compose_document()
        sizes: dict[int, int] = {}

        def expanded(n) -> int:  # nodes after expanding every alias; shared nodes counted once each use
            if id(n) in sizes:
                return sizes[id(n)]
            sizes[id(n)] = 1  # a recursive alias counts once: it cannot be expanded at all
            if isinstance(n, yaml.SequenceNode):
                total = 1 + sum(expanded(c) for c in n.value)
            elif isinstance(n, yaml.MappingNode):
                total = 1 + sum(expanded(k) + expanded(v) for k, v in n.value)
            else:
                total = 1
            sizes[id(n)] = total
            if total > MAX_YAML_NODES:
                raise yaml.constructor.ConstructorError(
                    None, None, f"aliases expand to more than {MAX_YAML_NODES} values (refused)", n.start_mark)
            return total

        if node is not None:
            expanded(node)
        return node

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(None, None, f"duplicate key {key!r}",
                                                        key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep)


def model_from_dict(cls, d: dict, source: str = "<dict>"):
    """Validate a plain dict against a config model; raise ConfigError (one line) on any mistake."""
    try:
        return cls.model_validate(d)
    except ValidationError as exc:
        raise ConfigError(f"{source}: {_render(exc.errors(include_url=False)[0])}") from None


def read_yaml(path: str | Path) -> Any:
    """Parse a YAML file (duplicate keys refused); every failure is one ConfigError line."""
    source = str(path)
    try:
        data = yaml.load(Path(path).read_text(encoding="utf-8"), Loader=_UniqueKeyLoader)
    except FileNotFoundError:
        raise ConfigError(f"{source}: file not found") from None
    except OSError as exc:
        raise ConfigError(f"{source}: cannot read the file ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{source}: not a UTF-8 text file") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError(f"{source}: invalid YAML{where}: {getattr(exc, 'problem', None) or exc}"
                          .replace("\n", " ")) from None
    return data


def load_config(path: str | Path | None, cls, default_path: Path):
    """Load and validate one config file of model `cls`; None: `default_path` (or the defaults)."""
    if path is None:
        if not default_path.is_file():
            return cls()
        path = default_path
    data = read_yaml(path)
    if data is None:
        raise ConfigError(f"{path}: the file is empty; expected a mapping with keys "
                          f"{', '.join(cls.model_fields)}")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping with keys {', '.join(cls.model_fields)}, "
                          f"got {type(data).__name__}")
    return model_from_dict(cls, data, str(path))


def robot_config_from_dict(d: dict, source: str = "<dict>") -> RobotConfig:
    """Validate a plain dict (missing keys take docs/model.md defaults); raise ConfigError on any mistake."""
    return model_from_dict(RobotConfig, d, source)


def load_robot_config(path: str | Path | None = None) -> RobotConfig:
    """Load a robot config file; None: the packaged configs/robot.yaml (or the built-in defaults)."""
    return load_config(path, RobotConfig, DEFAULT_PATH)


def default_robot_dict() -> dict:
    """A fresh deep copy of the docs/model.md defaults as a plain dict (safe to mutate)."""
    return RobotConfig().to_dict()


# ----------------------------------------------------------------------------- the simulated rig
RIG_SIM_PATH = PACKAGE_ROOT / "configs" / "rig-sim.yaml"


def _two(v: list) -> list:
    if len(v) != 2:
        raise Invalid("must be a list of 2 numbers")
    return v


class Tracker(ConfigModel):
    """The simulated Aurora: frame rate, white noise, dropouts."""

    rate_hz: number(gt=0, le=1000, unit="Hz") = 40.0
    noise_mm: number(ge=0, unit="mm RMS per axis") = 0.3
    noise_deg: number(ge=0, unit="degrees RMS per axis") = 0.1
    dropout: number(ge=0, lt=1, unit="probability per sample") = 0.0


class Regulator(ConfigModel):
    """The simulated pressure regulators: first-order lag and resolution."""

    tau_s: number(ge=0, unit="seconds") = 0.03
    resolution_bar: number(ge=0, unit="bar") = 0.01


class Obstacle(ConfigModel):
    """A cylinder standing on a surface, axis along z, that the robot can push (docs/protocols.md)."""

    enabled: StrictBool = False
    centre_m: Annotated[list[Finite], AfterValidator(_two)] = Field(default_factory=lambda: [0.04, 0.005])
    radius_m: Length = 0.02
    z_top_m: Finite = 0.09  # its end nearer the clamp; it extends height_m further along +z
    height_m: Length = 0.035
    mass_g: number(gt=0, unit="grams") = 17.0
    mu_static: number(ge=0) = 0.3
    mu_kinetic: number(ge=0) = 0.25
    contact_stiffness_n_m2: number(gt=0, unit="N per m of penetration per m of rod") = 2.0e4


class RigSimConfig(ConfigModel):
    """configs/rig-sim.yaml: the simulated rig's own "true" robot, its hidden effects and physics."""

    robot: str | None = None  # the true robot's config file; null: configs/robot.yaml
    effects: dict[str, dict] = Field(default_factory=dict)  # hidden from the model under test
    tracker: Tracker = Field(default_factory=Tracker)
    regulator: Regulator = Field(default_factory=Regulator)
    obstacle: Obstacle = Field(default_factory=Obstacle)
    seed: integer(0, 2**31 - 1) = 0

    @field_validator("effects", mode="before")
    @classmethod
    def _known_effects(cls, v: Any) -> Any:
        return validate_effects(v)

    def to_dict(self) -> dict:
        return self.model_dump()


def load_rig_sim_config(path: str | Path | None = None) -> RigSimConfig:
    return load_config(path, RigSimConfig, RIG_SIM_PATH)


# ----------------------------------------------------------------------------- the serial rig
RIG_SERIAL_PATH = PACKAGE_ROOT / "configs" / "rig-serial.yaml"


def _four_by_four(v: list) -> list:
    if len(v) != 4 or any(len(r) != 4 for r in v):
        raise Invalid("must be a 4x4 matrix (list of 4 rows of 4 numbers)")
    m = np.asarray(v, float)
    if not np.allclose(m[3], [0, 0, 0, 1]) or not np.allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-6):
        raise Invalid("must be a rigid transform: orthonormal rotation block, last row 0 0 0 1")
    return v


class AuroraPort(ConfigModel):
    port: str = "/dev/ttyUSB0"
    baud: integer(9600, 1228739) = 115200
    timeout_s: number(gt=0, le=10, unit="seconds") = 0.5
    mode: Literal["tx", "bx"] = "tx"
    max_missing_frames: integer(1, 100000) = 20
    max_retries_per_s: integer(0, 100) = 3  # CRC errors / lost replies resent in any second


class TeensyPort(ConfigModel):
    port: str = "/dev/ttyACM0"
    baud: integer(9600, 12000000) = 115200
    timeout_s: number(gt=0, le=10, unit="seconds") = 0.2
    watchdog_ms: integer(50, 5000) = 500
    max_retries_per_s: integer(0, 100) = 3  # garbled or lost replies resent in any second


class RigSerialConfig(ConfigModel):
    """configs/rig-serial.yaml: the real rig (ports, baud, timeouts, limits, watchdog, registration)."""

    aurora: AuroraPort = Field(default_factory=AuroraPort)
    teensy: TeensyPort = Field(default_factory=TeensyPort)
    groups: integer(1, 16) = 3
    pressure_max_bar: number(gt=0, le=10, unit="bar") = 2.0
    # tracker frame -> robot base frame, translation in metres (softcli.rig.aurora.fit_registration)
    registration: Annotated[list[list[Finite]], AfterValidator(_four_by_four)] = Field(
        default_factory=lambda: np.eye(4).tolist())
    operator_prompts: StrictBool = True  # ask the operator to hang each known load
    # emulators only: a file `softcli emulate --load-link` maps; known loads (and obstacle places)
    # reach the simulated robot through it, and no operator is asked (softcli.rig.loadlink)
    load_link: str | None = None

    def to_dict(self) -> dict:
        return self.model_dump()


def load_rig_serial_config(path: str | Path | None = None) -> RigSerialConfig:
    return load_config(path, RigSerialConfig, RIG_SERIAL_PATH)
