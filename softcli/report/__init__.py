"""Reports of finished runs: the figures and tables a soft-robotics paper shows, from the run alone.

    from softcli.report import build_report
    build_report("results/20261213-130027-tracking")             # figures/*.png, tables/, report.md
    build_report(run_a, others=[run_b], out="cmp", labels=["nominal", "calibrated"],
                 formats=("pdf", "png"), dpi=600)                  # an overlay, written into cmp/ only

Everything comes from the run directory (run.yaml, points.csv, log.csv, summary.json), so a
run copied from another machine reports the same, byte for byte. Headless (Agg, no pyplot).
A figure that cannot be drawn from what a run recorded (an older run without some column) is
listed in report.md instead of failing the report; a directory that is not a readable run is one
InputError.

Importing this package subscribes `report_finished_run` to the run engine's report hooks
(softcli.experiments.hooks): `run_experiment(report=True)` then builds each finished run's report.

Also: `python -m softcli.report RUN_DIR [OTHER_RUN ...] [--out DIR] [--label NAME ...] [--format pdf ...]`.
"""
from __future__ import annotations

import sys
from pathlib import Path

from ..errors import InputError
from ..experiments.hooks import subscribe_report
from ..serialize import write_atomic
from .base import Plot
from .rundata import Run, kind_of_run, load_run

__all__ = ["build_report", "report_finished_run", "figure_options", "FORMATS_ENV", "DPI_ENV", "load_run", "plots_for", "compare_plots", "Run", "Plot"]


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


def _render(plots, figdir: Path, made: list, failed: list, formats=("png",), dpi: int = 300) -> None:
    from .style import save

    for p in plots:
        try:
            fig = p.build()
            sizes = save(fig, figdir / p.name, formats, dpi)
            fig.clear()
            made.append((p, sizes))
        except Exception as e:  # noqa: BLE001 - one figure must not cost the whole report
            msg = str(e).strip().splitlines()[0] if str(e).strip() else ""
            failed.append((p, f"{type(e).__name__}: {msg}"[:200]))


def _inside(path: Path, root: Path) -> bool:
    path, root = path.resolve(), root.resolve()
    return path == root or root in path.parents


FORMATS_ENV = "SOFTCLI_FIG_FORMATS"  # e.g. "pdf,png": the formats of reports built without formats=
DPI_ENV = "SOFTCLI_FIG_DPI"  # e.g. "600": the PNG resolution of reports built without dpi=


def figure_options(formats=None, dpi=None) -> tuple[tuple[str, ...], int]:
    """(formats, dpi) to use: the arguments, else $SOFTCLI_FIG_FORMATS and $SOFTCLI_FIG_DPI, else PNG at 300 dpi.
    The environment is how a run's own report (built by the run engine) gets the experiment command's options."""
    import os

    from .style import MIN_DPI, check_formats

    if formats is None:
        formats = os.environ.get(FORMATS_ENV) or ("png",)
    try:
        formats = check_formats(formats)
    except ValueError as e:
        raise InputError(f"--format: {e}") from None
    if dpi is None:
        raw = os.environ.get(DPI_ENV) or "300"
        try:
            dpi = int(raw)
        except ValueError:
            raise InputError(f"{DPI_ENV}={raw!r}: allowed an integer >= {MIN_DPI}") from None
    if isinstance(dpi, bool) or not isinstance(dpi, int) or dpi < MIN_DPI:
        raise InputError(f"--dpi {dpi}: allowed an integer >= {MIN_DPI} (print needs {MIN_DPI} dpi or more)")
    return formats, dpi


def _refuse_live_runs(run_dirs) -> None:
    """A run that another process still drives (its run.lock names a live pid) has no report yet:
    one built now would be stale at once and written into a directory being written."""
    from ..experiments.integrity import lock_holder

    for d in run_dirs:
        pid = lock_holder(d)
        if pid is not None:
            raise InputError(f"{d}: run in progress (pid {pid}); its report is built when it ends "
                             f"(or run `softcli report {d}` after it has)")


