"""report.md: title, status, provenance, the summary metrics as tables, every figure embedded."""
from __future__ import annotations

from .base import md_table
from .rundata import kind_of_run

__all__ = ["report"]


def _provenance(run) -> str:
    m = run.meta
    rig = m.get("rig") or {}
    commit = m.get("git_commit")
    rows = [
        ("experiment", f"`{run.exp.get('name', '?')}` ({run.kind})"),
        ("description", run.exp.get("description") or "–"),
        ("experiment file", f"`{m.get('experiment_file')}`" if m.get("experiment_file") else "–"),
        ("softcli version", m.get("softcli_version") or "–"),
        ("git commit", f"`{commit[:12]}`" if commit else "–"),
        ("seed", m.get("seed", "–")),
        ("rig", rig.get("kind", "–")),
        ("control law", run.exp.get("law", "–")),
        ("start", m.get("start_time") or "–"),
        ("end", m.get("end_time") or "–"),
        ("command", f"`{m.get('command')}`" if m.get("command") else "–"),
        ("conditions finished", len(m.get("finished_conditions") or [])),
        ("points / log rows", f"{len(run.points)} / {len(run.log)}"),
    ]
    if m.get("resumed"):
        rows.append(("resumed", ", ".join(map(str, m["resumed"]))))
    return md_table(["", ""], rows, align=["l", "l"], name="provenance")


def _figures(made, failed, formats=("png",)) -> str:
    """Each figure embedded (PNG, else SVG), the other formats linked."""
    shown = next((f for f in ("png", "svg") if f in formats), None)
    out = []
    for p, size in made:
        links = ", ".join(f"[{f.upper()}](figures/{p.name}.{f})" for f in formats if f != shown)
        head = f"![{p.name}](figures/{p.name}.{shown})\n\n" if shown else f"**{p.name}**\n\n"
        out.append(head + f"*{p.caption}*" + (f" ({links})" if links else "") + "\n")
    if failed:
        out.append("Figures that could not be drawn from this run's data:\n")
        out += [f"- `{p.name}`: {why}" for p, why in failed]
        out.append("")
    return "\n".join(out)


def report(run, made, failed, others=(), cmade=(), cfailed=(), formats=("png",)) -> str:
    kind = kind_of_run(run)
    status = run.status
    badge = {"complete": "complete", "interrupted": "**interrupted**",
             "running": "**incomplete (still running or crashed)**"}
    lines = [f"# {kind.title}: {run.title}", "",
             f"Run `{run.name}`, status: {badge.get(status, status)}."]
    reason = run.meta.get("reason") or run.summary.get("reason")
    if reason:
        lines.append(f"Reason: {reason}.")
    if run.summary.get("recomputed"):
        lines.append("(summary.json was missing: the metrics below are recomputed from points.csv.)")
    lines += ["", "## Provenance", "", _provenance(run)]
    body = ""
    if len(run.points):
        try:
            body = kind.tables(run)
        except Exception as e:  # noqa: BLE001
            body = f"(the summary tables could not be written: {type(e).__name__}: {e})\n"
    else:
        body = "No steady-state points were recorded (the run stopped before its first point).\n"
    lines += ["## Results", "", body]
    if run.summary.get("reference"):
        from .reference import reference_section

        lines.append(reference_section(run.summary.get("reference")))
    if made or failed:
        lines += ["## Figures", "", _figures(made, failed, formats)]
    if others:
        from . import compare

        lines += ["## Comparison", "", compare.tables(run, list(others)), _figures(cmade, cfailed, formats)]
    names = ", ".join(f"`{r.name}`" for r in [run, *others])
    lines.append(f"*Built by `softcli report` from the run.yaml, points.csv, log.csv and summary.json of {names}; "
                 f"every table is also in tables/ as CSV and LaTeX (booktabs).*")
    return "\n".join(lines).rstrip() + "\n"
