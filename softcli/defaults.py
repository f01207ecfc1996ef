"""Where softcli's default files come from: the directory you work in first, then the packaged ones.

A file you did not name on the command line (an experiment `experiments/<name>.yaml`, the robot
`configs/robot.yaml`, the rig `configs/rig-sim.yaml` or `configs/rig-serial.yaml`) is looked for
under the current working directory first. Only when it is not there is the copy that ships with
softcli used, and a one-line note on stderr names that file, so an edited local copy is never
silently ignored. The loaders (softcli.config) are then always given an explicit path.

`file_record(path)` is what run.yaml records of every file a run used: its absolute path and
the sha256 of its bytes.
"""
from __future__ import annotations

import hashlib
from pathlib import Path

from .errors import InputError, note
from .shipped import PACKAGE_ROOT  # the repository, or the defaults an installed wheel ships

__all__ = ["PACKAGE_ROOT", "ROBOT", "RIG_FILES", "resolve", "load_robot_config", "experiment_file", "robot_config", "rig_config",
           "file_record", "packaged_experiments", "local_experiments"]

ROBOT = "configs/robot.yaml"
_noted: set[str] = set()


def _rig_files() -> dict[str, str]:
    """rig name -> its default config file, as each registered rig declares it (RigEntry.default_config)."""
    from .registry import registry  # the rig registry, read at call time (a plugin's rig included)

    return {name: e.default_config for name, e in registry("softcli.rigs").items()
            if getattr(e, "default_config", None)}


def __getattr__(name):  # RIG_FILES: from the rigs' declarations when asked for
    if name == "RIG_FILES":
        return _rig_files()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _note(relative: str, packaged: Path) -> None:
    """Once per file and process: the packaged file is used because there is no local one."""
    if relative in _noted:
        return
    _noted.add(relative)
    note(f"note: no {relative} in {Path.cwd()}; using the packaged {packaged}", "softcli.defaults")


def resolve(relative: str, given=None, *, note: bool = True) -> Path | None:
    """The file to use for `relative` (e.g. "configs/robot.yaml"): `given` if named, else
    ./relative if it exists, else the packaged copy (with a note on stderr), else None."""
    if given is not None:
        return Path(given)
    local = Path.cwd() / relative
    if local.is_file():
        return local
    packaged = PACKAGE_ROOT / relative
    if packaged.is_file():
        if note and packaged.resolve() != local.resolve():
            _note(relative, packaged)
        return packaged
    return None


def experiment_file(name: str, given=None) -> Path:
    """An experiment file: `given`, or experiments/<name> here, or the packaged one."""
    path = resolve(f"experiments/{name}", given)
    if path is None:
        raise InputError(f"experiments/{name}: not found here ({Path.cwd()}) nor among the packaged experiments")
    return path


def robot_config(given=None) -> Path | None:
    """The robot config: `given`, ./configs/robot.yaml, or the packaged one (None: built-in defaults)."""
    return resolve(ROBOT, given)


def rig_config(rig_kind: str, given=None) -> Path | None:
    """The rig config of `--rig rig_kind`: `given`, or ./configs/rig-<kind>.yaml, or the packaged one.
    A rig without a default file gets `given` (possibly None)."""
    relative = _rig_files().get(rig_kind)
    if relative is None:
        return None if given is None else Path(given)
    return resolve(relative, given)


def file_record(path) -> dict | None:
    """{"path": absolute path, "sha256": hash of the bytes} of a file a run used; None for none."""
    if path is None:
        return None
    p = Path(path).resolve()
    try:
        digest = hashlib.sha256(p.read_bytes()).hexdigest()
    except OSError:
        digest = None
    return {"path": str(p), "sha256": digest}


EXPERIMENT_FOLDERS = ("experiments", "experiments/thesis")  # where `softcli list` looks, here and packaged


def _declares_kind(path: Path) -> bool:
    """Whether a YAML file reads as an experiment (a top-level `kind:` line), without parsing it."""
    import re

    try:
        return re.search(r"(?m)^kind\s*:", path.read_text(encoding="utf-8", errors="replace")) is not None
    except OSError:
        return False


def local_experiments() -> list[Path]:
    """The experiment files under the current working directory: ./*.yaml that declare a `kind:`
    (a lab's own files beside its configs), experiments/*.yaml and experiments/thesis/*.yaml."""
    here = Path.cwd()
    found = [p for p in sorted(here.glob("*.yaml")) if _declares_kind(p)]
    for folder in EXPERIMENT_FOLDERS:
        d = here / folder
        found += sorted(d.glob("*.yaml")) if d.is_dir() else []
    return found


def packaged_experiments() -> list[Path]:
    """The experiment files that ship with softcli (experiments/ and experiments/thesis/)."""
    found = []
    for folder in EXPERIMENT_FOLDERS:
        d = PACKAGE_ROOT / folder
        found += sorted(d.glob("*.yaml")) if d.is_dir() else []
    return found


def load_robot_config(path=None):
    """The robot config (softcli.config.RobotConfig) of `path`, or of ./configs/robot.yaml, else
    of the packaged one (with a note), else the built-in defaults."""
    from .config import load_robot_config as load

    return load(robot_config(path))
