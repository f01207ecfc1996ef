"""The model effects of softcli: each one declared once, with the functions that apply it.

An effect (docs/interfaces.md, "Names of model effects") is one subclass of `EffectSpec` in this file,
registered by being defined. It declares its parameters (names, units, the rule a config must
obey, the neutral value), how a least-squares fit sees them (a vector with bounds, typical sizes,
finite-difference steps and starting points), its kind and the hooks that apply it. As in
PyElastica's `NoForces`, the base class's hooks do nothing, and an effect overrides the ones of
its kind:

  static  `apply_robot(params, robot)`: changes the robot itself, the packed arrays that
          `softcli.model.RobotModel` hands the solver core (`RobotParams`), slot by slot as
          softcli.core.layout names them. Applied in `chain` order (the chamber layout first,
          then what scales it). An effect that turns `robot.gravity` turns every weight: the
          rod's, the tip masses' and hung loads' (they are computed after the whole chain).
  time    a filter along time, at one `stage`: "pressure" (between the pressure given and the
          pressure the chambers see, before the statics) or "deflection" (on the tip deflection
          from the rest pose, after the statics). `advance(params, state, x, dt)` steps it online
          (the simulated rig); `filter_rows(params, x, timing)` runs it along a recorded log.
  sensor  `to_measured(params, pos, rot)`: what the tracker makes of the true tip pose;
          `load_to_base(params, force)`: a known load given in the measurement frame, turned
          into the robot base frame. Applied in `chain` order (the frame turns, then the offset).

Each effect also declares its `magnitude` (`Magnitude`: the unit of its size, a typical size,
size -> parameters drawn at random, parameters -> size; the diagnose study hides effects by it)
and may refine its fit bounds for a robot (`bounds_for(robot_cfg)`, e.g. modulus_offset keeps
E(p) > 0).

The robot model, the simulated rig, the config validation and `softcli diagnose` all read this
registry (`EFFECTS`, a softcli.registry.Registry read at call time); adding an effect means
adding one class here (and its tests), or, in a lab's own package, one class and an entry point
of the group `softcli.effects` (docs/api.md, "Writing a plugin").

`Pipeline(effects)` is the one order the effects act in (pressure -> static -> deflection ->
sensor), called by the simulated rig, diagnose and the evidence simulator alike.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, NamedTuple

import numpy as np

from .errors import InputError
from .geometry import rot_z
from .registry import Registry

__all__ = ["Parameter", "Magnitude", "RobotParams", "RowTiming", "EffectSpec", "OffsetMm", "EFFECTS", "NAMES", "KINDS",
           "of_kind", "in_chain", "spec", "excluded_by", "alike", "lag_filter", "creep_filter", "play_filter",
           "trade_off_note", "group_pressures", "Pipeline"]

KINDS = ("static", "time", "sensor")


@dataclass(frozen=True)
class Parameter:
    """One parameter of an effect as a config writes it (docs/interfaces.md's name and unit).

    rule: the bounds a config value must obey (gt, ge, lt, le); size 3: a list of three numbers.
    """

    name: str
    unit: str | None
    neutral: float | tuple
    size: int = 1
    rule: dict = field(default_factory=dict)


class Magnitude(NamedTuple):
    """How big an effect is, as one number: `unit` of that number (words allowed: "|gain - 1|"), a
    `typical` size (a clear but plausible one), `draw(m, rng)` -> parameters of size m (direction or
    sign drawn with the numpy Generator rng) and `size(parameters)` -> m, its inverse."""

    unit: str
    typical: float
    draw: Callable
    size: Callable


def _unit(rng, n=3):
    v = rng.normal(size=n)
    return v / np.linalg.norm(v)


def _sign(rng):
    return 1.0 if rng.random() < 0.5 else -1.0


def _one_group(m, rng, neutral):
    """A per-group parameter of magnitude m (group_gain, group_rotation): one group (drawn) off its
    neutral value by +-m, the others at it."""
    k = int(rng.integers(3))
    return [float(neutral + (_sign(rng) * m if j == k else 0.0)) for j in range(3)]


def _signed(param: str, unit: str, typical: float, neutral: float = 0.0) -> Magnitude:
    """A scalar parameter off its neutral value by +-m (the sign drawn)."""
    return Magnitude(unit, typical, lambda m, r: {param: neutral + _sign(r) * m}, lambda p: abs(p[param] - neutral))


def _plain(param: str, unit: str, typical: float) -> Magnitude:
    """A scalar parameter that is its own size (>= 0)."""
    return Magnitude(unit, typical, lambda m, r: {param: m}, lambda p: p[param])


@dataclass
class RobotParams:
    """The packed robot of one model, in the solver core's units, that static effects change.

    geo and elaw: the packed rod and modulus law, slot by slot as softcli.core.layout names them
    (K_se = E kse_hat, K_bt = E kbt_hat, w = rho A g); gfz (G,), gl (G, 3): axial fluid force and
    fluid moment per Pa of each group. gain: delivered / commanded pressure; tip_force: a constant
    tip load [N] that is not a weight; tip_mass_kg: masses carried at the tip; tip_offset: the
    tracked point in the tip frame [m]. `section(rotation_deg)` rebuilds kse_hat, kbt_hat, gfz and
    gl from the chamber layout turned by that angle.

    gravity [m/s^2, base frame] is the robot's one gravity vector: an effect may turn it, and every
    weight follows it. `weights()` (called once every static effect is applied) writes the rod's
    weight per length into geo and returns the constant tip force with the tip masses' weight, so
    self-weight, tip masses and hung loads (RobotModel.gravity_m_s2) all use the final vector.
    """

    geo: np.ndarray
    gfz: np.ndarray
    gl: np.ndarray
    elaw: np.ndarray
    gravity: np.ndarray
    pressure_max_bar: float
    e_kpa: object                      # E [kPa] of the config's law at a scalar pressure [bar]
    section: object                    # rotation_deg -> (kse_hat, kbt_hat, gfz, gl)
    mass_per_length_kg_m: float = 0.0  # rho A: the rod's weight per length is this times gravity
    gain: float = 1.0
    tip_force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    tip_mass_kg: float = 0.0
    tip_offset: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def rotate_chambers(self, angle_deg: float) -> None:
        from .core import layout as lay  # here, not at the top: softcli.core's import is not free (see there)

        kse, kbt, self.gfz, self.gl = self.section(angle_deg)
        self.geo[lay.GEO_KSE_S], self.geo[lay.GEO_KBT_S] = kse, kbt

    def __post_init__(self):
        from .core import layout as lay

        self._weight_packed = self.geo[lay.GEO_W_S].copy()

    def weights(self) -> np.ndarray:
        """Write the rod's weight per length (rho A g) into geo; the constant tip force [N] with the
        weight of the tip masses, both along the robot's gravity as it stands now.

        The weight slots of geo are derived: an effect changes `mass_per_length_kg_m`, `tip_mass_kg`
        or `gravity`, and one that wrote those slots itself would be overwritten here, so it is refused."""
        from .core import layout as lay

        if not np.array_equal(self.geo[lay.GEO_W_S], self._weight_packed):
            raise TypeError("a static effect wrote geo's weight slots (softcli.core.layout.GEO_W_S): change "
                            "robot.mass_per_length_kg_m, robot.tip_mass_kg or robot.gravity instead")
        g = np.asarray(self.gravity, dtype=float).reshape(3)
        self.geo[lay.GEO_W_S] = self.mass_per_length_kg_m * g
        return np.asarray(self.tip_force, dtype=float).reshape(3) + self.tip_mass_kg * g


@dataclass
class RowTiming:
    """The time structure of a recorded log for the offline filters (rows in time order).

    start[i]: row i is the first of a run (time restarted); rest[i] (on start rows): that run
    began at rest at t = 0; target (n, G) or None: where each row's measured pressure was heading.
    """

    t: np.ndarray
    start: np.ndarray
    rest: np.ndarray
    target: np.ndarray | None = None


class EffectSpec:
    """Base of every effect: declarations (class attributes) and hooks that do nothing.

    Fit space: `labels` name the entries of the vector a fit works on, with `lower`/`upper`
    bounds, `scale` (typical size, least_squares' x_scale), `step` (finite differences) and
    `starts` (starting points tried; the first is neutral); `to_params`/`from_params` convert.
    `alike`: other effects with a similar signature in tip positions, and what separates them
    (diagnose reconsiders those pairs in the final model); `separated_by`: the same note for a tie
    only.
    `magnitude`: a `Magnitude` (its size as one number, a typical size, drawing and reading it).
    `groups`: an effect with one parameter per chamber group is declared for that many groups, and
    `usable(robot_dict, n_groups)` says whether it applies to a robot at all (diagnose tries only
    those); `excludes`: effects that one of this effect's values already is (group_gain with equal
    gains is regulator_gain on the fluid loads): a model holds at most one of them.
    """

    name: str = ""
    kind: str = ""
    stage: str | None = None           # time effects: "pressure" or "deflection"
    chain: int = 0                     # order of application within a kind (lower first)
    doc: str = ""
    parameters: tuple = ()
    labels: tuple = ()
    lower: tuple = ()
    upper: tuple = ()
    scale: tuple = ()
    step: tuple = ()
    starts: tuple = ()
    alike: dict = {}
    separated_by: dict = {}            # like alike, for the tie notes only (not reconsidered in the final model)
    groups: int | None = None          # the number of chamber groups the effect is declared for (None: any)
    excludes: tuple = ()               # effects never in one model with this one (one contains the other)
    magnitude: Magnitude | None = None  # its size as one number (diagnose-study draws effects by it)

    _REQUIRED = ("name", "kind", "doc", "parameters", "labels", "lower", "upper", "scale", "step", "starts",
                 "magnitude")

    def __init_subclass__(cls, abstract: bool = False, **kw):
        super().__init_subclass__(**kw)
        if abstract:  # a shared base of several effects, not an effect itself
            return
        missing = [a for a in cls._REQUIRED if not getattr(cls, a)]
        if missing:
            raise TypeError(f"effect {cls.__name__}: declare {', '.join(missing)}")
        if cls.kind not in KINDS:
            raise TypeError(f"effect {cls.name}: kind = {cls.kind!r}: allowed {', '.join(KINDS)}")
        if cls.kind == "time" and cls.stage not in ("pressure", "deflection"):
            raise TypeError(f"effect {cls.name}: a time effect declares stage 'pressure' or 'deflection'")
        n = len(cls.labels)
        if not all(len(v) == n for v in (cls.lower, cls.upper, cls.scale, cls.step, *cls.starts)):
            raise TypeError(f"effect {cls.name}: labels, lower, upper, scale, step and starts differ in length")
        if not isinstance(cls.magnitude, Magnitude):
            raise TypeError(f"effect {cls.name}: magnitude must be a softcli.effects.Magnitude(unit, typical, draw, "
                            f"size), not {cls.magnitude!r}")
        where = f"{cls.__module__}.{cls.__qualname__}"
        if cls.name in EFFECTS.entries and EFFECTS.origin.get(cls.name) != where:
            raise TypeError(f"effect {cls.name} ({where}): registered twice (also by {EFFECTS.origin[cls.name]})")
        EFFECTS.add(cls.name, cls(), where)

    # ---- parameters <-> the fitted vector --------------------------------------------------------
    @property
    def size(self) -> int:
        return len(self.labels)

    def to_params(self, x, r) -> dict:
        """docs/interfaces.md's parameters of the fit vector x; r(value, digits) rounds for output."""
        return {self.parameters[0].name: r(x[0], 4)}

    def from_params(self, p: dict) -> list:
        return [p.get(self.parameters[0].name, self.parameters[0].neutral)]

    def usable(self, robot_dict: dict, n_groups: int) -> bool:
        """Whether the effect applies to this robot (its config as a dict, its group count)."""
        return self.groups in (None, n_groups)

    def parameters_of(self, x, exact: bool = False) -> dict:
        """The parameters of the vector x (rounded for output unless exact)."""
        return self.to_params(np.asarray(x, float), (lambda v, nd: float(v)) if exact else _round)

    def bounds_for(self, robot_cfg) -> tuple[tuple, tuple]:
        """(lower, upper) of the fit vector for this robot (a softcli.config.RobotConfig); default the
        declared ones. An effect whose admissible range depends on the robot narrows them here."""
        return tuple(self.lower), tuple(self.upper)

    def vector(self, params: dict) -> np.ndarray:
        return np.clip(np.asarray(self.from_params(params), float), self.lower, self.upper)

    def neutral(self) -> np.ndarray:
        """The fit vector at which the effect does nothing (the nominal model)."""
        return np.asarray(self.starts[0], float)

    def neutral_parameters(self) -> dict:
        return {p.name: (list(p.neutral) if p.size > 1 else p.neutral) for p in self.parameters}

    # ---- hooks (no-ops here; each effect overrides those of its kind) ---------------------------------
    def apply_robot(self, params: dict, robot: RobotParams) -> None:
        """static: change the packed robot."""

    def advance(self, params: dict, state, x, dt: float):
        """time, online: (new state, output) after dt [s] with input x held constant."""
        return state, x

    def time_constant_s(self, params: dict) -> float:
        """time: its time constant (the online integration's substeps follow it)."""
        return 0.0

    def filter_rows(self, params: dict, x: np.ndarray, timing: RowTiming | None) -> np.ndarray:
        """time, offline: the filter's output at every row of a log (rows in time order); timing
        None: a table without time, every row taken as settled."""
        return x

    def to_measured(self, params: dict, pos: np.ndarray, rot: np.ndarray | None):
        """sensor: (position (..., 3), rotation (..., 3, 3) or None) as the tracker reports them."""
        return pos, rot

    def load_to_base(self, params: dict, force: np.ndarray) -> np.ndarray:
        """sensor: a load vector (..., 3) given in the measurement frame, in the base frame."""
        return force

    def from_measured(self, params: dict, pos: np.ndarray) -> np.ndarray:
        """sensor: the inverse of `to_measured` for positions (the true point of a measured one)."""
        return pos


def _accept(name: str, obj, where: str) -> "EffectSpec":
    """An entry point's object (an EffectSpec subclass, registered by being defined) as the registry keeps it."""
    if isinstance(obj, type) and issubclass(obj, EffectSpec):
        if obj.name != name:
            raise TypeError(f"the class declares name = {obj.name!r}, the entry point is named {name!r}: make them one")
        return EFFECTS.entries[obj.name]
    if isinstance(obj, EffectSpec) and obj.name == name:
        return obj
    raise TypeError(f"{obj!r} is not a subclass of softcli.effects.EffectSpec")


# name -> the effect (an instance of its class), in definition order: read at call time, entry points included
EFFECTS: Registry = Registry("softcli.effects", "effect", _accept)


def _round(x, nd):
    return float(round(float(x), nd))


def _vec3(p: dict, name: str) -> np.ndarray:
    return np.asarray(p.get(name, (0.0, 0.0, 0.0)), float).reshape(3)


# =============================================================================================
# sensor
# =============================================================================================
class OffsetMm(EffectSpec, abstract=True):
    """An effect of one vector parameter offset_mm [mm], fitted as it is, within +-50 mm."""

    parameters = (Parameter("offset_mm", "mm", (0.0, 0.0, 0.0), size=3),)
    labels, lower, upper = ("dx_mm", "dy_mm", "dz_mm"), (-50.0,) * 3, (50.0,) * 3
    scale, step, starts = (1.0,) * 3, (1e-3,) * 3, ((0.0, 0.0, 0.0),)

    def to_params(self, x, r):
        return {"offset_mm": [r(v, 4) for v in x]}

    def from_params(self, p):
        return list(p.get("offset_mm", [0, 0, 0]))


class SensorOffset(OffsetMm):
    name, kind, chain = "sensor_offset", "sensor", 1
    magnitude = Magnitude("mm", 2.0, lambda m, r: {"offset_mm": [float(x) for x in m * _unit(r)]},
                          lambda p: float(np.linalg.norm(p["offset_mm"])))
    doc = "constant bias of the tracker"

    def to_measured(self, params, pos, rot):
        return pos + _vec3(params, "offset_mm") * 1e-3, rot

    def from_measured(self, params, pos):
        return pos - _vec3(params, "offset_mm") * 1e-3


class FrameRotation(EffectSpec):
    name, kind, chain = "frame_rotation", "sensor", 0
    magnitude = _signed("yaw_deg", "deg", 3.0)
    doc = "tracker frame rotated about the base z axis (registration error)"
    parameters = (Parameter("yaw_deg", "degrees", 0.0),)
    labels, lower, upper, scale, step, starts = ("yaw_deg",), (-45.0,), (45.0,), (1.0,), (1e-3,), ((0.0,),)
    alike = {"chamber_rotation": "both rotate the tip about the base z axis; only the measured tip orientation "
                                 "(roll about the tip axis) separates them"}

    def to_measured(self, params, pos, rot):
        Rz = rot_z(float(params.get("yaw_deg", 0.0)))
        return pos @ Rz.T, None if rot is None else np.einsum("ij,...jk->...ik", Rz, rot)

    def load_to_base(self, params, force):
        return force @ rot_z(float(params.get("yaw_deg", 0.0)))

    def from_measured(self, params, pos):
        return pos @ rot_z(float(params.get("yaw_deg", 0.0)))


class SensorScale(EffectSpec):
    name, kind, chain = "sensor_scale", "sensor", 0  # with the frame's turn (they commute), before the offset
    magnitude = _signed("factor", "|factor - 1|", 0.01, neutral=1.0)
    doc = ("the tracker's registration scale: every measured position is factor x the true one (about the base "
           "origin; with sensor_offset and frame_rotation the registration is a rigid transform with a scale)")
    parameters = (Parameter("factor", None, 1.0, rule={"gt": 0}),)
    labels, lower, upper, scale, step, starts = ("factor",), (0.8,), (1.25,), (0.001,), (1e-6,), ((1.0,),)
    separated_by = {"modulus_offset": "both change how far the tip moves per bar; the unpressurised rest pose separates "
                               "them (its distance from the base, the robot's length, is scaled by the tracker, "
                               "never by the stiffness), as does a known distance moved by the tracked tool",
             "regulator_gain": "both change how far the tip moves per bar; the unpressurised rest pose (its "
                               "distance from the base is scaled by the tracker only) separates them"}

    def to_params(self, x, r):
        return {"factor": r(x[0], 6)}

    def to_measured(self, params, pos, rot):
        return pos * float(params.get("factor", 1.0)), rot

    def from_measured(self, params, pos):
        return pos / float(params.get("factor", 1.0))


# =============================================================================================
# static: the robot itself
# =============================================================================================
class ModulusOffset(EffectSpec):
    name, kind, chain = "modulus_offset", "static", 1
    magnitude = _signed("delta_kpa", "kPa", 30.0)
    doc = "E(p) shifted by a constant (the seed's Delta E)"
    parameters = (Parameter("delta_kpa", "kPa", 0.0),)
    labels, lower, upper, scale, step, starts = ("delta_kpa",), (-150.0,), (400.0,), (10.0,), (1e-2,), ((0.0,),)
    alike = {"tip_mass": "both change how far the robot sags and bends; bending sweeps to high pressure (large "
                         "angles, where the tip weight's lever arm changes) separate them",
             "regulator_gain": "both scale the deflection per bar; a known load separates them (the compliance "
                               "follows E, not the gain: a 10 g lateral load at p = (0.5, 0, 0)), as do the "
                               "self-weight sag at large bending angles and the elongation under equal pressures",
             "viscoelastic_creep": "at steady state creep is a softer robot; dwells long against tau_s "
                                   "separate them"}

    def to_params(self, x, r):
        return {"delta_kpa": r(x[0], 3)}

    def bounds_for(self, robot_cfg):
        """The lower bound raised so that E(p) stays 10 kPa above 0 over the robot's pressure range."""
        e_min = min(robot_cfg.modulus.e_kpa(float(p)) for p in np.linspace(0, robot_cfg.robot.pressure_max_bar, 201))
        return (max(self.lower[0], -(e_min - 10.0)),), tuple(self.upper)

    def apply_robot(self, params, robot):
        dE = float(params.get("delta_kpa", 0.0))
        if not dE:
            return
        # the effect shifts the validated law: it must stay positive over the range too
        e_lo = min(robot.e_kpa(p) for p in np.linspace(0, robot.pressure_max_bar, 201)) + dE
        if e_lo <= 0:
            raise InputError(f"effects.modulus_offset.delta_kpa = {dE:g}: makes E(p) = {e_lo:.4g} kPa "
                             f"<= 0 within 0..{robot.pressure_max_bar:g} bar")
        from .core import layout as lay

        robot.elaw[lay.ELAW_DELTA] += dE


class ModulusShape(EffectSpec):
    name, kind, chain = "modulus_shape", "static", 2  # after modulus_offset: it reads the law's tanh part only
    magnitude = _signed("high_kpa", "kPa at p_max", 20.0)
    doc = ("the shape of E(p) corrected: E changes by high_kpa at robot.pressure_max_bar and not at all at 0 bar, "
           "in between as the tanh law falls (its amplitude b and its level a changed together: a bounded, "
           "monotone correction within the law's own form). Needs modulus.law tanh")
    parameters = (Parameter("high_kpa", "kPa", 0.0),)
    labels, lower, upper, scale, step, starts = ("high_kpa",), (-120.0,), (120.0,), (10.0,), (1e-2,), ((0.0,),)
    separated_by = {"regulator_gain": "both change the bending most at high pressure; bending sweeps from low pressure "
                               "(0.2 bar, where E is the law's own and a gain still scales the bending) separate "
                               "them, as does a known load at high pressure (the compliance follows E, not the gain)"}

    def to_params(self, x, r):
        return {"high_kpa": r(x[0], 3)}

    def usable(self, robot_dict: dict, n_groups: int) -> bool:
        return (robot_dict.get("modulus") or {}).get("law", "tanh") == "tanh"

    def apply_robot(self, params, robot):
        dE = float(params.get("high_kpa", 0.0))
        if not dE:
            return
        from .core import layout as lay

        el = robot.elaw
        if el[lay.ELAW_KIND] != lay.LAW_TANH:
            raise InputError(f"effects.modulus_shape.high_kpa = {dE:g}: the constant modulus law has no shape to "
                             "correct; use modulus_offset, or modulus.law tanh")
        c, d, pmax = el[lay.ELAW_C], el[lay.ELAW_D], robot.pressure_max_bar
        span = math.tanh(c - d * pmax) - math.tanh(c)  # the law's tanh, at p_max against 0 bar
        if abs(span * el[lay.ELAW_B]) < 1e-9:
            raise InputError(f"effects.modulus_shape.high_kpa = {dE:g}: this E(p) law does not change with "
                             "pressure (b or d is 0); use modulus_offset")
        db = dE / span
        a, b = el[lay.ELAW_A] - db * math.tanh(c), el[lay.ELAW_B] + db
        e_lo = min(a + b * math.tanh(c - d * p) + el[lay.ELAW_DELTA] for p in np.linspace(0, pmax, 201))
        if e_lo <= 0:
            raise InputError(f"effects.modulus_shape.high_kpa = {dE:g}: makes E(p) = {e_lo:.4g} kPa <= 0 within "
                             f"0..{pmax:g} bar")
        el[lay.ELAW_A], el[lay.ELAW_B] = a, b


class ChamberRotation(EffectSpec):
    name, kind, chain = "chamber_rotation", "static", 0  # first: it rebuilds the section
    magnitude = _signed("angle_deg", "deg", 5.0)
    doc = "the whole chamber layout rotated about the axis (manufacturing)"
    parameters = (Parameter("angle_deg", "degrees", 0.0),)
    labels, lower, upper, scale, step, starts = ("angle_deg",), (-60.0,), (60.0,), (1.0,), (1e-3,), ((0.0,),)

    def apply_robot(self, params, robot):
        angle = float(params.get("angle_deg", 0.0))
        if angle:
            robot.rotate_chambers(angle)


class GroupRotation(EffectSpec):
    name, kind, chain = "group_rotation", "static", 1  # after chamber_rotation, which rebuilds the section
    magnitude = Magnitude("largest |angle| deg", 4.0, lambda m, r: {"angles_deg": _one_group(m, r, 0.0)},
                          lambda p: float(np.max(np.abs(p["angles_deg"]))))
    doc = ("each chamber group turned about the axis by its own angle (where each group was cast): the group's "
           "fluid moment per bar turned by its angle. The section's second moments stay as laid out (the model's "
           "section has no product of inertia to carry the change: about 1 % of the bending stiffness for one "
           "group of the default layout turned by 5 degrees). Declared for robots of 3 groups. Three equal angles "
           "are chamber_rotation for a layout of 3-fold symmetry, so a model holds one of the two (equal angles "
           "are named chamber_rotation: fewer parameters)")
    parameters = (Parameter("angles_deg", "degrees", (0.0, 0.0, 0.0), size=3),)
    labels, lower, upper = ("angle_1_deg", "angle_2_deg", "angle_3_deg"), (-30.0,) * 3, (30.0,) * 3
    scale, step, starts = (1.0,) * 3, (1e-3,) * 3, ((0.0, 0.0, 0.0),)
    groups = 3
    excludes = ("chamber_rotation",)

    def to_params(self, x, r):
        return {"angles_deg": [r(v, 4) for v in x]}

    def from_params(self, p):
        return list(p.get("angles_deg", [0.0, 0.0, 0.0]))

    def apply_robot(self, params, robot):
        a = np.radians(np.asarray(params.get("angles_deg", (0.0, 0.0, 0.0)), float).ravel())
        if a.size != len(robot.gl):
            raise InputError(f"effects.group_rotation.angles_deg = {np.degrees(a).tolist()}: one angle per chamber "
                             f"group; this robot has {len(robot.gl)} groups (group_rotation is declared for robots "
                             f"of {self.groups})")
        gl = np.array(robot.gl, float)
        c, s = np.cos(a), np.sin(a)
        u, v = gl[:, 0].copy(), gl[:, 1].copy()
        gl[:, 0], gl[:, 1] = c * u - s * v, s * u + c * v  # A_c (r x e3) turns with r
        robot.gl = gl


class RegulatorGain(EffectSpec):
    name, kind, chain = "regulator_gain", "static", 1
    magnitude = _signed("gain", "|gain - 1|", 0.05, neutral=1.0)
    doc = "delivered pressure = gain x commanded (all groups)"
    parameters = (Parameter("gain", None, 1.0, rule={"gt": 0}),)
    labels, lower, upper, scale, step, starts = ("gain",), (0.5,), (1.5,), (0.01,), (1e-5,), ((1.0,),)
    alike = {"tip_mass": "both change the deflection per bar over a narrow range; wide bending sweeps separate them"}

    def to_params(self, x, r):
        return {"gain": r(x[0], 5)}

    def apply_robot(self, params, robot):
        robot.gain *= float(params.get("gain", 1.0))


class GroupGain(EffectSpec):
    name, kind, chain = "group_gain", "static", 2  # after chamber_rotation, which rebuilds the fluid loads
    magnitude = Magnitude("largest |gain - 1|", 0.1, lambda m, r: {"gains": _one_group(m, r, 1.0)},
                          lambda p: float(np.max(np.abs(np.asarray(p["gains"], float) - 1.0))))
    doc = ("each chamber group's delivered pressure = its own gain x commanded (a regulator per group off by a "
           "factor): the group's fluid force and moment per bar multiplied by its gain; the modulus law still "
           "reads the commanded pressure (x regulator_gain). Declared for robots of 3 groups. Three equal gains "
           "are regulator_gain's common gain on the fluid loads, so a model holds one of the two (equal gains "
           "are named regulator_gain: fewer parameters)")
    parameters = (Parameter("gains", None, (1.0, 1.0, 1.0), size=3, rule={"gt": 0}),)
    labels, lower, upper = ("gain_1", "gain_2", "gain_3"), (0.5,) * 3, (1.5,) * 3
    scale, step, starts = (0.01,) * 3, (1e-5,) * 3, ((1.0, 1.0, 1.0),)
    groups = 3
    excludes = ("regulator_gain",)

    def to_params(self, x, r):
        return {"gains": [r(v, 5) for v in x]}

    def from_params(self, p):
        return list(p.get("gains", [1.0, 1.0, 1.0]))

    def apply_robot(self, params, robot):
        g = np.asarray(params.get("gains", (1.0, 1.0, 1.0)), float).ravel()
        if g.size != len(robot.gfz):
            raise InputError(f"effects.group_gain.gains = {g.tolist()}: one gain per chamber group; this robot has "
                             f"{len(robot.gfz)} groups (group_gain is declared for robots of {self.groups})")
        robot.gfz = robot.gfz * g
        robot.gl = robot.gl * g[:, None]


def _tilt(m, rng):
    """mount_tilt of magnitude m [deg]: a tilt of m degrees about a horizontal axis drawn uniformly."""
    a = rng.uniform(0.0, 2.0 * math.pi)
    return {"about_x_deg": float(m * math.cos(a)), "about_y_deg": float(m * math.sin(a))}


class MountTilt(EffectSpec):
    name, kind, chain = "mount_tilt", "static", 1
    magnitude = Magnitude("deg", 2.0, lambda m, r: _tilt(m, r), lambda p: float(np.hypot(p["about_x_deg"], p["about_y_deg"])))
    doc = ("the robot mounted tilted: gravity in the base frame is the configured vector turned by the rotation "
           "vector (about_x_deg, about_y_deg, 0); every weight follows it (the rod's, tip masses', hung loads')")
    parameters = (Parameter("about_x_deg", "degrees", 0.0), Parameter("about_y_deg", "degrees", 0.0))
    labels, lower, upper = ("about_x_deg", "about_y_deg"), (-30.0, -30.0), (30.0, 30.0)
    scale, step, starts = (1.0, 1.0), (1e-3, 1e-3), ((0.0, 0.0),)
    separated_by = {"sensor_offset": "a small tilt moves the unpressurised tip sideways as an offset would; bending sweeps "
                              "to large angles separate them (the sideways sag changes with the pose, an offset "
                              "does not), as does a 20 g load hung from the tip at p = (0, 0, 0)"}

    def to_params(self, x, r):
        return {"about_x_deg": r(x[0], 4), "about_y_deg": r(x[1], 4)}

    def from_params(self, p):
        return [float(p.get("about_x_deg", 0.0)), float(p.get("about_y_deg", 0.0))]

    def apply_robot(self, params, robot):
        a = np.radians([float(params.get("about_x_deg", 0.0)), float(params.get("about_y_deg", 0.0)), 0.0])
        if np.any(a):
            from .geometry import exp_so3

            robot.gravity = exp_so3(a) @ np.asarray(robot.gravity, float).reshape(3)


class TipMass(EffectSpec):
    name, kind, chain = "tip_mass", "static", 1
    magnitude = _plain("grams", "g", 5.0)
    doc = "an unmodelled mass at the tip (sensor, cap)"
    parameters = (Parameter("grams", "grams", 0.0, rule={"ge": 0}),)
    labels, lower, upper, scale, step, starts = ("grams",), (0.0,), (200.0,), (1.0,), (1e-3,), ((0.0,),)

    def apply_robot(self, params, robot):
        robot.tip_mass_kg += float(params.get("grams", 0.0)) * 1e-3  # weighs along the robot's gravity


class StiffnessScale(EffectSpec):
    name, kind, chain = "stiffness_scale", "static", 2  # after chamber_rotation, which rebuilds the section
    magnitude = _signed("factor", "|factor - 1|", 0.5, neutral=1.0)
    doc = ("all elastic stiffnesses (K_se, K_bt) and the fluid loads (f_P, l_P) multiplied by factor: bending "
           "under pressure alone is unchanged but for gravity, tip-load compliance is divided by factor")
    parameters = (Parameter("factor", None, 1.0, rule={"gt": 0}),)
    labels, lower, upper, scale, step, starts = ("factor",), (0.2,), (5.0,), (0.01,), (1e-5,), ((1.0,),)
    alike = {"modulus_offset": "without known loads both show mostly as the sag under the robot's own weight; "
                               "a 10 g lateral load at p = (0.5, 0, 0) separates them (its deflection is divided "
                               "by the factor)",
             "regulator_gain": "without known loads both change the sag and the bending per bar alike; a 10 g "
                               "lateral load at p = (0.5, 0, 0) separates them",
             "tip_mass": "without known loads both change how far the robot sags; a 20 g load hung from the tip "
                         "at p = (0.8, 0, 0) separates them"}

    def to_params(self, x, r):
        return {"factor": r(x[0], 5)}

    def apply_robot(self, params, robot):
        f = float(params.get("factor", 1.0))
        from .core import layout as lay

        robot.geo[lay.GEO_STIFF_S] *= f
        robot.gfz = robot.gfz * f
        robot.gl = robot.gl * f


class AxialStiffnessScale(EffectSpec):
    name, kind, chain = "axial_stiffness_scale", "static", 2
    magnitude = _signed("factor", "|factor - 1|", 0.5, neutral=1.0)
    doc = ("the axial rigidity alone (K_se[2,2] = E A) multiplied by factor: elongation under pressure and "
           "tension divided by it (a strain-limiting layer, fibres)")
    parameters = (Parameter("factor", None, 1.0, rule={"gt": 0}),)
    labels, lower, upper, scale, step, starts = ("factor",), (0.2,), (20.0,), (0.01,), (1e-5,), ((1.0,),)

    def to_params(self, x, r):
        return {"factor": r(x[0], 5)}

    def apply_robot(self, params, robot):
        from .core import layout as lay

        robot.geo[lay.GEO_KSE_AXIAL] *= float(params.get("factor", 1.0))


class TipOffset(OffsetMm):
    name, kind, chain = "tip_offset", "static", 1
    magnitude = Magnitude("mm", 8.0, lambda m, r: {"offset_mm": [float(x) for x in m * _unit(r)]},
                          lambda p: float(np.linalg.norm(p["offset_mm"])))
    doc = ("the tracked point sits at p(L) + R(L) offset (a cap or coil mount beyond the rod's end, offset in "
           "the tip frame); loads still act at p(L)")

    def apply_robot(self, params, robot):
        robot.tip_offset = robot.tip_offset + _vec3(params, "offset_mm") * 1e-3


# =============================================================================================
# time filters
# =============================================================================================
_LN = math.log


class ActuationLag(EffectSpec):
    name, kind, stage = "actuation_lag", "time", "pressure"
    magnitude = _plain("tau_s", "s", 0.2)
    doc = "first-order lag from commanded to delivered pressure"
    parameters = (Parameter("tau_s", "seconds", 0.0, rule={"gt": 0}),)
    labels, lower, upper, scale, step = ("log_tau_s",), (_LN(1e-4),), (_LN(20.0),), (0.5,), (1e-3,)
    starts = tuple((_LN(tau),) for tau in (1e-4, 0.02, 0.05, 0.1, 0.2, 0.5, 1.5))
    alike = {"viscoelastic_creep": "both make the tip settle late; a lag also delays the start of each motion, "
                                   "creep only its end"}

    def to_params(self, x, r):
        return {"tau_s": r(math.exp(x[0]), 5)}

    def from_params(self, p):
        return [math.log(max(float(p.get("tau_s", 1e-4)), 1e-4))]

    def time_constant_s(self, params):
        return float(params.get("tau_s", 0.0))

    def advance(self, params, state, x, dt):
        tau = float(params.get("tau_s", 0.0))
        y = x + (state - x) * math.exp(-dt / tau) if tau > 0 else np.array(x, float)
        return y, y

    def filter_rows(self, params, x, timing):
        if timing is None:
            return x
        return lag_filter(x, timing.t, timing.start, timing.rest, float(params["tau_s"]), timing.target)


class PressureHysteresis(EffectSpec):
    name, kind, stage, chain = "pressure_hysteresis", "time", "pressure", 1  # after actuation_lag
    magnitude = _plain("width_bar", "bar", 0.05)
    doc = ("a dead band of each group's delivered pressure (a play operator: rate-independent): the delivered "
           "pressure moves only once the pressure given is width_bar / 2 away, and then follows it at that "
           "distance, so a dwell approached from below is delivered width_bar / 2 low and one approached from "
           "above width_bar / 2 high (valve or diaphragm friction)")
    parameters = (Parameter("width_bar", "bar", 0.0, rule={"ge": 0}),)
    labels, lower, upper, scale, step = ("width_bar",), (0.0,), (0.4,), (0.01,), (1e-5,)
    starts = ((0.0,), (0.02,), (0.08,))
    separated_by = {"actuation_lag": "both leave the tip behind the motion; a lag only until the dwell settles, the dead "
                              "band for good: the settled tip at one pressure approached from below and from "
                              "above (an up-and-down sweep) separates them"}

    def to_params(self, x, r):
        return {"width_bar": r(x[0], 5)}

    def advance(self, params, state, x, dt):
        h = 0.5 * float(params.get("width_bar", 0.0))
        y = np.clip(state, x - h, x + h) if h > 0 else np.array(x, float)
        return y, y

    def filter_rows(self, params, x, timing):
        h = 0.5 * float(params.get("width_bar", 0.0))
        if timing is None or h <= 0:
            return x
        return play_filter(x, timing.start, timing.rest, h)


class ViscoelasticCreep(EffectSpec):
    name, kind, stage = "viscoelastic_creep", "time", "deflection"
    magnitude = Magnitude("fraction (tau 2 s)", 0.1, lambda m, r: {"tau_s": 2.0, "fraction": m}, lambda p: p["fraction"])
    doc = ("rate-dependent softening: the tip deflection d (from the rest pose) becomes d + fraction * z, "
           "z a first-order (tau_s) low-pass of d (a standard linear solid)")
    parameters = (Parameter("tau_s", "seconds", 1.0, rule={"gt": 0}), Parameter("fraction", None, 0.0,
                                                                                 rule={"ge": 0, "lt": 1}))
    labels, lower, upper = ("log_tau_s", "fraction"), (_LN(0.05), 0.0), (_LN(200.0), 0.9)
    scale, step = (0.5, 0.02), (1e-3, 1e-5)
    starts = tuple((_LN(tau), f) for tau in (1.0, 0.3, 3.0, 10.0, 30.0) for f in (0.0, 0.03, 0.1))

    def to_params(self, x, r):
        return {"tau_s": r(math.exp(x[0]), 4), "fraction": r(x[1], 5)}

    def from_params(self, p):
        return [math.log(max(float(p.get("tau_s", 1.0)), 0.05)), p.get("fraction", 0.0)]

    def time_constant_s(self, params):
        return float(params.get("tau_s", 0.0))

    def advance(self, params, state, x, dt):
        frac = float(params.get("fraction", 0.0))
        if frac <= 0:
            return state, x
        z = state + (1.0 - math.exp(-max(dt, 0.0) / float(params["tau_s"]))) * (x - state)
        return z, x + frac * z

    def filter_rows(self, params, x, timing):
        frac = float(params.get("fraction", 0.0))
        if frac == 0.0:
            return x
        if timing is None:  # no time: each row settled
            return x + frac * x
        return x + frac * creep_filter(x, timing.t, timing.start, timing.rest, float(params["tau_s"]))


# =============================================================================================
# the registry, read
# =============================================================================================
def __getattr__(name):  # NAMES: the registry's names when asked for (never a snapshot taken at import)
    if name == "NAMES":
        return tuple(EFFECTS)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def spec(name: str) -> EffectSpec:
    return EFFECTS[name]


def of_kind(kind: str, stage: str | None = None) -> tuple[str, ...]:
    """Names of the effects of one kind (and stage), in registry order."""
    return tuple(n for n, s in EFFECTS.items() if s.kind == kind and (stage is None or s.stage == stage))


def in_chain(effects: dict, kind: str, stage: str | None = None) -> list[tuple[EffectSpec, dict]]:
    """(spec, parameters) of the given effects of one kind, in the order they apply."""
    chosen = [(s, effects[n]) for n, s in EFFECTS.items()
              if n in effects and s.kind == kind and (stage is None or s.stage == stage)]
    return sorted(chosen, key=lambda sp: sp[0].chain)


class Pipeline:
    """The effects of one model in the one order they act: pressure -> static -> deflection -> sensor.

    pressure    time effects of stage "pressure", on the pressures given (`advance_pressure` online,
                step by step with a state per filter; `pressures` offline along a log's rows);
    static      the robot itself: `static` is the dict a RobotConfig's `effects` takes (the robot
                model applies them, softcli.model);
    deflection  time effects of stage "deflection", on the tip deflection from the rest pose
                (`advance_deflection` online, `deflections` offline);
    sensor      what the tracker makes of the true tip (`measured`), its inverse for positions
                (`true_point`), and a known load given in the measurement frame in the base frame
                (`load_to_base`).
    """

    def __init__(self, effects: dict | None):
        effects = dict(effects or {})
        self.static = {n: effects[n] for n in of_kind("static") if n in effects}
        self.pressure = in_chain(effects, "time", "pressure")
        self.deflection = in_chain(effects, "time", "deflection")
        self.sensor = in_chain(effects, "sensor")

    # ---- pressure ---------------------------------------------------------------------------------
    def pressure_states(self, n_groups: int) -> list:
        return [np.zeros(n_groups) for _ in self.pressure]

    def pressure_time_constant_s(self) -> float:
        """The shortest time constant of the pressure filters (0: none has one: no substeps needed)."""
        taus = [t for t in (f.time_constant_s(p) for f, p in self.pressure) if t > 0]
        return min(taus) if taus else 0.0

    def advance_pressure(self, states: list, p, dt: float):
        """Online: (states, delivered pressures) after dt [s] with the given pressures p held."""
        for k, (effect, params) in enumerate(self.pressure):
            states[k], p = effect.advance(params, states[k], p, dt)
        return states, p

    def pressures(self, P, timing: "RowTiming | None", p_max: float):
        """Offline: the pressures the chambers see at every row (each filter's output kept within 0..p_max)."""
        for effect, params in self.pressure:
            P = np.clip(effect.filter_rows(params, P, timing), 0.0, p_max)
        return P

    # ---- deflection -------------------------------------------------------------------------------
    def deflection_states(self) -> list:
        return [np.zeros(3) for _ in self.deflection]

    def advance_deflection(self, states: list, d, dt: float):
        """Online: (states, deflection as it shows) after dt [s] of the true deflection d."""
        for k, (effect, params) in enumerate(self.deflection):
            states[k], d = effect.advance(params, states[k], d, dt)
        return states, d

    def deflections(self, d, timing: "RowTiming | None"):
        """Offline: the deflections of every row (rows in time order) as they show."""
        for effect, params in self.deflection:
            d = effect.filter_rows(params, d, timing)
        return d

    # ---- sensor -----------------------------------------------------------------------------------
    def measured(self, pos, rot=None):
        """(position, rotation or None) as the tracker reports the true ones."""
        for effect, params in self.sensor:
            pos, rot = effect.to_measured(params, pos, rot)
        return pos, rot

    def true_point(self, measured):
        """The true point of a measured position (the tracker undone)."""
        pos = np.asarray(measured, float)
        for effect, params in reversed(self.sensor):
            pos = effect.from_measured(params, pos)
        return pos

    @property
    def turning(self) -> list:
        """The sensor effects that turn load vectors (those that implement load_to_base), in chain order."""
        return [(e, p) for e, p in self.sensor if type(e).load_to_base is not EffectSpec.load_to_base]

    def load_to_base(self, force):
        """A known load given in the measurement frame, in the robot base frame."""
        for effect, params in reversed(self.sensor):
            force = effect.load_to_base(params, force)
        return force


def excluded_by(names) -> set:
    """Effects that cannot join a model holding `names` (an effect one of them already contains, either way)."""
    out = set()
    for n in names:
        out |= set(EFFECTS[n].excludes)
        out |= {m for m, s in EFFECTS.items() if n in s.excludes}
    return out


def trade_off_note(a: str, b: str, n_groups: int = 3) -> str | None:
    """What separates two effects whose signatures in tip positions are alike (None: not known alike),
    its pressures for a robot of n_groups groups: the notes' "p = (0.8, 0, 0)" (group 1 alone) is
    written with one number per group."""
    note = _alike(a, b) if a in EFFECTS and b in EFFECTS else None
    return None if note is None else group_pressures(note, n_groups)


def _alike(a: str, b: str, notes_too: bool = True) -> str | None:
    sa, sb = EFFECTS[a], EFFECTS[b]
    note = sa.alike.get(b) or sb.alike.get(a)
    if note is None and notes_too:
        note = sa.separated_by.get(b) or sb.separated_by.get(a)
    return note


def alike(a: str, b: str) -> bool:
    """Whether two effects are declared alike (`alike`, not only a tie note): diagnose reconsiders
    such pairs in the final model."""
    return a in EFFECTS and b in EFFECTS and _alike(a, b, notes_too=False) is not None


def group_pressures(text: str, n_groups: int) -> str:
    """`text` with each "p = (x, 0, 0)" (group 1 at x, the others at 0) written for n_groups groups."""
    import re

    n = max(1, int(n_groups))
    return re.sub(r"p = \(([^,()]+)(?:, 0)+\)", lambda m: "p = (" + ", ".join([m.group(1)] + ["0"] * (n - 1)) + ")",
                  text)


# =============================================================================================
# offline time filters (numba, compiled on first use)
# =============================================================================================
# Both run along the rows of a log in time order. `start[i]` marks the first row of a run (the time
# column restarted); `rest[i]` (on those rows) says the run started from rest at t = 0 (pressures 0,
# no creep), as every run of softcli's runner does; otherwise the first row is taken as settled.
def _njit(fn):
    import numba

    return numba.njit(cache=True)(fn)


def _lag_filter(u, c, t, start, rest, tau, mode):
    n, G = u.shape
    y = np.empty_like(u)
    prev_u = np.zeros(G)
    prev_y = np.zeros(G)
    al = 1.0 / tau
    for i in range(n):
        if start[i]:
            if not rest[i]:
                for g in range(G):
                    y[i, g] = u[i, g]
                continue
            dt = t[i]
            for g in range(G):
                prev_u[g] = 0.0
                prev_y[g] = 0.0
        else:
            dt = t[i] - t[i - 1]
            for g in range(G):
                prev_u[g] = u[i - 1, g]
                prev_y[g] = y[i - 1, g]
        if dt <= 0.0:
            for g in range(G):
                y[i, g] = prev_y[g]
            continue
        a = np.exp(-dt * al)
        for g in range(G):
            if mode == 0:
                # a command, held since the previous sample: exact response to a step
                y[i, g] = a * prev_y[g] + (1.0 - a) * u[i, g]
                continue
            # a measured pressure: between samples it approaches its target c exponentially (a
            # first-order regulator) when the two samples say so; otherwise it is taken as linear
            d0 = prev_u[g] - c[i, g]
            d1 = u[i, g] - c[i, g]
            r = d1 / d0 if abs(d0) > 1e-6 else -1.0
            if 0.0 < r < 1.0 - 1e-9:
                be = -np.log(r) / dt
                if abs(al - be) > 1e-6 * al:
                    k = d0 * al / (al - be)
                    y[i, g] = c[i, g] + k * np.exp(-be * dt) + (prev_y[g] - c[i, g] - k) * a
                else:
                    y[i, g] = c[i, g] + (prev_y[g] - c[i, g]) * a + d0 * al * dt * a
            else:
                cc = tau / dt * (1.0 - a)
                y[i, g] = a * prev_y[g] + u[i, g] - a * prev_u[g] - (u[i, g] - prev_u[g]) * cc
    return y


def _creep_filter(d, t, start, rest, tau):
    n = d.shape[0]
    z = np.empty_like(d)
    for i in range(n):
        if start[i]:
            if not rest[i]:
                for k in range(3):
                    z[i, k] = d[i, k]
                continue
            dt = t[i]
            a = 1.0 - np.exp(-max(dt, 0.0) / tau)
            for k in range(3):
                z[i, k] = a * d[i, k]
            continue
        dt = t[i] - t[i - 1]
        a = 1.0 - np.exp(-max(dt, 0.0) / tau)
        for k in range(3):
            z[i, k] = z[i - 1, k] + a * (d[i, k] - z[i - 1, k])
    return z


def _play_filter(u, start, rest, h):
    n, G = u.shape
    y = np.empty_like(u)
    for i in range(n):
        for g in range(G):
            if start[i]:
                prev = 0.0 if rest[i] else u[i, g]  # a run from rest starts vented; else the first row is settled
            else:
                prev = y[i - 1, g]
            y[i, g] = min(max(prev, u[i, g] - h), u[i, g] + h)
    return y


_compiled = {}


def lag_filter(u, t, start, rest, tau: float, target=None) -> np.ndarray:
    """Pressures after a first-order lag tau_s [s] of the given ones (rows in time order).

    target None: u are commands, each held since the previous row. Otherwise u are measured
    pressures and target[i] is where row i's pressure was heading (the settled pressure of its dwell).
    """
    if "lag" not in _compiled:
        _compiled["lag"] = _njit(_lag_filter)
    u = np.ascontiguousarray(u, float)
    c = u if target is None else np.ascontiguousarray(target, float)
    return _compiled["lag"](u, c, np.ascontiguousarray(t, float), np.ascontiguousarray(start, np.bool_),
                            np.ascontiguousarray(rest, np.bool_), float(tau), 0 if target is None else 1)


def creep_filter(d, t, start, rest, tau: float) -> np.ndarray:
    """z: the first-order (tau_s) low-pass of the deflections d, updated at each row as the rig does."""
    if "creep" not in _compiled:
        _compiled["creep"] = _njit(_creep_filter)
    return _compiled["creep"](np.ascontiguousarray(d, float), np.ascontiguousarray(t, float),
                              np.ascontiguousarray(start, np.bool_), np.ascontiguousarray(rest, np.bool_),
                              float(tau))


def play_filter(u, start, rest, half_width: float) -> np.ndarray:
    """Pressures after a play operator of half width `half_width` [bar] (rows in time order): each row's
    output is the previous output clipped to within half_width of the row's input. Exact for inputs
    monotone between rows (a first-order regulator's approach to each command), as the rig's is."""
    if "play" not in _compiled:
        _compiled["play"] = _njit(_play_filter)
    return _compiled["play"](np.ascontiguousarray(u, float), np.ascontiguousarray(start, np.bool_),
                             np.ascontiguousarray(rest, np.bool_), float(half_width))
