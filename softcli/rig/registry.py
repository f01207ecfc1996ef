"""The rigs an experiment can run on (`--rig NAME`): one registry entry each, found by name.

RIGS maps a name to a `RigEntry`: a one-line help, a factory that builds the rig from the
experiment's `rig:` overrides, the seed, the realtime flag and the rig YAML, and its declarations:
its default config file (`default_config`, e.g. configs/rig-sim.yaml, looked for here first, then
packaged: softcli.defaults.rig_config) and whether its true robot follows the run's robot config
(`follows_run_robot(rig_config)`, so `softcli calibrate` pins it to the nominal robot). The
built-in entries import their rig class lazily (no numba for `softcli --help`); a new rig is its
class in its own file under rig/ plus one `register_rig(...)` line here, or, in a lab's package, a
`RigEntry` named by an entry point of the group `softcli.rigs` (RIGS is a softcli.registry.Registry,
read at call time). What a rig can do beyond the `Rig` interface is read from its capabilities
(`rig.base.TruthSource`, ...), never its name.

A factory may also take a `robot_cfg` keyword (the robot config of the run, `--config`): the
simulated rig then solves that robot as its true robot, unless its own YAML names one (`robot:`).

An experiment's `rig:` overrides (fields of the simulated rig's config) reach only a rig that
declares it honours them (`register_rig(..., overrides=True)`): for any other rig an experiment
with overrides is refused, naming them and the rigs that take them, never run with them ignored.
Every rig a factory builds must keep the rig contract (`rig.base.RigProtocol`): one that lacks a
member is refused with a `RigError` naming it.
"""
from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Callable

from ..errors import InputError
from ..registry import Registry

__all__ = ["RigEntry", "RigError", "RIGS", "register_rig", "make_rig", "rig_names"]


class RigError(TypeError):
    """A registered rig that does not keep the rig contract (a programming error of its factory)."""


@dataclass(frozen=True)
class RigEntry:
    """One `--rig` choice. make(overrides, seed, realtime, rig_config[, robot_cfg=]) -> an unopened Rig.
    overrides: whether the rig honours an experiment's `rig:` overrides; default_config: its rig YAML
    when none is given (relative, e.g. "configs/rig-sim.yaml"; None: the factory gets None);
    follows_run_robot(rig_config) -> whether its true robot is the run's robot config (None: never)."""

    name: str
    help: str
    make: Callable
    overrides: bool = False
    default_config: str | None = None
    follows_run_robot: Callable | None = None

    @property
    def takes_robot(self) -> bool:
        """Whether the factory takes the run's robot config (`robot_cfg=`)."""
        try:
            return "robot_cfg" in inspect.signature(self.make).parameters
        except (TypeError, ValueError):
            return False


def _check(entry, where: str) -> RigEntry:
    if not isinstance(entry, RigEntry):
        raise TypeError(f"{entry!r} is not a softcli.rig.registry.RigEntry (give RigEntry(name, help, make, ...))")
    gaps = [a for a in ("name", "help") if not isinstance(getattr(entry, a), str) or not getattr(entry, a)]
    gaps += [a for a in ("make",) if not callable(entry.make)]
    if entry.follows_run_robot is not None and not callable(entry.follows_run_robot):
        gaps.append("follows_run_robot (a callable or None)")
    if entry.default_config is not None and not isinstance(entry.default_config, str):
        gaps.append("default_config (a relative path or None)")
    if gaps:
        raise TypeError(f"rig {getattr(entry, 'name', None)!r} ({where}) is missing: {', '.join(gaps)}")
    return entry


def _accept(name: str, entry, where: str) -> RigEntry:
    _check(entry, where)
    if entry.name != name:
        raise TypeError(f"the RigEntry declares name = {entry.name!r}, the entry point is named {name!r}: make them one")
    return entry


RIGS: Registry = Registry("softcli.rigs", "rig", _accept)


