"""The runs catalog: an SQLite index of the run directories under a results folder.

    softcli runs                                   # every run, newest first
    softcli runs --kind tracking --tag pilot --where rmse_mm<1.5 --since 2026-12-01
    softcli runs show 20261217-130822-tiny
    softcli runs compare RUN_A RUN_B

The index is a real database file, `<results>/.softcli-runs.sqlite` (the standard library's
sqlite3), and only an index: the run directories (run.yaml, summary.json) are the truth. It is
refreshed from them whenever it is read: a run directory that is new, or whose run.yaml or
summary.json changed (modification time or size), is read again; one that is gone is dropped; a
missing, unreadable or older-schema database file is rebuilt. A run is also indexed as it finishes
(the CLI's subscriber, `index_subscriber`).

Two writers (two runs finishing at once, a run and a `softcli runs`) are safe: WAL journal, a busy
timeout, every change inside one `BEGIN IMMEDIATE` transaction, rows written as upserts.

Metrics are the numbers of summary.json, flattened to dotted keys (`conditions.circle.rmse_mm`).
`--where rmse_mm<1.5` names a metric by its whole key or by a dotted suffix of it; a run matches
when it has that metric and every one of its metrics so named satisfies the comparison.
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import os
import re
import sqlite3
import time
from pathlib import Path
from typing import Iterable

from .errors import InputError

__all__ = ["DB_NAME", "db_path", "connect", "refresh", "index_run", "index_subscriber", "query", "find_run", "show",
           "compare", "parse_where", "parse_date", "flatten_metrics", "scan"]

DB_NAME = ".softcli-runs.sqlite"
SCHEMA_VERSION = 2  # 2: operator and host (run.yaml since the times carry their UTC offset)
BUSY_TIMEOUT_MS = 30_000
SCAN_DEPTH = 3  # results/<run>, results/<sweep>/<run>, results/<sweep>/runs/<run>
# run.yaml's statuses; "stopped": run.yaml says running but no process holds its run.lock (killed,
# e.g. SIGKILL or a power cut: continue it with --resume); "unreadable": a run.yaml that cannot be read
STATUSES = ("complete", "interrupted", "running", "stopped", "unreadable")
LOCK_NAME = "run.lock"  # softcli.experiments.integrity.RunLock's file: the pid driving the run

_SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    run TEXT PRIMARY KEY,          -- the run directory, relative to the results folder (POSIX)
    name TEXT, kind TEXT, robot TEXT, robot_file TEXT, rig TEXT, status TEXT, reason TEXT,
    start_time TEXT, start_ts REAL, end_time TEXT, seed INTEGER, fingerprint TEXT,
    experiment_file TEXT, softcli_version TEXT, tags TEXT, overrides TEXT, operator TEXT, host TEXT,
    run_stamp TEXT, summary_stamp TEXT
);
CREATE TABLE IF NOT EXISTS metrics (
    run TEXT NOT NULL, key TEXT NOT NULL, value REAL, PRIMARY KEY (run, key)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS tags (run TEXT NOT NULL, tag TEXT NOT NULL, PRIMARY KEY (run, tag)) WITHOUT ROWID;
CREATE INDEX IF NOT EXISTS runs_kind ON runs (kind);
CREATE INDEX IF NOT EXISTS runs_start ON runs (start_ts);
CREATE INDEX IF NOT EXISTS metrics_key ON metrics (key);
CREATE INDEX IF NOT EXISTS tags_tag ON tags (tag);
"""


# ---- the database --------------------------------------------------------------------------
def db_path(root) -> Path:
    return Path(root) / DB_NAME


