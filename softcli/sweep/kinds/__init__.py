"""The task kinds a sweep file can name (`task:`), one module each, found through KINDS.

A kind module declares everything about itself: its sweep-file model, how a validated file
becomes a Plan (a list of Tasks, each a chunk of work with the swept values it stands for), how a
worker runs one Task into rows, and the figures and summary of the finished table. It must define
`load(data, source, base_dir) -> Plan` and `run(task) -> TaskOutput` (REQUIRED).

KINDS is the sweep-task registry (softcli.registry.Registry, read at call time): the built-in
kinds below (the module's name, imported on demand, so a worker imports only the kind it runs),
and any module an installed package names under the entry-point group `softcli.sweep_tasks`
(`my-task = "mylab.sweeps"`). Adding a kind is one new module and one line here, or an entry point.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any, Callable

from ...registry import Registry

__all__ = ["Task", "TaskOutput", "Plan", "KINDS", "REQUIRED", "kind_module"]

REQUIRED = ("load", "run")  # what a sweep-task module defines


@dataclass
class Task:
    """One unit of work: `params` become columns of every row it gives; `items` count for progress."""

    id: str
    kind: str
    params: dict
    payload: dict
    items: int = 1


@dataclass
class TaskOutput:
    """What a task gives back: its rows, and files to keep (a tar archive's bytes, or None)."""

    rows: Any  # pandas.DataFrame
    files: bytes | None = None


@dataclass
class Plan:
    """A validated sweep: what to run and how to present it."""

    kind: str
    name: str
    unit: str                       # what `items` count: poses, runs, datasets
    spec: dict                      # the sweep file as validated (provenance)
    tasks: list[Task]
    fingerprint_inputs: dict        # everything the rows depend on (robot configs, experiments)
    figures: Callable = field(repr=False, default=None)   # (table, out_dir, plan) -> [png paths]
    summary: Callable = field(repr=False, default=None)   # (table, plan) -> dict


def _missing(module) -> list[str]:
    return [f"{h}()" for h in REQUIRED if not callable(getattr(module, h, None))]


def _accept(name: str, obj, where: str):
    """An entry point's sweep task: a module (or object) with load() and run()."""
    gaps = _missing(obj)
    if gaps:
        raise TypeError(f"sweep task {name!r} ({getattr(obj, '__name__', obj)!r}) is missing: {', '.join(gaps)}")
    return obj


KINDS: Registry = Registry("softcli.sweep_tasks", "sweep task", _accept)
for _name, _module in {"atlas": "atlas", "experiment": "experiment", "diagnose-study": "diagnose_study",
                       "model-error": "model_error"}.items():
    KINDS.add(_name, f"{__name__}.{_module}", __name__)  # imported on first use


def kind_module(name: str):
    """The module of a kind (a built-in one imported on demand: a worker imports only the kind it runs)."""
    entry = KINDS[name]
    if isinstance(entry, ModuleType) or not isinstance(entry, str):
        return entry
    module = importlib.import_module(entry)
    gaps = _missing(module)
    if gaps:
        raise TypeError(f"sweep task {name!r} ({entry}) is missing: {', '.join(gaps)}")
    return module