def register_rig(name: str, make: Callable, help: str, overrides: bool = False, default_config: str | None = None,
                 follows_run_robot: Callable | None = None) -> RigEntry:
    if name in RIGS.entries:
        raise ValueError(f"rig {name!r} is registered twice")
    entry = _check(RigEntry(name, help, make, bool(overrides), default_config, follows_run_robot), __name__)
    RIGS.add(name, entry, __name__)
    return entry


def rig_names() -> list[str]:
    return list(RIGS)


def _refuse_overrides(entry: RigEntry, overrides: dict) -> None:
    """An experiment's `rig:` overrides on a rig that cannot honour them: one InputError (exit 2)."""
    takers = [n for n, e in RIGS.items() if e.overrides]
    keys = ", ".join(sorted(map(str, overrides)))
    where = (f"only --rig {' or '.join(takers)} takes them" if takers else "no registered rig takes them")
    raise InputError(f"rig: {{{keys}}}: the {entry.name} rig cannot honour an experiment's rig: overrides ({where}); "
                     "remove them from the experiment, or run it on that rig")


def make_rig(name: str, overrides: dict | None = None, seed: int | None = None, realtime: bool = False,
             rig_config=None, robot_cfg=None):
    """The rig `--rig name` means, built (not opened). robot_cfg: the run's robot config, given to
    a factory that takes it (the simulated rig's true robot when its YAML names none). Refused:
    an unknown name, and overrides on a rig that does not honour them (InputError, exit 2); a built
    rig that lacks a member of the rig contract (RigError)."""
    entry = RIGS.get(name)
    if entry is None:
        raise InputError(f"--rig {name!r}: allowed {', '.join(RIGS)}")
    overrides = dict(overrides or {})
    if overrides and not entry.overrides:
        _refuse_overrides(entry, overrides)
    if entry.takes_robot:
        rig = entry.make(overrides, seed, realtime, rig_config, robot_cfg=robot_cfg)
    else:
        rig = entry.make(overrides, seed, realtime, rig_config)
    from .base import contract_gaps

    gaps = contract_gaps(rig)
    if gaps:
        raise RigError(f"rig {name!r} ({type(rig).__module__}.{type(rig).__qualname__}) does not keep the rig contract "
                       f"(rig.base.RigProtocol): it lacks {', '.join(gaps)}")
    return rig


def _make_sim(overrides, seed, realtime, rig_config, robot_cfg=None):
    from ..config import RigSimConfig, load_rig_sim_config, model_from_dict
    from .sim import SimRig

    base = load_rig_sim_config(rig_config).to_dict()
    for key, val in overrides.items():
        if isinstance(val, dict) and isinstance(base.get(key), dict) and key != "effects":
            base[key].update(val)
        else:
            base[key] = val
    cfg = model_from_dict(RigSimConfig, base, "rig-sim (with the experiment's rig: overrides)")
    # the true robot: the one the rig config names (`robot:`), else the run's robot (--config),
    # with the rig's hidden effects on top; the model under test never sees those effects
    return SimRig(cfg, robot_cfg=None if cfg.robot else robot_cfg, seed=seed, realtime=realtime)


def _sim_follows_run_robot(rig_config) -> bool:
    """The simulated rig's true robot is the run's unless its YAML names one (`robot:`)."""
    from ..config import load_rig_sim_config

    return load_rig_sim_config(rig_config).robot is None


def _make_serial(overrides, seed, realtime, rig_config):
    from .serial_rig import SerialRig

    return SerialRig.from_config(rig_config)


register_rig("sim", _make_sim, "the simulated rig (configs/rig-sim.yaml plus the experiment's rig: overrides); "
             "its true robot is the --config robot unless rig-sim.yaml names one", overrides=True,
             default_config="configs/rig-sim.yaml", follows_run_robot=_sim_follows_run_robot)
register_rig("serial", _make_serial, "the Aurora tracker and Teensy regulators (configs/rig-serial.yaml)",
             default_config="configs/rig-serial.yaml")
