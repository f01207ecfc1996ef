"""The task kinds a sweep file can name (`task:`), one module each, found through KINDS.

A kind module declares everything about itself: its sweep-file model, how a validated file
becomes a Plan (a list of Tasks, each a chunk of work with the swept values it stands for), how a
worker runs one Task into rows, and the figures and summary of the finished table. Adding a kind
is one new module and one line in KINDS.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any, Callable

__all__ = ["Task", "TaskOutput", "Plan", "KINDS", "kind_module"]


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


KINDS = {"atlas": "atlas", "experiment": "experiment", "diagnose-study": "diagnose_study", "model-error": "model_error"}


def kind_module(name: str):
    """The module of a kind (imported on demand: a worker imports only the kind it runs)."""
    return importlib.import_module(f"{__name__}.{KINDS[name]}")
