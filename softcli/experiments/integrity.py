"""Run integrity: what keeps a run directory true across crashes, signals, full disks and resumes.

The runner calls these; each is a small rule with a reason:
- RunLock: one process drives one run (on hardware, two would drive one rig). `run.lock` holds
  the pid; a lock whose pid is dead is stale and taken over, with a message.
- fingerprint / first_difference: a resume must continue the experiment that was measured, on
  the same robot and rig config, so run.yaml keeps a hash of them and names the first key that
  differs.
- repair_torn_tail: a crash (SIGKILL, power, a full disk) can leave half a CSV row; appending to
  it would glue the next row on. The partial line is cut off, and the cut is reported.
- set_aside_unfinished: rows of a condition that was not finished are moved to partial/ (kept,
  never counted), so after any interruption each condition has exactly its points.
- signals_as_interrupts: SIGTERM and SIGHUP end a run as Ctrl-C does (vent, `interrupted`).
- RunSignals: SIGINT, SIGTERM and SIGHUP stop a run once: the first raises where the run is, every
  later one (a double Ctrl-C) is noted and ignored until the run has vented and recorded its end;
  `shield()` defers them around what must not be cut short (the vent, the end record).
- without_port_paths: what a resume compares of the rig leaves out where its devices are plugged
  in (a re-enumerated /dev/ttyUSB1 is the same rig); devices are matched by identity instead.
- DeclaredLog: points.csv holds the columns its kind declares, no other: the header is the declaration
  (not the first row), an undeclared column is refused naming it, a resume under another declaration too.
"""
from __future__ import annotations

import contextlib
import csv
import errno
import hashlib
import json
import os
import signal
import sys
from pathlib import Path

from ..errors import InputError
from .runtypes import CsvLog

__all__ = ["DeclaredLog", "RunLock", "SignalInterrupt", "fingerprint", "first_difference", "check_same_experiment",
           "repair_torn_tail", "set_aside_unfinished", "log_clock_end", "signals_as_interrupts",
           "is_disk_full", "SpaceReserve", "LOCK_NAME", "PARTIAL_DIR", "RunSignals", "without_port_paths",
           "lock_holder", "check_devices", "comparable",
           "plain_message"]

LOCK_NAME = "run.lock"
PARTIAL_DIR = "partial"
CSV_FILES = ("log.csv", "points.csv")


# ---- messages a person reads ------------------------------------------------------------------
_NUMPY_REPR = None


def plain_message(msg) -> str:
    """One line for a person: numpy's reprs as plain numbers ("np.float64(inf)" -> "inf",
    "array([1., 2.])" -> "[1., 2.]"), and control characters (NUL and other bytes of a binary file,
    line breaks) never echoed: each is shown as "?"."""
    import re

    global _NUMPY_REPR
    if _NUMPY_REPR is None:
        _NUMPY_REPR = (re.compile(r"\b(?:np|numpy)\.(?:float|int|uint|complex|bool|longdouble|str_|bytes_|datetime64)"
                                  r"\w*\(([^()]*)\)"),
                       re.compile(r"\barray\(([^()]*?)(?:,\s*dtype=\w+)?\)"))
    text = str(msg)
    for pattern in _NUMPY_REPR:
        text = pattern.sub(r"\1", text)
    return "".join("?" if (ord(c) < 32 and c != "\t") or ord(c) == 127 else c for c in text)


def _note(msg: str) -> None:
    print(f"softcli: {msg}", file=sys.stderr, flush=True)


# ---- one process per run ----------------------------------------------------------------------
def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # exists, owned by someone else
        return True
    return True


class RunLock:
    """`run.lock` in the run directory, holding the pid of the process that drives the run."""

    def __init__(self, run_dir: Path):
        self.path = Path(run_dir) / LOCK_NAME
        self.held = False

    def acquire(self) -> "RunLock":
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                pid = self._holder()
                if pid is not None and pid != os.getpid() and _alive(pid):
                    raise InputError(f"{self.path.parent}: run in progress (pid {pid}); "
                                     f"wait for it or stop it before resuming") from None
                _note(f"note: stale lock of pid {pid} (not running) in {self.path.parent} taken over")
                with contextlib.suppress(FileNotFoundError):
                    self.path.unlink()
                continue
            with os.fdopen(fd, "w") as f:
                f.write(f"{os.getpid()}\n")
            self.held = True
            return self
        raise InputError(f"{self.path}: could not take the run lock")

    def _holder(self) -> int | None:
        try:
            return int(self.path.read_text().split()[0])
        except (OSError, ValueError, IndexError):
            return None

    def release(self) -> None:
        if self.held:
            self.held = False
            with contextlib.suppress(OSError):
                if self._holder() == os.getpid():
                    self.path.unlink()

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()


