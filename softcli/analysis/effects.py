"""The library of candidate model effects that `softcli diagnose` can add to the robot model.

Every name of INTERFACES.md ("Names of model effects") is here, with how its parameters map to
the vector a least-squares fit works on, their bounds, typical sizes (for scaling), finite-difference
steps and starting points. Where each effect acts in the model (the same place as in the simulated
rig, softcli.rig.sim):

  static   modulus_offset, chamber_rotation, regulator_gain, tip_mass: the robot itself
           (softcli.model.RobotModel applies them from the config's `effects:`);
  dynamic  actuation_lag: a first-order lag between the pressure given and the pressure delivered;
           viscoelastic_creep: the tip deflection d (from the rest pose) becomes d + fraction * z,
           z a first-order low-pass (tau_s) of d;
  sensor   sensor_offset, frame_rotation: the tracker, p_meas = Rz(yaw) p + offset.

Time constants are fitted as log(tau): they span decades and must stay positive.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

STATIC = ("modulus_offset", "chamber_rotation", "regulator_gain", "tip_mass")
DYNAMIC = ("actuation_lag", "viscoelastic_creep")
SENSOR = ("sensor_offset", "frame_rotation")


@dataclass(frozen=True)
class EffectSpec:
    name: str
    kind: str                      # "static" | "dynamic" | "sensor"
    labels: tuple[str, ...]        # names of the fitted vector's entries
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    scale: tuple[float, ...]       # typical size of each entry (least_squares x_scale)
    step: tuple[float, ...]        # absolute finite-difference step of each entry
    starts: tuple[tuple[float, ...], ...]  # starting points tried (the best one is refined)
    needs_time: bool = False
    doc: str = ""
    # (vector -> INTERFACES.md parameters) and back
    _to: object = field(default=None, repr=False, compare=False)
    _from: object = field(default=None, repr=False, compare=False)

    @property
    def size(self) -> int:
        return len(self.labels)

    def parameters(self, x, exact: bool = False) -> dict:
        """INTERFACES.md's parameters of the vector x (rounded for output unless exact)."""
        return self._to(np.asarray(x, float), (lambda v, nd: float(v)) if exact else _r)

    def vector(self, params: dict) -> np.ndarray:
        v = np.asarray(self._from(params), float)
        return np.clip(v, self.lower, self.upper)

    def neutral(self) -> np.ndarray:
        """The parameters at which the effect does nothing (the nominal model)."""
        return np.asarray(self.starts[0], float)


def _r(x, nd):
    return float(round(float(x), nd))


