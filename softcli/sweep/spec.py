"""Sweep files: the YAML a user writes, validated, and the axes it sweeps expanded into points.

A sweep file has one `task:` (a kind of softcli.sweep.kinds) and axes. An axis is one of

    name: {grid: [start, stop, num]}              num evenly spaced values, ends included
    name: {list: [v1, v2, ...]}                   (a bare list or a bare value means the same)
    name: {random: {low: a, high: b, n: N, log: false}}   N uniform draws (log-uniform if log)

Grid and list axes combine as an outer product in file order, the last axis varying fastest.
Random axes of one block are drawn together (they must share `n`): N points, each with one draw
of every random axis, which then combine with the grid and list axes. Draws depend only on the
sweep's `seed` and the axis name, so a sweep file always means the same points.

Every mistake is one InputError line: ``FILE: field = value: what is allowed``.
"""
from __future__ import annotations

import itertools
import zlib
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError, model_validator

from .adapters import InputError

__all__ = ["SweepModel", "Axis", "parse_axes", "expand", "validate", "render_error", "set_dotted"]


class SweepModel(BaseModel):
    """Base of every sweep-file section: unknown keys are refused with the allowed ones named."""

    model_config = ConfigDict(extra="forbid", frozen=False)

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        if isinstance(data, dict):
            names = set(cls.model_fields) | {f.alias for f in cls.model_fields.values() if f.alias}
            for k in data:
                if k not in names:
                    raise ValueError(f"unknown key {k!r}; allowed: {', '.join(sorted(names))}")
        return data


class Axis:
    """One swept axis: its name and the values it takes (random ones drawn on `values(seed)`)."""

    def __init__(self, name: str, kind: str, values=None, low=None, high=None, n=None, log=False):
        self.name, self.kind = name, kind
        self._values, self.low, self.high, self.n, self.log = values, low, high, n, log

    def values(self, seed: int) -> list:
        if self.kind != "random":
            return list(self._values)
        rng = np.random.default_rng([int(seed), zlib.crc32(self.name.encode())])
        u = rng.random(self.n)
        if self.log:
            v = np.exp(np.log(self.low) + u * (np.log(self.high) - np.log(self.low)))
        else:
            v = self.low + u * (self.high - self.low)
        return [float(x) for x in v]

    def describe(self) -> dict:
        if self.kind == "random":
            return {"random": {"low": self.low, "high": self.high, "n": self.n, "log": self.log}}
        return {"list": list(self._values)}


