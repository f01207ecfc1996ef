"""The run engine: executes any plan on any rig, and owns what every run must get right.

- vent on every way out (the Rig context manager), success, error, Ctrl-C or a lost device;
- a run directory exactly as docs/interfaces.md: run.yaml (provenance, status, finished conditions),
  log.csv (every tracker sample), points.csv (one row per steady-state point), summary.json;
- data flushed as it is measured (at most ~1 s lost in a crash), resume from the first
  unfinished condition, progress on a terminal and silence otherwise;
- integrity (experiments.integrity): one process per run (run.lock), a resume only of the same
  experiment on the same configs (fingerprint), torn CSV tails trimmed, an unfinished condition's
  rows set aside so each condition has exactly its points, SIGTERM/SIGHUP ended as Ctrl-C, a full
  disk ended cleanly, and run.yaml never `complete` before summary.json is written;
- every way out records its end: the first signal stops the run, later ones (a double Ctrl-C) are
  noted and ignored until it has vented and written run.yaml; a signal in the summary leaves the
  run `interrupted` (a resume writes the summary), one in the report leaves it `complete`;
- the devices by identity: after the rig opens run.yaml records `devices:` (rig.device_identity()),
  a resume on other devices is refused, a changed port is not (the fingerprint holds no port);
- nothing compiles while pressurised: the loop's solves are done once before the rig opens
  (preflight.warm_up); a rig that cannot be opened leaves no new run directory;
- the rig's io counters (rig.io_stats()) in run.yaml and summary.json as `io`;
- run.log in the run directory: every record of the `softcli` loggers (debug included, whatever
  -v/-q say on the console) from the run's start to its end, the report stage included, with the
  traceback of an error; kept on every way out;
- run.yaml's provenance: start/end times in ISO 8601 with the UTC offset, host, operator
  (--operator, else $SOFTCLI_OPERATOR, else the login user), Python and the dependencies' versions;
- a warning on stderr before a run for each path most of whose waypoints the robot cannot reach;
- `live=True`: softcli.live.LiveView(run_dir) started before the rig opens (its URL on stderr), fed
  every log.csv row as it is written, closed on every way out.
Plans (softcli.experiments.kinds, dispatched by softcli.experiments.plans) never touch a device or
a file directly: they get a Context (experiments.runtypes). The engine returns a finished run
directory and then calls its subscribers with the result (as bluesky's RunEngine.subscribe):
the report is one such subscriber, added by `run_experiment(report=True)`, never called from
inside the run. The engine never imports the report: softcli.report subscribes its builder to the
engine's report hooks (experiments.hooks) when it is imported, and `report=True` calls those.
"""
from __future__ import annotations

import datetime as _dt
import json
import logging
import shutil
import subprocess
import sys
import threading
from pathlib import Path
from typing import Iterable

import yaml

from .. import defaults
from ..version import __version__
from ..defaults import file_record
from ..errors import ControllerDiverged, HardwareError, InfeasibleError, InputError
from ..rig.base import DeviceIdentity, IoCounters, TruthSource
from ..rig.registry import make_rig
from ..serialize import plain, write_atomic
from . import plans, preflight
from .hooks import Subscriber, report_hooks, subscribe_report
from .integrity import (DeclaredLog, RunLock, RunSignals, SignalInterrupt, check_devices, check_same_experiment, comparable,
                        fingerprint, is_disk_full, log_clock_end, plain_message, repair_torn_tail, set_aside_unfinished, SpaceReserve)
from .runtypes import Condition, Context, CsvLog, Progress, status

__all__ = ["run_experiment", "report_subscriber", "subscribe_report", "Subscriber", "git_commit", "Condition", "Context", "CsvLog", "Progress",
           "now_iso", "run_metadata", "operator_name", "RUN_LOG", "DEPENDENCIES"]

log = logging.getLogger(__name__)
RUN_LOG = "run.log"
FILE_ONLY = "softcli_file_only"  # a record attribute: run.log only, never the console (tracebacks)
# the distributions whose versions run.yaml records (`versions:`), as pip names them
DEPENDENCIES = ("numpy", "scipy", "numba", "pandas", "pyserial", "matplotlib", "softcli")

FRAME_GAP_S = 0.025  # a resumed part's clock starts one tracker frame (40 Hz) after the last sample


def git_commit() -> str | None:
    try:
        root = Path(__file__).resolve().parents[2]
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or None if out.returncode == 0 else None
    except (OSError, subprocess.SubprocessError):
        return None


def now_iso() -> str:
    """Now, local time with its UTC offset, ISO 8601 to the second (2026-12-17T16:05:00+01:00)."""
    return _dt.datetime.now().astimezone().isoformat(timespec="seconds")