def lock_holder(run_dir) -> int | None:
    """The pid of a live process that holds `run_dir`'s run.lock, else None (no lock, or a stale one)."""
    lock = RunLock(run_dir)
    pid = lock._holder()
    if pid is None or pid == os.getpid() or not _alive(pid):
        return None
    return pid


# ---- the same experiment on resume ------------------------------------------------------------
def fingerprint(*parts) -> str:
    """sha256 of the canonical JSON of the parts (the experiment, the robot, the rig as run)."""
    text = json.dumps(parts, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()


PORT_KEYS = ("port", "load_link", "link", "link_path")


def _is_port_key(key) -> bool:
    k = str(key)
    return k in PORT_KEYS or k.endswith("_port") or k.endswith("_link")


def without_port_paths(rig, depth: int = 0):
    """The rig as run.yaml records it, minus the paths its devices are plugged in at (aurora.port,
    teensy.port, load_link: keys named port or load_link, or ending in _port or _link, in the rig's
    own settings and its devices' sections): a resume compares this, and the devices' identity."""
    if isinstance(rig, dict) and depth < 2:
        return {k: v if k == "effects" else without_port_paths(v, depth + 1)
                for k, v in rig.items() if not _is_port_key(k)}
    return rig


def comparable(as_run: dict) -> dict:
    """The run as a resume compares it (and the fingerprint hashes it): the rig without port paths."""
    return {k: (without_port_paths(v) if k == "rig" else v) for k, v in as_run.items()}


SERIAL_KEYS = ("serial", "serial_number", "sn", "id")


def check_devices(recorded: dict | None, now: dict | None, run_dir) -> None:
    """Refuse to resume `run_dir` on devices other than those it was measured with (by identity:
    the tracker's serial number, the controller's ID), whatever port they are on now."""
    if not recorded or not now:
        return
    for name in sorted(set(recorded) & set(now)):
        a, b = recorded[name], now[name]
        if isinstance(a, dict) and isinstance(b, dict):  # {"serial": ..., "firmware": ...}: the serial decides
            key = next((k for k in SERIAL_KEYS if a.get(k) is not None and b.get(k) is not None), None)
            if key is not None and a[key] == b[key]:
                continue  # the same device (its firmware may have been updated)
        if a is None or b is None or a == b:
            continue
        raise InputError(f"--resume {run_dir}: the {name} is {_plain_text(b)}, but the run was measured with "
                         f"{_plain_text(a)}; connect that device (any port will do), or start a new run")


def _plain_text(v) -> str:
    from ..serialize import plain

    v = plain(v)
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {x}" for k, x in v.items()) + "}"
    return repr(v) if isinstance(v, str) else str(v)


