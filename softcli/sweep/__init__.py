"""Sweeps: many solves, runs or diagnoses from one YAML file, in-process or on a Dask cluster.

    from softcli.sweep import run_sweep, read_results
    root = run_sweep("experiments/sweeps/atlas.yaml", scheduler="none")   # or None: LocalCluster
    df = read_results(root)                                                # one row per pose

Task kinds (`task:` in the file): atlas, experiment, diagnose-study (softcli.sweep.kinds).
The command line is `python -m softcli.sweep SWEEP.yaml [--scheduler ADDR|none] [--workers N]
[--out DIR]`; docs/sweep.md describes the files, the results and what a cluster needs.
"""
from .cli import main
from .engine import load_sweep, run_sweep
from .store import read_results

__all__ = ["run_sweep", "load_sweep", "read_results", "main"]