def operator_name(operator: str | None = None) -> str | None:
    """Who runs it: --operator, else $SOFTCLI_OPERATOR, else the login user (None if unknown)."""
    import getpass
    import os

    for name in (operator, os.environ.get("SOFTCLI_OPERATOR")):
        if name is not None and str(name).strip():
            return str(name).strip()
    try:
        return getpass.getuser()
    except Exception:  # noqa: BLE001 - no login name (a container without a passwd entry)
        return None


_MODULE_OF = {"pyserial": "serial"}  # a distribution whose module has another name


def _versions() -> dict:
    """Each dependency's version: the imported module's own __version__ (free: most are imported
    by then), else the installed distribution's metadata (a scan of sys.path, ~10 ms each)."""
    from importlib import metadata

    out = {}
    for dist in DEPENDENCIES:
        mod = sys.modules.get(_MODULE_OF.get(dist, dist))
        version = getattr(mod, "__version__", None) if mod is not None else None
        if not isinstance(version, str):
            try:
                version = metadata.version(dist)
            except metadata.PackageNotFoundError:
                version = None
        out[dist] = version
    if out.get("softcli") is None:
        out["softcli"] = __version__
    return out


def run_metadata(operator: str | None = None) -> dict:
    """run.yaml's who, where and with what: host, operator, Python and the dependencies' versions."""
    import platform
    import socket

    return {"host": socket.gethostname(), "operator": operator_name(operator),
            "python": platform.python_version(), "versions": _versions()}


_RUN_THREADS: dict[int, int] = {}  # open run.log handler -> the thread driving that run
_SAVED_LEVEL: list = [None]  # the `softcli` logger's level before the first run.log opened
class _StderrNow(logging.StreamHandler):
    """A StreamHandler on whatever sys.stderr is when it writes (a test's capture, rich's proxy)."""

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, _value):
        pass


_LIBRARY_CONSOLE = _StderrNow()  # warnings on stderr while a library run logs (no CLI console)
_LIBRARY_CONSOLE.addFilter(lambda r: not getattr(r, FILE_ONLY, False))


class _RunLogFile:
    """run.log of one run: a handler on the `softcli` logger from the run's start to its end, every
    record at debug level (the console's -v/-q do not filter it), each line flushed as written."""

    def __init__(self, run_dir: Path):
        self.path = Path(run_dir) / RUN_LOG
        self.handler = None

    def __enter__(self):
        try:
            handler = _QuietFileHandler(self.path, mode="a", encoding="utf-8")
        except OSError as e:  # a run log that cannot be opened must not cost the run
            print(f"softcli: could not open {self.path}: {e.strerror or e}", file=sys.stderr, flush=True)
            return self
        handler.setLevel(logging.DEBUG)
        handler.setFormatter(_RunLogFormatter())
        me = threading.get_ident()
        # two runs at once in one process (a threaded dask worker): a run's own thread writes only to
        # its own run.log; a helper thread's records (a keep-alive's warning) go to every open one
        handler.addFilter(lambda r: r.thread == me or r.thread not in _RUN_THREADS.values())
        root = logging.getLogger("softcli")
        if not _RUN_THREADS:  # the first open run.log: the logger's level, restored when the last closes
            _SAVED_LEVEL[0] = root.level
            if not root.handlers and not logging.getLogger().handlers:
                # used as a library (no CLI console): warnings still reach stderr, as logging's last
                # resort would have said them had run.log not been the one handler
                _LIBRARY_CONSOLE.setLevel(logging.WARNING)
                root.addHandler(_LIBRARY_CONSOLE)
        _RUN_THREADS[id(handler)] = me
        if root.getEffectiveLevel() > logging.DEBUG:
            root.setLevel(logging.DEBUG)  # the console handler's own level keeps the console as asked
        root.addHandler(handler)
        self.handler = handler
        return self

    def __exit__(self, *exc):
        if self.handler is not None:
            root = logging.getLogger("softcli")
            root.removeHandler(self.handler)
            _RUN_THREADS.pop(id(self.handler), None)
            if not _RUN_THREADS:
                root.removeHandler(_LIBRARY_CONSOLE)
                if _SAVED_LEVEL[0] is not None:
                    root.setLevel(_SAVED_LEVEL[0])
                    _SAVED_LEVEL[0] = None
            try:
                self.handler.close()
            except OSError:
                pass
            self.handler = None
        return False


class _QuietFileHandler(logging.FileHandler):
    """A FileHandler that loses a line, never the run, when the disk is full (no "Logging error"
    traceback on stderr)."""

    def handleError(self, record):  # noqa: N802 - logging's name
        pass


