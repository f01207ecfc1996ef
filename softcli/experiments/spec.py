"""Experiment files (experiments/*.yaml): validated on load, before anything moves.

One model per `kind:`; every field has the unit in its name and the default of PROTOCOLS.md.
A wrong key, a bad value or a path that is not a path is one ConfigError line naming the field.
"""
from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import AfterValidator, Field, StrictBool, field_validator

from ..config import ConfigError, ConfigModel, Invalid, integer, model_from_dict, number, read_yaml
from ..errors import InputError

Pos = number(gt=0)
NonNeg = number(ge=0)
Real = number()
Grams = number(ge=0, unit="grams")
Gain = number(unit="N/m")


def _len(n):
    def check(v):
        if len(v) != n:
            raise Invalid(f"must be a list of {n} numbers")
        return v
    return AfterValidator(check)


Vec3 = Annotated[list[Real], _len(3)]
Gains3 = Annotated[list[Gain], _len(3)]


class PathSpec(ConfigModel):
    """A waypoint path (softcli.experiments.paths.make_path); `shape` picks the generator."""

    name: str
    shape: Literal["circle", "square", "heart", "line", "cylindrical_helix", "square_helix"]
    radius_m: Pos | None = None
    half_side_m: Pos | None = None
    half_length_m: Pos | None = None
    width_m: Pos | None = None
    height_m: Pos | None = None
    z_m: Real | None = None
    z0_m: Real | None = None
    n: integer(2, 100000) | None = None
    points_per_turn: integer(4, 10000) | None = None
    turns: integer(1, 1000) | None = None
    rise_per_turn_m: NonNeg | None = None
    centre_xy: Annotated[list[Real], _len(2)] | None = None
    start_deg: Real | None = None  # circles and cylindrical helices
    start: Literal["corner", "mid"] | Real | None = None  # squares: a corner, mid-side, or degrees
    plane: Literal["xy", "xz"] | None = None
    axis: Literal["x", "y"] | None = None
    back_and_forth: StrictBool | None = None

    def args(self) -> dict:
        d = self.model_dump(exclude_none=True)
        d.pop("name")
        return d


class Common(ConfigModel):
    kind: str
    name: str
    description: str = ""
    seed: integer(0, 2**31 - 1) = 0
    rig: dict = Field(default_factory=dict)  # overrides of configs/rig-sim.yaml for this experiment
    dwell_s: NonNeg = 0.3  # settle time at each waypoint / condition
    average_samples: integer(1, 1000) = 5  # tracker samples averaged for a steady-state point
    control_rate_hz: number(gt=0, le=20000, unit="Hz") = 1000.0
    law: Literal["observer", "seed"] = "observer"
    # observer law: time constant of the tip-force estimate's low-pass filter
    filter_tau_s: number(ge=0, le=10, unit="s") = 0.15

    @field_validator("rig", mode="before")
    @classmethod
    def _rig_overrides(cls, v: Any) -> Any:
        from ..config import RigSimConfig

        if v:
            model_from_dict(RigSimConfig, v, "rig")  # same rules as configs/rig-sim.yaml
        return v or {}


class Tracking(Common):
    kind: Literal["tracking"]
    paths: list[PathSpec]


class Calibration(Common):
    kind: Literal["calibration"]
    pressure_start_bar: NonNeg = 0.0
    pressure_stop_bar: NonNeg = 2.0
    pressure_step_bar: Pos = 0.1
    single: StrictBool = True  # each group alone
    dual: StrictBool = True  # each pair of groups at equal pressure
    dwell_s: NonNeg = 1.0
    average_samples: integer(1, 1000) = 10
    refine_path: PathSpec | None = None  # tracking run that refines Delta E (softcli calibrate)
    refine_delta_kpa: list[Real] = Field(default_factory=lambda: [0.0, -15.0, -30.0, -45.0])
    validate_paths: list[PathSpec] = Field(default_factory=list)


