"""One registration mechanism for what a lab may add to softcli: experiment kinds, model effects, rigs
and sweep tasks.

Each is a `Registry`: a mapping name -> registered object, read at call time. Its entries come from
softcli's own modules (which register theirs when imported) and from Python entry points of the
installed packages, one group each:

    softcli.kinds        an `ExperimentKind` subclass (softcli.experiments.kinds.base)
    softcli.effects      an `EffectSpec` subclass (softcli.effects)
    softcli.rigs         a `RigEntry` (softcli.rig.registry)
    softcli.sweep_tasks  a sweep-task module (softcli.sweep.kinds)

so a lab's package adds one with a line of its own pyproject.toml, and no edit to softcli:

    [project.entry-points."softcli.effects"]
    valve_drift = "mylab.effects:ValveDrift"

The entry points are read on the first read of a registry and again whenever sys.path has changed
(`refresh()` forces it); nothing is frozen at import, so a name registered later (an effect class
defined after softcli was imported, a package installed into the running environment) is seen by
every reader. Each registry checks what it is given: an entry that leaves out a declaration its
kind requires fails at load with a `PluginError` naming the entry point, its distribution and what
is missing (exit 2 on the command line).

Everything here is generic: the registries themselves are built by their own modules (effects.py,
experiments/kinds, rig/registry.py, sweep/kinds), which say how an entry is checked and where the
built-in entries come from (a module imported when the registry is first read: never a name this
module imports, so the layers stay as they are).
"""
from __future__ import annotations

import importlib
import sys
from collections.abc import Mapping
from typing import Callable

from .errors import InputError

__all__ = ["Registry", "PluginError", "GROUPS", "OWNERS", "registries", "registry", "entry_points", "resolve_hook"]

GROUPS = ("softcli.kinds", "softcli.effects", "softcli.rigs", "softcli.sweep_tasks")


class PluginError(InputError):
    """An installed package's entry point that cannot be registered (a declaration left out, the
    wrong type, a name registered twice): one line naming it and what is wrong (exit 2)."""


_REGISTRIES: dict[str, "Registry"] = {}


def registries() -> dict[str, "Registry"]:
    """group -> Registry, for every registry built so far."""
    return dict(_REGISTRIES)


def entry_points(group: str) -> list:
    """The entry points of one group installed now, by name."""
    from importlib import metadata

    return sorted(metadata.entry_points(group=group), key=lambda ep: ep.name)


def _line(e: BaseException) -> str:
    return " ".join(str(e).split())


def _dist_name(ep) -> str:
    dist = getattr(ep, "dist", None)
    name = None
    if dist is not None:
        name = getattr(dist, "name", None) or dist.metadata.get("Name")
    return f" (package {name})" if name else ""


