"""Runs a sweep's tasks in-process or on Dask, and owns what every sweep must get right.

- the same rows whichever way it runs: a task is a pure function of its Task (models restart
  cold at each chunk), and rows carry no timings;
- finished tasks written as they finish (softcli.sweep.store), rerunning skips them;
- SIGINT / SIGTERM stop cleanly: pending tasks are cancelled, what is finished is kept, sweep.yaml
  says `interrupted`, and KeyboardInterrupt is raised (the CLI exits 130);
- a task that raises is recorded with its error and the sweep goes on; at the end, after every
  file is written, InfeasibleError (exit 3) lists the failed tasks;
- a progress bar on a terminal (tasks done, items per second, time to go), silence otherwise.

- a --scheduler address is checked before anything is written: a malformed one is exit 2 naming it
  and the allowed form, one where nothing answers is exit 4 within CONNECT_S; with every worker of
  the cluster gone for LOST_WORKERS_S the sweep stops (exit 4) instead of waiting, its finished
  tasks kept and sweep.yaml `interrupted` with the reason.

Dask: the default is a LocalCluster with one single-threaded worker process per core; with an
address, an existing cluster (`dask scheduler` + `dask worker`s, dask-jobqueue, dask-kubernetes).
Each worker imports softcli and loads the compiled solver kernels from numba's cache (see
docs/sweep.md); inside a task numba's thread pool is held to one thread, one task per core.
"""
from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import json
import logging
import os
import platform
import signal
import sys
import threading
import time
import traceback
import uuid
from pathlib import Path

from . import adapters
from ..errors import HardwareError
from .adapters import InfeasibleError, InputError, SoftcliError
from .kinds import Plan, Task, TaskOutput, kind_module
from .store import Store, read_results

log = logging.getLogger(__name__)

__all__ = ["run_sweep", "load_sweep", "execute", "fingerprint", "versions", "worker_info", "check_scheduler",
           "ClusterLost"]

WINDOW_PER_WORKER = 3     # tasks in flight per worker thread (keeps workers fed, interrupts quick)
POLL_S = 0.25
META_EVERY_S = 1.0        # sweep.yaml is rewritten at most this often while tasks finish
CONNECT_S = 5.0           # a scheduler address where nothing answers within this is refused
LOST_WORKERS_S = 10.0     # no worker at all for this long: the cluster is lost (a restarting nanny is back sooner)
WORKER_CHECK_S = 1.0      # how often the scheduler is asked how many workers it has
SCHEDULER_FORM = "tcp://HOST:PORT (or HOST:PORT, tls://HOST:PORT), or none to run in this process"


class ClusterLost(HardwareError):
    """The scheduler cannot be reached, or every worker is gone (exit 4)."""


def check_scheduler(address: str | None) -> None:
    """A --scheduler value: None, "none", or an address where a scheduler listens (InputError for a
    malformed one, ClusterLost when nothing answers there within CONNECT_S)."""
    import re
    import socket

    if address is None or address == "none":
        return
    m = re.fullmatch(r"(?:(tcp|tls)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9](?:[A-Za-z0-9.\-_]*[A-Za-z0-9])?):(\d{1,5})",
                     str(address).strip())
    if not m or not 0 < int(m.group(3)) < 65536:
        raise InputError(f"--scheduler {address!r}: not a scheduler address; allowed {SCHEDULER_FORM}")
    host, port = m.group(2).strip("[]"), int(m.group(3))
    deadline = time.monotonic() + CONNECT_S
    while True:  # a refused connection is tried again until CONNECT_S (a scheduler that is just starting)
        try:
            socket.create_connection((host, port), timeout=max(deadline - time.monotonic(), 0.1)).close()
            return
        except OSError as e:
            if isinstance(e, ConnectionRefusedError) and time.monotonic() + 0.25 < deadline:
                time.sleep(0.25)
                continue
            why = "no answer" if isinstance(e, TimeoutError) else (e.strerror or str(e))
            break
    raise ClusterLost(f"--scheduler {address}: no scheduler reachable there ({why}, within {CONNECT_S:g} s); "
                      f"start one (`dask scheduler --port {port}`) and its workers, or give --scheduler none") from None


