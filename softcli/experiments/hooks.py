"""What subscribes to a finished run: the hook list of the run engine (as bluesky's RunEngine.subscribe).

The run engine (runner.py) never imports what reacts to a run. A layer above it subscribes
instead, on import: softcli.report adds its report builder with `subscribe_report`, and
`run_experiment(report=True)` then calls every report hook with the finished run's result
(`{"run_dir", "status", "summary", ...}`). This module imports nothing, so subscribing costs the
subscriber nothing beyond itself.

    from softcli.experiments.hooks import subscribe_report
    subscribe_report(lambda result: print("finished:", result["run_dir"]))
"""
from __future__ import annotations

from typing import Callable

__all__ = ["Subscriber", "REPORT_HOOKS", "subscribe_report", "unsubscribe_report", "report_hooks"]

Subscriber = Callable[[dict], None]  # called with the result of a finished run

# what `report=True` runs after a run, in the order subscribed (softcli.report adds its builder)
REPORT_HOOKS: list[Subscriber] = []


def subscribe_report(hook: Subscriber) -> Subscriber:
    """Add `hook` to what builds a finished run's report (once: subscribing it again changes
    nothing). Returns the hook, so it can decorate a function."""
    if hook not in REPORT_HOOKS:
        REPORT_HOOKS.append(hook)
    return hook


def unsubscribe_report(hook: Subscriber) -> None:
    if hook in REPORT_HOOKS:
        REPORT_HOOKS.remove(hook)


def report_hooks() -> list[Subscriber]:
    """The report hooks now subscribed (a copy: a hook may unsubscribe while they run)."""
    return list(REPORT_HOOKS)