def _open(path: Path) -> sqlite3.Connection:
    con = sqlite3.connect(str(path), timeout=BUSY_TIMEOUT_MS / 1000, isolation_level=None)
    con.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
    con.execute("PRAGMA journal_mode = WAL")
    con.execute("PRAGMA synchronous = NORMAL")
    version = con.execute("PRAGMA user_version").fetchone()[0]
    if version != SCHEMA_VERSION:
        con.execute("BEGIN IMMEDIATE")
        try:
            if con.execute("PRAGMA user_version").fetchone()[0] != SCHEMA_VERSION:  # not rebuilt meanwhile
                for table in ("runs", "metrics", "tags"):
                    con.execute(f"DROP TABLE IF EXISTS {table}")
                for stmt in filter(str.strip, _SCHEMA.split(";")):
                    con.execute(stmt)
                con.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            con.execute("COMMIT")
        except BaseException:
            con.execute("ROLLBACK")
            raise
    return con


def connect(root) -> sqlite3.Connection:
    """The index of results folder `root` (made if missing; rebuilt if unreadable or of another
    schema)."""
    root = Path(root)
    if not root.is_dir():
        raise InputError(f"{root}: no such results folder (run directories go where `--out` says, default results/)")
    path = db_path(root)
    try:
        con = _open(path)
        con.execute("SELECT count(*) FROM runs").fetchone()
        return con
    except sqlite3.DatabaseError as e:
        if "locked" in str(e) or "busy" in str(e):
            raise InputError(f"{path}: the runs index is busy (another softcli holds it); try again") from None
        for suffix in ("", "-wal", "-shm"):  # not a database (or a damaged one): only an index, rebuild it
            try:
                Path(str(path) + suffix).unlink()
            except FileNotFoundError:
                pass
        return _open(path)


def _write(con: sqlite3.Connection):
    """A write transaction (BEGIN IMMEDIATE: the write lock taken at once, waits on busy_timeout)."""

    class _Tx:
        def __enter__(self):
            con.execute("BEGIN IMMEDIATE")
            return con

        def __exit__(self, kind, *_):
            con.execute("ROLLBACK" if kind else "COMMIT")
            return False

    return _Tx()


# ---- reading a run directory ---------------------------------------------------------------
def _stamp(path: Path) -> str:
    """What says a file changed: its modification time (ns) and size; "-" for no file."""
    try:
        st = path.stat()
    except OSError:
        return "-"
    return f"{st.st_mtime_ns}:{st.st_size}"


def scan(root) -> dict[str, tuple[str, str]]:
    """Every run directory under root (one holding run.yaml), relative POSIX path -> the stamps of
    its run.yaml and summary.json. Hidden folders and a run's own sub-folders are not entered."""
    root = Path(root)
    found: dict[str, tuple[str, str]] = {}

    def walk(d: Path, rel: str, depth: int) -> None:
        try:
            entries = list(os.scandir(d))
        except OSError:
            return
        for e in entries:
            if e.name.startswith(".") or not e.is_dir(follow_symlinks=False):
                continue
            sub = Path(e.path)
            key = f"{rel}/{e.name}" if rel else e.name
            run_yaml = sub / "run.yaml"
            stamp = _stamp(run_yaml)
            if stamp != "-":
                found[key] = (stamp, _stamp(sub / "summary.json"))
            elif depth < SCAN_DEPTH:
                walk(sub, key, depth + 1)

    walk(root, "", 1)
    return found


def flatten_metrics(summary, prefix: str = "") -> dict[str, float]:
    """Every finite number of a summary as dotted key -> value (booleans and text left out)."""
    out: dict[str, float] = {}
    if isinstance(summary, dict):
        items = summary.items()
    elif isinstance(summary, list):
        items = enumerate(summary)
    else:
        return out
    for k, v in items:
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, (dict, list)):
            out.update(flatten_metrics(v, key))
        elif isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
            out[key] = float(v)
    return out


def _load_yaml(path: Path):
    import yaml

    loader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
    with open(path, encoding="utf-8") as f:
        return yaml.load(f, Loader=loader)


def _timestamp(text) -> float | None:
    """Epoch seconds of an ISO 8601 time: with its UTC offset (run.yaml's times, 2026-12-17T16:05:00+01:00,
    or a trailing Z) exactly; without one (runs recorded before the offset was), local time. A time
    YAML read as a datetime (unquoted in a hand-written run.yaml) counts the same."""
    if not text:
        return None
    if isinstance(text, _dt.datetime):
        return text.timestamp()
    if isinstance(text, _dt.date):
        return _dt.datetime(text.year, text.month, text.day).timestamp()
    raw = str(text).strip()
    if raw.endswith(("Z", "z")):
        raw = raw[:-1] + "+00:00"
    try:
        t = _dt.datetime.fromisoformat(raw)
    except ValueError:
        return None
    return t.timestamp()


