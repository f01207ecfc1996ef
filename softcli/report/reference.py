"""The report's reference section: a run's numbers beside a reference-data file's, with the ratio.

Renders the rows of softcli.analysis.reference.reference_rows (summary.json's "reference" key) as
a Markdown section of report.md. Pure: rows in, text out.
"""
from __future__ import annotations

import math

from .base import md_table

__all__ = ["reference_section", "reference_table", "OFF_FACTOR"]

OFF_FACTOR = 1.3  # a ratio outside x/÷ this is marked


def _num(v, digits=3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    return f"{v:.{digits}g}"


def _mark(ratio) -> str:
    if ratio is None or not math.isfinite(ratio) or ratio <= 0:
        return "no value"
    return "" if abs(math.log(ratio)) <= math.log(OFF_FACTOR) else f"outside ×/÷{OFF_FACTOR:g}"


def reference_table(rows) -> str:
    """Markdown table: quantity, run, reference, unit, ratio (run / reference), flag, source."""
    body = [[r["quantity"], _num(r.get("run")), _num(r.get("reference")), r.get("unit", ""), _num(r.get("ratio")),
             _mark(r.get("ratio")), f"{r.get('source', '')} ({r.get('id', '')})"] for r in rows]
    return md_table(["quantity", "run", "reference", "unit", "run / reference", "", "source"], body,
                    align=["l", "r", "r", "l", "r", "l", "l"])


def reference_section(reference: dict | None) -> str:
    """report.md's section for summary.json's "reference": {"file": path, "rows": [...]} ('' when None)."""
    if not reference:
        return ""
    rows = reference.get("rows") or []
    head = f"## Reference data\n\nThe run's numbers beside those of `{reference.get('file', '?')}`"
    if reference.get("error"):
        return head + f": the file could not be read ({reference['error']}).\n"
    if not rows:
        return head + ": no entry of that file was measured the same way by this run.\n"
    n_off = sum(1 for r in rows if _mark(r.get("ratio")))
    return (head + f" ({len(rows)} numbers, {n_off} outside ×/÷{OFF_FACTOR:g} or without a value).\n\n"
            + reference_table(rows))
