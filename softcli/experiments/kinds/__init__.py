"""The experiment kinds: one file each in this package, found here by name.

    from softcli.experiments.kinds import get_kind, all_kinds
    get_kind("tracking").build(exp, model)

Every module in this package (but base) is imported on first use, so adding a kind is adding
one file, experiments/kinds/<kind>.py, whose `ExperimentKind` subclass is `@register`ed
(experiments/kinds/base.py says what it must declare). A lab's own package adds one with an entry
point of the group `softcli.kinds` naming its ExperimentKind subclass (`register` checks it as it
checks ours).

Optional declarations, checked here (`declaration_problems`) for every kind as it is loaded:
reference_matcher (a function, or "module:function": its summary's numbers matched to reference
data, softcli.analysis.reference), and a gallery entry: gallery_file (its protocol, a file of
experiments/ or an absolute path) with gallery_figures (the figures of its report the gallery
copies), and optionally gallery_reduce(d) -> d, the protocol cut down for `gallery --reduced`. KINDS is that registry (softcli.registry.Registry, read at call time); the
experiment loader, the plans, the report and the CLI all ask it; none lists the kinds itself.
"""
from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

from ...registry import Registry, entry_points
from .base import REGISTERED, ExperimentKind, KindError, register

__all__ = ["ExperimentKind", "KindError", "register", "all_kinds", "get_kind", "kind_names", "declarations", "KINDS",
           "declaration_problems"]

_loaded = False
DECLARED = ("name", "title", "help", "command", "default_file", "order")


def declaration_problems(kind) -> list[str]:
    """What is wrong with a kind's optional declarations (empty: nothing)."""
    out = []
    matcher = getattr(kind, "reference_matcher", None)
    if matcher is not None and not callable(matcher) and not (isinstance(matcher, str) and ":" in matcher):
        out.append(f"reference_matcher = {matcher!r}: a function or 'module:function'")
    file, figures = getattr(kind, "gallery_file", None), getattr(kind, "gallery_figures", None)
    if file is not None and not isinstance(file, str):
        out.append(f"gallery_file = {file!r}: a file name")
    if file and not (isinstance(figures, (tuple, list)) and figures and all(isinstance(f, str) and f for f in figures)):
        out.append("gallery_figures (the figures of its report the gallery shows), with gallery_file")
    if figures and not file:
        out.append("gallery_file (its protocol), with gallery_figures")
    return out


def _check(kind) -> None:
    problems = declaration_problems(kind)
    if problems:
        raise KindError(f"experiment kind {kind.name!r} ({type(kind).__module__}): " + "; ".join(problems))


def _accept(name: str, cls, where: str) -> ExperimentKind:
    """An entry point's kind: an ExperimentKind subclass, checked and registered as `@register` does."""
    if not (isinstance(cls, type) and issubclass(cls, ExperimentKind)):
        raise KindError(f"{cls!r} is not a subclass of softcli.experiments.kinds.ExperimentKind")
    if getattr(cls, "name", None) != name:
        raise KindError(f"the kind declares name = {getattr(cls, 'name', None)!r}, the entry point is named "
                        f"{name!r}: make them one")
    problems = declaration_problems(cls)
    if problems:
        raise KindError(f"experiment kind {name!r} ({cls.__module__}.{cls.__qualname__}): " + "; ".join(problems))
    if not isinstance(REGISTERED.get(name), cls):
        register(cls)  # refuses a kind that leaves a declaration out, naming it
    return REGISTERED[name]


def _builtins() -> None:
    _load_all()
    for kind in list(REGISTERED.values()):
        _check(kind)


KINDS: Registry = Registry("softcli.kinds", "experiment kind", _accept, builtins=_builtins)
KINDS.entries = REGISTERED  # one store: `@register` writes it, the entry points add to it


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
    """name -> kind, every kind of this package and of the installed packages' entry points."""
    KINDS.load()  # the kind files of this package (once), then the entry points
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
    pydantic; tests check they equal the imported kinds' attributes. A kind of an installed
    package's entry point (softcli.kinds) is imported to read its declarations, and only then."""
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
    if entry_points("softcli.kinds"):
        from ...registry import PluginError

        known = {d.get("name") for d in out}
        try:
            kinds = all_kinds()
        except PluginError:  # said, one line, by the command that reads the kinds (not while the CLI is built)
            kinds = {}
        for name, kind in kinds.items():
            if name not in known:
                out.append({a: getattr(kind, a, None) for a in DECLARED})
    return sorted(out, key=lambda d: (d["order"], d.get("name", "")))