class Registry(Mapping):
    """name -> registered object of one kind of extension (see the module docstring).

    group: the entry-point group; what: what an entry is called in messages ("effect");
    accept(name, obj, where) -> the object to store under name (it checks the declarations and
    raises TypeError/ValueError naming what is missing); builtins: a module imported (or a function
    called) when the registry is first read, which registers the built-in entries, or None."""

    def __init__(self, group: str, what: str, accept: Callable, builtins: str | Callable | None = None):
        self.group, self.what = group, what
        self._accept, self._builtins = accept, builtins
        self.entries: dict[str, object] = {}
        self.origin: dict[str, str] = {}        # name -> where it came from (module, or entry point)
        self._loaded_eps: dict[str, object] = {}  # "name = value" of each entry point loaded
        self._path_key = None
        self._builtins_loaded = builtins is None
        self._busy = False
        _REGISTRIES[group] = self

    # ---- writing -------------------------------------------------------------------------------
    def add(self, name: str, obj, where: str = "") -> None:
        """Store obj under name (its module registers a built-in one; an entry point a plugin's)."""
        if not isinstance(name, str) or not name:
            raise TypeError(f"{self.what} {obj!r} ({where}): declare a name")
        if name in self.entries and self.origin.get(name) != where:
            raise TypeError(f"{self.what} {name!r} ({where}) is already registered by {self.origin.get(name)}")
        self.entries[name] = obj
        self.origin[name] = where

    def remove(self, name: str) -> None:
        """Forget an entry (tests that register a throw-away one)."""
        self.entries.pop(name, None)
        self.origin.pop(name, None)

    def __setitem__(self, name: str, obj) -> None:  # a test's stand-in (monkeypatch.setitem)
        self.entries[name] = obj
        self.origin[name] = "set"

    def __delitem__(self, name: str) -> None:
        del self.entries[name]
        self.origin.pop(name, None)

    def refresh(self) -> None:
        """Read the entry points again at the next read."""
        self._path_key = None

    # ---- reading -------------------------------------------------------------------------------
    def load(self) -> "Registry":
        """The built-ins (once) and every entry point of the group not yet loaded (when sys.path changed)."""
        if self._busy:  # a plugin module that reads the registry while it is being loaded
            return self
        key = tuple(sys.path)
        if self._builtins_loaded and key == self._path_key:
            return self
        self._busy = True
        try:
            if not self._builtins_loaded:
                if callable(self._builtins):
                    self._builtins()
                else:
                    importlib.import_module(self._builtins)
                self._builtins_loaded = True
            for ep in entry_points(self.group):
                self.add_entry_point(ep)
            self._path_key = key
        finally:
            self._busy = False
        return self

    def add_entry_point(self, ep) -> None:
        """Load one entry point (an importlib.metadata.EntryPoint) of this group into the registry."""
        ident = f"{ep.name} = {ep.value}"
        if ident in self._loaded_eps:
            return
        where = f"entry point {self.group}: {ident}{_dist_name(ep)}"
        try:
            obj = ep.load()
        except Exception as e:  # noqa: BLE001 - any failure of a plugin's import is said in one line
            raise PluginError(f"{where}: cannot be loaded: {type(e).__name__}: {_line(e)}") from None
        try:
            stored = self._accept(ep.name, obj, where)
        except (TypeError, ValueError) as e:
            if isinstance(e, PluginError):
                raise
            raise PluginError(f"{where}: {_line(e)}") from None
        if ep.name in self.entries and self.entries[ep.name] is not stored:
            raise PluginError(f"{where}: {self.what} {ep.name!r} is already registered by "
                              f"{self.origin.get(ep.name) or 'softcli'}")
        self._loaded_eps[ident] = stored
        if ep.name not in self.entries:
            self.add(ep.name, stored, where)

    def __getitem__(self, name):
        return self.load().entries[name]

    def __iter__(self):
        return iter(list(self.load().entries))

    def __len__(self) -> int:
        return len(self.load().entries)

    def __contains__(self, name) -> bool:
        return name in self.load().entries

    def names(self) -> list[str]:
        return list(self)

    def keys(self):
        return list(self.load().entries)

    def values(self):
        return list(self.load().entries.values())

    def items(self):
        return list(self.load().entries.items())

    def get(self, name, default=None):
        return self.load().entries.get(name, default)

    def __repr__(self) -> str:
        return f"Registry({self.group!r}: {', '.join(self.entries)})"


# the module that builds each group's registry, imported (by name, not as an edge of the layers) when
# a lower layer reads it: softcli.defaults asks the rig registry for a rig's default config file
OWNERS = {"softcli.kinds": "softcli.experiments.kinds", "softcli.effects": "softcli.effects",
          "softcli.rigs": "softcli.rig.registry", "softcli.sweep_tasks": "softcli.sweep.kinds"}


def registry(group: str) -> Registry:
    """The registry of an entry-point group (GROUPS), its module imported if it was not yet."""
    if group not in _REGISTRIES:
        importlib.import_module(OWNERS[group])
    return _REGISTRIES[group]


def resolve_hook(value, what: str):
    """A declared hook: a callable as it is, or "module:attribute" imported now (None stays None)."""
    if value is None or callable(value):
        return value
    if isinstance(value, str) and ":" in value:
        module, _, attr = value.partition(":")
        obj = importlib.import_module(module)
        for part in attr.split("."):
            obj = getattr(obj, part)
        return obj
    raise TypeError(f"{what} = {value!r}: a callable or 'module:attribute'")