def _time_text(value) -> str | None:
    """run.yaml's time as the catalog shows it: the text as written (a datetime YAML made, in ISO 8601)."""
    if value is None:
        return None
    if isinstance(value, (_dt.datetime, _dt.date)):
        return value.isoformat()
    return str(value)


def _robot_name(meta: dict) -> str:
    path = ((meta.get("files") or {}).get("robot") or {}).get("path")
    return Path(path).stem if path else "built-in"


def read_run(run_dir: Path) -> tuple[dict, dict[str, float]]:
    """The catalog's row and metrics of one run directory (a broken file gives what can be read)."""
    try:
        meta = _load_yaml(run_dir / "run.yaml")
    except Exception as e:  # noqa: BLE001 - a torn or hand-edited run.yaml is listed with its problem
        meta = {"status": "unreadable", "reason": f"run.yaml: {type(e).__name__}"}
    if not isinstance(meta, dict):
        meta = {"status": "unreadable", "reason": "run.yaml: not a mapping"}
    try:
        summary = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        summary = {}
    exp = meta.get("experiment") if isinstance(meta.get("experiment"), dict) else {}
    rig = meta.get("rig") if isinstance(meta.get("rig"), dict) else {}
    files = meta.get("files") if isinstance(meta.get("files"), dict) else {}
    tags = meta.get("tags") or []
    row = {
        "name": exp.get("name") or run_dir.name, "kind": exp.get("kind"), "robot": _robot_name({"files": files}),
        "robot_file": ((files.get("robot") or {}).get("path")), "rig": rig.get("kind"),
        "status": meta.get("status"), "reason": meta.get("reason"),
        "start_time": _time_text(meta.get("start_time")),
        "start_ts": _timestamp(meta.get("start_time")),
        "end_time": _time_text(meta.get("end_time")),
        "seed": meta.get("seed") if isinstance(meta.get("seed"), int) else None,
        "fingerprint": meta.get("fingerprint"), "experiment_file": meta.get("experiment_file"),
        "softcli_version": meta.get("softcli_version"),
        "tags": json.dumps([str(t) for t in tags] if isinstance(tags, list) else [str(tags)]),
        "overrides": json.dumps([str(o) for o in (meta.get("overrides") or [])]),
        "operator": None if meta.get("operator") is None else str(meta.get("operator")),
        "host": None if meta.get("host") is None else str(meta.get("host")),
    }
    return row, flatten_metrics({k: v for k, v in summary.items() if k not in ("status", "reason")}
                                if isinstance(summary, dict) else {})


_COLUMNS = ("name", "kind", "robot", "robot_file", "rig", "status", "reason", "start_time", "start_ts", "end_time",
            "seed", "fingerprint", "experiment_file", "softcli_version", "tags", "overrides", "operator", "host")


def _upsert(con: sqlite3.Connection, key: str, row: dict, metrics: dict, stamps: tuple[str, str]) -> None:
    cols = ("run", *_COLUMNS, "run_stamp", "summary_stamp")
    values = (key, *(row[c] for c in _COLUMNS), *stamps)
    con.execute(f"INSERT INTO runs ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))}) "
                f"ON CONFLICT(run) DO UPDATE SET " + ", ".join(f"{c} = excluded.{c}" for c in cols[1:]), values)
    con.execute("DELETE FROM metrics WHERE run = ?", (key,))
    con.executemany("INSERT OR REPLACE INTO metrics (run, key, value) VALUES (?, ?, ?)",
                    [(key, k, v) for k, v in metrics.items()])
    con.execute("DELETE FROM tags WHERE run = ?", (key,))
    con.executemany("INSERT OR IGNORE INTO tags (run, tag) VALUES (?, ?)", [(key, t) for t in json.loads(row["tags"])])


