"""softcli: experiment runner for pneumatic soft continuum robots.

The public API, for a notebook or a script (docs/api.md has a worked example):

    import softcli
    model = softcli.RobotModel(softcli.load_robot_config())   # ./configs/robot.yaml, else the packaged one
    result = softcli.run_experiment(softcli.load_experiment("experiments/tracking.yaml"), "experiments/tracking.yaml")
    run = softcli.load_run(result["run_dir"])                  # run.yaml, points.csv, log.csv, summary.json
    softcli.diagnose(run.dir / "points.csv")                   # which effect the model misses
    softcli.calibrate("experiments/calibration.yaml")           # E(p) from bending tests

The names are loaded on first use (PEP 562), so `import softcli` stays light: no numba,
scipy, pandas or matplotlib until a name that needs them is asked for.
"""
from __future__ import annotations

import importlib

from .version import __version__

__all__ = ["__version__", "RobotModel", "load_robot_config", "load_experiment", "experiment_from_dict",
           "run_experiment", "load_run", "diagnose", "calibrate", "compute_workspace"]

# public name -> (module, attribute), imported when first asked for
_LAZY = {
    "RobotModel": ("softcli.model", "RobotModel"),
    "load_robot_config": ("softcli.defaults", "load_robot_config"),
    "load_experiment": ("softcli.experiments.spec", "load_experiment"),
    "experiment_from_dict": ("softcli.experiments.spec", "experiment_from_dict"),
    "run_experiment": ("softcli.experiments.runner", "run_experiment"),
    "load_run": ("softcli.report.rundata", "load_run"),
    "diagnose": ("softcli.analysis.diagnose", "diagnose"),
    "calibrate": ("softcli.experiments.calibrate", "calibrate"),
    "compute_workspace": ("softcli.workspace", "compute_workspace"),
}

# names whose runs build their report (report=True): the report package subscribes on import
_WITH_REPORT = ("run_experiment", "calibrate")


def __getattr__(name: str):
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'softcli' has no attribute {name!r}") from None
    if name in _WITH_REPORT:  # the report subscribes to finished runs when it is imported
        importlib.import_module("softcli.report")
    value = getattr(importlib.import_module(module), attr)
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