# ------------------------------------------------------------------------------------ the file
def load_sweep(path: str | Path) -> Plan:
    """A sweep file validated and planned; any mistake is one InputError line."""
    from .kinds import KINDS

    path = Path(path)
    data = adapters.read_yaml(path)
    if not isinstance(data, dict):
        raise InputError(f"{path}: expected a mapping with a `task:` key ({', '.join(KINDS)})")
    task = data.get("task")
    if task not in KINDS:
        raise InputError(f"{path}: task = {task!r}: allowed {', '.join(KINDS)}")
    data.setdefault("name", path.stem)
    return kind_module(task).load(data, str(path), path.resolve().parent)


def fingerprint(plan: Plan) -> str:
    """What the rows depend on: the validated file and the resolved inputs (robots, experiments)."""
    blob = json.dumps(adapters.plain({"spec": plan.spec, "inputs": plan.fingerprint_inputs,
                                      "tasks": [t.id for t in plan.tasks]}), sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()


def versions() -> dict:
    out = {"softcli": adapters.softcli_version(), "python": platform.python_version()}
    for mod in ("numpy", "numba", "pandas", "pyarrow", "dask", "distributed"):
        try:
            out[mod] = __import__(mod).__version__
        except Exception:
            out[mod] = None
    return out


# ---------------------------------------------------------------------------------- the worker
def execute(task: Task):
    """Run one task: ("ok", TaskOutput, cpu_s) or ("error", "Type: message", traceback, cpu_s).

    Never raises. cpu_s is the CPU time of the task's thread: with the elapsed time it tells a
    starved worker (a busy machine) from an idle one (a slow scheduler)."""
    try:
        import numba

        numba.set_num_threads(1)  # one task per core: no nested parallelism in forward_batch
    except Exception:
        pass
    c0 = time.thread_time()
    try:
        out = kind_module(task.kind).run(task)
        return ("ok", out, time.thread_time() - c0)
    except Exception as e:  # recorded, and the sweep goes on
        msg = " ".join(f"{type(e).__name__}: {e}".split())
        return ("error", msg, traceback.format_exc(), time.thread_time() - c0)


def worker_info() -> dict:
    """What a worker runs: versions, host, numba cache dir; loads the kernels (warm-up)."""
    t0 = time.perf_counter()
    cfg = adapters.robot_config(adapters.default_robot_dict(None), "warm-up")
    adapters.robot_model(cfg).forward([0.1] + [0.0] * (len(cfg.chamber_layout()) - 1), compliance=True)
    return {"host": platform.node(), "pid": os.getpid(), "versions": versions(),
            "numba_cache_dir": adapters.numba_cache_dir(), "warm_up_s": round(time.perf_counter() - t0, 3)}


# -------------------------------------------------------------------------------- stopping
class Stop:
    """Set by SIGINT/SIGTERM. While `raise_now` (an in-process task runs) the signal interrupts it."""

    def __init__(self):
        self.requested = False
        self.signal = None
        self.raise_now = False


@contextlib.contextmanager
def _signals(stop: Stop):
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        again = stop.requested
        stop.requested = True
        stop.signal = signal.Signals(signum).name
        if again or stop.raise_now:
            raise KeyboardInterrupt

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


# ------------------------------------------------------------------------------- executors
class InProcess:
    """Tasks one after another in this process (`--scheduler none`): no Dask at all."""

    description = {"kind": "none", "workers": 1}

    def __init__(self):
        self.workers = []

    def run(self, tasks, stop: Stop):
        for task in tasks:
            if stop.requested:
                return
            stop.raise_now = True
            try:
                res = execute(task)
            except KeyboardInterrupt:
                return
            finally:
                stop.raise_now = False
            if stop.requested and res[0] != "ok":
                return  # interrupted inside the task: not a failure of the task
            yield task, res

    def close(self):
        pass


class _NoAllExit(logging.Filter):
    """asyncio's "Task exception was never retrieved" for distributed's AllExit: a gather given up
    on purpose (a result waited for with a timeout while the workers were gone), not an error."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[0] if record.exc_info else None
        if exc is None and record.args and isinstance(record.args, dict):
            exc = type(record.args.get("exception"))
        return not (exc is not None and exc.__name__ == "AllExit")


_NO_ALL_EXIT = _NoAllExit()


class DaskExecutor:
    """Tasks on a Dask cluster: a LocalCluster (address None) or an existing scheduler."""

    def __init__(self, address: str | None, workers: int | None):
        from distributed import Client, LocalCluster

        logging.getLogger("asyncio").addFilter(_NO_ALL_EXIT)

        self.cluster = None
        if address is None:
            import dask

            n = int(workers or os.cpu_count() or 1)
            # the workers' statistical profiler samples every thread every 10 ms: not needed here
            with dask.config.set({"distributed.worker.profile.enabled": False}):
                self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                            dashboard_address=None, silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
            self.description = {"kind": "LocalCluster", "address": self.cluster.scheduler_address,
                                "workers": n, "threads_per_worker": 1}
        else:
            try:
                self.client = Client(address, timeout="10s")
            except (OSError, TimeoutError) as e:
                raise ClusterLost(f"--scheduler {address}: cannot connect ({' '.join(str(e).split())[:160]})") from None
            need = int(workers or 1)
            try:
                self.client.wait_for_workers(need, timeout=60)
            except TimeoutError:
                n = len(self.client.nthreads())
                self.client.close()
                raise InputError(f"--scheduler {address}: {n} worker(s) connected within 60 s, "
                                 f"{need} needed; start `dask worker {address}`") from None
            self.description = {"kind": "scheduler", "address": address}
        self.nthreads = sum(self.client.nthreads().values()) or 1
        self.description["worker_threads"] = self.nthreads
        self.workers = self._warm_up()
        self.description["workers"] = len(self.workers)

    def _warm_up(self) -> list[dict]:
        """One warm-up task per worker: import softcli, load the kernels, report versions."""
        addrs = list(self.client.nthreads())
        futs = [self.client.submit(worker_info, workers=[a], allow_other_workers=False, pure=False) for a in addrs]
        infos = self.client.gather(futs)
        mine = adapters.softcli_version()
        for a, info in zip(addrs, infos):
            info["address"] = a
            theirs = info["versions"]["softcli"]
            if theirs != mine:
                raise InputError(f"worker {a} runs softcli {theirs}, this client {mine}: install the same version")
        return infos

    def run(self, tasks, stop: Stop):
        from distributed import wait

        nonce = uuid.uuid4().hex[:8]
        todo = list(tasks)[::-1]
        pending = {}
        window = WINDOW_PER_WORKER * self.nthreads
        try:
            while todo or pending:
                while todo and len(pending) < window and not stop.requested:
                    t = todo.pop()
                    f = self.client.submit(execute, t, key=f"softcli-sweep-{t.id}-{nonce}", pure=False)
                    pending[f] = t
                if stop.requested:
                    return
                try:
                    done, _ = wait(list(pending), timeout=POLL_S, return_when="FIRST_COMPLETED")
                except TimeoutError:
                    self._check_workers(len(pending) + len(todo))
                    continue
                for f in done:
                    t = pending.pop(f)
                    res = self._result(f, len(pending) + len(todo) + 1)
                    f.release()
                    yield t, res
                    if stop.requested:
                        return
        finally:
            for f in pending:
                f.cancel()

    def _result(self, f, waiting: int):
        """The future's result; a result lost with its worker is recomputed, so this waits, asking the
        scheduler for workers meanwhile (ClusterLost when none is left)."""
        while True:
            try:
                return f.result(timeout=max(POLL_S, WORKER_CHECK_S))
            except TimeoutError:
                self._check_workers(waiting)
            except Exception as e:  # the worker died (KilledWorker) or could not unpickle
                return ("error", " ".join(f"{type(e).__name__}: {e}".split()), "", 0.0)

    _no_workers_since: float | None = None
    _last_check: float = 0.0

    def _check_workers(self, waiting: int) -> None:
        """ClusterLost when the scheduler has had no worker for LOST_WORKERS_S (or cannot be asked)."""
        now = time.monotonic()
        if now - self._last_check < WORKER_CHECK_S:
            return
        self._last_check = now
        try:
            n = len(self.client.nthreads())
        except Exception:  # noqa: BLE001 - a scheduler that cannot answer has no workers for us
            n = 0
        if n:
            self._no_workers_since = None
            return
        if self._no_workers_since is None:
            self._no_workers_since = now
        elif now - self._no_workers_since >= LOST_WORKERS_S:
            where = self.description.get("address") or "the cluster"
            raise ClusterLost(f"every worker of {where} was lost (none for {LOST_WORKERS_S:g} s, {waiting} task(s) "
                              "not done); finished tasks are kept: start workers and rerun the same command to resume")

    def close(self):
        with contextlib.suppress(Exception):
            self.client.close(timeout=10)
        if self.cluster is not None:
            with contextlib.suppress(Exception):
                self.cluster.close(timeout=20)


# -------------------------------------------------------------------------------- progress
class Bar:
    """rich progress on a terminal: tasks (chunks) done of those to run, the ones already done and
    skipped, rows written, items per second, elapsed and time to go. Silent otherwise."""

    def __init__(self, enabled: bool, n_tasks: int, n_items: int, unit: str, label: str, skipped: int = 0):
        self.items, self.rows, self.unit, self.t0 = 0, 0, unit, time.perf_counter()
        self.skipped = skipped
        self.p = None
        if enabled and sys.stderr.isatty():
            from rich.console import Console
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                                       TimeRemainingColumn)

            self.p = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                              TextColumn("chunks{task.fields[skipped]}  {task.fields[rows]} rows  {task.fields[rate]}"),
                              TextColumn("elapsed"), TimeElapsedColumn(), TextColumn("to go"), TimeRemainingColumn(),
                              console=Console(stderr=True), transient=False)
            self.p.start()
            self.tid = self.p.add_task(label, total=n_tasks, rate=f"0 {unit}/s", rows="0",
                                       skipped=f" ({skipped} done before, skipped)" if skipped else "")

    def advance(self, items: int, rows: int = 0):
        self.items += items
        self.rows += rows
        if self.p is not None:
            rate = self.items / max(time.perf_counter() - self.t0, 1e-9)
            self.p.update(self.tid, advance=1, rows=f"{self.rows:,}",
                          rate=f"{rate:,.0f} {self.unit}/s" if rate >= 10 else f"{rate:.2f} {self.unit}/s")

    def stop(self):
        if self.p is not None:
            self.p.stop()


def _rows_of(rows) -> int:
    """How many rows a task wrote (a table, a list of records, or nothing)."""
    try:
        return int(len(rows)) if rows is not None else 0
    except TypeError:
        return 0


# ------------------------------------------------------------------------------------ the run
def _now() -> str:
    return _dt.datetime.now().isoformat(timespec="seconds")


def run_sweep(path, scheduler: str | None = None, workers: int | None = None, out: str = "results",
              progress: bool = True) -> Path:
    """Run (or resume) the sweep of file `path`; returns its directory <out>/<name>.

    scheduler: None = a LocalCluster (workers = `workers` or the number of cores), "none" = in this
    process without Dask, anything else = the address of a running Dask scheduler.
    Raises InputError (exit 2) for a bad file, InfeasibleError (exit 3) when tasks failed (after
    writing everything), KeyboardInterrupt (exit 130) when SIGINT/SIGTERM stopped it.
    """
    if workers is not None and (isinstance(workers, bool) or int(workers) < 1):
        raise InputError(f"--workers {workers}: must be an integer >= 1")
    plan = load_sweep(path)
    check_scheduler(scheduler)  # before anything is written
    fp = fingerprint(plan)
    store = Store(Path(out) / plan.name)
    prev = store.open(fp)
    done = store.done()
    todo = [t for t in plan.tasks if t.id not in done]
    meta = {
        "sweep_file": str(path), "name": plan.name, "task": plan.kind, "fingerprint": fp,
        "sweep": plan.spec, "versions": versions(), "git_commit": adapters.git_commit(),
        "command": " ".join(sys.argv), "scheduler": None, "workers": None,
        "start_time": prev.get("start_time") or _now(), "end_time": None, "status": "running",
        "tasks": {"total": len(plan.tasks), "done": len(done & {t.id for t in plan.tasks}), "failed": 0,
                  "skipped_finished": len(plan.tasks) - len(todo)},
        "unit": plan.unit, "failed": [], "runs": list(prev.get("runs", [])),
    }
    this_run = {"start": _now(), "end": None, "tasks_run": 0, "status": "running"}
    meta["runs"].append(this_run)
    store.write_meta(meta)
    stop = Stop()
    failed: list[dict] = []
    ex = None
    t_run = t_start = time.perf_counter()
    items_run = 0
    cpu_s = 0.0
    last_meta = time.monotonic()
    bar = None
    try:
        with _signals(stop):
            if todo:
                ex = InProcess() if scheduler == "none" else DaskExecutor(scheduler, workers)
            else:
                ex = InProcess()
            meta["scheduler"] = ex.description
            meta["workers"] = ex.workers
            meta["numba_cache_dir"] = adapters.numba_cache_dir()
            store.write_meta(meta)
            skipped = len(plan.tasks) - len(todo)
            log.info("sweep %s: %d chunks, %d already done (skipped), %d to run (%s)", plan.name, len(plan.tasks),
                     skipped, len(todo), ex.description)
            bar = Bar(progress, len(todo), sum(t.items for t in todo), plan.unit, plan.name, skipped=skipped)
            t_run = time.perf_counter()
            for task, res in ex.run(todo, stop):
                if res[0] == "ok":
                    out_: TaskOutput = res[1]
                    store.write(task.id, out_.rows, out_.files)
                    meta["tasks"]["done"] += 1
                    items_run += task.items
                else:
                    failed.append({"task": task.id, "params": adapters.plain(task.params), "error": res[1],
                                   "traceback": res[2]})
                    meta["tasks"]["failed"] = len(failed)
                    meta["failed"] = [{k: f[k] for k in ("task", "params", "error")} for f in failed]
                this_run["tasks_run"] += 1
                cpu_s += res[-1]
                bar.advance(task.items, _rows_of(res[1].rows) if res[0] == "ok" else 0)
                if res[0] != "ok" or time.monotonic() - last_meta >= META_EVERY_S:
                    store.write_meta(meta)  # parts are the record of progress; this is a summary
                    last_meta = time.monotonic()
    except KeyboardInterrupt:
        stop.requested = True
        stop.signal = stop.signal or "SIGINT"
    except SoftcliError as e:  # a cluster that cannot be used or was lost: recorded, never left `running`
        lost = e
    else:
        lost = None
    finally:
        if bar is not None:
            bar.stop()
        if ex is not None:
            ex.close()
    if lost is not None:
        meta["reason"] = str(lost)
        if failed:
            (store.root / "failed.yaml").write_text(_yaml(failed))
        return _finish(store, meta, this_run, "interrupted", raise_=lost)
    elapsed = time.perf_counter() - t_run
    this_run["elapsed_s"] = round(elapsed, 3)
    this_run["items_per_s"] = round(items_run / elapsed, 3) if elapsed > 0 and items_run else None
    this_run["task_cpu_s"] = round(cpu_s, 3)  # summed over tasks: / (elapsed_s x workers) = utilisation
    if failed:
        (store.root / "failed.yaml").write_text(_yaml(failed))
    if stop.requested:
        return _finish(store, meta, this_run, "interrupted", raise_=KeyboardInterrupt(
            f"sweep {plan.name} interrupted by {stop.signal}: finished tasks kept in {store.root}"))
    log.info("sweep %s: %d chunks run in %.1f s (%d failed), %d done before and skipped", plan.name,
             this_run["tasks_run"], elapsed, len(failed), meta["tasks"]["skipped_finished"])
    from ..experiments.runtypes import status

    with status(progress, f"sweep {plan.name}: reading the results, summary and figures"):
        table = read_results(store.root)
        meta["rows"] = int(len(table))
        try:
            meta["summary"] = plan.summary(table, plan) if (plan.summary and len(table)) else {}
        except Exception as e:  # a summary must not lose the sweep
            meta["summary"] = {"error": f"{type(e).__name__}: {e}"}
        if plan.figures and len(table):
            try:
                meta["figures"] = [os.path.relpath(p, store.root)
                                   for p in plan.figures(table, store.root / "figures", plan)]
            except Exception as e:
                meta["figures_error"] = f"{type(e).__name__}: {e}"
    log.info("sweep %s: %d rows, %.1f s in all", plan.name, meta["rows"], time.perf_counter() - t_start)
    if failed:
        first = failed[0]
        return _finish(store, meta, this_run, "failed", raise_=InfeasibleError(
            f"sweep {plan.name}: {len(failed)} of {len(plan.tasks)} tasks failed (first: {first['task']}: "
            f"{first['error'][:200]}); they are listed in {store.meta_path}; rerun to retry them"))
    return _finish(store, meta, this_run, "complete")


def _yaml(obj) -> str:
    import yaml

    return yaml.safe_dump(adapters.plain(obj), sort_keys=False)


def _finish(store: Store, meta: dict, this_run: dict, status: str, raise_=None) -> Path:
    meta["status"] = this_run["status"] = status
    meta["end_time"] = this_run["end"] = _now()
    store.write_meta(meta)
    if raise_ is not None:
        raise raise_
    return store.root
