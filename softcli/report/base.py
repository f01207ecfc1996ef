"""What a kind's report hands the report builder: named, captioned figure builders, tables, labels."""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Callable

import matplotlib

from .style import STYLE

__all__ = ["Plot", "slug", "md_table", "run_labels"]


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


def md_table(headers, rows, align=None) -> str:
    """A GitHub Markdown table; `align`: one of 'l', 'r' per column (numbers right by default)."""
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
    return "\n".join(out) + "\n"


def run_labels(runs) -> list[str]:
    """One legend label per run: its directory name, numbered when two runs share one."""
    out, seen = [], {}
    for r in runs:
        n = r.name
        seen[n] = seen.get(n, 0) + 1
        out.append(n if seen[n] == 1 else f"{n} #{seen[n]}")
    return out
