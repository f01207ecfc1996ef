"""The experiment kinds: one file each in this package, found here by name.

    from softcli.experiments.kinds import get_kind, all_kinds
    get_kind("tracking").build(exp, model)

Every module in this package (but base) is imported on first use, so adding a kind is adding
one file, experiments/kinds/<kind>.py, whose `ExperimentKind` subclass is `@register`ed
(experiments/kinds/base.py says what it must declare). The experiment loader, the plans, the
report and the CLI all ask this registry; none lists the kinds itself.
"""
from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

from .base import REGISTERED, ExperimentKind, KindError, register

__all__ = ["ExperimentKind", "KindError", "register", "all_kinds", "get_kind", "kind_names", "declarations"]

_loaded = False
DECLARED = ("name", "title", "help", "command", "default_file", "order")


def _kind_modules() -> list[str]:
    return sorted(m.name for m in pkgutil.iter_modules(__path__) if m.name != "base" and not m.name.startswith("_"))


def _load_all() -> None:
    global _loaded
    if _loaded:
        return
    for name in _kind_modules():
        importlib.import_module(f"{__name__}.{name}")
    _loaded = True


def all_kinds() -> dict[str, ExperimentKind]:
    """name -> kind, every kind of this package."""
    _load_all()
    return dict(sorted(REGISTERED.items(), key=lambda item: (item[1].order, item[0])))


def kind_names() -> list[str]:
    return list(all_kinds())


def get_kind(name) -> ExperimentKind | None:
    """The kind called `name`, or None."""
    return all_kinds().get(name)


def declarations() -> list[dict]:
    """The literal declarations (name, title, help, command, default_file, order) of every kind,
    read from the kind files' source without importing them, in listing order.

    The CLI builds its commands from these, so `softcli --help` imports neither numpy nor
    pydantic; tests check they equal the imported kinds' attributes."""
    out = []
    for module in _kind_modules():
        tree = ast.parse((Path(__file__).parent / f"{module}.py").read_text())
        for node in tree.body:
            if isinstance(node, ast.ClassDef) and any(
                    getattr(d, "id", None) == "register" for d in node.decorator_list):
                decl = {"command": None, "default_file": None, "order": ExperimentKind.order}
                for stmt in node.body:
                    if (isinstance(stmt, ast.Assign) and len(stmt.targets) == 1
                            and getattr(stmt.targets[0], "id", None) in DECLARED):
                        decl[stmt.targets[0].id] = ast.literal_eval(stmt.value)
                out.append(decl)
    return sorted(out, key=lambda d: (d["order"], d.get("name", "")))
