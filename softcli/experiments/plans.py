"""Plans: what each kind of experiment does, as conditions executed through a Context.

build(exp, model)   -> the conditions (checked before anything moves: gains admissible, ...)
execute(cond, ctx)  -> runs one condition, writing log.csv rows (every tracker sample) and
                       points.csv rows (one per steady-state point)
summarize(exp, dir) -> the metrics of summary.json, from the recorded run alone (a kinds.base.RunView)

Each dispatches on `kind:` to the registered kind (experiments/kinds/<kind>.py); the steps they
are made of are in experiments/steps.py.
"""
from __future__ import annotations

from ..errors import InputError
from .kinds import get_kind
from .kinds.base import RunView
from .runtypes import Condition
from .steps import dwell

__all__ = ["build", "execute", "summarize", "kind_of", "dwell"]


def kind_of(name):
    """The registered kind `name`; an unknown one is one InputError naming the known kinds."""
    kind = get_kind(name)
    if kind is None:
        from .kinds import kind_names

        raise InputError(f"kind = {name!r}: allowed {', '.join(kind_names())}")
    return kind


def build(exp, model) -> list[Condition]:
    return kind_of(exp.kind).build(exp, model)


def execute(cond: Condition, ctx) -> None:
    kind_of(ctx.exp.kind).execute(cond, ctx)


def summarize(exp, run_dir) -> dict:
    run = RunView.of(run_dir)  # points.csv, log.csv, run.yaml, read when the kind asks
    return kind_of(exp.kind).summarize(exp, run.points, run)
