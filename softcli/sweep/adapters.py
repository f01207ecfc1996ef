"""The one door from softcli.sweep to the rest of softcli: every import of it is here.

Sweeps only orchestrate: robots, solves, experiments and diagnoses are the rest of softcli's
work, reached through these few public entry points. When one of them is renamed or moves, this
file changes and nothing else in the package does. All imports are lazy, so that importing the
sweep package (for `--help`, or on a Dask client) compiles nothing.
"""
from __future__ import annotations

from pathlib import Path

__all__ = [
    "InputError", "InfeasibleError", "SoftcliError", "softcli_version", "git_commit", "plain", "read_yaml",
    "default_robot_dict", "robot_config", "robot_model", "rot_to_quat", "experiment_dict",
    "check_experiment", "run_experiment", "diagnose", "effect_names",
    "numba_cache_dir",
]

from ..errors import InfeasibleError, InputError, SoftcliError  # noqa: E402  (tiny, no numba)


def softcli_version() -> str:
    from .. import __version__

    return __version__


def git_commit() -> str | None:
    from ..experiments.runner import git_commit as _git_commit

    return _git_commit()


def plain(obj):
    """numpy -> plain Python for YAML (non-finite floats become null)."""
    from ..serialize import plain as _plain

    return _plain(obj)


def read_yaml(path: str | Path):
    """A YAML file parsed as softcli parses its own (duplicate keys refused); errors are one line."""
    from ..config import ConfigError, read_yaml as _read

    try:
        return _read(path)
    except ConfigError as e:
        raise InputError(str(e)) from None


# ---------------------------------------------------------------------------------------- robot
def default_robot_dict(path: str | Path | None = None) -> dict:
    """The robot config as a plain dict: the file at `path`, or configs/robot.yaml."""
    from ..config import ConfigError, load_robot_config

    try:
        return load_robot_config(path).to_dict()
    except ConfigError as e:
        raise InputError(str(e)) from None


def robot_config(d: dict, source: str):
    """A validated RobotConfig of a plain dict; a bad value is one InputError line."""
    from ..config import ConfigError, robot_config_from_dict

    try:
        return robot_config_from_dict(d, source)
    except ConfigError as e:
        raise InputError(str(e)) from None


def robot_model(cfg):
    """RobotModel of a validated config (loads the cached numba kernels on first use)."""
    from ..model import RobotModel

    return RobotModel(cfg)


def rot_to_quat(R):
    from ..geometry import rot_to_quat as _q

    return _q(R)


# ---------------------------------------------------------------------------------- experiments
def experiment_dict(path: str | Path) -> dict:
    """An experiment file as a plain dict (validated once, so a bad file fails before any task)."""
    from ..config import ConfigError, read_yaml

    try:
        data = read_yaml(path)
        check_experiment(data, str(path))
    except ConfigError as e:
        raise InputError(str(e)) from None
    return data


def check_experiment(d: dict, source: str):
    """The validated experiment of a plain dict; a bad value is one InputError line."""
    from ..config import ConfigError
    from ..experiments.spec import experiment_from_dict

    try:
        return experiment_from_dict(d, source)
    except ConfigError as e:
        raise InputError(str(e)) from None


def write_robot(robot: dict | None, directory) -> str | None:
    """A task's robot config (a dict, or None for the default) as a YAML file in `directory`; its path."""
    if robot is None:
        return None
    import yaml

    path = Path(directory) / "robot.yaml"
    path.write_text(yaml.safe_dump(robot, sort_keys=False))
    return str(path)


def run_experiment(d: dict, out: str, seed: int | None, report: bool, robot_path: str | None = None) -> dict:
    """Run one experiment (plain dict) on the simulated rig; {"run_dir", "status", "summary"}."""
    if report:
        from .. import report as _report  # noqa: F401 - subscribes the report to finished runs (a worker too)
    from ..experiments.runner import run_experiment as _run

    exp = check_experiment(d, f"experiment {d.get('name')!r}")
    return _run(exp, None, robot_cfg_path=robot_path, rig_kind="sim", out=out, seed=seed,
                progress=False, report=report)


# ------------------------------------------------------------------------------------- diagnose
def diagnose(table, robot_path: str | None = None) -> dict:
    """softcli diagnose on a measurement table (DataFrame or CSV path); its JSON result."""
    from ..analysis.diagnose import diagnose as _diagnose

    return _diagnose(table, robot_config_path=robot_path)


def effect_names() -> tuple[str, ...]:
    """The effects diagnose can name (the model-effect vocabulary as implemented)."""
    from ..effects import NAMES

    return tuple(NAMES)


def numba_cache_dir() -> str:
    """Where the solver kernels' compiled code is cached (NUMBA_CACHE_DIR, else beside the source)."""
    import os

    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        return env
    from ..core import __file__ as core_init

    return str(Path(core_init).parent / "__pycache__")
