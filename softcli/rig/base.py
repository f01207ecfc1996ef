"""One rig interface for every experiment: set pressures, read the tip, apply known loads, vent.

Experiments never talk to a port: they get a Rig. Every Rig is a context manager that vents on
every way out — success, error, Ctrl-C, a lost device — and closes; `vent()` must be safe to
call repeatedly and after a fault.

What only some rigs can do is a capability, a `typing.Protocol` checked with `isinstance` (as
bluesky's `Readable`/`Movable`), never a rig's name: `TruthSource` (a simulation knows the true
tip and contact), `MovableObstacle` (an obstacle a plan can place), `ScriptedLoads` (known loads
and scripted force profiles: the simulated rig applies them, the serial rig asks the operator),
`DeviceIdentity` and `IoCounters`. A rig has a capability by implementing its methods itself: the
`Rig` base class's `set_load` is a placeholder taking no load, so a rig that keeps it cannot script
loads and does not claim ScriptedLoads.

The contract every rig keeps is `RigProtocol` (what the engine, the plans and their steps use of a
rig: cfg and vented included); `Rig` implements it but the devices, and `rig.registry.make_rig`
refuses a rig that lacks a member, naming it (`contract_gaps`).
"""
from __future__ import annotations

import abc
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ..errors import InputError
from ..units import G_ACC, gravity_vector

__all__ = ["Sample", "Load", "Rig", "RigProtocol", "RigConfig", "TruthSource", "MovableObstacle", "ScriptedLoads",
           "DeviceIdentity", "IoCounters", "CAPABILITIES", "protocol_members", "contract_gaps", "capabilities_of",
           "missing_capabilities"]


@dataclass
class Sample:
    """One tracker sample of the tip, in the robot base frame (SI)."""

    t: float  # s, rig clock (simulated time on the simulated rig)
    position: np.ndarray  # m
    quaternion: np.ndarray  # (w, x, y, z)
    valid: bool = True  # False: missing, disabled, out of volume or otherwise flagged
    frame: int = 0  # tracker frame number
    rms_mm: float = float("nan")  # tracker's own fit error
    pressures_bar: np.ndarray | None = None  # measured (delivered) pressures at the same time
    flags: str = ""  # why a sample is not valid, human-readable


@dataclass
class Load:
    """A known external load on the tip, as the protocols of docs/protocols.md apply them.

    kind: "none"; "pulley" (constant direction `direction`, weight `grams`); "pulley_point" (a
    string over a pulley at the fixed point `point_m`: the force points from the tip to it);
    "hanging" (a weight hanging from the tip: mass times the robot's gravity vector); "profile" (a
    scripted force [N] as a function of time: `profile(t) -> (3,)`).

    `force(tip, t, gravity)`: gravity is the robot's gravity vector [m/s^2, base frame]
    (RobotModel.gravity_m_s2): a hung weight points along it and every weight is grams times its
    length. A bare number g is read as (0, 0, g), the default robot's gravity.
    """

    kind: str = "none"
    grams: float = 0.0
    direction: tuple = (1.0, 0.0, 0.0)
    point_m: tuple = (0.0, 0.0, 0.0)
    profile: object = None

    def force(self, tip: np.ndarray, t: float, gravity=G_ACC) -> np.ndarray:
        g_vec = gravity_vector(gravity)
        w = self.grams * 1e-3 * float(np.linalg.norm(g_vec))
        if self.kind == "none":
            return np.zeros(3)
        if self.kind == "pulley":
            d = np.asarray(self.direction, float)
            return w * d / np.linalg.norm(d)
        if self.kind == "pulley_point":
            d = np.asarray(self.point_m, float) - tip
            n = np.linalg.norm(d)
            return w * d / n if n > 1e-9 else np.zeros(3)
        if self.kind == "hanging":
            return self.grams * 1e-3 * g_vec
        if self.kind == "profile":
            return np.asarray(self.profile(t), float).reshape(3)
        raise InputError(f"load kind = {self.kind!r}: allowed none, pulley, pulley_point, hanging, profile")


