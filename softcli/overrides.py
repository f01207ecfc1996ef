"""Command-line overrides of an experiment file (Hydra's `key=value`), validated as the file is.

    softcli run experiments/tracking.yaml dwell_s=0.1 paths.0.radius_m=0.02
    softcli track dwell_s=0.1                      # the kind's default file, overridden
    softcli stiffness-test configurations.z-p08.gains_n_m=[0,20]
    softcli track --set name=quick                 # --set KEY=VALUE: the same, always an override

A KEY is a dotted path into the file's mapping: field names, list indices (`paths.0`, also
`paths[0]`), or the `name:` of a list item (`paths.circle.radius_m`). A VALUE is read as a YAML
scalar or flow collection, exactly as after `key:` in the file (`0.1`, `true`, `null`, `[[1,0,0]]`,
`{name: c, shape: circle}`); text that is not YAML stays text. A key the file does not set is
added (the experiment's model then says whether it exists). The overridden document is validated
by the experiment's own model: a bad value or an unknown key is one line naming the override
(ConfigError, exit 2).

The experiment returned carries what was applied: `overrides_of(exp)` is the list of
"key=value" strings (in order, as typed), `tags_of(exp)` the run's `--tag`s; run.yaml records
both (`overrides:`, `tags:`). An override changes the experiment as run, and so its fingerprint: a
`--resume` must be given the same overrides (the CLI re-applies the recorded ones when none are
given).
"""
from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any, Iterable

import yaml

from .config import ConfigError

__all__ = ["Override", "parse_override", "is_override", "split_arguments", "apply_overrides", "load_with_overrides",
           "overrides_of", "tags_of", "check_tags", "OVERRIDES_ATTR", "TAGS_ATTR"]

OVERRIDES_ATTR = "_softcli_overrides"  # set on the experiment model: run.yaml's `overrides:`
TAGS_ATTR = "_softcli_tags"  # run.yaml's `tags:`

_NAME = r"[A-Za-z_][A-Za-z0-9_-]*"
_PART = rf"(?:{_NAME}|\d+)"
_KEY = re.compile(rf"^{_NAME}(?:\[\d+\])*(?:\.{_PART}(?:\[\d+\])*)*$")
_TAG = re.compile(r"^[A-Za-z0-9_.:+/@-]{1,64}$")


class Override:
    """One `key=value`: the key's parts (str field or int index), the parsed value, the text."""

    __slots__ = ("key", "parts", "value", "text")

    def __init__(self, key: str, parts: list, value: Any, text: str):
        self.key, self.parts, self.value, self.text = key, parts, value, text

    def __repr__(self) -> str:
        return f"Override({self.text!r})"


def is_override(token: str) -> bool:
    """Whether a command-line token is a `key=value` (a valid dotted key before the first '=')."""
    key, eq, _ = token.partition("=")
    return bool(eq) and bool(_KEY.match(key))


def _value(raw: str) -> Any:
    """The YAML reading of `raw` (as after `key:` in a file); text that is not YAML stays text."""
    if raw.strip() == "":
        return None  # `key=` is `key:` in a file: null
    try:
        return yaml.safe_load(raw)
    except yaml.YAMLError:
        return raw


def parse_override(token: str) -> Override:
    key, eq, raw = token.partition("=")
    if not eq or not _KEY.match(key):
        raise ConfigError(f"override {token!r}: expected KEY=VALUE with a dotted KEY (e.g. dwell_s=0.1, "
                          f"paths.0.radius_m=0.02)")
    parts: list = []
    for piece in key.replace("[", ".").replace("]", "").split("."):
        parts.append(int(piece) if piece.isdigit() else piece)
    return Override(key, parts, _value(raw), f"{key}={raw}")


def split_arguments(args: Iterable[str] | None, sets: Iterable[str] | None = ()) -> tuple[str | None, list[str]]:
    """(FILE or None, overrides) from a command's arguments: `key=value` tokens are overrides,
    any other token (or one naming an existing file) is the experiment FILE; `--set` values are
    overrides whatever they look like. More than one FILE is refused."""
    files, overrides = [], []
    for tok in args or ():
        if is_override(tok) and not Path(tok).is_file():
            overrides.append(tok)
        else:
            files.append(tok)
    if len(files) > 1:
        raise ConfigError(f"give one experiment FILE, got {len(files)}: {' '.join(files)} "
                          f"(overrides are KEY=VALUE, e.g. dwell_s=0.1, or --set KEY=VALUE)")
    for tok in sets or ():
        parse_override(tok)  # refused at once if it is not KEY=VALUE
        overrides.append(tok)
    return (files[0] if files else None), overrides


