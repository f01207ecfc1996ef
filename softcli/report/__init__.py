"""Reports of finished runs: the figures and tables a soft-robotics paper shows, from the run alone.

    from softcli.report import build_report
    build_report("results/20261213-130027-tracking")             # figures/*.png + report.md
    build_report(run_a, others=[run_b])                            # + figures/compare-*.png

Everything comes from the run directory (run.yaml, points.csv, log.csv, summary.json), so a
run copied from another machine reports the same, byte for byte. Headless (Agg, no pyplot).
A figure that cannot be drawn from what a run recorded (an older run without some column) is
listed in report.md instead of failing the report; a directory that is not a readable run is one
InputError.

Also: `python -m softcli.report RUN_DIR [OTHER_RUN ...]`.
"""
from __future__ import annotations

import sys
from pathlib import Path

from ..errors import InputError
from ..serialize import write_atomic
from .base import Plot
from .rundata import Run, kind_of_run, load_run

__all__ = ["build_report", "load_run", "plots_for", "compare_plots", "Run", "Plot"]


def plots_for(run: Run) -> list[Plot]:
    """The figures of one run (builders; call .build() for a matplotlib Figure)."""
    kind = kind_of_run(run)
    if not len(run.points) and not (kind.plots_from_log and len(run.log)):
        return []  # nothing steady was recorded (some kinds draw from log.csv alone)
    return kind.plots(run)


def compare_plots(run: Run, others: list[Run]) -> list[Plot]:
    """Overlays of `run` and `others` (same kind), named compare-*."""
    from . import compare

    return compare.plots(run, others)


def _render(plots, figdir: Path, made: list, failed: list) -> None:
    import matplotlib

    from .style import STYLE, save

    for p in plots:
        try:
            with matplotlib.rc_context(STYLE):
                fig = p.make()
                size = save(fig, figdir / f"{p.name}.png")
            fig.clear()
            made.append((p, size))
        except Exception as e:  # noqa: BLE001 - one figure must not cost the whole report
            msg = str(e).strip().splitlines()[0] if str(e).strip() else ""
            failed.append((p, f"{type(e).__name__}: {msg}"[:200]))


def build_report(run_dir, others=()) -> Path:
    """Write run_dir/figures/*.png and run_dir/report.md; with `others`, also the comparison
    (figures/compare-*.png and a section of report.md). Returns the path of report.md."""
    from . import markdown

    run = load_run(run_dir)
    other_runs = [load_run(o) for o in (others or ())]
    for o in other_runs:
        if o.kind != run.kind:
            raise InputError(f"{o.dir}: a {o.kind} run cannot be overlaid on {run.dir.name} ({run.kind}); "
                             f"compare runs of one kind")
    figdir = run.dir / "figures"
    try:
        figdir.mkdir(exist_ok=True)
    except OSError as e:
        raise InputError(f"{figdir}: cannot write the figures ({e.strerror})") from None
    made, failed = [], []
    _render(plots_for(run), figdir, made, failed)
    cmade, cfailed = [], []
    if other_runs:
        _render(compare_plots(run, other_runs), figdir, cmade, cfailed)
    text = markdown.report(run, made, failed, other_runs, cmade, cfailed)
    out = run.dir / "report.md"
    write_atomic(out, text)
    for p, why in failed + cfailed:
        print(f"softcli report: figure {p.name} not drawn: {why}", file=sys.stderr)
    return out


def main(argv=None) -> int:
    """`python -m softcli.report RUN_DIR [OTHER ...]`: prints the path of report.md."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print("usage: python -m softcli.report RUN_DIR [OTHER_RUN_DIR ...]")
        return 0 if args else 2
    try:
        print(build_report(args[0], others=args[1:]))
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return e.exit_code
    return 0