class Rig(abc.ABC):
    """The interface. Pressures in bar at this edge (the rig's units), positions in m."""

    n_groups: int = 3
    pressure_max_bar: float = 2.0
    name: str = "rig"
    cfg = None  # the rig's validated config (RigConfig: model_dump() is run.yaml's rig:), None without one

    @property
    def frames_skipped(self) -> int:
        """Tracker frames made while nobody was reading (a reader late by more than a frame):
        a real tracker does not keep them. 0 where every frame is delivered (the simulated rig)."""
        return 0

    # ---- lifecycle ---------------------------------------------------------------------------
    def open(self) -> "Rig":
        return self

    @abc.abstractmethod
    def close(self) -> None:
        """Release the devices. Called after vent(); must not raise on a dead device."""

    @abc.abstractmethod
    def vent(self) -> None:
        """Bring every chamber to atmosphere now. Safe to call repeatedly and after a fault."""

    def __enter__(self) -> "Rig":
        try:
            return self.open()
        except BaseException:
            self._safe_shutdown()
            raise

    def __exit__(self, exc_type, exc, tb) -> bool:
        self._safe_shutdown()
        return False  # never swallow the reason we are leaving

    vented: bool | None = None  # after the context exits: whether vent() went through

    def _safe_shutdown(self) -> None:
        try:
            self.vent()
            self.vented = True
        except Exception:  # the device may be gone: venting is best effort, closing must happen
            self.vented = False
        finally:
            try:
                self.close()
            except Exception:
                pass

    # ---- actuation and sensing -----------------------------------------------------------------
    def check_pressures(self, pressures_bar) -> np.ndarray:
        p = np.asarray(pressures_bar, dtype=float).reshape(-1)
        if p.shape[0] != self.n_groups:
            raise InputError(f"pressures_bar = {p.tolist()}: the rig has {self.n_groups} groups")
        for i, x in enumerate(p.tolist()):
            if not (0.0 <= x <= self.pressure_max_bar + 1e-9):
                raise InputError(f"pressure p{i + 1} = {x:g} bar: the rig allows 0 to {self.pressure_max_bar:g} bar")
        return p

    @abc.abstractmethod
    def set_pressures(self, pressures_bar) -> None:
        """Command group pressures [bar] (validated against the rig's limits)."""

    @abc.abstractmethod
    def read(self) -> Sample:
        """The next tracker sample (waits for the next frame: 40 Hz on the Aurora)."""

    def latest(self) -> Sample:
        """The most recent sample without waiting for a new one (once the first has arrived)."""
        return self.read()

    _handed_frame: int | None = None  # the newest frame read() or fresh() has handed out

    def fresh(self) -> list[Sample]:
        """The samples measured since the last read() or fresh(), oldest first; [] while no new
        frame has come. A fast control loop calls it every tick: it sees each frame exactly
        once, never waits for one, and never gets one twice."""
        s = self.latest()
        if s.frame == self._handed_frame:
            return []
        self._handed_frame = s.frame
        return [s]

    @abc.abstractmethod
    def wait(self, seconds: float) -> None:
        """Let time pass with the present commands (sim: advance simulated time)."""

    @abc.abstractmethod
    def time(self) -> float:
        """Rig clock [s] since open."""

    def set_load(self, load: Load | None) -> None:
        """No load: the placeholder of a rig without ScriptedLoads, which takes only None (or a load
        of nothing: kind "none", or 0 g). A rig that can apply or announce loads overrides this and
        so has the ScriptedLoads capability; any other load is refused here, naming the rig."""
        load = load or Load()
        if load.kind != "none" and (load.kind == "profile" or load.grams != 0):
            what = load.kind if load.kind == "profile" else f"{load.kind}, {load.grams:g} g"
            raise InputError(f"the {self.name} rig cannot apply a load ({what}): it has no ScriptedLoads "
                             "capability (rig.base)")
        self.load = load

    def settle(self, seconds: float, average_last: int = 10) -> Sample:
        """Dwell, then average the last valid samples: a quasi-static measurement."""
        self.wait(max(0.0, seconds))
        got = []
        for _ in range(max(average_last * 3, average_last)):
            s = self.read()
            if s.valid:
                got.append(s)
            if len(got) >= average_last:
                break
        if not got:
            return s
        pos = np.mean([g.position for g in got], axis=0)
        q = np.mean([g.quaternion * np.sign(g.quaternion @ got[0].quaternion) for g in got], axis=0)
        q = q / np.linalg.norm(q)
        last = got[-1]
        return Sample(t=last.t, position=pos, quaternion=q, valid=True, frame=last.frame,
                      rms_mm=last.rms_mm, pressures_bar=last.pressures_bar, flags=f"mean of {len(got)}")


# ---- capabilities ---------------------------------------------------------------------------------
class _Capability(type(Protocol)):
    """The metaclass of the capabilities: `isinstance(rig, Capability)` holds when the rig has the
    capability's methods and has them itself. A method it only inherits from `Rig`'s placeholder (Rig.set_load,
    which takes no load) does not count: a rig that cannot script loads does not claim ScriptedLoads."""

    def __instancecheck__(cls, obj) -> bool:
        if not super().__instancecheck__(obj):
            return False
        own = _METHODS.get(cls)
        if own is None:
            own = _METHODS[cls] = tuple(n for n, v in vars(cls).items() if callable(v) and not n.startswith("_"))
        return not any(getattr(type(obj), n, None) is getattr(Rig, n, _ABSENT) for n in own)


_ABSENT = object()
_METHODS: dict = {}  # capability -> the names of its methods


