"""The package's imports run one way: no circles, no private names across modules, and the lower
layers (core/, model.py, rig/) never reach up into experiments/, analysis/, report/ or the CLI.

The imports are read with `ast` from the source (module-level and function-level imports alike),
so a lazy import inside a function counts as much as one at the top. An edge goes from a module
to the softcli module it names: `from . import x` is an edge to the submodule x when x is one,
and `from .m import name` an edge to m. Python also runs a package's __init__ before any of its
submodules; those implicit parent edges are not counted (every submodule would otherwise sit in
a circle with a package that lists it). Dynamic imports (importlib, as the kinds registry uses to
find experiments/kinds/*.py) are not edges: the registry is read, never imported by name.
"""
from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "softcli"
PACKAGE = "softcli"

# Modules that may not import the layers above them (prefix match on dotted names).
LOWER = ("softcli.core", "softcli.model", "softcli.rig")
UPPER = ("softcli.experiments", "softcli.analysis", "softcli.report", "softcli.cli")

# Violations in files this change does not own, to be removed by their owners; the lead empties
# this set. Each entry is the exact message the checks below produce. Nothing else may fail.
KNOWN_VIOLATIONS_TO_REMOVE: set[str] = set()


@dataclass(frozen=True)
class Import:
    source: str  # the importing module
    target: str  # the softcli module imported (or imported from)
    name: str | None  # the name taken from target (`from target import name`), if any
    line: int


