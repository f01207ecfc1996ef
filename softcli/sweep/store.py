"""A sweep's directory on disk: Parquet part files, kept run directories, provenance in sweep.yaml.

    <out>/<name>/
      sweep.yaml           the file, its fingerprint, versions, scheduler, start, end, status, failures
      rows/<task>.parquet  one part per finished task (one row per pose, run or dataset)
      runs/<task>/         (experiment sweeps) each run's own run directory
      figures/*.png

A part is written to a temporary name and renamed (atomic on one filesystem), and a task's run
directory is in place before its part: a part on disk means the task is finished. Rerunning the
same sweep skips tasks whose part exists; a different sweep into the same directory is refused.
"""
from __future__ import annotations

import io
import os
import shutil
import tarfile
from pathlib import Path

import yaml

from .adapters import InputError, plain

__all__ = ["Store", "read_results"]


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
        return {p.stem for p in self.rows.glob("*.parquet")}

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
        pq.write_table(table, tmp)
        os.replace(tmp, self.rows / f"{task_id}.parquet")

    def write_meta(self, meta: dict) -> None:
        tmp = self.root / ".sweep.yaml.tmp"
        tmp.write_text(yaml.safe_dump(plain(meta), sort_keys=False, allow_unicode=True))
        os.replace(tmp, self.meta_path)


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
    frames = [pq.read_table(p).to_pandas() for p in parts]
    frames = [f for f in frames if len(f.columns)]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