class _RunLogFormatter(logging.Formatter):
    def formatTime(self, record, datefmt=None):  # noqa: N802 - logging's name
        t = _dt.datetime.fromtimestamp(record.created).astimezone()
        return t.isoformat(timespec="milliseconds")

    def format(self, record):
        text = f"{self.formatTime(record)} {record.levelname:<7} {record.name}: {record.getMessage()}"
        if record.exc_info:
            text += "\n" + self.formatException(record.exc_info)
        return text




def report_subscriber(result: dict) -> None:
    """The finished run's report (figures/ and report.md): every hook subscribed to it in
    experiments.hooks, in order (softcli.report subscribes its builder when it is imported; the engine
    never imports the report); not on a full disk. With no hook subscribed: one warning, the run kept
    as it is (`softcli report RUN_DIR` builds its report later)."""
    if str(result.get("reason") or "").startswith("disk full"):
        return
    hooks = report_hooks()
    if not hooks:
        log.warning("no report is subscribed to finished runs (import softcli.report, which subscribes on import): "
                    "%s has no report.md; `softcli report %s` builds it", result["run_dir"], result["run_dir"])
        return
    for hook in hooks:
        hook(result)


def run_experiment(exp, exp_path: str | None, robot_cfg_path=None, rig_kind: str = "sim", out: str = "results",
                   seed: int | None = None, resume: str | None = None, progress: bool = True,
                   realtime: bool = False, rig_config=None, report: bool = True,
                   subscribers: Iterable[Subscriber] = (), allow_unreachable: bool = False,
                   record: dict | None = None, live: bool = False, operator: str | None = None) -> dict:
    """Execute an experiment; returns {"run_dir", "status", "summary"} (docs/interfaces.md), plus
    "exit_code" when the run did not complete. Each subscriber is then called with that result;
    report=True then runs the report hooks (figures and report.md; softcli.report subscribes them when
    imported, the CLI imports it; with none subscribed the run is kept and a warning says so). `record`: more of run.yaml, written
    from the start (the CLI's `overrides` and `tags`; a resume's tags join those already there).
    live: serve softcli.live.LiveView of the run (imported only then). operator: run.yaml's
    `operator` (None: $SOFTCLI_OPERATOR, else the login user).

    robot_cfg_path / rig_config None: ./configs/robot.yaml and ./configs/rig-<rig>.yaml of the
    working directory, else the packaged ones (softcli.defaults). On the simulated rig the true
    robot is this robot unless the rig config names its own. Refused before any run directory is
    made: a robot without pressure groups, a rig whose groups differ from the robot's, and (unless
    allow_unreachable) an experiment whose waypoints are all out of the robot's reach (exit 3); a
    path most of whose waypoints are out of reach is a warning, and the run goes on."""
    from ..config import load_robot_config
    from ..model import RobotModel

    robot_cfg_path = defaults.robot_config(robot_cfg_path)  # ./configs/robot.yaml first, then the packaged one
    robot_cfg = load_robot_config(robot_cfg_path)
    model = RobotModel(robot_cfg)
    preflight.check_actuated(model, robot_cfg_path)
    plan = plans.build(exp, model)  # refused before anything moves or any directory is made
    if seed is not None and not 0 <= seed < 2**32:
        raise InputError(f"--seed = {seed}: allowed 0 to {2**32 - 1}")
    meta = _read_run(resume, exp) if resume else {}
    seed = meta.get("seed", seed) if resume else seed
    seed = exp.seed if seed is None else seed
    rig_config = defaults.rig_config(rig_kind, rig_config)
    rig = make_rig(rig_kind, exp.rig, seed, realtime, rig_config, robot_cfg=robot_cfg)
    preflight.check_rig_groups(rig, model, robot_cfg_path)
    plans.kind_of(exp.kind).check_rig(rig)  # a capability the kind needs (ScriptedLoads, ...), before anything moves
    said = []  # the warnings said before the run directory exists, for run.log too
    if not (allow_unreachable or getattr(exp, "allow_unreachable", False)):
        said = _check_reach(exp, model)
    as_run = _as_run(exp, robot_cfg, rig_kind, rig)
    files = _files_used(exp_path, robot_cfg_path, rig_config, rig)
    if resume:
        check_same_experiment(meta, as_run, resume)
    preflight.warm_up(model, exp)  # the kernels compiled and the loop's first solves done before the rig opens
    _preload_summary_modules()
    run_dir = Path(resume) if resume else _new_run_dir(out, exp.name)
    with _RunLogFile(run_dir):
        log.debug("experiment %s (kind %s), robot %s, rig %s %s, seed %s, %d conditions (%d points) to do",
                  exp_path or "(in memory)", exp.kind, robot_cfg_path or "built-in", rig_kind, rig_config or "",
                  seed, len(plan) - len(set(meta.get("finished_conditions") or [])), sum(c.points for c in plan))
        for text in said:
            log.warning(text, extra={FILE_ONLY: True})
        try:
            result = _run_in(run_dir, exp, exp_path, plan, meta, as_run, seed, files, record, rig, model, progress,
                             resume, live, operator, report, subscribers)
        except BaseException as e:
            log.debug("run %s left with %s: %s", run_dir, type(e).__name__, e, exc_info=True,
                      extra={FILE_ONLY: True})
            raise
        if result.get("reason"):  # the CLI says why a run stopped, once (the console does not repeat it)
            log.info("run %s: %s (%s)", run_dir.name, result["status"], result["reason"], extra={FILE_ONLY: True})
        else:
            log.info("run %s: %s", run_dir.name, result["status"])
    return result


