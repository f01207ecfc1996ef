"""A run directory as the report sees it: run.yaml, points.csv, log.csv and summary.json.

Everything a report shows comes from these files alone (no configs on this machine, no clock),
so a run copied from another machine reports the same. A directory that is not a readable run
is one InputError naming the file and what is wrong with it.
"""
from __future__ import annotations

import json
import math
from functools import cached_property
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from ..errors import InputError

__all__ = ["Run", "load_run", "kind_of_run", "fmt", "fmt_p", "stars", "AXES"]

AXES = "xyz"


def _read_csv(path: Path) -> pd.DataFrame:
    if not path.exists():
        raise InputError(f"{path}: missing (a run directory has run.yaml, log.csv and points.csv)")
    if path.stat().st_size == 0:
        return pd.DataFrame()  # interrupted before the first row
    try:
        df = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, ValueError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise InputError(f"{path}: not a readable CSV ({first})") from None
    if len(df.columns) and "condition" not in df.columns:
        raise InputError(f"{path}: no `condition` column (columns: {', '.join(map(str, df.columns[:8]))}...)")
    if "condition" in df.columns:
        df["condition"] = df["condition"].astype(str)
    return df


class Run:
    """One run directory, loaded and checked. `points`/`log` are DataFrames (maybe empty)."""

    def __init__(self, run_dir):
        d = Path(run_dir)
        if not d.is_dir():
            raise InputError(f"{d}: not a run directory (no such directory)")
        self.dir = d
        self.name = d.resolve().name
        self.label: str | None = None  # set by build_report(labels=...): the legends use it
        ry = d / "run.yaml"
        if not ry.exists():
            raise InputError(f"{d}: no run.yaml, so not a softcli run directory")
        try:
            meta = yaml.safe_load(ry.read_text())
        except (yaml.YAMLError, UnicodeDecodeError) as e:
            mark = getattr(e, "problem_mark", None)
            where = f" at line {mark.line + 1}" if mark is not None else ""
            raise InputError(f"{ry}: not valid YAML{where}") from None
        if not isinstance(meta, dict) or not isinstance(meta.get("experiment"), dict):
            raise InputError(f"{ry}: no `experiment:` mapping (the experiment as run)")
        from ..experiments.kinds import all_kinds

        kind = meta["experiment"].get("kind")
        kinds = all_kinds()
        if kind not in kinds:
            raise InputError(f"{ry}: experiment.kind = {kind!r}: allowed {', '.join(kinds)}")
        self.meta = meta
        self.exp = meta["experiment"]
        self.kind = kind
        self.points = _read_csv(d / "points.csv")
        self.log = _read_csv(d / "log.csv")
        if len(self.log) and "valid" in self.log.columns:
            bad = self.log["valid"].fillna(1) == 0  # flagged tracker samples: no position
            if bad.any():
                for c in ("x", "y", "z"):
                    if c in self.log.columns:
                        self.log.loc[bad, c] = np.nan
        self.summary = self._summary()

    # ------------------------------------------------------------------ summary
    def _summary(self) -> dict:
        p = self.dir / "summary.json"
        if p.exists():
            try:
                s = json.loads(p.read_text())
            except (json.JSONDecodeError, UnicodeDecodeError) as e:
                raise InputError(f"{p}: not valid JSON (line {getattr(e, 'lineno', '?')})") from None
            if not isinstance(s, dict):
                raise InputError(f"{p}: expected a JSON object")
            return s
        # a run that crashed before writing its summary: recompute it from the CSVs
        if len(self.points):
            try:
                from ..experiments.plans import summarize
                from ..experiments.spec import experiment_from_dict

                exp = experiment_from_dict(self.exp, "run.yaml experiment")
                s = summarize(exp, self.dir)
                s = json.loads(json.dumps(s, default=float).replace("NaN", "null"))
                s["recomputed"] = True
                return s
            except Exception:  # noqa: BLE001 - an old or foreign run: report without metrics
                return {}
        return {}

    # ------------------------------------------------------------------ convenience
    @property
    def status(self) -> str:
        return str(self.meta.get("status") or self.summary.get("status") or "unknown")

    @property
    def title(self) -> str:
        return str(self.exp.get("name") or self.name)

    @cached_property
    def groups(self) -> int:
        """Number of pressure groups recorded (p1_cmd, p2_cmd, ...)."""
        cols = set(self.points.columns) | set(self.log.columns)
        g = 0
        while f"p{g + 1}_cmd" in cols:
            g += 1
        return g

    def pcols(self, suffix: str = "_cmd") -> list[str]:
        return [f"p{i + 1}{suffix}" for i in range(self.groups)]

    @cached_property
    def robot_cfg(self):
        """The robot config the run used (run.yaml `robot`), or None if it does not validate."""
        from ..config import robot_config_from_dict

        try:
            return robot_config_from_dict(self.meta.get("robot") or {}, "run.yaml robot")
        except Exception:  # noqa: BLE001
            return None

    @cached_property
    def model(self):
        """RobotModel of the run's robot config (None if unavailable)."""
        if self.robot_cfg is None:
            return None
        from ..model import RobotModel

        return RobotModel(self.robot_cfg)

    @property
    def outer_radius_m(self) -> float:
        r = (self.meta.get("robot") or {}).get("robot", {}) or {}
        v = r.get("outer_radius_m")
        if v is None and self.robot_cfg is not None:
            v = self.robot_cfg.robot.outer_radius_m
        return float(v) if v is not None else 0.0115

    @property
    def pressure_max_bar(self) -> float:
        r = (self.meta.get("robot") or {}).get("robot", {}) or {}
        return float(r.get("pressure_max_bar") or 2.0)

    def conditions(self, df: pd.DataFrame | None = None) -> list[str]:
        """Conditions in recorded order."""
        df = self.points if df is None else df
        if not len(df) or "condition" not in df.columns:
            return []
        return list(dict.fromkeys(df["condition"].tolist()))

    def col(self, df: pd.DataFrame, name: str) -> np.ndarray:
        """A column as floats; NaN if it is absent (an older run), so figures degrade, not fail."""
        if name in df.columns:
            return pd.to_numeric(df[name], errors="coerce").to_numpy(dtype=float)
        return np.full(len(df), np.nan)

    def xyz(self, df: pd.DataFrame, suffix: str = "", scale: float = 1e3) -> np.ndarray:
        return np.column_stack([self.col(df, f"{a}{suffix}") for a in AXES]) * scale