@runtime_checkable
class TruthSource(Protocol, metaclass=_Capability):
    """A rig that knows the truth behind its measurement (a simulation): the true tip, the
    obstacle's place, contact force and penetration. Logged beside the measurement, never fed
    to a controller. A truth source delivers every tracker frame (none is skipped unseen)."""

    def truth(self) -> dict:
        """Column -> value of what is true now (x_true, ..., obstacle_x, contact_n, penetration_mm)."""


@runtime_checkable
class MovableObstacle(Protocol, metaclass=_Capability):
    """A rig with an obstacle a plan can put at a known place before a condition."""

    def place_obstacle(self, centre_m, radius_m: float, height_m: float) -> None:
        """Put the cylinder (back) at centre_m (x, y) with the given radius and height [m]."""


@runtime_checkable
class ScriptedLoads(Protocol, metaclass=_Capability):
    """A rig on which a plan can apply a known `Load` (a weight, a pulley, a scripted profile): the
    simulated rig applies it, the serial rig announces it to the operator (or its load link applies
    it). A rig that keeps `Rig.set_load` (no load but none) does not have it; an experiment kind
    that needs it declares `requires = (ScriptedLoads,)` and is refused on such a rig before anything
    moves."""

    def set_load(self, load: Load | None) -> None:
        """Apply (simulated) or announce to the operator (hardware) the load; None removes it."""


@runtime_checkable
class DeviceIdentity(Protocol, metaclass=_Capability):
    """A rig whose devices say who they are: run.yaml records it, and a resume on other devices is refused."""

    def device_identity(self) -> dict:
        """Device -> its identity (serial number, firmware), None where a device cannot say."""


@runtime_checkable
class IoCounters(Protocol, metaclass=_Capability):
    """A rig with link counters (frames, retries, timeouts): run.yaml's and summary.json's `io`."""

    def io_stats(self) -> dict:
        """Counter name -> value, plain data."""


CAPABILITIES = (TruthSource, MovableObstacle, ScriptedLoads, DeviceIdentity, IoCounters)


# ---- the contract ---------------------------------------------------------------------------------
class RigConfig(Protocol):
    """What the engine reads of a rig's config: `model_dump()`, the `rig:` block of run.yaml (the
    fingerprint a resume compares), and, on a TruthSource, `robot` (the true robot's file, or None)."""

    def model_dump(self) -> dict:
        """The config as plain data."""


@runtime_checkable
class RigProtocol(Protocol):
    """The rig contract: everything the run engine, the plans and their steps rely on of a rig.
    `Rig` below implements all of it but the devices; a rig built otherwise must have every member
    (`make_rig` refuses one that does not, naming what it lacks). What only some rigs can do is a
    capability above, never a member here.

    - name, n_groups, pressure_max_bar: the rig's pressure channels and their limit [bar];
    - cfg: its validated config (`RigConfig`), or None: run.yaml records `cfg.model_dump()`;
    - vented: after the `with` block, whether the vent on the way out went through (run.yaml's `vented`);
    - frames_skipped: tracker frames lost while nobody read (summary.json; 0 where none can be);
    - the context manager (opens; vents and closes on every way out), open, close, vent;
    - set_pressures [bar], read / latest / fresh (Samples), wait(seconds), time() [s since open];
    - set_load(None): every rig takes "no load" (steps remove a load they may not have set);
      applying one is ScriptedLoads.
    """

    name: str
    n_groups: int
    pressure_max_bar: float
    cfg: RigConfig | None
    vented: bool | None

    @property
    def frames_skipped(self) -> int: ...

    def __enter__(self): ...

    def __exit__(self, exc_type, exc, tb) -> bool: ...

    def open(self): ...

    def close(self) -> None: ...

    def vent(self) -> None: ...

    def set_pressures(self, pressures_bar) -> None: ...

    def read(self) -> Sample: ...

    def latest(self) -> Sample: ...

    def fresh(self) -> list[Sample]: ...

    def wait(self, seconds: float) -> None: ...

    def time(self) -> float: ...

    def set_load(self, load: Load | None) -> None: ...


def protocol_members(protocol) -> tuple[str, ...]:
    """The members a protocol asks for: its annotated attributes, methods and properties."""
    names = set(vars(protocol).get("__annotations__", {}))
    names |= {n for n in vars(protocol) if not n.startswith("_") or n in ("__enter__", "__exit__")}
    return tuple(sorted(names))


def contract_gaps(rig, protocol=RigProtocol) -> list[str]:
    """The members of `protocol` (the rig contract by default) that `rig` lacks."""
    return [n for n in protocol_members(protocol) if not hasattr(rig, n)]


def capabilities_of(rig) -> list[str]:
    """The names of the capabilities `rig` has (for messages and `softcli list`)."""
    return [c.__name__ for c in CAPABILITIES if isinstance(rig, c)]


def missing_capabilities(rig, required) -> list[str]:
    """The names of the capabilities in `required` that `rig` does not have."""
    return [c.__name__ for c in required if not isinstance(rig, c)]