def _run_in(run_dir: Path, exp, exp_path, plan, meta, as_run, seed, files, record, rig, model, progress, resume,
            live, operator, report, subscribers) -> dict:
    """The run in its directory (run.log open): lock, record, conditions, summary, subscribers."""
    lock, reserve = RunLock(run_dir), SpaceReserve(run_dir)
    signals = RunSignals()  # one signal stops the run; more are ignored until its end is recorded
    view = None
    with signals:
        try:
            lock.acquire()
            reserve.hold()
            done, clock = _prepare_resume(run_dir, meta) if resume else (set(), None)
            _record_provenance(meta, exp_path, as_run, seed, done, resumed=bool(resume), files=files, record=record,
                               operator=operator)
            write_atomic(run_dir / "run.yaml", yaml.safe_dump(plain(meta), sort_keys=False))
            if live:
                view = _start_live(run_dir)
        except BaseException:
            signals.stop_now()
            _close_live(view)
            lock.release()
            reserve.release()
            if not resume:  # a run that failed at start-up leaves no directory behind
                shutil.rmtree(run_dir, ignore_errors=True)
            raise
        phase = "conditions"
        # said once the rig is open (a refusal at start-up, or a rig that cannot be opened, stays the
        # one line on stderr)
        started = f"{'resuming' if resume else 'starting'} run {exp.name}: {run_dir}"
        try:
            outcome = _execute_conditions(plan, done, meta, run_dir, rig, model, exp, progress, clock, reserve,
                                          signals, on_row=_live_pusher(view), started=started)
            phase = "summary"
            log.debug("writing the summary")
            summary = _finish(exp, run_dir, rig, meta, outcome)
        except _RigNotOpened as e:  # nothing was measured: a new run leaves no directory (a resumed one stays)
            if not resume:
                lock.release()
                reserve.release()
                _close_live(view)
                view = None
                shutil.rmtree(run_dir, ignore_errors=True)
            raise e.error from None
        except BaseException as e:  # a signal or an error outside the conditions: the end is still recorded
            signals.stop_now()
            with signals.shield():
                outcome, summary = _record_end(run_dir, rig, meta, e, phase)
            if phase == "summary" and outcome["status"] != "complete":
                phase = "stopped in the summary"
        finally:
            with signals.shield():
                _close_live(view)
                reserve.release()
                lock.release()
    result = _result(run_dir, outcome, summary)
    if phase == "stopped in the summary":  # the user wants out (a resume writes the summary and the report)
        report = False
    for callback in [*subscribers, *([_report_with_status(progress)] if report else [])]:
        try:
            callback(result)
        except KeyboardInterrupt:
            log.info("report interrupted", extra={FILE_ONLY: True})
            print(f"softcli: report interrupted; the run is recorded ({result['status']}) in {run_dir}; build its "
                  f"report with `softcli report {run_dir}`", file=sys.stderr, flush=True)
            raise
    return result


def _report_with_status(progress: bool) -> Subscriber:
    """The report subscriber under a spinner (its 10-20 s are otherwise silent), timed in run.log."""

    def report(result: dict) -> None:
        import time

        t0 = time.perf_counter()
        log.debug("report: building figures/ and report.md")
        with status(progress, "report: figures and report.md"):
            report_subscriber(result)
        log.info("report: %s (%.1f s)", Path(result["run_dir"]) / "report.md", time.perf_counter() - t0)

    return report


