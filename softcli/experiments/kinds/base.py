"""What an experiment kind declares, and the registry that checks each one as it is added.

A kind is one subclass of `ExperimentKind` in one file, experiments/kinds/<kind>.py, decorated
with `@register` (as a pymeasure Procedure declares its parameters and hooks, and poliastro lists
its propagators in one registry). It declares:

- name (the `kind:` of experiment files), title (report.md's heading), spec (the pydantic model
  of the file, a subclass of experiments.fields.Common), help (one line);
- order (optional): where it is listed among the kinds (CLI help, messages);
- command and default_file: the CLI command that runs it (`softcli <command> [FILE]`, FILE by
  default experiments/<default_file>); command None: only `softcli run FILE` (or its own command);
- the plan: build(exp, model) -> [Condition], checked before anything moves; execute(cond, ctx),
  which writes log.csv and points.csv rows through the Context; summarize(exp, points, run_dir)
  -> summary.json's metrics from the recorded data alone;
- the report: plots(run) -> [report.base.Plot], tables(run) -> Markdown, compare_metrics(run)
  -> [(metric name with unit, {row: value})] put side by side by `softcli report A B`, and
  optionally compare_plots(runs) -> [Plot] beyond the common summary figure. A kind whose
  figure code is long declares `figures`, the module (e.g. "softcli.report.tracking") whose
  plots(run), tables(run) and compare_plots(runs) are then its own.

Optional hooks with defaults: estimate_s(exp, conditions) -> the rig time of the conditions
(`softcli list`, `--dry-run`; default: each point dwells dwell_s and collects average_samples
frames), and console_tables(summary) -> [(title, headers, rows)], what a command prints after a
run (default: every number of the summary).

`register` refuses a kind that leaves any of these out, naming what is missing.
"""
from __future__ import annotations

import importlib
from typing import ClassVar

__all__ = ["ExperimentKind", "KindError", "register", "metrics_per_row", "REGISTERED", "REQUIRED_DECLARATIONS", "REQUIRED_HOOKS"]

REQUIRED_DECLARATIONS = ("name", "title", "spec", "help")
REQUIRED_HOOKS = ("build", "execute", "summarize", "plots", "tables", "compare_metrics")
FIGURE_HOOKS = ("plots", "tables")  # a declared `figures` module provides these
TRACKER_HZ = 40.0  # the tracker's frame rate an estimate assumes (configs/rig-sim.yaml, the Aurora)


class KindError(TypeError):
    """An experiment kind that does not declare everything a kind must (a programming error)."""


class ExperimentKind:
    """The declarations and hooks of one experiment kind (see the module docstring)."""

    name: ClassVar[str]
    title: ClassVar[str]
    spec: ClassVar[type]
    help: ClassVar[str]
    command: ClassVar[str | None] = None
    default_file: ClassVar[str | None] = None
    order: ClassVar[int] = 100  # where it is listed (CLI help, error messages); then by name
    # figures drawn from log.csv alone (a run without steady-state points still has them)
    plots_from_log: ClassVar[bool] = False
    # the module of its figures (plots, tables, compare_plots), imported when a report asks
    figures: ClassVar[str | None] = None

    def build(self, exp, model) -> list:
        raise NotImplementedError

    def execute(self, cond, ctx) -> None:
        raise NotImplementedError

    def summarize(self, exp, points, run_dir) -> dict:
        raise NotImplementedError

    def plots(self, run) -> list:
        return self._figures().plots(run)

    def tables(self, run) -> str:
        return self._figures().tables(run)

    def compare_metrics(self, run) -> list:
        raise NotImplementedError

    def estimate_s(self, exp, conditions) -> float:
        """Seconds of rig time the conditions take: each point settles for dwell_s and collects
        average_samples tracker frames (40 Hz). A kind whose points take longer says so."""
        per_point = max(float(getattr(exp, "dwell_s", 0.0)), int(getattr(exp, "average_samples", 1)) / TRACKER_HZ)
        return sum(c.points for c in conditions) * per_point

    def console_tables(self, summary: dict) -> list:
        """What a command prints after a run: [(title, headers, rows)] from summary.json. Empty:
        the CLI lists every number of the summary."""
        return []

    def compare_plots(self, runs) -> list:
        module = self._figures() if self.figures else None
        return module.compare_plots(runs) if hasattr(module, "compare_plots") else []

    def _figures(self):
        if not self.figures:
            raise NotImplementedError(f"experiment kind {self.name!r}: no figures module and no plots()/tables()")
        return importlib.import_module(self.figures)


def metrics_per_row(rows: dict | None, metrics: dict[str, str]) -> list[tuple[str, dict]]:
    """compare_metrics for a summary section of one dict per row (condition, stage, ...):
    metrics maps the metric's name with unit to its key in each row."""
    rows = rows or {}
    return [(label, {n: v.get(key) for n, v in rows.items()}) for label, key in metrics.items()]


REGISTERED: dict[str, ExperimentKind] = {}


def missing(cls) -> list[str]:
    """What `cls` leaves out of what a kind must declare and implement."""
    out = [a for a in REQUIRED_DECLARATIONS if not getattr(cls, a, None)]
    out += [f"{h}()" for h in REQUIRED_HOOKS if getattr(cls, h, None) is getattr(ExperimentKind, h)
            and not (h in FIGURE_HOOKS and getattr(cls, "figures", None))]
    spec = getattr(cls, "spec", None)
    if spec is not None and "kind" not in getattr(spec, "model_fields", {}):
        out.append("spec with a `kind` field")
    return out


def register(cls):
    """Class decorator: check `cls` declares a whole kind and add it to the registry."""
    where = f"{cls.__module__}.{cls.__qualname__}"
    if not (isinstance(cls, type) and issubclass(cls, ExperimentKind)):
        raise KindError(f"{where}: an experiment kind must subclass ExperimentKind")
    gaps = missing(cls)
    if gaps:
        raise KindError(f"experiment kind {getattr(cls, 'name', None) or cls.__name__!r} ({where}) is missing: "
                        + ", ".join(gaps))
    if cls.name in REGISTERED and type(REGISTERED[cls.name]).__qualname__ != cls.__qualname__:
        raise KindError(f"experiment kind {cls.name!r} ({where}) is already registered by "
                        f"{type(REGISTERED[cls.name]).__module__}")
    REGISTERED[cls.name] = cls()
    return cls
