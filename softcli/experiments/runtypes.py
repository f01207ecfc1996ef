"""What plans and the run engine share: conditions, the Context a plan gets, the CSV logs, progress.

Plans (experiments/kinds/) and the engine (runner.py) both import from here and never from
each other, so imports run one way: kinds -> runtypes <- runner. A plan touches the rig, the
model and the two logs only through a `Context`.
"""
from __future__ import annotations

import csv
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..rig.base import TruthSource

__all__ = ["FLUSH_S", "CsvLog", "Condition", "Progress", "Context", "status", "spinner_allowed"]

FLUSH_S = 1.0


class CsvLog:
    """Append-only CSV whose header is fixed by its first row; flushed at least every second.

    on_row: called with each row dict as it is written (the live view's push; None costs nothing)."""

    def __init__(self, path: Path, on_row=None):
        self.on_row = on_row
        self.path = Path(path)
        self.header: list[str] | None = None
        if self.path.exists() and self.path.stat().st_size > 0:
            with self.path.open(newline="") as f:
                self.header = next(csv.reader(f), None)
        self._f = self.path.open("a", newline="")
        self._w = csv.writer(self._f)
        self._last_flush = time.monotonic()
        self.rows = 0

    def write(self, row: dict) -> None:
        if self.header is None:
            self.header = list(row)
            self._w.writerow(self.header)
        extra = set(row) - set(self.header)
        if extra:
            raise RuntimeError(f"{self.path.name}: columns {sorted(extra)} not in the header")
        self._w.writerow([_cell(row.get(k, "")) for k in self.header])
        self.rows += 1
        if self.on_row is not None:
            self.on_row(row)
        if time.monotonic() - self._last_flush > FLUSH_S:
            self.flush()

    def flush(self) -> None:
        self._f.flush()
        os.fsync(self._f.fileno())
        self._last_flush = time.monotonic()

    def close(self) -> None:
        if not self._f.closed:
            self.flush()
            self._f.close()


def _cell(v):
    if isinstance(v, (float, np.floating)):
        return "" if not np.isfinite(v) else f"{float(v):.9g}"
    if isinstance(v, (np.integer,)):
        return int(v)
    return v


@dataclass
class Condition:
    """One unit of a plan that can be finished, skipped on resume, and reported on its own."""

    id: str
    label: str
    params: dict = field(default_factory=dict)
    points: int = 1


class Progress:
    """A rich progress bar over conditions and points, only on a terminal and without --json."""

    def __init__(self, enabled: bool, conditions: int, points: int):
        self.enabled = enabled
        self._p = None
        if enabled:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress as RP, TextColumn, TimeElapsedColumn

            self._p = RP(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                         transient=False)
            self._p.start()
            self._cond = self._p.add_task("conditions", total=conditions)
            self._pts = self._p.add_task("points", total=points)

    def condition(self, label: str) -> None:
        if self._p:
            self._p.update(self._cond, description=f"[bold]{label}")

    def advance_point(self, n: int = 1) -> None:
        if self._p:
            self._p.advance(self._pts, n)

    def done_condition(self) -> None:
        if self._p:
            self._p.advance(self._cond)

    def stop(self) -> None:
        if self._p:
            self._p.stop()


def spinner_allowed(enabled: bool = True) -> bool:
    """Whether a spinner may draw: asked for (not -q, not --json) and stderr a terminal (never in
    a log file or CI's captured output)."""
    import sys

    if not enabled:
        return False
    try:
        return bool(sys.stderr.isatty())
    except (AttributeError, ValueError):
        return False


class status:
    """`with status(enabled, "building the report"):` a rich spinner with the elapsed time on stderr
    for a phase that otherwise says nothing; nothing at all unless spinner_allowed(enabled).
    `update(text)` changes the text while it spins."""

    def __init__(self, enabled: bool, text: str):
        self.text, self._status, self._t0 = text, None, time.monotonic()
        self.enabled = spinner_allowed(enabled)

    def __enter__(self):
        self._t0 = time.monotonic()
        if self.enabled:
            from rich.console import Console

            # rich's Live refreshes the spinner ~12 times a second and renders this object again
            # each time (__rich__), so the elapsed seconds go on without a thread of ours
            self._status = Console(stderr=True).status(self, spinner="dots")
            self._status.start()
        return self

    def __rich__(self) -> str:
        return f"{self.text} ({time.monotonic() - self._t0:.0f} s)"

    def update(self, text: str) -> None:
        self.text = text

    @property
    def elapsed_s(self) -> float:
        return time.monotonic() - self._t0

    def __exit__(self, *exc):
        if self._status is not None:
            status_, self._status = self._status, None
            status_.stop()
        return False


class Context:
    """What a plan may use: the rig, the model, the two logs, the clock of the condition.

    truth: log the rig's ground truth beside each sample (only a `TruthSource` rig has one)."""

    def __init__(self, rig, model, exp, log: CsvLog, points: CsvLog, progress: Progress, truth: bool):
        self.rig, self.model, self.exp = rig, model, exp
        self.log, self.points, self.progress = log, points, progress
        self.truth = truth
        self.G = model.n_groups
        # a resumed run continues the recorded clock: log.csv's t and frame never go back
        self.t_offset, self.frame_offset = 0.0, 0

    def log_sample(self, s, condition: str, point: int, p_cmd, ref=None, K=None, force=None, extra=None):
        """One log.csv row in the measurement columns of docs/interfaces.md (plus what is known)."""
        row = {"t": s.t + self.t_offset, "condition": condition, "point": point}
        for i, p in enumerate(np.asarray(p_cmd, float)):
            row[f"p{i + 1}_cmd"] = p
        pm = s.pressures_bar if s.pressures_bar is not None else np.full(self.G, np.nan)
        for i, p in enumerate(pm):
            row[f"p{i + 1}"] = p
        row.update(x=s.position[0], y=s.position[1], z=s.position[2], qw=s.quaternion[0], qx=s.quaternion[1],
                   qy=s.quaternion[2], qz=s.quaternion[3], valid=int(bool(s.valid)), frame=s.frame + self.frame_offset)
        f = np.zeros(3) if force is None else force
        row.update(fx=f[0], fy=f[1], fz=f[2])
        r = np.full(3, np.nan) if ref is None else ref
        row.update(x_ref=r[0], y_ref=r[1], z_ref=r[2])
        k = np.full(3, np.nan) if K is None else np.diag(K)
        row.update(kx=k[0], ky=k[1], kz=k[2])
        if self.truth and isinstance(self.rig, TruthSource):
            row.update(self.rig.truth())
        if extra:
            row.update(extra)
        self.log.write(row)