def _check_reach(exp, model) -> list[str]:
    """Refuse a plan none of whose waypoints is reachable (exit 3); warn, on one line per path, of
    each path most of whose waypoints are out of reach (the run goes on). Returns the warnings."""
    said = []
    rows = preflight.reachability(exp, model)
    if rows and all(len(r["unreachable"]) == r["points"] for r in rows):
        preflight.refuse_all_unreachable(exp, model)  # its own words (exit 3)
    for r in rows:
        bad, n = len(r["unreachable"]), r["points"]
        if n and 2 * bad > n:
            miss = f", the nearest admissible tip up to {r['worst_mm']:.1f} mm away" if r.get("worst_mm") else ""
            said.append(f"path {r['path']}: {bad} of {n} waypoints are out of the robot's reach (it reaches "
                        f"{n - bad}, {100.0 * (n - bad) / n:.0f} %{miss}); the run goes on (`--dry-run` lists them)")
            log.warning("%s", said[-1])
    return said


def _start_live(run_dir: Path):
    """softcli.live.LiveView of the run, started; its URL on stderr. Imported only for --live."""
    try:
        from ..live import LiveView
    except ImportError as e:
        raise InputError(f"--live: the live view is not available ({type(e).__name__}: {e})") from None
    view = LiveView(run_dir)
    try:
        url = view.start()
    except Exception as e:
        _close_live(view)
        raise InputError(f"--live: the live view could not start ({type(e).__name__}: {e})") from None
    print(f"live view: {url}", file=sys.stderr, flush=True)
    log.info("live view: %s", url, extra={FILE_ONLY: True})
    return view


def _live_pusher(view):
    """CsvLog's on_row for the live view (None without one: nothing per row). A view that fails
    is said once and dropped; the run goes on."""
    if view is None:
        return None
    state = {"on": True}

    def push(row: dict) -> None:
        if state["on"]:
            try:
                view.push(row)
            except Exception as e:  # noqa: BLE001 - a live view must never cost the run
                state["on"] = False
                log.warning("live view: stopped updating (%s: %s); the run goes on", type(e).__name__, e)

    return push


def _close_live(view) -> None:
    if view is None:
        return
    try:
        view.close()
    except Exception as e:  # noqa: BLE001 - closing the view must never cost the run's record
        log.warning("live view: close failed (%s: %s)", type(e).__name__, e)


def _preload_summary_modules() -> None:
    """What the summary imports, imported before the rig opens: a Ctrl-C that lands inside an import
    leaves a module half initialised (pandas' C extensions then crash the report)."""
    import pandas  # noqa: F401


class _RigNotOpened(Exception):
    """The rig could not be opened: nothing was measured (carries the reason)."""

    def __init__(self, error: BaseException):
        super().__init__(str(error))
        self.error = error


def _record_end(run_dir: Path, rig, meta: dict, exc: BaseException, phase: str) -> tuple[dict, dict]:
    """The end of a run that left its normal path (a signal in the summary, an error outside the
    conditions): run.yaml `interrupted` with the reason, vented and end time; then the outcome
    and summary of a stopped run, or the error raised again."""
    when = (" while writing the summary (every condition is finished: --resume writes it)"
            if phase == "summary" else "")
    if isinstance(exc, SignalInterrupt):
        outcome = _stopped(f"terminated by {exc.name}{when}", exc.exit_code)
    elif isinstance(exc, KeyboardInterrupt):
        outcome = _stopped(f"interrupted by the user (Ctrl-C){when}", 130)
    else:
        outcome = None
    if meta.get("status") == "complete":  # stopped in the last write of a complete run: make sure it is on disk
        _write_record(run_dir, meta)
        if outcome is None:
            raise exc
        return {"status": "complete", "reason": None, "exit_code": 0}, _read_summary(run_dir)
    meta["status"] = "interrupted"
    meta["reason"] = outcome["reason"] if outcome else f"error{when}: {type(exc).__name__}: {exc}"
    if meta.get("vented") is None:
        meta["vented"] = rig.vented
    meta["end_time"] = now_iso()
    _write_record(run_dir, meta)
    summary = {"status": "interrupted", "reason": meta["reason"]}
    if phase == "summary":  # a summary.json half made (or marked complete) must not outlive this
        try:
            write_atomic(run_dir / "summary.json", json.dumps(summary, indent=2))
        except OSError as e:
            if not is_disk_full(e):
                raise
    if outcome is None:
        raise exc
    return outcome, summary


def _read_summary(run_dir: Path) -> dict:
    try:
        return json.loads((run_dir / "summary.json").read_text())
    except (OSError, ValueError):
        return {}