def kind_of_run(run: Run):
    """The registered experiment kind of a loaded run (its figures, tables, comparison metrics)."""
    from ..experiments.kinds import get_kind

    return get_kind(run.kind)


def load_run(run_dir) -> Run:
    return Run(run_dir)


def fmt(v, digits: int = 3) -> str:
    """A number for a table: 3 significant digits, '–' for missing."""
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    try:
        f = float(v)
    except (TypeError, ValueError):
        return str(v)
    if not math.isfinite(f):
        return "–"
    if f == 0:
        return "0"
    if abs(f) >= 1000 or abs(f) < 1e-3:
        return f"{f:.{digits}g}"
    return f"{f:.{max(0, digits - 1 - int(math.floor(math.log10(abs(f)))))}f}"


def fmt_p(p) -> str:
    """A p-value the way papers print it."""
    if p is None:
        return "–"
    try:
        p = float(p)
    except (TypeError, ValueError):
        return "–"
    if not math.isfinite(p):
        return "–"
    if p < 0.001:
        return "< 0.001"
    return f"{p:.3f}"


def stars(p) -> str:
    try:
        p = float(p)
    except (TypeError, ValueError):
        return ""
    if not math.isfinite(p):
        return ""
    return "***" if p < 0.001 else "**" if p < 0.01 else "*" if p < 0.05 else "n.s."