def refresh(root, con: sqlite3.Connection | None = None) -> dict:
    """Bring the index of `root` up to date with its run directories; {"added", "updated", "removed"}."""
    root = Path(root)
    own = con is None
    con = con or connect(root)
    try:
        on_disk = scan(root)
        known = {r: (a, b) for r, a, b in con.execute("SELECT run, run_stamp, summary_stamp FROM runs")}
        stale = [k for k, st in on_disk.items() if known.get(k) != st]
        gone = [k for k in known if k not in on_disk]
        if stale or gone:
            rows = []
            for k in stale:  # read the files outside the write lock
                stamps = on_disk[k]
                row, metrics = read_run(root / k)
                rows.append((k, row, metrics, stamps))
            with _write(con):
                for k, row, metrics, stamps in rows:
                    _upsert(con, k, row, metrics, stamps)
                for k in gone:
                    for table in ("runs", "metrics", "tags"):
                        con.execute(f"DELETE FROM {table} WHERE run = ?", (k,))
        return {"added": sum(k not in known for k in stale), "updated": sum(k in known for k in stale),
                "removed": len(gone), "runs": len(on_disk)}
    finally:
        if own:
            con.close()


def _root_and_key(run_dir: Path, root=None) -> tuple[Path, str]:
    run_dir = Path(run_dir).resolve()
    if root is None:
        root = run_dir.parent
    root = Path(root).resolve()
    try:
        key = run_dir.relative_to(root).as_posix()
    except ValueError:
        root, key = run_dir.parent, run_dir.name
    return root, key


def index_run(run_dir, root=None) -> str:
    """Index one run directory now (into the index of `root`, default its parent folder); its key."""
    root, key = _root_and_key(run_dir, root)
    row, metrics = read_run(root / key)
    stamps = (_stamp(root / key / "run.yaml"), _stamp(root / key / "summary.json"))
    con = connect(root)
    try:
        with _write(con):
            _upsert(con, key, row, metrics, stamps)
    finally:
        con.close()
    return key


def index_subscriber(root):
    """A run subscriber (runner.run_experiment(subscribers=...)) indexing the finished run into
    the catalog of results folder `root`. A failure to index is said on stderr, never fails the run."""

    def subscriber(result: dict) -> None:
        import sys

        try:
            index_run(result["run_dir"], root)
        except (OSError, sqlite3.Error, InputError) as e:
            print(f"softcli: note: run not indexed in {db_path(root)} ({e}); `softcli runs` will index it",
                  file=sys.stderr, flush=True)

    return subscriber


# ---- asking --------------------------------------------------------------------------------
_WHERE = re.compile(r"^\s*([A-Za-z0-9_.\-\[\]]+)\s*(<=|>=|!=|==|<|>|=)\s*(\S.*?)\s*$")


def parse_where(text: str) -> tuple[str, str, float]:
    """`rmse_mm<1.5` -> ("rmse_mm", "<", 1.5); one line naming the text and what is allowed."""
    m = _WHERE.match(text or "")
    if not m:
        raise InputError(f"--where {text!r}: allowed METRIC<VALUE, METRIC<=VALUE, METRIC>VALUE, METRIC>=VALUE, "
                         f"METRIC=VALUE or METRIC!=VALUE (e.g. rmse_mm<1.5; quote it in the shell)")
    key, op, raw = m.groups()
    try:
        value = float(raw)
    except ValueError:
        raise InputError(f"--where {text!r}: {raw!r} is not a number") from None
    return key.replace("[", ".").replace("]", ""), {"==": "="}.get(op, op), value


def parse_date(text: str, what: str, end: bool = False) -> float:
    """Epoch seconds of a date (YYYY-MM-DD: its start, or with end=True its end) or an ISO time."""
    try:
        if re.fullmatch(r"\d{4}-\d{2}-\d{2}", text or ""):
            day = _dt.datetime.fromisoformat(text)
            return (day + _dt.timedelta(days=1)).timestamp() - 1e-6 if end else day.timestamp()
        text = text[:-1] + "+00:00" if text.endswith(("Z", "z")) else text
        return _dt.datetime.fromisoformat(text).timestamp()
    except (TypeError, ValueError, AttributeError):
        raise InputError(f"{what} {text!r}: allowed a date YYYY-MM-DD or an ISO 8601 time "
                         f"(YYYY-MM-DDTHH:MM[:SS][+HH:MM])") from None