def _where(parts) -> str:
    return ".".join(str(p) for p in parts) or "top level"


def _kind(v) -> str:
    return {dict: "a mapping", list: "a list", str: "text", bool: "a boolean", int: "a number",
            float: "a number", type(None): "null"}.get(type(v), type(v).__name__)


def _apply_one(doc: dict, ov: Override, source: str) -> tuple:
    """Set ov's value in doc (in place); returns the resolved location (names of list items as
    their indices), the way the experiment's model reports errors."""
    node, loc = doc, []
    for i, part in enumerate(ov.parts):
        last = i == len(ov.parts) - 1
        here = _where(ov.parts[:i]) if i else "the file"
        if isinstance(node, list):
            if isinstance(part, str):  # a list item by its name:
                named = [j for j, item in enumerate(node) if isinstance(item, dict) and item.get("name") == part]
                if not named:
                    names = [str(item.get("name")) for item in node if isinstance(item, dict) and "name" in item]
                    allowed = (f"an index 0..{len(node) - 1}" + (f" or a name: {', '.join(names)}" if names else "")
                               if node else "none (the list is empty)")
                    raise ConfigError(f"{source}: override {ov.text}: {here} has no item {part!r}; allowed {allowed}")
                part = named[0]
            elif part >= len(node):
                allowed = f"an index 0..{len(node) - 1}" if node else "none (the list is empty; set the whole list)"
                raise ConfigError(f"{source}: override {ov.text}: {here} has {len(node)} item"
                                  f"{'' if len(node) == 1 else 's'}; allowed {allowed}")
            loc.append(part)
            if last:
                node[part] = ov.value
            else:
                if node[part] is None:
                    node[part] = {}
                node = node[part]
        elif isinstance(node, dict):
            if isinstance(part, int) and part not in node:
                raise ConfigError(f"{source}: override {ov.text}: {here} is a mapping, not a list "
                                  f"(no item {part}); allowed keys: {', '.join(map(str, node)) or 'none set'}")
            loc.append(part)
            if last:
                node[part] = ov.value
            else:
                if node.get(part) is None:
                    node[part] = [] if isinstance(ov.parts[i + 1], int) else {}
                node = node[part]
        else:
            raise ConfigError(f"{source}: override {ov.text}: {here} is {_kind(node)} ({node!r}), "
                              f"not a mapping or a list")
    return tuple(loc)


def apply_overrides(doc: dict, overrides: Iterable[str], source: str = "<experiment>") -> tuple[dict, list]:
    """A deep copy of doc with the overrides set, in order; and [(Override, resolved location)]."""
    if not isinstance(doc, dict):
        raise ConfigError(f"{source}: expected a mapping with a `kind:` key")
    out = copy.deepcopy(doc)
    applied = []
    for tok in overrides:
        ov = parse_override(tok)
        applied.append((ov, _apply_one(out, ov, source)))
    return out, applied


def _error_loc(err: dict) -> tuple:
    """The location a validation error names (as softcli.config renders it)."""
    from .config import Invalid

    cause = err.get("ctx", {}).get("error")
    loc = tuple(err["loc"])
    if isinstance(cause, Invalid):
        loc += tuple(cause.path)
    return loc


def _dotted(loc) -> str:
    """A location as softcli.config's messages write it: paths[0].radius_m."""
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else f".{part}" if out else str(part)
    return out or "top level"


