"""The run engine: executes any plan on any rig, and owns what every run must get right.

- vent on every way out (the Rig context manager), success, error, Ctrl-C or a lost device;
- a run directory exactly as INTERFACES.md: run.yaml (provenance, status, finished conditions),
  log.csv (every tracker sample), points.csv (one row per steady-state point), summary.json;
- data flushed as it is measured (at most ~1 s lost in a crash), resume from the first
  unfinished condition, progress on a terminal and silence otherwise.
Plans (softcli.experiments.kinds, dispatched by softcli.experiments.plans) never touch a device or
a file directly: they get a Context (experiments.runtypes). The engine returns a finished run
directory and then calls its subscribers with the result (as bluesky's RunEngine.subscribe):
the report is one such subscriber, added by `run_experiment(report=True)`, never called from
inside the run.
"""
from __future__ import annotations

import datetime as _dt
import json
import subprocess
import sys
from pathlib import Path
from typing import Callable, Iterable

import yaml

from .. import __version__
from ..errors import HardwareError, InputError
from ..rig.base import TruthSource
from ..rig.registry import make_rig
from ..serialize import plain, write_atomic
from . import plans
from .runtypes import Condition, Context, CsvLog, Progress

__all__ = ["run_experiment", "report_subscriber", "git_commit", "Condition", "Context", "CsvLog", "Progress"]

Subscriber = Callable[[dict], None]  # called with the result of a finished run


def git_commit() -> str | None:
    try:
        root = Path(__file__).resolve().parents[2]
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def report_subscriber(result: dict) -> None:
    """Build figures/ and report.md of the finished run (softcli.report)."""
    from ..report import build_report

    build_report(result["run_dir"])


def run_experiment(exp, exp_path: str | None, robot_cfg_path=None, rig_kind: str = "sim", out: str = "results",
                   seed: int | None = None, resume: str | None = None, progress: bool = True,
                   realtime: bool = False, rig_config=None, report: bool = True,
                   subscribers: Iterable[Subscriber] = ()) -> dict:
    """Execute an experiment; returns {"run_dir", "status", "summary"} (INTERFACES.md), plus
    "exit_code" when the run did not complete. Each subscriber is then called with that result;
    report=True subscribes the report (figures and report.md)."""
    from ..config import load_robot_config
    from ..model import RobotModel

    robot_cfg = load_robot_config(robot_cfg_path)
    model = RobotModel(robot_cfg)
    plan = plans.build(exp, model)  # refused before anything moves or any directory is made
    run_dir, meta, done = _open_run_dir(exp, out, resume)
    seed = meta.get("seed", seed) if resume else seed
    seed = exp.seed if seed is None else seed
    rig = make_rig(rig_kind, exp.rig, seed, realtime, rig_config)
    _record_provenance(meta, exp, exp_path, robot_cfg, rig_kind, rig, seed, done, resumed=bool(resume))
    write_atomic(run_dir / "run.yaml", yaml.safe_dump(plain(meta), sort_keys=False))
    status, reason, pts_rows = _execute_conditions(plan, done, meta, run_dir, rig, model, exp, progress)
    summary = _write_summary(exp, run_dir, rig, status, reason, pts_rows)
    result = _result(run_dir, status, reason, summary)
    for callback in [*subscribers, *([report_subscriber] if report else [])]:
        callback(result)
    return result


def _open_run_dir(exp, out, resume) -> tuple[Path, dict, set]:
    """The run directory: the one being resumed (its run.yaml and finished conditions), or a new one."""
    if resume:
        run_dir = Path(resume)
        meta = yaml.safe_load((run_dir / "run.yaml").read_text())
        if meta.get("experiment", {}).get("name") != exp.name:
            raise InputError(f"--resume {resume}: that run is of experiment {meta.get('experiment', {}).get('name')!r}, "
                             f"not {exp.name!r}")
        return run_dir, meta, set(meta.get("finished_conditions", []))
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    run_dir = Path(out) / f"{stamp}-{exp.name}"
    k = 1
    while run_dir.exists():
        k += 1
        run_dir = Path(out) / f"{stamp}-{exp.name}-{k}"
    run_dir.mkdir(parents=True)
    return run_dir, {}, set()


def _record_provenance(meta, exp, exp_path, robot_cfg, rig_kind, rig, seed, done, resumed) -> None:
    now = _dt.datetime.now().isoformat(timespec="seconds")
    meta.update({
        "softcli_version": __version__, "git_commit": git_commit(), "experiment_file": exp_path,
        "experiment": plain(exp.model_dump()), "robot": plain(robot_cfg.to_dict()),
        "rig": {"kind": rig_kind, **plain(getattr(getattr(rig, "cfg", None), "model_dump", dict)())},
        "seed": seed, "start_time": meta.get("start_time") or now,
        "end_time": None, "status": "running", "finished_conditions": sorted(done),
        "command": " ".join(sys.argv),
    })
    if resumed:
        meta.setdefault("resumed", []).append(now)


def _execute_conditions(plan: list[Condition], done: set, meta: dict, run_dir: Path, rig, model, exp,
                        progress: bool) -> tuple[str, str | None, int]:
    """Run the unfinished conditions inside the rig (vented on every way out); run.yaml records
    each finished one. Returns (status, reason, points.csv rows written now)."""
    todo = [c for c in plan if c.id not in done]
    bar = Progress(progress, len(todo), sum(c.points for c in todo))
    log, pts = CsvLog(run_dir / "log.csv"), CsvLog(run_dir / "points.csv")
    ctx = Context(rig, model, exp, log, pts, bar, truth=isinstance(rig, TruthSource))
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
    return status, reason, pts.rows


def _write_summary(exp, run_dir: Path, rig, status: str, reason: str | None, pts_rows: int) -> dict:
    """summary.json: the kind's metrics from the recorded CSVs, the status, and what the rig lost."""
    has_points = pts_rows or (run_dir / "points.csv").stat().st_size
    summary = plain(plans.summarize(exp, run_dir) if has_points else {})
    summary["status"] = status
    if reason:
        summary["reason"] = reason
    if not isinstance(rig, TruthSource):  # a simulation delivers every frame; a real tracker may not
        summary["tracker_frames_skipped"] = rig.frames_skipped
    write_atomic(run_dir / "summary.json", json.dumps(summary, indent=2))
    return summary


def _result(run_dir: Path, status: str, reason: str | None, summary: dict) -> dict:
    result = {"run_dir": str(run_dir), "status": status, "summary": summary}
    if status != "complete" and reason and reason.startswith("hardware"):
        result["exit_code"] = 4
    elif status != "complete":
        result["exit_code"] = 130
    return result