class StiffnessConfiguration(ConfigModel):
    name: str
    pressures_bar: list[NonNeg]
    axis: Literal["x", "y", "z"]
    gains_n_m: list[Gain]
    loads_g: list[Grams]
    load: Literal["pulley", "hanging"] = "pulley"  # pulley: along +axis; hanging: +z (gravity)
    # stiffening gains shrink the deflection towards the regulators' resolution (0.01 bar ~ 0.5 mm):
    # scale each gain's loads by C_nat / C_desired (>= 1) so every gain deflects about as much
    scale_loads_with_gain: StrictBool = False


class Stiffness(Common):
    kind: Literal["stiffness"]
    configurations: list[StiffnessConfiguration]
    repeats: integer(1, 100) = 3
    hold_s: Pos = 2.0  # control loop time under each load
    settle_fraction: number(gt=0, lt=1) = 0.5  # the mean of the last part of each hold is the deflection


class Stage(ConfigModel):
    """One interaction stage: a gain and a scripted push (sim) / a finger (hardware)."""

    gains_n_m: Gains3
    axis: Literal["x", "y", "z"]
    amplitude_n: Real = 0.03
    duration_s: Pos = 8.0


class Interaction(Common):
    kind: Literal["interaction"]
    pressures_bar: list[NonNeg] = Field(default_factory=lambda: [0.5, 0.0, 0.0])
    stages: list[Stage]


class HoldingLoad(ConfigModel):
    kind: Literal["pulley", "pulley_point", "hanging"]
    direction: Vec3 | None = None
    point_m: Vec3 | None = None


class Holding(Common):
    kind: Literal["holding"]
    paths: list[PathSpec]
    load: HoldingLoad
    loads_g: list[Grams]
    gains_n_m: list[Gains3]
    repeats: integer(1, 100) = 3


class ObstacleSpec(ConfigModel):
    centre_m: Annotated[list[Real], _len(2)]
    radius_m: Pos = 0.02
    height_m: Pos = 0.035


class AvoidanceRun(ConfigModel):
    path: PathSpec
    obstacle: ObstacleSpec
    region_points: Annotated[list[integer(0, 10**7)], _len(2)]  # first, last waypoint softened
    region_period: integer(1, 10**7) | None = None  # repeat the region every N points (helices: one turn)


class Avoidance(Common):
    kind: Literal["avoidance"]
    runs: list[AvoidanceRun]
    softening_n_m: Gains3 = Field(default_factory=lambda: [-3.0, -3.0, 0.0])
    strategies: list[Literal["none", "region", "full"]] = Field(default_factory=lambda: ["none", "region", "full"])


KINDS = {"tracking": Tracking, "calibration": Calibration, "stiffness": Stiffness,
         "interaction": Interaction, "holding": Holding, "avoidance": Avoidance}
Experiment = Union[Tracking, Calibration, Stiffness, Interaction, Holding, Avoidance]


def experiment_from_dict(d: dict, source: str = "<dict>"):
    if not isinstance(d, dict):
        raise ConfigError(f"{source}: expected a mapping with a `kind:` key")
    kind = d.get("kind")
    if kind not in KINDS:
        raise ConfigError(f"{source}: kind = {kind!r}: allowed {', '.join(KINDS)}")
    exp = model_from_dict(KINDS[kind], d, source)
    _check_paths(exp, source)
    return exp


def _check_paths(exp, source):
    """Build every path once now, so a bad path argument fails before anything moves."""
    from .paths import make_path

    specs = list(getattr(exp, "paths", []) or [])
    specs += [r.path for r in getattr(exp, "runs", []) or []]
    for attr in ("refine_path",):
        if getattr(exp, attr, None) is not None:
            specs.append(getattr(exp, attr))
    specs += list(getattr(exp, "validate_paths", []) or [])
    for spec in specs:
        try:
            make_path(spec.args())
        except (InputError, TypeError, ValueError) as e:
            raise ConfigError(f"{source}: path {spec.name!r}: {e}") from None


def load_experiment(path: str | Path):
    data = read_yaml(path)
    if data is None:
        raise ConfigError(f"{path}: the file is empty; expected an experiment with a `kind:` key")
    return experiment_from_dict(data, str(path))
