"""Experiment files (experiments/*.yaml): validated on load, before anything moves.

One model per `kind:`, declared by the kind (experiments/kinds/<kind>.py, its `spec`); every
field has the unit in its name and the default of docs/protocols.md. A wrong key, a bad value or a
path that is not a path is one ConfigError line naming the field.
"""
from __future__ import annotations

from pathlib import Path

from ..config import ConfigError, ConfigModel, model_from_dict, read_yaml
from ..errors import InputError
from .fields import PathSpec
from .kinds import all_kinds

__all__ = ["experiment_from_dict", "load_experiment", "path_specs", "spec_models", "KINDS"]


def spec_models() -> dict:
    """kind name -> the pydantic model of its experiment files."""
    return {name: kind.spec for name, kind in all_kinds().items()}


def __getattr__(name):  # KINDS is read from the registry when asked for, so a new kind is in it
    if name == "KINDS":
        return spec_models()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def experiment_from_dict(d: dict, source: str = "<dict>"):
    if not isinstance(d, dict):
        raise ConfigError(f"{source}: expected a mapping with a `kind:` key")
    kinds = all_kinds()
    kind = d.get("kind")
    if kind not in kinds:
        raise ConfigError(f"{source}: kind = {kind!r}: allowed {', '.join(kinds)}")
    exp = model_from_dict(kinds[kind].spec, d, source)
    _check_paths(exp, source)
    return exp


def _check_paths(exp, source):
    """Build every path once now, so a bad path argument fails before anything moves."""
    from .paths import make_path

    for spec in path_specs(exp):
        try:
            make_path(spec.args())
        except (InputError, TypeError, ValueError) as e:
            raise ConfigError(f"{source}: path {spec.name!r}: {e}") from None


def path_specs(value) -> list[PathSpec]:
    """Every PathSpec in an experiment, in the order of its fields (lists and sub-models too)."""
    if isinstance(value, PathSpec):
        return [value]
    if isinstance(value, (list, tuple)):
        return [p for v in value for p in path_specs(v)]
    if isinstance(value, ConfigModel):
        return [p for name in type(value).model_fields for p in path_specs(getattr(value, name))]
    return []


def load_experiment(path: str | Path):
    data = read_yaml(path)
    if data is None:
        raise ConfigError(f"{path}: the file is empty; expected an experiment with a `kind:` key")
    return experiment_from_dict(data, str(path))
