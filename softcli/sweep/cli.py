"""The sweep command: parse arguments, call run_sweep, print one line, return the exit code."""
from __future__ import annotations

import argparse
import sys

__all__ = ["main", "parser"]


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="softcli sweep", description=(
        "Run a sweep file (task: atlas | experiment | diagnose-study) on a Dask cluster or in-process. "
        "Finished tasks are kept: rerun the same command to resume."))
    p.add_argument("sweep", help="the sweep file (YAML), e.g. experiments/sweeps/atlas.yaml")
    p.add_argument("--scheduler", default=None, metavar="ADDR|none",
                   help="address of a running Dask scheduler (tcp://host:8786), or 'none' to run in this "
                        "process without Dask; default: a local cluster with one worker per core")
    p.add_argument("--workers", type=int, default=None, metavar="N", help="size of the local cluster (default: cores)")
    p.add_argument("--out", default="results", metavar="DIR", help="parent directory of the sweep's directory")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def main(argv: list[str] | None = None) -> int:
    """Exit codes: 0 done, 2 bad input (a malformed --scheduler too), 3 some tasks failed (all else kept),
    4 the cluster cannot be reached or every worker was lost (finished tasks kept), 130 interrupted."""
    from .adapters import SoftcliError
    from .engine import run_sweep

    args = parser().parse_args(sys.argv[1:] if argv is None else argv)
    try:
        root = run_sweep(args.sweep, scheduler=args.scheduler, workers=args.workers, out=args.out,
                         progress=not args.no_progress)
    except SoftcliError as e:
        from ..experiments.integrity import plain_message

        print(f"softcli: error: {plain_message(e)}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt as e:
        print(f"softcli: {e or 'interrupted'}", file=sys.stderr)
        return 130
    print(root)
    return 0