def _refusal(source: str, err: dict, applied: list, rendered: str) -> str:
    """One line for a validation error of the overridden document, naming the override at fault.
    rendered: softcli.config's wording of the error ("paths[0].radius_m = -1: must be > 0")."""
    loc = _error_loc(err)
    for ov, where in reversed(applied):  # the last override touching the place is the one at fault
        if loc == where:
            dotted = _dotted(loc)
            rest = rendered[len(dotted):] if rendered.startswith(dotted) else f": {rendered}"
            return f"{source}: override {ov.key if rest.startswith(' = ') else ov.text}{rest}"
    for ov, where in reversed(applied):
        if loc[:len(where)] == where or where[:len(loc)] == loc:
            return f"{source}: override {ov.text}: {rendered}"
    texts = " ".join(ov.text for ov, _ in applied)
    return f"{source} with overrides {texts}: {rendered}"


def experiment_with_overrides(doc: dict, overrides: list[str], source: str):
    """The experiment model of `doc` with the overrides applied, validated by the kind's model
    (and its paths built), each refusal one line naming the override."""
    from pydantic import ValidationError

    from .config import model_from_dict
    from .experiments.kinds import all_kinds

    merged, applied = apply_overrides(doc, overrides, source)
    kinds = all_kinds()
    kind = merged.get("kind")
    if kind not in kinds:
        at_fault = [ov for ov, where in applied if where == ("kind",)]
        what = f"override {at_fault[-1].key} = {kind!r}" if at_fault else f"kind = {kind!r}"
        raise ConfigError(f"{source}: {what}: allowed {', '.join(kinds)}")
    try:
        exp = kinds[kind].spec.model_validate(merged)
    except ValidationError as exc:
        err = exc.errors(include_url=False)[0]
        try:  # the config loader's own wording of the same error
            model_from_dict(kinds[kind].spec, merged, source)
            rendered = str(exc).splitlines()[0]
        except ConfigError as e:
            rendered = str(e)[len(source) + 2:] if str(e).startswith(f"{source}: ") else str(e)
        raise ConfigError(_refusal(source, err, applied, rendered)) from None
    _check_paths(exp, source, applied)
    return exp


def _check_paths(exp, source: str, applied: list) -> None:
    """Every path of the overridden experiment built once now, as the loader does for a file."""
    from .errors import InputError
    from .experiments.paths import make_path
    from .experiments.spec import path_specs

    for spec in path_specs(exp):
        try:
            make_path(spec.args())
        except (InputError, TypeError, ValueError) as e:
            raise ConfigError(f"{source}: path {spec.name!r}: {e} (with overrides "
                              f"{' '.join(ov.text for ov, _ in applied)})") from None


def load_with_overrides(path, overrides: Iterable[str] = (), tags: Iterable[str] = ()):
    """The experiment of file `path` with the overrides applied (softcli.experiments.spec's
    validation, worded per override), carrying `overrides_of` and `tags_of`.

    The file alone is validated first, so a mistake in the file is reported as the file's."""
    from .config import read_yaml
    from .experiments.spec import load_experiment

    overrides, tags = list(overrides), check_tags(tags)
    exp = load_experiment(path)
    if overrides:
        exp = experiment_with_overrides(read_yaml(path), overrides, str(path))
    object.__setattr__(exp, OVERRIDES_ATTR, [parse_override(o).text for o in overrides])
    object.__setattr__(exp, TAGS_ATTR, tags)
    return exp


def check_tags(tags: Iterable[str] | None) -> list[str]:
    """The run's `--tag`s, in order, each once; a tag is 1-64 of letters, digits and _ . : + / @ -."""
    out: list[str] = []
    for t in tags or ():
        if not _TAG.match(t):
            raise ConfigError(f"--tag {t!r}: allowed 1 to 64 letters, digits or _ . : + / @ - (no spaces or commas)")
        if t not in out:
            out.append(t)
    return out


def overrides_of(exp) -> list[str]:
    """The overrides applied to an experiment loaded by load_with_overrides (else [])."""
    return list(getattr(exp, OVERRIDES_ATTR, None) or [])


def tags_of(exp) -> list[str]:
    return list(getattr(exp, TAGS_ATTR, None) or [])


def recorded_overrides(run_dir) -> list[str]:
    """The overrides run.yaml of `run_dir` records (what a --resume re-applies when given none)."""
    try:
        meta = yaml.safe_load((Path(run_dir) / "run.yaml").read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError):
        return []
    found = meta.get("overrides") if isinstance(meta, dict) else None
    return [str(o) for o in found] if isinstance(found, list) else []