def build_report(run_dir, others=(), out=None, labels=None, formats=None, dpi=None) -> Path:
    """Write the figures (figures/<name>.<format>), the tables (tables/<name>.csv and .tex) and report.md
    of the run in run_dir; with `others`, overlay those runs of the same kind (figures/compare-*, and a
    Comparison section). Returns the path of report.md.

    out: the directory to write into (made if missing); default run_dir itself. It may not be, or lie
    inside, any input run, so an overlay never changes a run; with `others` it is required.
    labels: one legend label per run (run_dir first, then others), instead of the directory names.
    formats: any of "png", "pdf", "svg" (PDF and SVG are vectors); dpi: of the PNGs, at least 300. Not given:
    $SOFTCLI_FIG_FORMATS (e.g. "pdf,png") and $SOFTCLI_FIG_DPI, else PNG at 300 dpi (figure_options).
    """
    from . import markdown
    from .base import collect_tables
    from .tables import write_tables

    formats, dpi = figure_options(formats, dpi)
    _refuse_live_runs([run_dir, *(others or ())])
    run = load_run(run_dir)
    other_runs = [load_run(o) for o in (others or ())]
    runs = [run] + other_runs
    for o in other_runs:
        if o.kind != run.kind:
            raise InputError(f"{o.dir}: a {o.kind} run cannot be overlaid on {run.dir.name} ({run.kind}); "
                             f"compare runs of one kind")
    if labels:
        labels = [str(x) for x in labels]
        if len(labels) != len(runs):
            raise InputError(f"--label given {len(labels)} time(s) for {len(runs)} run(s): give one label per run, "
                             f"in the order of the runs")
        for r, lab in zip(runs, labels):
            r.label = lab
    if out is None:
        if other_runs:
            raise InputError("an overlay of runs needs --out DIR: the comparison is not written into an input run")
        target = run.dir
    else:
        target = Path(out)
        for r in runs:
            if _inside(target, r.dir) and not (r is run and not other_runs):
                raise InputError(f"--out {target}: inside the input run {r.dir}; choose a directory outside every "
                                 f"input run")
    figdir, tabdir = target / "figures", target / "tables"
    try:
        figdir.mkdir(parents=True, exist_ok=True)
        tabdir.mkdir(exist_ok=True)
    except OSError as e:
        raise InputError(f"{figdir}: cannot write the figures ({e.strerror})") from None
    made, failed = [], []
    _render(plots_for(run), figdir, made, failed, formats, dpi)
    cmade, cfailed = [], []
    if other_runs:
        _render(compare_plots(run, other_runs), figdir, cmade, cfailed, formats, dpi)
    with collect_tables() as tables:
        text = markdown.report(run, made, failed, other_runs, cmade, cfailed, formats=formats)
    write_tables(tables, tabdir)
    path = target / "report.md"
    write_atomic(path, text)
    for p, why in failed + cfailed:
        print(f"softcli report: figure {p.name} not drawn: {why}", file=sys.stderr)
    return path


def main(argv=None) -> int:
    """`python -m softcli.report RUN_DIR [OTHER ...] [--out DIR] [--label NAME ...] [--format F ...] [--dpi N]`:
    prints the path of report.md."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m softcli.report", description="Rebuild the report of runs.")
    ap.add_argument("runs", nargs="*", metavar="RUN_DIR")
    ap.add_argument("--out", default=None)
    ap.add_argument("--label", action="append", default=None)
    ap.add_argument("--format", action="append", default=None, choices=["png", "pdf", "svg"])
    ap.add_argument("--dpi", type=int, default=None)
    args = ap.parse_args(list(sys.argv[1:] if argv is None else argv))
    if not args.runs:
        ap.print_usage(sys.stderr)
        return 2
    try:
        print(build_report(args.runs[0], others=args.runs[1:], out=args.out, labels=args.label,
                           formats=tuple(args.format) if args.format else None, dpi=args.dpi))
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return e.exit_code
    return 0


@subscribe_report
def report_finished_run(result: dict) -> None:
    """A finished run's figures/ and report.md: the report's subscription to the run engine
    (experiments.hooks), made when this package is imported. `run_experiment(report=True)` calls it
    with the run's result; the engine itself never imports the report."""
    build_report(result["run_dir"])
