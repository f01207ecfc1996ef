"""What a kind's report hands the report builder: named, captioned figure builders, tables, labels."""
from __future__ import annotations

import contextlib
import contextvars
import re
from dataclasses import dataclass, field
from typing import Callable

import matplotlib

from .style import STYLE

__all__ = ["Plot", "Table", "slug", "md_table", "collect_tables", "run_labels", "heading"]


@dataclass
class Plot:
    """One figure of a report: figures/<name>.png, a one-line caption, and how to draw it."""

    name: str
    caption: str
    make: Callable

    def build(self):
        """The matplotlib Figure (not saved): what the tests open."""
        with matplotlib.rc_context(STYLE):
            return self.make()


def slug(s) -> str:
    """A file-name-safe piece of a condition name."""
    return re.sub(r"[^A-Za-z0-9._-]+", "_", str(s)).strip("_") or "x"


@dataclass
class Table:
    """One table of a report, cell for cell as report.md prints it (tables/<name>.csv and .tex)."""

    name: str
    headers: list
    rows: list
    align: list = field(default_factory=list)


_COLLECTOR: contextvars.ContextVar = contextvars.ContextVar("softcli_report_tables", default=None)


@contextlib.contextmanager
def collect_tables():
    """Within this block every md_table() is also recorded, in order: `with collect_tables() as tables: ...`."""
    found: list[Table] = []
    token = _COLLECTOR.set(found)
    try:
        yield found
    finally:
        _COLLECTOR.reset(token)


def md_table(headers, rows, align=None, name=None) -> str:
    """A GitHub Markdown table; `align`: one of 'l', 'r' per column (numbers right by default).

    `name` names the table's files (tables/<name>.csv, .tex) when a report is being built; without one
    it is numbered."""
    def cell(v):
        return str(v).replace("|", "\\|").replace("\n", " ")

    if align is None:  # numbers right, words left
        def numeric(v):
            t = str(v).replace("%", "").replace("±", " ").replace("<", "").replace("(n=", " ").replace(")", "")
            parts = t.split()
            try:
                return bool(parts) and all(float(x.replace("−", "-")) is not None for x in parts[:1])
            except ValueError:
                return str(v).strip() in ("–", "")
        align = ["l"] + ["r" if rows and all(numeric(r[i]) for r in rows) else "l" for i in range(1, len(headers))]
    out = ["| " + " | ".join(cell(h) for h in headers) + " |",
           "| " + " | ".join("---:" if a == "r" else ":---:" if a == "c" else "---" for a in align) + " |"]
    out += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
    found = _COLLECTOR.get()
    if found is not None:
        base = slug(name) if name else f"table-{len(found) + 1}"
        taken = {t.name for t in found}
        unique, k = base, 2
        while unique in taken:
            unique, k = f"{base}-{k}", k + 1
        found.append(Table(unique, [cell(h) for h in headers], [[cell(v) for v in r] for r in rows], list(align)))
    return "\n".join(out) + "\n"


def run_labels(runs) -> list[str]:
    """One legend label per run: the label the user gave it (`softcli report A B --label ...`), else its
    directory name; numbered when two runs share one."""
    out, seen = [], {}
    for r in runs:
        n = getattr(r, "label", None) or r.name
        seen[n] = seen.get(n, 0) + 1
        out.append(n if seen[n] == 1 else f"{n} #{seen[n]}")
    return out


def heading(run, subject: str) -> str:
    """A figure title: `subject`, then the experiment's name unless that only repeats the kind
    ("Directional stiffness: ..." for an experiment named "stiffness", not "Directional stiffness — stiffness")."""
    name = str(run.title).strip()
    plain = name.lower().replace("-", " ").replace("_", " ")
    if not name or plain.startswith(str(run.kind).lower()) or plain in subject.lower():
        return subject
    return f"{subject} ({name})"
