"""Report tables as files a paper takes: tables/<name>.csv and tables/<name>.tex (booktabs).

The cells are the strings report.md prints (report.base.md_table records them while the report
is built), so the CSV, the LaTeX and the Markdown carry the same numbers, digit for digit.
"""
from __future__ import annotations

import csv
import io
import re
from pathlib import Path

from ..serialize import write_atomic

__all__ = ["to_csv", "to_latex", "latex_cell", "write_tables"]

# what report.md writes -> what LaTeX (pdflatex, no extra packages beyond booktabs) reads
_TEX = [("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("$", r"\$"), ("#", r"\#"), ("_", r"\_"),
        ("{", r"\{"), ("}", r"\}"), ("~", r"\textasciitilde{}"), ("^", r"\^{}")]
_MATH = {"±": r"\pm", "−": "-", "×": r"\times", "⁻¹": "^{-1}", "²": "^{2}", "³": "^{3}", "°": r"^{\circ}",
         "Δ": r"\Delta", "≤": r"\leq", "≥": r"\geq", "→": r"\to", "·": r"\cdot", "μ": r"\mu", "σ": r"\sigma",
         "θ": r"\theta", "≈": r"\approx", "∞": r"\infty", "<": "<", ">": ">"}
_TEXT = {"–": "--", "—": "---"}


def latex_cell(text: str) -> str:
    """One Markdown cell as LaTeX: special characters escaped, `code` as \\texttt, the few Unicode signs
    report.md uses as math."""
    s = str(text).replace("\\|", "|")
    parts = re.split(r"(`[^`]*`)", s)
    out = []
    for part in parts:
        code = part.startswith("`") and part.endswith("`") and len(part) >= 2
        body = part[1:-1] if code else part
        body = re.sub(r"\*\*([^*]+)\*\*", r"\1", body)  # Markdown bold
        for a, b in _TEX:
            body = body.replace(a, b)
        body = re.sub(r"\*+", lambda m: r"\ensuremath{^{" + m.group(0) + "}}", body)  # significance stars
        for a, b in _TEXT.items():
            body = body.replace(a, b)
        for a, b in _MATH.items():
            body = body.replace(a, r"\ensuremath{" + b + "}")
        out.append(r"\texttt{" + body + "}" if code else body)
    return "".join(out)


def to_csv(table) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(table.headers)
    w.writerows(table.rows)
    return buf.getvalue()


def to_latex(table, caption: str | None = None) -> str:
    """A booktabs tabular (\\toprule, \\midrule, \\bottomrule), numbers right-aligned; needs \\usepackage{booktabs}."""
    n = len(table.headers)
    align = (list(table.align) + ["l"] * n)[:n]
    spec = "".join("r" if a == "r" else "c" if a == "c" else "l" for a in align)
    lines = [f"% {table.name}: written by softcli report (same cells as report.md); needs \\usepackage{{booktabs}}"]
    if caption:
        lines.append(f"% {caption}")
    lines += [f"\\begin{{tabular}}{{{spec}}}", r"\toprule",
              " & ".join(latex_cell(h) for h in table.headers) + r" \\", r"\midrule"]
    lines += [" & ".join(latex_cell(c) for c in r) + r" \\" for r in table.rows]
    lines += [r"\bottomrule", r"\end{tabular}", ""]
    return "\n".join(lines)


def write_tables(tables, out_dir: Path) -> list[Path]:
    """tables/<name>.csv and .tex of every table; returns the CSV paths in order."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for t in tables:
        write_atomic(out_dir / f"{t.name}.csv", to_csv(t))
        write_atomic(out_dir / f"{t.name}.tex", to_latex(t))
        paths.append(out_dir / f"{t.name}.csv")
    return paths