def _read_run(resume, exp) -> dict:
    """run.yaml of the run to resume, checked to be a run of this experiment."""
    run_dir = Path(resume)
    if not run_dir.is_dir():
        raise InputError(f"--resume {resume}: no such directory")
    if not (run_dir / "run.yaml").is_file():
        raise InputError(f"--resume {resume}: not a run directory (no run.yaml)")
    from ..config import read_yaml

    meta = read_yaml(run_dir / "run.yaml")
    if not isinstance(meta, dict):
        raise InputError(f"--resume {resume}: run.yaml is not a run record")
    if (meta.get("experiment") or {}).get("name") != exp.name:
        raise InputError(f"--resume {resume}: that run is of experiment {(meta.get('experiment') or {}).get('name')!r}, "
                         f"not {exp.name!r}")
    return meta


def _new_run_dir(out, name) -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: is a file, not a directory")
    run_dir = out / f"{stamp}-{name}"
    k = 1
    while True:
        try:
            run_dir.mkdir(parents=True)
            return run_dir
        except FileExistsError:  # another run of this name started in the same second: the next number
            k += 1
            run_dir = out / f"{stamp}-{name}-{k}"
        except OSError as e:
            raise InputError(f"--out {out}: cannot make the run directory there ({e.strerror or e})") from None


def _prepare_resume(run_dir: Path, meta: dict) -> set:
    """Make the directory safe to append to: torn tails trimmed, the unfinished conditions' rows
    set aside (kept in partial/). Returns the finished conditions and (t, frame) of the last sample."""
    done = set(meta.get("finished_conditions") or [])
    attempt = len(meta.get("resumed") or []) + 1
    repairs = [r for r in (repair_torn_tail(run_dir / n) for n in ("log.csv", "points.csv")) if r]
    moved = set_aside_unfinished(run_dir, done, attempt)
    if repairs:
        meta.setdefault("repairs", []).extend(repairs)
    if moved:
        meta.setdefault("set_aside", []).append({"attempt": attempt, "rows": moved})
    return done, log_clock_end(run_dir)


def _as_run(exp, robot_cfg, rig_kind, rig) -> dict:
    """The experiment, robot and rig exactly as run.yaml records them (and resume compares)."""
    return {"experiment": plain(exp.model_dump()), "robot": plain(robot_cfg.to_dict()),
            "rig": {"kind": rig_kind, **plain(rig.cfg.model_dump() if rig.cfg is not None else {})}}


def _files_used(exp_path, robot_path, rig_path, rig) -> dict:
    """Every file the run reads, as run.yaml's `files:` (absolute path and sha256 of each). Not
    part of the fingerprint: a resume compares contents, not where the files are."""
    files = {"experiment": file_record(exp_path), "robot": file_record(robot_path), "rig": file_record(rig_path)}
    if isinstance(rig, TruthSource):  # the simulated rig's true robot: its own file, or the run's robot
        own = getattr(rig.cfg, "robot", None)
        files["rig_true_robot"] = file_record(own) if own else files["robot"]
    return files


def _record_provenance(meta, exp_path, as_run, seed, done, resumed, files=None, record=None, operator=None) -> None:
    """run.yaml's record of what runs, by whom, where and with what. A resume keeps the first
    start's time, host, operator and versions, and appends its own to `resumed_by`."""
    now = now_iso()
    who = run_metadata(operator)
    meta.update({
        "softcli_version": __version__, "git_commit": git_commit(), "experiment_file": exp_path,
        **as_run, "fingerprint": fingerprint(*comparable(as_run).values()), "files": files or {},
        "seed": seed, "start_time": meta.get("start_time") or now,
        "end_time": None, "status": "running", "reason": None, "finished_conditions": sorted(done),
        "command": " ".join(sys.argv),
    })
    for key, value in who.items():
        meta.setdefault(key, value)  # a run recorded before these fields gets them from its resume
    if resumed:
        meta.setdefault("resumed", []).append(now)
        entry = {"time": now, **{k: who[k] for k in ("host", "operator")}}
        if who["versions"] != meta.get("versions") or who["python"] != meta.get("python"):
            entry.update(python=who["python"], versions=who["versions"])  # resumed with other software
        meta.setdefault("resumed_by", []).append(entry)
    for key, value in (record or {}).items():
        if key == "tags":  # a resume's tags join the run's own
            value = list(dict.fromkeys([*(meta.get("tags") or []), *(value or [])]))
        meta[key] = plain(value)