def _number(where: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise InputError(f"{where} = {v!r}: must be a finite number")
    return float(v)


def _parse_axis(where: str, name: str, spec) -> Axis:
    if not isinstance(spec, dict):
        vals = spec if isinstance(spec, list) else [spec]
        spec = {"list": vals}
    if len(spec) != 1 or next(iter(spec)) not in ("grid", "list", "random"):
        raise InputError(f"{where} = {spec!r}: give one of grid: [start, stop, num], list: [...], "
                         "random: {low, high, n}")
    kind, body = next(iter(spec.items()))
    if kind == "list":
        if not isinstance(body, list) or not body:
            raise InputError(f"{where}.list = {body!r}: must be a non-empty list of values")
        for v in body:
            if isinstance(v, (dict, list)) or v is None:
                raise InputError(f"{where}.list = {body!r}: values must be numbers, strings or booleans")
        return Axis(name, "list", values=list(body))
    if kind == "grid":
        if not isinstance(body, list) or len(body) != 3:
            raise InputError(f"{where}.grid = {body!r}: must be [start, stop, num]")
        a, b = _number(f"{where}.grid[0]", body[0]), _number(f"{where}.grid[1]", body[1])
        num = body[2]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise InputError(f"{where}.grid[2] = {num!r}: the count must be an integer >= 1")
        return Axis(name, "grid", values=[float(x) for x in np.linspace(a, b, num)])
    if not isinstance(body, dict):
        raise InputError(f"{where}.random = {body!r}: must be a mapping {{low, high, n, log}}")
    extra = set(body) - {"low", "high", "n", "log"}
    if extra:
        raise InputError(f"{where}.random: unknown key {sorted(extra)[0]!r}; allowed: high, log, low, n")
    for k in ("low", "high", "n"):
        if k not in body:
            raise InputError(f"{where}.random.{k}: missing (give low, high, n)")
    lo, hi = _number(f"{where}.random.low", body["low"]), _number(f"{where}.random.high", body["high"])
    n, log = body["n"], body.get("log", False)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InputError(f"{where}.random.n = {n!r}: must be an integer >= 1")
    if not isinstance(log, bool):
        raise InputError(f"{where}.random.log = {log!r}: must be true or false")
    if hi < lo:
        raise InputError(f"{where}.random.high = {hi:g}: must be >= low = {lo:g}")
    if log and lo <= 0:
        raise InputError(f"{where}.random.low = {lo:g}: must be > 0 with log: true")
    return Axis(name, "random", low=lo, high=hi, n=n, log=log)


def parse_axes(where: str, block) -> list[Axis]:
    """The axes of one block (a mapping name -> axis spec), in file order."""
    if block is None:
        return []
    if not isinstance(block, dict):
        raise InputError(f"{where} = {block!r}: must be a mapping of name: axis")
    axes = [_parse_axis(f"{where}.{name}", str(name), spec) for name, spec in block.items()]
    ns = {a.n for a in axes if a.kind == "random"}
    if len(ns) > 1:
        raise InputError(f"{where}: random axes are drawn together and must share n; got n = {sorted(ns)}")
    return axes


def expand(axes: list[Axis], seed: int) -> list[dict]:
    """Every point of the axes: grid/list outer product (last fastest) with the random draws."""
    if not axes:
        return [{}]
    factors: list[list[dict]] = []
    random_done = False
    for ax in axes:
        if ax.kind == "random":
            if random_done:
                continue
            rnd = [a for a in axes if a.kind == "random"]
            cols = {a.name: a.values(seed) for a in rnd}
            factors.append([{k: cols[k][i] for k in cols} for i in range(rnd[0].n)])
            random_done = True
        else:
            factors.append([{ax.name: v} for v in ax.values(seed)])
    out = []
    for combo in itertools.product(*factors):
        point = {}
        for part in combo:
            point.update(part)
        out.append(point)
    return out


def render_error(source: str, exc: ValidationError) -> str:
    """One line for the first error pydantic found: FILE: dotted.field = value: rule."""
    err = exc.errors(include_url=False)[0]
    loc = ".".join(str(p) for p in err.get("loc", ()))
    msg = err.get("msg", "invalid")
    for prefix in ("Value error, ", "Assertion failed, "):
        if msg.startswith(prefix):
            msg = msg[len(prefix):]
    if err.get("type") == "literal_error":
        expected = err.get("ctx", {}).get("expected", "")
        msg = f"allowed {expected}"
    value = err.get("input")
    where = f"{source}: {loc}" if loc else f"{source}"
    if isinstance(value, dict) or value is None or err.get("type") == "missing":
        if err.get("type") == "missing":
            return f"{where}: missing (required)"
        return f"{where}: {msg}"
    return f"{where} = {value!r}: {msg}"


def validate(cls, data: dict, source: str):
    """data validated by the pydantic model cls, or one InputError line."""
    try:
        return cls.model_validate(data)
    except ValidationError as e:
        raise InputError(render_error(source, e)) from None


def set_dotted(d: dict, key: str, value, where: str) -> None:
    """d[a][b][c] = value for key "a.b.c" (integer parts index lists, missing mappings are made).

    Unknown keys are left for the validator of d (the robot or experiment model) to refuse."""
    parts = key.split(".")
    node = d
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise InputError(f"{where}: {'.'.join(parts[:i]) or key} has {len(node)} entries; "
                                 f"{part!r} is not an index 0..{len(node) - 1}")
            part = int(part)
        elif not isinstance(node, dict):
            raise InputError(f"{where}: {'.'.join(parts[:i])} is a value, not a section")
        if last:
            node[part] = value
        else:
            if isinstance(node, dict) and node.get(part) is None:
                node[part] = {}
            node = node[part]