# ----------------------------------------------------------------------------- reading the imports
def package_sources(root: Path = ROOT, package: str = PACKAGE) -> dict[str, tuple[str, bool]]:
    """module name -> (source, is_package) for every .py file of the package."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root.parent).with_suffix("")
        parts = list(rel.parts)
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        out[".".join(parts)] = (path.read_text(), is_pkg)
    return out


def _resolve(module: str, is_pkg: bool, level: int, name: str | None) -> str:
    """The absolute module a (possibly relative) `from ... import` names."""
    if level == 0:
        return name or ""
    base = module.split(".") if is_pkg else module.split(".")[:-1]
    base = base[: len(base) - (level - 1)] if level > 1 else base
    return ".".join(base + ([name] if name else []))


def imports(sources: dict[str, tuple[str, bool]], package: str = PACKAGE) -> list[Import]:
    """Every import of one package module by another, anywhere in the file."""
    out = []
    for module, (src, is_pkg) in sources.items():
        for node in ast.walk(ast.parse(src)):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.name in sources:
                        out.append(Import(module, a.name, None, node.lineno))
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(module, is_pkg, node.level, node.module)
                if base != package and not base.startswith(package + "."):
                    continue
                for a in node.names:
                    sub = f"{base}.{a.name}"
                    if sub in sources:  # `from pkg import submodule`
                        out.append(Import(module, sub, None, node.lineno))
                    else:
                        out.append(Import(module, base, a.name, node.lineno))
    return out


def module_aliases(sources, module) -> dict[str, str]:
    """alias -> package module, for the names a module binds to other package modules."""
    src, is_pkg = sources[module]
    out = {}
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, ast.ImportFrom):
            base = _resolve(module, is_pkg, node.level, node.module)
            for a in node.names:
                if f"{base}.{a.name}" in sources:
                    out[a.asname or a.name] = f"{base}.{a.name}"
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name in sources and a.asname:
                    out[a.asname] = a.name
    return out


# ----------------------------------------------------------------------------- the three rules
def circles(edges: list[Import]) -> list[list[str]]:
    """Strongly connected groups of more than one module (Tarjan), each sorted, plus self-imports."""
    graph: dict[str, set[str]] = {}
    for e in edges:
        graph.setdefault(e.source, set()).add(e.target)
        graph.setdefault(e.target, set())
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1 or v in graph[v]:
                out.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_imports(sources, edges: list[Import]) -> list[str]:
    """`from other import _name`, and `other._name` on a module bound by an import."""
    out = [f"{e.source} imports {e.target}.{e.name} (line {e.line})"
           for e in edges if e.name and _private(e.name) and e.target != e.source]
    for module in sources:
        aliases = module_aliases(sources, module)
        for node in ast.walk(ast.parse(sources[module][0])):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in aliases and _private(node.attr) and aliases[node.value.id] != module):
                out.append(f"{module} uses {aliases[node.value.id]}.{node.attr} (line {node.lineno})")
    return sorted(set(out))


def _under(module: str, prefixes) -> bool:
    return any(module == p or module.startswith(p + ".") for p in prefixes)


def upward_imports(edges: list[Import], lower=LOWER, upper=UPPER) -> list[str]:
    return sorted({f"{e.source} imports {e.target} (line {e.line}): {e.source.split('.')[1]} is below it"
                   for e in edges if _under(e.source, lower) and _under(e.target, upper)})


def violations(sources) -> list[str]:
    edges = imports(sources)
    out = ["import circle: " + " <-> ".join(c) for c in circles(edges)]
    out += ["private name: " + p for p in private_imports(sources, edges)]
    out += ["upward import: " + u for u in upward_imports(edges)]
    return out


# ----------------------------------------------------------------------------- the tests
def test_the_package_imports_run_one_way():
    found = violations(package_sources())
    unexpected = [v for v in found if v not in KNOWN_VIOLATIONS_TO_REMOVE]
    assert not unexpected, "\n".join(unexpected)


def test_the_known_violations_are_still_there():
    """An allow-listed violation that is fixed must leave the list (so the list only shrinks)."""
    gone = KNOWN_VIOLATIONS_TO_REMOVE - set(violations(package_sources()))
    assert not gone, f"fixed, remove from KNOWN_VIOLATIONS_TO_REMOVE: {sorted(gone)}"


SYNTHETIC = {
    "softcli": ("", True),
    "softcli.core": ("", True),
    "softcli.core.kernels": ("import numpy\n", False),
    "softcli.model": ("from .core import kernels\n\ndef f():\n    from .report import draw\n", False),
    "softcli.report": ("from ..model import _hidden\n", True),
    "softcli.a": ("from . import b\n", False),
    "softcli.b": ("def g():\n    from .a import thing\n", False),  # function-level import closes a circle
    "softcli.c": ("from . import model\nx = model._secret\n", False),
    "softcli.rig": ("", True),
    "softcli.rig.sim": ("def h():\n    from ..experiments.runner import run\n", False),
    "softcli.experiments": ("", True),
    "softcli.experiments.runner": ("from ..rig import sim\n", False),
}


def test_the_checks_catch_each_kind_of_violation():
    found = violations(SYNTHETIC)
    text = "\n".join(found)
    assert "import circle: softcli.a <-> softcli.b" in text, text
    # model -> report -> model (function-level import counts); rig.sim <-> experiments.runner
    assert "softcli.model <-> softcli.report" in text, text
    assert "softcli.experiments.runner <-> softcli.rig.sim" in text, text
    assert "private name: softcli.report imports softcli.model._hidden" in text, text
    assert "private name: softcli.c uses softcli.model._secret" in text, text
    assert "upward import: softcli.model imports softcli.report" in text, text
    assert "upward import: softcli.rig.sim imports softcli.experiments.runner" in text, text
    assert not any("core.kernels" in v for v in found), text  # numpy is not a package module


@pytest.mark.parametrize("module,is_pkg,level,name,expected", [
    ("softcli.experiments.kinds.tracking", False, 2, "steps", "softcli.experiments.steps"),
    ("softcli.experiments.kinds.tracking", False, 3, "report", "softcli.report"),
    ("softcli.experiments.kinds", True, 1, "base", "softcli.experiments.kinds.base"),
    ("softcli.report", True, 2, None, "softcli"),
])
def test_relative_imports_resolve_as_python_does(module, is_pkg, level, name, expected):
    assert _resolve(module, is_pkg, level, name) == expected


def test_every_kind_declares_what_the_cli_reads_without_importing_it():
    """The CLI builds its commands from the kind files' literal declarations: they must be the
    registered kinds' own."""
    from softcli.experiments.kinds import all_kinds, declarations

    kinds = all_kinds()
    decl = declarations()
    assert [d["name"] for d in decl] == list(kinds)
    for d in decl:
        for key, value in d.items():
            assert getattr(kinds[d["name"]], key) == value, (d["name"], key)


def test_an_incomplete_kind_is_refused_naming_what_it_lacks():
    from softcli.experiments.kinds import ExperimentKind, KindError, register

    class Half(ExperimentKind):
        name = "half"
        title = "Half a kind"

        def build(self, exp, model):
            return []

    with pytest.raises(KindError, match=r"'half' .* is missing: spec, help, execute\(\), summarize\(\), "
                                        r"plots\(\), tables\(\), compare_metrics\(\)"):
        register(Half)