def first_difference(a, b, where: str = "") -> str | None:
    """Dotted path (list items as [i]) of the first place where a and b differ, or None."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in list(a) + [k for k in b if k not in a]:
            if k not in a or k not in b:
                return f"{where}.{k}".lstrip(".")
            d = first_difference(a[k], b[k], f"{where}.{k}")
            if d:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list):
        for i, (x, y) in enumerate(zip(a, b)):
            d = first_difference(x, y, f"{where}[{i}]")
            if d:
                return d
        return None if len(a) == len(b) else f"{where}[{min(len(a), len(b))}]"
    return None if a == b else (where.lstrip(".") or "<top>")


def _at(obj, dotted: str):
    import re

    for name, idx in re.findall(r"([^.\[\]]+)|\[(\d+)\]", dotted):
        try:
            obj = obj[int(idx)] if idx else obj[name]
        except (KeyError, IndexError, TypeError):
            return "<absent>"
    return obj


def check_same_experiment(meta: dict, now: dict, run_dir) -> None:
    """Refuse to resume `run_dir` if the experiment, robot or rig config differ from those recorded.

    `now` maps the run.yaml keys ("experiment", "robot", "rig") to what this process would run."""
    now = comparable(now)
    recorded = comparable({k: meta.get(k) for k in now})
    if meta.get("fingerprint") and meta["fingerprint"] == fingerprint(*(now[k] for k in now)):
        return
    key = first_difference(recorded, now)
    if key is None:
        return
    raise InputError(f"--resume {run_dir}: {key} = {_at(now, key)!r} differs from the run's {_at(recorded, key)!r}; "
                     f"resume with the experiment and configs as they were, or start a new run")


# ---- CSV files that a crash left behind -------------------------------------------------------
def repair_torn_tail(path: Path) -> str | None:
    """Cut a partial last line (no newline at the end) off `path`; returns what was done, or None."""
    path = Path(path)
    if not path.is_file() or path.stat().st_size == 0:
        return None
    with path.open("rb+") as f:
        size = f.seek(0, os.SEEK_END)
        f.seek(size - 1)
        if f.read(1) == b"\n":
            return None
        # walk back to the last newline
        pos, chunk = size, 4096
        cut = 0
        while pos > 0:
            start = max(0, pos - chunk)
            f.seek(start)
            buf = f.read(pos - start)
            i = buf.rfind(b"\n")
            if i >= 0:
                cut = start + i + 1
                break
            pos = start
        f.truncate(cut)
        f.flush()
        os.fsync(f.fileno())
    what = f"{path.name}: trimmed a torn last line ({size - cut} bytes)"
    _note(what)
    return what


def set_aside_unfinished(run_dir: Path, finished: set, attempt: int) -> dict:
    """Move the rows of conditions not in `finished` out of log.csv and points.csv into
    partial/attempt-<k>-<file> (kept, not in any metric). Returns {file: rows moved}."""
    run_dir = Path(run_dir)
    moved = {}
    for name in CSV_FILES:
        src = run_dir / name
        if not src.is_file() or src.stat().st_size == 0:
            continue
        keep_tmp = src.with_suffix(".csv.tmp")
        aside_rows = []
        with src.open(newline="") as fin, keep_tmp.open("w", newline="") as fkeep:
            reader = csv.reader(fin)
            header = next(reader, None)
            if header is None:
                continue
            writer = csv.writer(fkeep)
            writer.writerow(header)
            ci = header.index("condition") if "condition" in header else None
            for row in reader:
                if ci is None or (len(row) > ci and row[ci] in finished):
                    writer.writerow(row)
                else:
                    aside_rows.append(row)
            fkeep.flush()
            os.fsync(fkeep.fileno())
        if aside_rows:
            (run_dir / PARTIAL_DIR).mkdir(exist_ok=True)
            with (run_dir / PARTIAL_DIR / f"attempt-{attempt}-{name}").open("w", newline="") as fa:
                w = csv.writer(fa)
                w.writerow(header)
                w.writerows(aside_rows)
            os.replace(keep_tmp, src)
            moved[name] = len(aside_rows)
        else:
            keep_tmp.unlink()
    return moved


def log_clock_end(run_dir: Path) -> tuple[float, int]:
    """(last t, last frame) in log.csv: a resumed part continues the run's clock from there."""
    path = Path(run_dir) / "log.csv"
    if not path.is_file() or path.stat().st_size == 0:
        return 0.0, 0
    with path.open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None) or []
        last = None
        for last in reader:
            pass
    if last is None:
        return 0.0, 0
    row = dict(zip(header, last))

    def num(key, cast):
        try:
            return cast(float(row.get(key, "") or 0))
        except ValueError:
            return cast(0)
    return num("t", float), num("frame", int)