class _RigSession:
    """`with rig:` whose way out (the vent and close) cannot be cut short by a further signal."""

    def __init__(self, rig, signals: RunSignals | None):
        self.rig, self.signals = rig, signals
        self.opened = False

    def _shield(self):
        import contextlib

        return self.signals.shield() if self.signals is not None else contextlib.nullcontext()

    def __enter__(self):
        out = self.rig.__enter__()
        self.opened = True
        return out

    def __exit__(self, *exc):
        if exc[0] is not None and self.signals is not None:
            self.signals.stop_now()
        with self._shield():
            return self.rig.__exit__(*exc)


def _record_devices(rig, meta: dict, run_dir: Path) -> None:
    """The devices' identity (serial numbers, IDs) in run.yaml once the rig is open; a resume on other
    devices than the run's is refused here, before any pressure, whatever port they are on."""
    if not isinstance(rig, DeviceIdentity):
        return
    now = plain(rig.device_identity() or {})
    if not now:
        return
    check_devices(meta.get("devices"), now, run_dir)
    meta["devices"] = {**(meta.get("devices") or {}), **{k: v for k, v in now.items() if v is not None}}
    write_atomic(run_dir / "run.yaml", yaml.safe_dump(plain(meta), sort_keys=False))


def _io_stats(rig) -> dict | None:
    if not isinstance(rig, IoCounters):
        return None
    try:
        return plain(rig.io_stats())
    except Exception as e:  # noqa: BLE001 - counters must never cost the run's record
        return {"error": f"{type(e).__name__}: {e}"}


def _execute_conditions(plan: list[Condition], done: set, meta: dict, run_dir: Path, rig, model, exp,
                        progress: bool, clock: tuple[float, int] | None = None, reserve=None,
                        signals: RunSignals | None = None, on_row=None, started: str | None = None) -> dict:
    """Run the unfinished conditions inside the rig (vented on every way out); run.yaml records
    each finished one. Returns the outcome: status, reason, exit code, points.csv rows written now.
    Raises _RigNotOpened when the rig could not be opened (nothing measured)."""
    import contextlib

    todo = [c for c in plan if c.id not in done]
    # points.csv under the kind's declared columns (refused here, before the rig opens, when a resumed
    # file was recorded under another declaration); log.csv's are the engine's measurement columns
    pts = DeclaredLog(run_dir / "points.csv", plans.kind_of(exp.kind).columns_for(model.n_groups),
                      f"experiment kind {exp.kind!r}")
    samples = CsvLog(run_dir / "log.csv", on_row=on_row)
    bar = Progress(progress, len(todo), sum(c.points for c in todo))
    ctx = Context(rig, model, exp, samples, pts, bar, truth=isinstance(rig, TruthSource))
    if clock is not None:  # a resumed part continues the run's clock, one frame after its last sample
        ctx.t_offset, ctx.frame_offset = clock[0] + FRAME_GAP_S, clock[1] + 1
    outcome = {"status": "complete", "reason": None, "exit_code": 0}
    error = None
    session = _RigSession(rig, signals)
    try:
        with session:
            _record_devices(rig, meta, run_dir)
            if started:
                log.info("%s", started)
            log.debug("rig open%s", f", devices {meta['devices']}" if meta.get("devices") else "")
            for k, cond in enumerate(todo, 1):
                log.debug("condition %d/%d: %s (%d points)", k, len(todo), cond.label, cond.points)
                bar.condition(cond.label)
                plans.execute(cond, ctx)
                samples.flush()
                pts.flush()
                done.add(cond.id)
                meta["finished_conditions"] = [c.id for c in plan if c.id in done]
                write_atomic(run_dir / "run.yaml", yaml.safe_dump(plain(meta), sort_keys=False))
                bar.done_condition()
    except SignalInterrupt as e:
        outcome = _stopped(f"terminated by {e.name}", e.exit_code)
    except KeyboardInterrupt:
        outcome = _stopped("interrupted by the user (Ctrl-C)", 130)
    except HardwareError as e:
        if not session.opened:
            error = e
            raise _RigNotOpened(e) from None
        outcome = _stopped(f"hardware fault: {e}", 4)
    except ControllerDiverged as e:
        outcome = _stopped(f"controller diverged: {e}", ControllerDiverged.exit_code)
    except InfeasibleError as e:
        outcome = _stopped(f"infeasible: {e}", 3)
    except OSError as e:
        if not session.opened and not is_disk_full(e):
            error = e
            raise _RigNotOpened(e) from None
        if not is_disk_full(e):
            error = e
            raise
        outcome = _stopped(f"disk full: {e.strerror or e} (data up to the last flush is kept)", 4)
        if reserve is not None:
            reserve.release()  # room for run.yaml and summary.json
    except BaseException as e:  # anything else: still vented (the rig's exit), recorded, then raised
        error = e
        raise
    finally:
        if signals is not None and (error is not None or outcome["status"] != "complete"):
            signals.stop_now()
        with (signals.shield() if signals is not None else contextlib.nullcontext()):
            bar.stop()
            _close_quietly(samples, pts)
            meta["vented"] = rig.vented
            meta["end_time"] = now_iso()
            log.debug("rig closed (vented: %s); %d conditions finished", meta["vented"], len(done))
            io = _io_stats(rig)
            if io is not None:
                meta["io"] = io
            if outcome["status"] != "complete" or error is not None:
                meta["status"] = "interrupted"
                meta["reason"] = outcome["reason"] or f"error: {error}"
                _write_record(run_dir, meta)
    outcome["points_rows"] = pts.rows
    return outcome


