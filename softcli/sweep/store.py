"""A sweep's directory on disk: Parquet part files, kept run directories, provenance in sweep.yaml.

    <out>/<name>/
      sweep.yaml           the file, its fingerprint, versions, scheduler, start, end, status, failures
      rows/<task>.parquet  one part per finished task (one row per pose, run or dataset)
      rows/<task>.parquet.json  the part's row count, size and sha256, written with it
      bad-parts/           parts a rerun found corrupt (kept, never read; their tasks are run again)
      runs/<task>/         (experiment sweeps) each run's own run directory
      figures/*.png

A part is written to a temporary name and renamed (atomic on one filesystem), and a task's run
directory is in place before its part: a part on disk means the task is finished. Rerunning the
same sweep skips tasks whose part exists and is whole: its size and checksum match what was recorded
when it was written, and its footer gives the recorded row count. A part that is not (0 bytes, cut
short, overwritten) is moved to bad-parts/ with a note naming it, and its task is run again.
"""
from __future__ import annotations

import hashlib
import io
import json
import os
import shutil
import sys
import tarfile
import time
from pathlib import Path

import yaml

from .adapters import InputError, plain

__all__ = ["Store", "read_results", "verify_part"]


class Store:
    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.rows = self.root / "rows"
        self.runs = self.root / "runs"
        self.meta_path = self.root / "sweep.yaml"

    def open(self, fingerprint: str) -> dict:
        """The previous provenance (resume) or {} (new); refuses a directory of another sweep."""
        prev = {}
        if self.meta_path.exists():
            prev = yaml.safe_load(self.meta_path.read_text()) or {}
            if prev.get("fingerprint") != fingerprint:
                raise InputError(f"{self.root}: holds another sweep (fingerprint {str(prev.get('fingerprint'))[:12]}, "
                                 f"this one {fingerprint[:12]}); give another --out or remove that directory")
        self.rows.mkdir(parents=True, exist_ok=True)
        for tmp in list(self.rows.glob(".*.tmp")) + list(self.runs.glob(".*.tmp")):
            shutil.rmtree(tmp, ignore_errors=True) if tmp.is_dir() else tmp.unlink(missing_ok=True)
        return prev

    def done(self) -> set[str]:
        """The finished tasks: those whose part is whole (verify_part); a bad part is set aside."""
        out = set()
        for part in sorted(self.rows.glob("*.parquet")):
            why = verify_part(part)
            if why is None:
                out.add(part.stem)
            else:
                self.set_aside(part, why)
        return out

    def set_aside(self, part: Path, why: str) -> None:
        bad = self.root / "bad-parts"
        bad.mkdir(exist_ok=True)
        dest = bad / f"{part.name}.{time.strftime('%Y%m%d-%H%M%S')}"
        os.replace(part, dest)
        record = _record_path(part)
        if record.exists():
            os.replace(record, dest.with_name(dest.name + ".json"))
        print(f"softcli: sweep: {part} is not a whole part ({why}); moved to {dest}, its task is run again",
              file=sys.stderr, flush=True)

    def write(self, task_id: str, rows, files: bytes | None = None) -> None:
        """The task's files (if any), then its part: atomically, so a part marks a finished task."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        if files is not None:
            self.runs.mkdir(parents=True, exist_ok=True)
            tmp = self.runs / f".{task_id}.tmp"
            final = self.runs / task_id
            shutil.rmtree(tmp, ignore_errors=True)
            tmp.mkdir()
            with tarfile.open(fileobj=io.BytesIO(files), mode="r:gz") as tar:
                tar.extractall(tmp, filter="data")
            shutil.rmtree(final, ignore_errors=True)
            os.replace(tmp, final)
        table = pa.Table.from_pandas(rows, preserve_index=False)
        tmp = self.rows / f".{task_id}.parquet.tmp"
        final = self.rows / f"{task_id}.parquet"
        pq.write_table(table, tmp)
        record = {"rows": int(table.num_rows), "bytes": tmp.stat().st_size, "sha256": _sha256(tmp)}
        rtmp = self.rows / f".{task_id}.parquet.json.tmp"
        rtmp.write_text(json.dumps(record))
        os.replace(rtmp, _record_path(final))  # the record first: a part never exists without it
        os.replace(tmp, final)

    def write_meta(self, meta: dict) -> None:
        tmp = self.root / ".sweep.yaml.tmp"
        tmp.write_text(yaml.safe_dump(plain(meta), sort_keys=False, allow_unicode=True))
        os.replace(tmp, self.meta_path)


def _record_path(part: Path) -> Path:
    return part.with_name(part.name + ".json")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def verify_part(part: Path) -> str | None:
    """None if `part` is whole, else why not: its size and sha256 against the record written with it,
    and the row count its Parquet footer gives (a part of an older sweep, without a record: the footer)."""
    import pyarrow.parquet as pq

    part = Path(part)
    size = part.stat().st_size
    if size == 0:
        return "0 bytes"
    record = None
    rp = _record_path(part)
    if rp.exists():
        try:
            record = json.loads(rp.read_text())
            int(record["rows"]), int(record["bytes"]), str(record["sha256"])
        except (OSError, ValueError, KeyError, TypeError):
            record = None  # an unreadable record: the footer decides
    if record is not None:
        if size != int(record["bytes"]):
            return f"{size} bytes, {record['bytes']} written"
        if _sha256(part) != record["sha256"]:
            return "its checksum differs from the one recorded when it was written"
    try:
        rows = pq.ParquetFile(part).metadata.num_rows
    except Exception as e:  # noqa: BLE001 - pyarrow raises several types for a damaged file
        return f"not readable as Parquet: {' '.join(str(e).split())[:120]}"
    if record is not None and rows != int(record["rows"]):
        return f"{rows} rows, {record['rows']} written"
    return None


def read_results(root: str | Path):
    """All rows of a sweep directory (or of its rows/ directory) as one pandas DataFrame.

    Parts are read one by one and concatenated, so parts whose columns differ (experiment
    summaries of different kinds) keep every column. Rows are in task order.
    """
    import pandas as pd
    import pyarrow.parquet as pq

    root = Path(root)
    rows = root / "rows" if (root / "rows").is_dir() else root
    parts = sorted(rows.glob("*.parquet"))
    if not parts:
        return pd.DataFrame()
    frames = []
    for p in parts:
        try:
            frames.append(pq.read_table(p).to_pandas())
        except Exception as e:  # noqa: BLE001 - a damaged part: named, never a traceback
            raise InputError(f"{p}: not a readable part ({' '.join(str(e).split())[:120]}); rerun the sweep "
                             f"to run its task again") from None
    frames = [f for f in frames if len(f.columns)]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