# ---- signals and full disks -------------------------------------------------------------------
class SignalInterrupt(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised where the run is, so it ends as Ctrl-C does."""

    def __init__(self, signum: int):
        self.signum = signum
        self.name = signal.Signals(signum).name
        self.exit_code = 128 + signum
        super().__init__(self.name)


@contextlib.contextmanager
def signals_as_interrupts(signals=(signal.SIGTERM, signal.SIGHUP)):
    """Within the block, the given signals raise SignalInterrupt (main thread only)."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise SignalInterrupt(signum)

    previous = {s: signal.signal(s, handler) for s in signals}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


class RunSignals:
    """SIGINT, SIGTERM and SIGHUP during a run (main thread only; elsewhere a no-op).

    The first signal raises where the run is (KeyboardInterrupt for SIGINT, SignalInterrupt for
    the others), so the run stops as Ctrl-C stops it. From then on the run is `stopping`: every
    further signal is noted on stderr and ignored, so a double Ctrl-C cannot cut short the vent or
    the end record. Inside `shield()` a first signal is held and raised when the block ends."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __init__(self):
        self.stopping = False
        self.first: int | None = None
        self._held: int | None = None
        self._shields = 0
        self._announcing = False
        self._previous: dict = {}

    def _raise(self, signum: int):
        self.stopping = True
        self.first = signum
        self._announcing = True  # a signal that lands while this is said is ignored without a line before it
        _write_stderr(f"softcli: {signal.Signals(signum).name}: stopping: venting and recording the run "
                      "(a further signal is ignored until that is done)\n")
        self._announcing = False
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise SignalInterrupt(signum)

    def _handler(self, signum, frame):
        if self.stopping:
            if self._announcing:
                return
            _write_stderr(f"softcli: {signal.Signals(signum).name} ignored: already stopping "
                          "(venting and recording the run)\n")
            return
        if self._shields:
            self._held = self._held or signum
            return
        self._raise(signum)

    def stop_now(self) -> None:
        """The run is ending (any reason): later signals are noted, not raised."""
        self.stopping = True

    @contextlib.contextmanager
    def shield(self):
        self._shields += 1
        try:
            yield
        finally:
            self._shields -= 1
        if not self._shields and self._held is not None and not self.stopping:
            signum, self._held = self._held, None
            self._raise(signum)

    def __enter__(self) -> "RunSignals":
        import threading

        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                if s == signal.SIGINT and signal.getsignal(s) is signal.SIG_IGN:
                    continue  # started with Ctrl-C ignored (a background job): leave it so
                try:
                    self._previous[s] = signal.signal(s, self._handler)
                except (OSError, ValueError):
                    pass
        return self

    def __exit__(self, *exc) -> None:
        for s, h in self._previous.items():
            signal.signal(s, h)
        self._previous = {}


def _write_stderr(text: str) -> None:
    """From a signal handler: one os.write, never a buffered print (that is not reentrant)."""
    with contextlib.suppress(OSError):
        os.write(2, text.encode())


class SpaceReserve:
    """A few kilobytes held in the run directory (`.reserve`) from the start, given back when the
    disk fills, so that run.yaml can still be marked `interrupted` and the summary written."""

    def __init__(self, run_dir: Path, nbytes: int = 64 * 1024):
        self.path = Path(run_dir) / ".reserve"
        self.nbytes = nbytes

    def hold(self) -> "SpaceReserve":
        with contextlib.suppress(OSError):  # no room even for this: nothing to give back later
            fd = os.open(self.path, os.O_CREAT | os.O_WRONLY | os.O_TRUNC, 0o644)
            try:
                os.posix_fallocate(fd, 0, self.nbytes)
            finally:
                os.close(fd)
        return self

    def release(self) -> None:
        with contextlib.suppress(OSError):
            self.path.unlink()


def is_disk_full(exc: BaseException) -> bool:
    return isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT)


# ---------------------------------------------------------------------------------- declared data
class DeclaredLog(CsvLog):
    """points.csv under a kind's declared columns (ExperimentKind.columns, expanded per group): the
    header is the declaration, whatever the first row holds (a later row may carry a column the first
    one had no value for), and a row with a column the kind does not declare is refused, naming the
    kind, the column and the declaration, before anything of it is written.

    A resumed file keeps its own header; one that lacks a declared column (a run recorded under another
    declaration) is refused when the log is opened, before the rig moves."""

    def __init__(self, path: Path, columns, owner: str, on_row=None):
        super().__init__(path, on_row=on_row)
        self.columns, self.owner = list(columns), owner
        self._declared = set(self.columns)
        if self.header is not None:
            lack = [c for c in self.columns if c not in self.header]
            if lack:
                self.close()
                raise InputError(f"{self.path}: its header lacks the columns {lack} that {owner} declares: it was "
                                 "recorded under another declaration and cannot be resumed by this softcli")

    def write(self, row: dict) -> None:
        extra = [k for k in row if k not in self._declared]
        if extra:
            from .kinds.base import KindError

            raise KindError(f"{self.path.name}: {self.owner} writes the columns {extra}, which it does not declare "
                            f"(its columns: {', '.join(self.columns)}); add them to its `columns`")
        if self.header is None:  # the first row: the header is the declaration, in its order
            row = {c: row.get(c, "") for c in self.columns}
        super().write(row)