def _stopped(reason: str, code: int) -> dict:
    return {"status": "interrupted", "reason": plain_message(reason), "exit_code": code}


def _close_quietly(*logs) -> None:
    """Close the logs; on a full disk the last buffered rows are lost, never the file."""
    for log in logs:
        try:
            log.close()
        except OSError as e:
            if not is_disk_full(e):
                raise


def _write_record(run_dir: Path, meta: dict) -> bool:
    """run.yaml, atomically; False (and a line on stderr) when the disk cannot take it."""
    try:
        write_atomic(run_dir / "run.yaml", yaml.safe_dump(plain(meta), sort_keys=False))
        return True
    except OSError as e:
        if not is_disk_full(e):
            raise
        print(f"softcli: could not update {run_dir / 'run.yaml'}: {e.strerror or e}", file=sys.stderr, flush=True)
        return False


def _finish(exp, run_dir: Path, rig, meta: dict, outcome: dict) -> dict:
    """summary.json first, then run.yaml's status: a run is never `complete` without a summary."""
    has_points = outcome["points_rows"] or ((run_dir / "points.csv").is_file() and (run_dir / "points.csv").stat().st_size)
    try:
        summary = plain(plans.summarize(exp, run_dir) if has_points else {})
    except OSError as e:
        if not is_disk_full(e):
            raise
        summary = {}
    if summary and getattr(exp, "reference_data", None):
        summary["reference"] = _reference(exp, summary, meta)
    summary["status"] = outcome["status"]
    if outcome["reason"]:
        summary["reason"] = outcome["reason"]
    if not isinstance(rig, TruthSource):  # a simulation delivers every frame; a real tracker may not
        summary["tracker_frames_skipped"] = rig.frames_skipped
    if meta.get("io") is not None:  # the serial links' counters (frames, retries, timeouts), as run.yaml's io
        summary["io"] = meta["io"]
    try:
        write_atomic(run_dir / "summary.json", json.dumps(summary, indent=2))
    except OSError as e:
        if not is_disk_full(e):
            raise
        print(f"softcli: could not write {run_dir / 'summary.json'}: {e.strerror or e}", file=sys.stderr, flush=True)
        return summary
    if outcome["status"] == "complete":
        meta["status"], meta["reason"] = "complete", None
        if not _write_record(run_dir, meta):
            outcome.update(_stopped("disk full: run.yaml could not be marked complete", 4))
            summary["status"], summary["reason"] = outcome["status"], outcome["reason"]
    return summary


def _reference(exp, summary: dict, meta: dict) -> dict:
    """The reference numbers (e.g. the thesis's) beside the run's, with ratios; never fails the run."""
    ref = Path(exp.reference_data)
    if not ref.is_absolute() and not ref.is_file():  # relative to the experiment file, or to the project
        here = Path(meta.get("experiment_file") or ".").resolve().parent
        for base in (here, *here.parents, Path(__file__).resolve().parents[2]):
            if (base / ref).is_file():
                ref = base / ref
                break
    try:
        from ..analysis.evidence_schema import load_evidence
        from ..analysis.reference import reference_rows
        from ..config import read_yaml

        rows = reference_rows(plain(exp.model_dump()), summary, load_evidence(ref), model_config=meta.get("robot"),
                              e_law=(read_yaml(ref) or {}).get("e_law_fit"))
        return {"file": str(exp.reference_data), "rows": plain(rows)}
    except Exception as e:  # noqa: BLE001 - a reference that cannot be read is said, the run is kept
        return {"file": str(exp.reference_data), "error": f"{type(e).__name__}: {e}"}


def _result(run_dir: Path, outcome: dict, summary: dict) -> dict:
    result = {"run_dir": str(run_dir), "status": outcome["status"], "summary": summary}
    if outcome["exit_code"]:
        result["exit_code"] = outcome["exit_code"]
        result["reason"] = outcome["reason"]
    return result
