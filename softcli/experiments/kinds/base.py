"""What an experiment kind declares, and the registry that checks each one as it is added.

A kind is one subclass of `ExperimentKind` in one file, experiments/kinds/<kind>.py, decorated
with `@register` (as a pymeasure Procedure declares its parameters and hooks, and poliastro lists
its propagators in one registry). It declares:

- name (the `kind:` of experiment files), title (report.md's heading), spec (the pydantic model
  of the file, a subclass of experiments.fields.Common), help (one line);
- order (optional): where it is listed among the kinds (CLI help, messages);
- command and default_file: the CLI command that runs it (`softcli <command> [FILE]`, FILE by
  default experiments/<default_file>); command None: only `softcli run FILE` (or its own command);
- columns: the columns of its points.csv rows, in order (`{g}` in a name: one column per pressure
  group, p1.., pN); the header is the declaration, and a row with a column not declared is refused
  naming it (`register` checks the declaration itself: names, no repeats, condition and point);
- requires (optional): the rig capabilities (rig.base: ScriptedLoads, ...) its plans need; a rig
  without one is refused before anything moves;
- the plan: build(exp, model) -> [Condition], checked before anything moves; execute(cond, ctx),
  which writes log.csv and points.csv rows through the Context; summarize(exp, points, run)
  -> summary.json's metrics from the recorded data alone: `run` is a RunView of the run directory
  (points, log, record: points.csv, log.csv, run.yaml, read when asked);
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
from functools import cached_property
from pathlib import Path
from typing import ClassVar

__all__ = ["ExperimentKind", "KindError", "register", "metrics_per_row", "REGISTERED", "REQUIRED_DECLARATIONS", "REQUIRED_HOOKS",
           "RunView", "GROUP", "ENGINE_COLUMNS", "expand_columns", "column_problems"]

REQUIRED_DECLARATIONS = ("name", "title", "spec", "help", "columns")
GROUP = "{g}"  # in a declared column name: one column per pressure group (p{g}_cmd: p1_cmd, p2_cmd, ...)
ENGINE_COLUMNS = ("condition", "point")  # what the run engine reads of every points.csv row (resume, set-aside)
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
    # points.csv's columns, in order ({g}: one per pressure group); the header, and all a row may hold
    columns: ClassVar[tuple[str, ...]]
    # the rig capabilities (rig.base protocols) its plans need; refused on a rig without one
    requires: ClassVar[tuple] = ()

    def build(self, exp, model) -> list:
        raise NotImplementedError

    def execute(self, cond, ctx) -> None:
        raise NotImplementedError

    def summarize(self, exp, points, run) -> dict:
        """summary.json's metrics: `points` is points.csv, `run` a RunView (run.points, run.log, run.record)."""
        raise NotImplementedError

    def columns_for(self, n_groups: int) -> list[str]:
        """points.csv's header for a robot of n_groups pressure groups."""
        return expand_columns(self.columns, n_groups)

    def check_rig(self, rig) -> None:
        """Refuse (InputError, exit 2) a rig that lacks a capability this kind's plans need."""
        if not self.requires:
            return
        from ...rig.base import capabilities_of, missing_capabilities

        lack = missing_capabilities(rig, self.requires)
        if lack:
            from ...errors import InputError

            has = capabilities_of(rig)
            raise InputError(f"kind = {self.name}: its plans need the rig capability {', '.join(lack)}, which the "
                             f"{getattr(rig, 'name', 'rig')} rig does not have (it has: {', '.join(has) or 'none'}); "
                             "run it on a rig that has it")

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
    problems = column_problems(cls.columns)
    if problems:
        raise KindError(f"experiment kind {cls.name!r} ({where}): " + "; ".join(problems))
    if cls.name in REGISTERED and type(REGISTERED[cls.name]).__qualname__ != cls.__qualname__:
        raise KindError(f"experiment kind {cls.name!r} ({where}) is already registered by "
                        f"{type(REGISTERED[cls.name]).__module__}")
    REGISTERED[cls.name] = cls()
    return cls


# ----------------------------------------------------------------------------- the data of a run
class RunView:
    """What `summarize` sees of a run: its directory and, each read when first asked, points.csv
    (`points`), log.csv (`log`) and run.yaml (`record`). A kind's summary comes from these alone, so
    a summary recomputed from a copied run directory is the same. `view / "name"` is a path in the
    run directory (and `os.fspath(view)` the directory), as a plain directory would give."""

    def __init__(self, run_dir, points=None):
        self.dir = Path(run_dir)
        if points is not None:
            self.__dict__["points"] = points

    @classmethod
    def of(cls, run, points=None) -> "RunView":
        """`run` itself if it is a view, else the view of the directory `run`."""
        return run if isinstance(run, RunView) else cls(run, points)

    @cached_property
    def points(self):
        import pandas as pd

        return pd.read_csv(self.dir / "points.csv")

    @cached_property
    def log(self):
        import pandas as pd

        return pd.read_csv(self.dir / "log.csv")

    @cached_property
    def record(self) -> dict:
        """run.yaml as a dict ({} if the run has none)."""
        import yaml

        try:
            meta = yaml.safe_load((self.dir / "run.yaml").read_text())
        except FileNotFoundError:
            return {}
        return meta if isinstance(meta, dict) else {}

    def __truediv__(self, name):
        return self.dir / name

    def __fspath__(self) -> str:
        return str(self.dir)

    def __str__(self) -> str:
        return str(self.dir)

    def __repr__(self) -> str:
        return f"RunView({str(self.dir)!r})"


def expand_columns(columns, n_groups: int) -> list[str]:
    """The declared columns with each `{g}` column repeated for the groups 1..n_groups, in order."""
    out = []
    for c in columns:
        out += [c.replace(GROUP, str(g)) for g in range(1, n_groups + 1)] if GROUP in c else [c]
    return out


def column_problems(columns) -> list[str]:
    """What is wrong with a `columns` declaration (empty: nothing)."""
    if isinstance(columns, str) or not isinstance(columns, (tuple, list)) or not columns:
        return ["columns must be a non-empty tuple of column names"]
    out = []
    bad = [c for c in columns if not isinstance(c, str) or not c or "{" in c.replace(GROUP, "")
           or "}" in c.replace(GROUP, "")]
    if bad:
        out.append(f"columns {bad!r}: a column is a non-empty name, with {GROUP} for one column per group")
    seen, twice = set(), []
    for c in columns:
        if c in seen and c not in twice:
            twice.append(c)
        seen.add(c)
    if twice:
        out.append(f"columns {twice!r} declared twice")
    lack = [c for c in ENGINE_COLUMNS if c not in columns]
    if lack:
        out.append(f"columns lack {', '.join(lack)} (every points.csv row says its condition and point)")
    return out