def _spec_list():
    ln = math.log
    return [
        EffectSpec(
            "sensor_offset", "sensor", ("dx_mm", "dy_mm", "dz_mm"), (-50.0,) * 3, (50.0,) * 3, (1.0,) * 3,
            (1e-3,) * 3, ((0.0, 0.0, 0.0),), doc="constant bias of the tracker",
            _to=lambda x, r: {"offset_mm": [r(v, 4) for v in x]},
            _from=lambda p: list(p.get("offset_mm", [0, 0, 0]))),
        EffectSpec(
            "frame_rotation", "sensor", ("yaw_deg",), (-45.0,), (45.0,), (1.0,), (1e-3,), ((0.0,),),
            doc="tracker frame rotated about the base z axis",
            _to=lambda x, r: {"yaw_deg": r(x[0], 4)}, _from=lambda p: [p.get("yaw_deg", 0.0)]),
        EffectSpec(
            "modulus_offset", "static", ("delta_kpa",), (-150.0,), (400.0,), (10.0,), (1e-2,), ((0.0,),),
            doc="E(p) shifted by a constant",
            _to=lambda x, r: {"delta_kpa": r(x[0], 3)}, _from=lambda p: [p.get("delta_kpa", 0.0)]),
        EffectSpec(
            "chamber_rotation", "static", ("angle_deg",), (-60.0,), (60.0,), (1.0,), (1e-3,), ((0.0,),),
            doc="the chamber layout rotated about the axis",
            _to=lambda x, r: {"angle_deg": r(x[0], 4)}, _from=lambda p: [p.get("angle_deg", 0.0)]),
        EffectSpec(
            "regulator_gain", "static", ("gain",), (0.5,), (1.5,), (0.01,), (1e-5,), ((1.0,),),
            doc="delivered pressure = gain x commanded",
            _to=lambda x, r: {"gain": r(x[0], 5)}, _from=lambda p: [p.get("gain", 1.0)]),
        EffectSpec(
            "tip_mass", "static", ("grams",), (0.0,), (200.0,), (1.0,), (1e-3,), ((0.0,),),
            doc="an unmodelled mass at the tip",
            _to=lambda x, r: {"grams": r(x[0], 4)}, _from=lambda p: [p.get("grams", 0.0)]),
        EffectSpec(
            "actuation_lag", "dynamic", ("log_tau_s",), (ln(1e-4),), (ln(20.0),), (0.5,), (1e-3,),
            ((ln(1e-4),), (ln(0.02),), (ln(0.05),), (ln(0.1),), (ln(0.2),), (ln(0.5),), (ln(1.5),)),
            needs_time=True, doc="first-order lag from the pressure given to the pressure delivered",
            _to=lambda x, r: {"tau_s": r(math.exp(x[0]), 5)},
            _from=lambda p: [math.log(max(float(p.get("tau_s", 1e-4)), 1e-4))]),
        EffectSpec(
            "viscoelastic_creep", "dynamic", ("log_tau_s", "fraction"), (ln(0.05), 0.0), (ln(200.0), 0.9),
            (0.5, 0.02), (1e-3, 1e-5),
            tuple((ln(tau), f) for tau in (1.0, 0.3, 3.0, 10.0, 30.0) for f in (0.0, 0.03, 0.1)),
            needs_time=True, doc="deflection creeps by `fraction` with time constant tau_s",
            _to=lambda x, r: {"tau_s": r(math.exp(x[0]), 4), "fraction": r(x[1], 5)},
            _from=lambda p: [math.log(max(float(p.get("tau_s", 1.0)), 0.05)), p.get("fraction", 0.0)]),
    ]


SPECS: dict[str, EffectSpec] = {s.name: s for s in _spec_list()}
NAMES: tuple[str, ...] = tuple(SPECS)

# Pairs whose signatures in tip positions alone are alike or identical: named in the verdict when
# both fit about equally well. (chamber_rotation and frame_rotation are the same rotation of the
# tip about the base axis for this isotropic section; only the tip orientation tells them apart.)
KNOWN_TRADE_OFFS = {
    frozenset(("chamber_rotation", "frame_rotation")):
        "both rotate the tip about the base z axis; only the measured tip orientation (roll about the "
        "tip axis) separates them",
    frozenset(("tip_mass", "modulus_offset")):
        "both change how far the robot sags and bends; bending sweeps to high pressure (large angles, "
        "where the tip weight's lever arm changes) separate them",
    frozenset(("regulator_gain", "modulus_offset")):
        "both scale the deflection per bar; the self-weight sag at large bending angles and the "
        "elongation under equal pressures separate them",
    frozenset(("regulator_gain", "tip_mass")):
        "both change the deflection per bar over a narrow range; wide bending sweeps separate them",
    frozenset(("viscoelastic_creep", "modulus_offset")):
        "at steady state creep is a softer robot; dwells long against tau_s separate them",
    frozenset(("viscoelastic_creep", "actuation_lag")):
        "both make the tip settle late; a lag also delays the start of each motion, creep only its end",
}


def trade_off_note(a: str, b: str) -> str | None:
    return KNOWN_TRADE_OFFS.get(frozenset((a, b)))


def split(effects: dict) -> tuple[dict, dict, dict]:
    """(static, dynamic, sensor) parts of an effects mapping."""
    st = {k: v for k, v in effects.items() if k in STATIC}
    dy = {k: v for k, v in effects.items() if k in DYNAMIC}
    se = {k: v for k, v in effects.items() if k in SENSOR}
    return st, dy, se


# ----------------------------------------------------------------------------- time filters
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
