"""Writing results: numpy and friends -> plain Python for YAML and strict JSON, and atomic files.

`plain` turns non-finite floats into null, so summary.json is strict JSON. `atomic_path` and
`write_atomic` are the one way softcli replaces a file: write a sibling `<name>.tmp`, then
`os.replace` it, so a reader (or a crash) sees the old file or the new one, never half of one.
"""
from __future__ import annotations

import contextlib
import math
import os
from pathlib import Path

import numpy as np

__all__ = ["plain", "atomic_path", "write_atomic"]


def plain(obj):
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return plain(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


@contextlib.contextmanager
def atomic_path(path):
    """Yield the temporary sibling to write; on a clean exit it replaces `path` in one step."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    yield tmp
    os.replace(tmp, path)


def write_atomic(path, text: str) -> None:
    """Replace the text file `path` with `text` in one step."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
