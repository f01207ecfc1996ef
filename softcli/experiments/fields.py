"""The building blocks of experiment files: typed numbers, waypoint paths and the fields every kind has.

Each kind's own model (experiments/kinds/<kind>.py) subclasses `Common`; every field has the unit
in its name and the default of docs/protocols.md.
"""
from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, StrictBool, field_validator

from ..config import ConfigModel, integer, list_of, model_from_dict, number

__all__ = ["Pos", "NonNeg", "Real", "Grams", "Gain", "list_of", "Vec2", "Vec3", "Gains3", "PathSpec",
           "Common", "SupervisorSpec", "Field", "StrictBool", "integer", "number"]

Pos = number(gt=0)
NonNeg = number(ge=0)
Real = number()
Grams = number(ge=0, unit="grams")
Gain = number(unit="N/m")




Vec2 = Annotated[list[Real], list_of(2)]
Vec3 = Annotated[list[Real], list_of(3)]
Gains3 = Annotated[list[Gain], list_of(3)]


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
    centre_xy: Vec2 | None = None
    start_deg: Real | None = None  # circles and cylindrical helices
    start: Literal["corner", "mid"] | Real | None = None  # squares: a corner, mid-side, or degrees
    plane: Literal["xy", "xz"] | None = None
    axis: Literal["x", "y"] | None = None
    back_and_forth: StrictBool | None = None

    def args(self) -> dict:
        d = self.model_dump(exclude_none=True)
        d.pop("name")
        return d


class SupervisorSpec(ConfigModel):
    """The run's supervisor (docs/control.md): stops a diverging loop, vented, data kept (exit 5)."""

    enabled: StrictBool = True
    window_s: number(gt=0, le=60, unit="s") = 1.0  # the tip error growing over this window ...
    growth_mm: number(gt=0, unit="mm") = 10.0  # ... by at least this (and a tenth of it every quarter)
    oscillation_mm: number(gt=0, unit="mm") = 5.0  # mean frame-to-frame tip motion over window_s beyond this
    max_error_mm: number(gt=0, unit="mm") = 80.0  # the tip this far from its goal ...
    max_error_s: number(ge=0, le=60, unit="s") = 0.25  # ... for this long
    pinned_s: number(gt=0, le=60, unit="s") = 1.0  # a pressure at a bound for pinned_fraction of this window ...
    pinned_fraction: number(gt=0, le=1) = 0.5
    pinned_error_mm: number(ge=0, unit="mm") = 5.0  # ... with the tip at least this far from its goal
    estimate_bound_s: number(gt=0, le=60, unit="s") = 1.0  # an estimate at its bound this long
    # the tip this far from the commanded spring's pose under the known load, on average over spring_error_s
    spring_error_mm: number(gt=0, unit="mm") = 20.0
    spring_error_s: number(gt=0, le=60, unit="s") = 1.0


class Common(ConfigModel):
    """The fields of every experiment file (settling, averaging, control rate, law, rig overrides)."""

    kind: str
    name: str
    description: str = ""
    seed: integer(0, 2**31 - 1) = 0
    rig: dict = Field(default_factory=dict)  # overrides of configs/rig-sim.yaml for this experiment
    dwell_s: NonNeg = 0.3  # settle time at each waypoint / condition
    average_samples: integer(1, 1000) = 5  # tracker samples averaged for a steady-state point
    control_rate_hz: number(gt=0, le=20000, unit="Hz") = 1000.0
    law: Literal["adaptive", "observer", "seed"] = "adaptive"  # docs/control.md
    # observer law: time constant of the tip-force estimate's low-pass filter
    filter_tau_s: number(ge=0, le=10, unit="s") = 0.15
    # an evidence file (e.g. data/thesis/measurements.yaml) whose numbers the summary and the report
    # put beside the run's, with the ratio
    reference_data: str | None = None
    # run even if no waypoint is reachable for the controller's model (the protocols as published,
    # run against a model that cannot reach them): each point gets the nearest admissible pressures
    allow_unreachable: bool = False
    # which natural stiffness a gain must leave K_nat + K_d positive definite with: the controller's
    # model (refused before anything moves), or, with law adaptive only, the robot's as the law
    # measures it (admitted for the stiffest robot its bounds allow, stopped with exit 3 if the
    # measured robot does not admit it; docs/control.md)
    gain_check: Literal["model", "measured"] = "model"
    # divergence detection on every closed loop (docs/control.md, "The supervisor")
    supervisor: SupervisorSpec = Field(default_factory=SupervisorSpec)

    @field_validator("rig", mode="before")
    @classmethod
    def _rig_overrides(cls, v: Any) -> Any:
        from ..config import RigSimConfig

        if v:
            model_from_dict(RigSimConfig, v, "rig")  # same rules as configs/rig-sim.yaml
        return v or {}
