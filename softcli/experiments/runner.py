"""The run engine: executes any plan on any rig, and owns what every run must get right.

- vent on every way out (the Rig context manager), success, error, Ctrl-C or a lost device;
- a run directory exactly as INTERFACES.md: run.yaml (provenance, status, finished conditions),
  log.csv (every tracker sample), points.csv (one row per steady-state point), summary.json;
- data flushed as it is measured (at most ~1 s lost in a crash), resume from the first
  unfinished condition, progress on a terminal and silence otherwise.
Plans (softcli.experiments.plans) never touch a device or a file directly: they get a Context.
"""
from __future__ import annotations

import csv
import datetime as _dt
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from .. import __version__
from ..errors import HardwareError, InputError
from ..serialize import plain

FLUSH_S = 1.0


class CsvLog:
    """Append-only CSV whose header is fixed by its first row; flushed at least every second."""

    def __init__(self, path: Path):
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
        self._w.writerow([_fmt(row.get(k, "")) for k in self.header])
        self.rows += 1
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


def _fmt(v):
    if isinstance(v, (float, np.floating)):
        return "" if not np.isfinite(v) else f"{float(v):.9g}"
    if isinstance(v, (np.integer,)):
        return int(v)
    return v


def write_atomic(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def git_commit() -> str | None:
    try:
        root = Path(__file__).resolve().parents[2]
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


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


class Context:
    """What a plan may use: the rig, the model, the two logs, the clock of the condition."""

    def __init__(self, rig, model, exp, log: CsvLog, points: CsvLog, progress: Progress, truth: bool):
        self.rig, self.model, self.exp = rig, model, exp
        self.log, self.points, self.progress = log, points, progress
        self.truth = truth
        self.G = model.n_groups

    def log_sample(self, s, condition: str, point: int, p_cmd, ref=None, K=None, force=None, extra=None):
        """One log.csv row in the measurement columns of INTERFACES.md (plus what is known)."""
        row = {"t": s.t, "condition": condition, "point": point}
        for i, p in enumerate(np.asarray(p_cmd, float)):
            row[f"p{i + 1}_cmd"] = p
        pm = s.pressures_bar if s.pressures_bar is not None else np.full(self.G, np.nan)
        for i, p in enumerate(pm):
            row[f"p{i + 1}"] = p
        row.update(x=s.position[0], y=s.position[1], z=s.position[2], qw=s.quaternion[0], qx=s.quaternion[1],
                   qy=s.quaternion[2], qz=s.quaternion[3], valid=int(bool(s.valid)), frame=s.frame)
        f = np.zeros(3) if force is None else force
        row.update(fx=f[0], fy=f[1], fz=f[2])
        r = np.full(3, np.nan) if ref is None else ref
        row.update(x_ref=r[0], y_ref=r[1], z_ref=r[2])
        k = np.full(3, np.nan) if K is None else np.diag(K)
        row.update(kx=k[0], ky=k[1], kz=k[2])
        if self.truth and hasattr(self.rig, "truth"):
            row.update(self.rig.truth())
        if extra:
            row.update(extra)
        self.log.write(row)


def make_rig(kind: str, exp, seed: int | None, realtime: bool = False, rig_config=None):
    """The rig an experiment runs on: the simulated one (default) or the serial one."""
    if kind == "sim":
        from ..config import RigSimConfig, load_rig_sim_config, model_from_dict
        from ..rig.sim import SimRig

        base = load_rig_sim_config(rig_config).to_dict()
        for key, val in (exp.rig or {}).items():
            if isinstance(val, dict) and isinstance(base.get(key), dict) and key != "effects":
                base[key].update(val)
            else:
                base[key] = val
        cfg = model_from_dict(RigSimConfig, base, "rig-sim (with the experiment's rig: overrides)")
        # the simulated rig's true robot is its own (rig-sim `robot:`, default configs/robot.yaml),
        # never the model under test: otherwise a model would always agree with its "measurement"
        return SimRig(cfg, seed=exp.seed if seed is None else seed, realtime=realtime)
    if kind == "serial":
        from ..rig.serial_rig import SerialRig

        return SerialRig.from_config(rig_config)
    raise InputError(f"--rig {kind!r}: allowed sim, serial")


def run_experiment(exp, exp_path: str | None, robot_cfg_path=None, rig_kind: str = "sim", out: str = "results",
                   seed: int | None = None, resume: str | None = None, progress: bool = True,
                   realtime: bool = False, rig_config=None, report: bool = True) -> dict:
    """Execute an experiment; returns {"run_dir", "status", "summary"} (INTERFACES.md)."""
    from ..config import load_robot_config
    from ..model import RobotModel
    from . import plans

    robot_cfg = load_robot_config(robot_cfg_path)
    model = RobotModel(robot_cfg)
    plan = plans.build(exp, model)
    if resume:
        run_dir = Path(resume)
        meta = yaml.safe_load((run_dir / "run.yaml").read_text())
        if meta.get("experiment", {}).get("name") != exp.name:
            raise InputError(f"--resume {resume}: that run is of experiment {meta.get('experiment', {}).get('name')!r}, "
                             f"not {exp.name!r}")
        done = set(meta.get("finished_conditions", []))
        seed = meta.get("seed", seed)
    else:
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        run_dir = Path(out) / f"{stamp}-{exp.name}"
        k = 1
        while run_dir.exists():
            k += 1
            run_dir = Path(out) / f"{stamp}-{exp.name}-{k}"
        run_dir.mkdir(parents=True)
        done = set()
        meta = {}
    seed = exp.seed if seed is None else seed
    rig = make_rig(rig_kind, exp, seed, realtime, rig_config)
    meta.update({
        "softcli_version": __version__, "git_commit": git_commit(), "experiment_file": exp_path,
        "experiment": plain(exp.model_dump()), "robot": plain(robot_cfg.to_dict()),
        "rig": {"kind": rig_kind, **plain(getattr(getattr(rig, "cfg", None), "model_dump", dict)())},
        "seed": seed, "start_time": meta.get("start_time") or _dt.datetime.now().isoformat(timespec="seconds"),
        "end_time": None, "status": "running", "finished_conditions": sorted(done),
        "command": " ".join(sys.argv),
    })
    if resume:
        meta.setdefault("resumed", []).append(_dt.datetime.now().isoformat(timespec="seconds"))
    write_atomic(run_dir / "run.yaml", yaml.safe_dump(plain(meta), sort_keys=False))
    todo = [c for c in plan if c.id not in done]
    bar = Progress(progress, len(todo), sum(c.points for c in todo))
    log, pts = CsvLog(run_dir / "log.csv"), CsvLog(run_dir / "points.csv")
    ctx = Context(rig, model, exp, log, pts, bar, truth=rig_kind == "sim")
    status, reason = "complete", None
    try:
        with rig:
            for cond in todo:
                bar.condition(cond.label)
                plans.execute(cond, ctx)
                log.flush()
                pts.flush()
                done.add(cond.id)
                meta["finished_conditions"] = [c.id for c in plan if c.id in done]
                write_atomic(run_dir / "run.yaml", yaml.safe_dump(plain(meta), sort_keys=False))
                bar.done_condition()
    except KeyboardInterrupt:
        status, reason = "interrupted", "interrupted by the user (Ctrl-C)"
    except HardwareError as e:
        status, reason = "interrupted", f"hardware fault: {e}"
    finally:
        bar.stop()
        log.close()
        pts.close()
        meta["status"] = status
        meta["reason"] = reason
        meta["end_time"] = _dt.datetime.now().isoformat(timespec="seconds")
        write_atomic(run_dir / "run.yaml", yaml.safe_dump(plain(meta), sort_keys=False))
    summary = plans.summarize(exp, run_dir) if pts.rows or (run_dir / "points.csv").stat().st_size else {}
    summary = plain(summary)
    summary["status"] = status
    if reason:
        summary["reason"] = reason
    if rig_kind != "sim":  # every received sample is in log.csv; these the tracker made unseen
        summary["tracker_frames_skipped"] = rig.frames_skipped
    write_atomic(run_dir / "summary.json", json.dumps(summary, indent=2))
    if report:
        try:
            from ..report import build_report

            build_report(run_dir)
        except ImportError:
            pass
    result = {"run_dir": str(run_dir), "status": status, "summary": summary}
    if status != "complete" and reason and reason.startswith("hardware"):
        result["exit_code"] = 4
    elif status != "complete":
        result["exit_code"] = 130
    return result