def _driven(run_dir: Path) -> bool:
    """Whether a live process holds the run's lock (the run is really going on)."""
    try:
        pid = int((run_dir / LOCK_NAME).read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    except OSError:
        return False
    return True


def _live_status(root: Path, row: dict) -> dict:
    """A row whose run.yaml says running, as it is now: running, or stopped (no process drives it)."""
    if row.get("status") == "running" and not _driven(Path(root) / row["run"]):
        row["status"] = "stopped"
        row["reason"] = row.get("reason") or "run.yaml says running, but no process holds its run.lock (killed?)"
    return row


def _row_dict(cur, row) -> dict:
    d = dict(zip([c[0] for c in cur.description], row))
    for k in ("tags", "overrides"):
        if k in d:
            d[k] = json.loads(d[k] or "[]")
    d.pop("run_stamp", None)
    d.pop("summary_stamp", None)
    return d


def query(root, kind: str | None = None, robot: str | None = None, tags: Iterable[str] = (),
          since: str | None = None, until: str | None = None, status: str | None = None,
          where: Iterable[str] = (), limit: int | None = None, refresh_first: bool = True) -> list[dict]:
    """The runs under `root` that pass every filter, newest first (each a dict of the catalog's
    columns). Tags: all of them. robot: the config's file name or stem, or a path ending so."""
    conditions = [parse_where(w) for w in where or ()]
    since_ts = None if since is None else parse_date(since, "--since")
    until_ts = None if until is None else parse_date(until, "--until", end=True)
    if status is not None and status not in STATUSES:
        raise InputError(f"--status {status!r}: allowed {', '.join(STATUSES)}")
    con = connect(root)
    try:
        if refresh_first:
            refresh(root, con)
        sql, args = ["SELECT * FROM runs r WHERE 1"], []
        if kind:
            sql.append("AND r.kind = ?")
            args.append(kind)
        if robot:
            sql.append("AND (r.robot = ? OR r.robot_file = ? OR r.robot_file LIKE ? ESCAPE '\\' "
                       "OR r.robot || '.yaml' = ?)")
            like = "%/" + robot.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")
            args += [robot, robot, like, robot]
        for t in tags or ():
            sql.append("AND EXISTS (SELECT 1 FROM tags t WHERE t.run = r.run AND t.tag = ?)")
            args.append(t)
        if since_ts is not None:
            sql.append("AND r.start_ts >= ?")
            args.append(since_ts)
        if until_ts is not None:
            sql.append("AND r.start_ts <= ?")
            args.append(until_ts)
        if status:  # running and stopped are both `running` in run.yaml: told apart by the lock below
            sql.append("AND r.status = ?")
            args.append("running" if status == "stopped" else status)
        for key, op, value in conditions:
            match = "(m.key = ? OR m.key LIKE ? ESCAPE '\\')"
            like = "%." + key.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_")
            sql.append(f"AND EXISTS (SELECT 1 FROM metrics m WHERE m.run = r.run AND {match}) "
                       f"AND NOT EXISTS (SELECT 1 FROM metrics m WHERE m.run = r.run AND {match} "
                       f"AND NOT (m.value {'<>' if op == '!=' else op} ?))")
            args += [key, like, key, like, value]
        sql.append("ORDER BY r.start_ts IS NULL, r.start_ts DESC, r.run DESC")
        if limit and status not in ("running", "stopped"):
            sql.append("LIMIT ?")
            args.append(int(limit))
        cur = con.execute(" ".join(sql), args)
        rows = [_live_status(Path(root), _row_dict(cur, row)) for row in cur.fetchall()]
        if status in ("running", "stopped"):
            rows = [r for r in rows if r["status"] == status][:limit or None]
        return rows
    finally:
        con.close()


def find_run(root, run: str, con: sqlite3.Connection | None = None) -> str:
    """The catalog key of RUN: a key, a directory name, a path to the run directory, or a unique
    prefix or suffix of a directory name."""
    root = Path(root)
    own = con is None
    con = con or connect(root)
    try:
        keys = [r[0] for r in con.execute("SELECT run FROM runs")]
        p = Path(run)
        if p.is_dir():
            try:
                rel = p.resolve().relative_to(root.resolve()).as_posix()
                if rel in keys:
                    return rel
            except ValueError:
                pass
        for rule in (lambda k: k == run, lambda k: k.rsplit("/", 1)[-1] == run,
                     lambda k: k.rsplit("/", 1)[-1].startswith(run), lambda k: k.endswith(run)):
            hits = [k for k in keys if rule(k)]
            if len(hits) == 1:
                return hits[0]
            if len(hits) > 1:
                raise InputError(f"run {run!r}: {len(hits)} runs match ({', '.join(sorted(hits)[:5])}"
                                 f"{', ...' if len(hits) > 5 else ''}); give more of the name")
        raise InputError(f"run {run!r}: no such run in {root} (`softcli runs` lists them)")
    finally:
        if own:
            con.close()


def show(root, run: str) -> dict:
    """One run: its catalog row, metrics (dotted key -> value) and where its directory is."""
    con = connect(root)
    try:
        refresh(root, con)
        key = find_run(root, run, con)
        cur = con.execute("SELECT * FROM runs WHERE run = ?", (key,))
        d = _live_status(Path(root), _row_dict(cur, cur.fetchone()))
        d["metrics"] = dict(con.execute("SELECT key, value FROM metrics WHERE run = ? ORDER BY key", (key,)))
        d["run_dir"] = str(Path(root) / key)
        return d
    finally:
        con.close()


def _flat(d, prefix: str = "") -> dict:
    out = {}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(d, list) and d and all(isinstance(v, dict) for v in d):
        for i, v in enumerate(d):
            out.update(_flat(v, f"{prefix}.{i}"))
    else:
        out[prefix] = d
    return out


def compare(root, a: str, b: str) -> dict:
    """Two runs side by side: their metadata, every metric of either (A, B, B - A), and the
    settings of the experiment, robot and rig as run that differ (dotted keys)."""
    ra, rb = show(root, a), show(root, b)
    metrics = []
    for key in sorted(set(ra["metrics"]) | set(rb["metrics"])):
        va, vb = ra["metrics"].get(key), rb["metrics"].get(key)
        metrics.append({"metric": key, "a": va, "b": vb, "b_minus_a": None if va is None or vb is None else vb - va})
    settings = []
    try:
        ma, mb = (_load_yaml(Path(r["run_dir"]) / "run.yaml") or {} for r in (ra, rb))
        for section in ("experiment", "robot", "rig"):
            fa, fb = _flat(ma.get(section) or {}), _flat(mb.get(section) or {})
            for key in sorted(set(fa) | set(fb)):
                if fa.get(key) != fb.get(key):
                    settings.append({"setting": f"{section}.{key}", "a": fa.get(key), "b": fb.get(key)})
    except Exception:  # noqa: BLE001 - an unreadable run.yaml: metrics and metadata still compare
        pass
    fields = ("run", "kind", "name", "robot", "rig", "status", "start_time", "seed", "tags", "overrides",
              "operator", "host", "fingerprint")
    return {"a": {k: ra.get(k) for k in fields}, "b": {k: rb.get(k) for k in fields},
            "same_experiment": ra.get("fingerprint") == rb.get("fingerprint") and ra.get("fingerprint") is not None,
            "metrics": metrics, "settings": settings}


def timed_query(root, **filters) -> tuple[list[dict], float]:
    """query() and its wall time [s] (what `softcli runs --json` reports as query_s)."""
    t0 = time.perf_counter()
    rows = query(root, **filters)
    return rows, time.perf_counter() - t0
