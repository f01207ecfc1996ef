"""The package's imports run one way: no circles, no private names across modules, and every module
imports only its own layer and the layers below it (LAYERS, bottom up; docs/architecture.md's table).

The imports are read with `ast` from the source (module-level and function-level imports alike),
so a lazy import inside a function counts as much as one at the top. An edge goes from a module
to the softcli module it names: `from . import x` is an edge to the submodule x when x is one,
and `from .m import name` an edge to m. Python also runs a package's __init__ before any of its
submodules; those implicit parent edges are not counted (every submodule would otherwise sit in
a circle with a package that lists it). Dynamic imports (importlib, as the kinds registry uses to
find experiments/kinds/*.py) are not edges: the registry is read, never imported by name.

The layers hold folders and modules: a module belongs to the layer of the longest entry it starts
with (`softcli.report.style` is in "figure style", the rest of `softcli.report` in "report"), and
every module of the package must belong to one. An import of a higher layer fails the test with
a message naming both modules and both layers, so experiments importing the report, or analysis
importing experiments, is caught whatever module of the folder does it.

Also here: no function of the package is longer than MAX_FUNCTION_LINES without a `# long:` comment
saying why (on the lines just above its `def`, or inside it).
"""
from __future__ import annotations

import ast
import functools
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "softcli"
DOCS = Path(__file__).resolve().parents[1] / "docs" / "architecture.md"
PACKAGE = "softcli"

# The layers, bottom up: (name, the packages and modules in it). A module may import its own layer
# and those below it, never one above. docs/architecture.md's table lists the same, in this order.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("foundation", ("softcli", "softcli.version", "softcli.units", "softcli.errors", "softcli.geometry",
                    "softcli.serialize", "softcli.shipped", "softcli.core", "softcli.paths", "softcli.live",
                    "softcli.registry")),
    ("effects", ("softcli.effects",)),
    ("configuration", ("softcli.config", "softcli.defaults")),
    ("model", ("softcli.model", "softcli.control")),
    ("figure style", ("softcli.report.style", "softcli.report.layout", "softcli.figstyle")),
    ("rigs", ("softcli.rig",)),
    ("analysis", ("softcli.analysis",)),
    ("experiments", ("softcli.experiments",)),
    ("report", ("softcli.report",)),
    ("sweeps and tools", ("softcli.sweep", "softcli.bench", "softcli.baseline", "softcli.soak", "softcli.thesis",
                          "softcli.overrides", "softcli.completion", "softcli.catalog", "softcli.plots",
                          "softcli.workspace", "softcli.multiseg")),
    ("commands", ("softcli.cli", "softcli.__main__")),
)

MAX_FUNCTION_LINES = 120
LONG_REASON = re.compile(r"#\s*long:\s*\S")

# Violations in files this change does not own, to be removed by their owners; the lead empties
# this set. Each entry is the exact message the checks below produce. Nothing else may fail.
KNOWN_VIOLATIONS_TO_REMOVE: set[str] = set()
# Functions over MAX_FUNCTION_LINES still without a `# long:` reason (none: every one states why)
LONG_WITHOUT_REASON_TO_REMOVE: set[str] = set()


@dataclass(frozen=True)
class Import:
    source: str  # the importing module
    target: str  # the softcli module imported (or imported from)
    name: str | None  # the name taken from target (`from target import name`), if any
    line: int


# ----------------------------------------------------------------------------- reading the imports
_TREES: dict[str, ast.AST] = {}


def _tree(src: str) -> ast.AST:
    """The parsed source, parsed once (every check walks the same files)."""
    if src not in _TREES:
        _TREES[src] = ast.parse(src)
    return _TREES[src]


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
        for node in ast.walk(_tree(src)):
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
    for node in ast.walk(_tree(src)):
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
        for node in ast.walk(_tree(sources[module][0])):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in aliases and _private(node.attr) and aliases[node.value.id] != module):
                out.append(f"{module} uses {aliases[node.value.id]}.{node.attr} (line {node.lineno})")
    return sorted(set(out))


def _under(module: str, prefix: str) -> bool:
    """`module` is `prefix` or inside it; the package itself (its __init__) holds only itself."""
    return module == prefix or (prefix != PACKAGE and module.startswith(prefix + "."))


def layer_of(module: str, layers=LAYERS) -> tuple[int, str] | None:
    """(index bottom up, name) of the layer `module` belongs to: the one holding the longest entry
    the module starts with; None when no entry covers it."""
    best = None
    for i, (name, entries) in enumerate(layers):
        for entry in entries:
            if _under(module, entry) and (best is None or len(entry) > best[0]):
                best = (len(entry), i, name)
    return None if best is None else (best[1], best[2])


def unlayered(sources, layers=LAYERS) -> list[str]:
    return sorted(m for m in sources if layer_of(m, layers) is None)


def against_the_layers(edges: list[Import], layers=LAYERS) -> list[str]:
    """Every import of a module in a higher layer than the importer's, naming both and their layers."""
    out = set()
    for e in edges:
        a, b = layer_of(e.source, layers), layer_of(e.target, layers)
        if a is not None and b is not None and b[0] > a[0]:
            out.add(f"{e.source} ({a[1]}) imports {e.target} ({b[1]}, a layer above it) (line {e.line})")
    return sorted(out)


def violations(sources, layers=LAYERS) -> list[str]:
    edges = imports(sources)
    out = ["import circle: " + " <-> ".join(c) for c in circles(edges)]
    out += ["private name: " + p for p in private_imports(sources, edges)]
    out += ["upward import: " + u for u in against_the_layers(edges, layers)]
    out += [f"no layer: {m} is in no layer of LAYERS (add it there and to docs/architecture.md's table)"
            for m in unlayered(sources, layers)]
    return out


# ----------------------------------------------------------------------------- the tests
@functools.lru_cache(maxsize=None)
def package_violations() -> tuple[str, ...]:
    return tuple(violations(package_sources()))


def test_the_package_imports_run_one_way():
    found = package_violations()
    unexpected = [v for v in found if v not in KNOWN_VIOLATIONS_TO_REMOVE]
    assert not unexpected, "\n".join(unexpected)


def test_the_known_violations_are_still_there():
    """An allow-listed violation that is fixed must leave the list (so the list only shrinks)."""
    gone = KNOWN_VIOLATIONS_TO_REMOVE - set(package_violations())
    assert not gone, f"fixed, remove from KNOWN_VIOLATIONS_TO_REMOVE: {sorted(gone)}"


SYNTHETIC = {
    "softcli": ("", True),
    "softcli.core": ("", True),
    "softcli.core.kernels": ("import numpy\n", False),
    "softcli.model": ("from .core import kernels\n\ndef f():\n    from .report import draw\n", False),
    "softcli.report": ("from ..model import _hidden\n", True),
    "softcli.report.style": ("from . import base\n", False),  # figure style (below) importing the report
    "softcli.report.base": ("from . import style\n", False),  # the report importing its style: fine
    "softcli.a": ("from . import b\n", False),
    "softcli.b": ("def g():\n    from .a import thing\n", False),  # function-level import closes a circle
    "softcli.c": ("from . import model\nx = model._secret\n", False),
    "softcli.rig": ("", True),
    "softcli.rig.sim": ("def h():\n    from ..experiments.runner import run\n", False),
    "softcli.analysis": ("", True),
    "softcli.analysis.fit": ("def k():\n    from ..experiments import paths\n", False),  # folder against folder
    "softcli.experiments": ("", True),
    "softcli.experiments.paths": ("", False),
    "softcli.experiments.runner": ("from ..rig import sim\n\ndef r():\n    from ..report import build\n", False),
}
SYNTHETIC_LAYERS = (("foundation", ("softcli", "softcli.core")), ("model", ("softcli.model",)),
                    ("figure style", ("softcli.report.style",)), ("rigs", ("softcli.rig",)),
                    ("analysis", ("softcli.analysis",)), ("experiments", ("softcli.experiments",)),
                    ("report", ("softcli.report",)))


def test_the_checks_catch_each_kind_of_violation():
    found = violations(SYNTHETIC, SYNTHETIC_LAYERS)
    text = "\n".join(found)
    assert "import circle: softcli.a <-> softcli.b" in text, text
    # model -> report -> model (function-level import counts); rig.sim <-> experiments.runner
    assert "softcli.model <-> softcli.report" in text, text
    assert "softcli.experiments.runner <-> softcli.rig.sim" in text, text
    assert "private name: softcli.report imports softcli.model._hidden" in text, text
    assert "private name: softcli.c uses softcli.model._secret" in text, text
    above = "a layer above it"
    assert f"upward import: softcli.model (model) imports softcli.report (report, {above}) (line 4)" in text, text
    assert f"upward import: softcli.rig.sim (rigs) imports softcli.experiments.runner (experiments, {above})" in text
    # folders against folders: analysis -> experiments, experiments -> report, whichever module does it
    assert f"upward import: softcli.analysis.fit (analysis) imports softcli.experiments.paths (experiments, {above})" \
        in text, text
    assert f"upward import: softcli.experiments.runner (experiments) imports softcli.report (report, {above})" in text
    # the longest entry decides: report.style sits below the rest of report/
    assert f"upward import: softcli.report.style (figure style) imports softcli.report.base (report, {above})" in text
    assert not any("softcli.report.base (report) imports" in v for v in found), text
    assert "no layer: softcli.a is in no layer" in text and "no layer: softcli.rig" not in text, text
    assert not any("core.kernels" in v for v in found), text  # numpy is not a package module


def test_every_layer_entry_is_a_module_of_the_package_and_in_the_docs_table():
    """LAYERS names only what exists, and docs/architecture.md's layer table lists every entry
    (`core/` for a package, `paths.py` for a module, `report/style.py` inside a package), in order."""
    sources = package_sources()
    lines = DOCS.read_text().splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("| layer |"))
    table = []
    for ln in lines[start:]:
        if not ln.startswith("|"):
            break
        table.append(ln)
    missing, order = [], []
    for _, entries in LAYERS:
        for entry in entries:
            assert entry in sources, f"LAYERS names {entry}, which is not a module of the package"
            if entry == PACKAGE:
                continue
            rel = entry[len(PACKAGE) + 1:].replace(".", "/")
            shown = f"`{rel}/`" if sources[entry][1] else f"`{rel}.py`"
            rows = [i for i, ln in enumerate(table) if shown in ln]
            if not rows:
                missing.append(shown)
            else:
                order.append((rows[0], entry))
    assert not missing, f"docs/architecture.md's layer table does not list {', '.join(missing)}"
    assert [e for _, e in sorted(order, key=lambda t: t[0])] == [e for _, e in order], \
        "docs/architecture.md's layer table lists the layers in another order than LAYERS"


# ----------------------------------------------------------------------------- long functions
def long_functions(sources, limit: int = MAX_FUNCTION_LINES) -> list[tuple[str, str, int, int, bool]]:
    """(module, function, first line, lines, whether a `# long:` comment states why) of every
    function or method longer than `limit` lines (its def to its last line, decorators not counted).
    The reason may be on the comment lines just above the def or on any line inside the function."""
    out = []
    for module, (src, _) in sources.items():
        lines = src.splitlines()
        for node in ast.walk(_tree(src)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n <= limit:
                    continue
                first = min([node.lineno] + [d.lineno for d in node.decorator_list])
                above, k = [], first - 2
                while k >= 0 and lines[k].lstrip().startswith("#"):
                    above.append(lines[k])
                    k -= 1
                body = lines[node.lineno - 1:node.end_lineno]
                out.append((module, node.name, node.lineno, n, any(LONG_REASON.search(t) for t in above + body)))
    return sorted(out)


def test_no_function_is_longer_than_the_limit_without_a_stated_reason():
    found = long_functions(package_sources())
    bad = [f"{m}.{name} (line {line}): {n} lines > {MAX_FUNCTION_LINES}, and no `# long: <why>` comment"
           for m, name, line, n, why in found if not why and f"{m}.{name}" not in LONG_WITHOUT_REASON_TO_REMOVE]
    assert not bad, "\n".join(bad)


def test_the_long_function_check_can_fail():
    body = "".join(f"    x{i} = {i}\n" for i in range(125))
    sources = {"softcli.m": (f"def plain():\n{body}\n\n# long: one table, row by row\ndef told():\n{body}\n"
                             f"\ndef short():\n    return 1\n", False)}
    found = {name: (n, why) for _, name, _, n, why in long_functions(sources)}
    assert found == {"plain": (126, False), "told": (126, True)}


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

    with pytest.raises(KindError, match=r"'half' .* is missing: spec, help, columns, execute\(\), summarize\(\), "
                                        r"plots\(\), tables\(\), compare_metrics\(\)"):
        register(Half)


# ----------------------------------------------------------------------------- declared data
def _kind_with_columns(columns):
    from softcli.experiments.fields import Common
    from softcli.experiments.kinds import ExperimentKind

    class Spec(Common):
        kind: str = "cols"

    class Cols(ExperimentKind):
        name, title, spec, help = "cols", "Columns", Spec, "a kind that only declares"

        def build(self, exp, model):
            return []

        def execute(self, cond, ctx):
            pass

        def summarize(self, exp, points, run):
            return {}

        def plots(self, run):
            return []

        def tables(self, run):
            return ""

        def compare_metrics(self, run):
            return []

    Cols.columns = columns
    return Cols


@pytest.mark.parametrize("columns, message", [
    (("condition", "x"), r"columns lack point"),
    (("condition", "point", "x", "x"), r"columns \['x'\] declared twice"),
    (("condition", "point", "p{i}_cmd"), r"columns \['p\{i\}_cmd'\]: a column is a non-empty name, with \{g\}"),
    ("condition", r"columns must be a non-empty tuple"),
])
def test_a_column_declaration_is_checked_when_the_kind_is_registered(columns, message):
    from softcli.experiments.kinds import KindError, register

    with pytest.raises(KindError, match=r"experiment kind 'cols' \(.*\): .*" + message):
        register(_kind_with_columns(columns))


def test_every_registered_kind_declares_columns_the_engine_can_read():
    from softcli.experiments.kinds import all_kinds
    from softcli.experiments.kinds.base import column_problems

    for name, kind in all_kinds().items():
        assert not column_problems(kind.columns), name
        cols = kind.columns_for(4)
        assert len(cols) == len(set(cols)) and "{g}" not in "".join(cols), name
        for c in kind.columns:  # a group column once per group, in group order
            if "{g}" in c:
                at = [cols.index(c.replace("{g}", str(g))) for g in (1, 2, 3, 4)]
                assert at == list(range(at[0], at[0] + 4)), (name, c)


def test_points_csv_has_the_declared_header_and_refuses_an_undeclared_column(tmp_path):
    import csv

    from softcli.errors import InputError
    from softcli.experiments.integrity import DeclaredLog
    from softcli.experiments.kinds import KindError
    from softcli.experiments.kinds.base import expand_columns

    columns = expand_columns(("condition", "point", "p{g}_cmd", "late"), 2)
    assert columns == ["condition", "point", "p1_cmd", "p2_cmd", "late"]
    log = DeclaredLog(tmp_path / "points.csv", columns, "experiment kind 'toy'")
    log.write({"point": 0, "condition": "a", "p1_cmd": 0.5})  # no `late` yet, another order
    log.write({"condition": "a", "point": 1, "late": 7})  # a column the first row did not have: fine
    with pytest.raises(KindError, match=r"points.csv: experiment kind 'toy' writes the columns \['oops'\], which it "
                                        r"does not declare \(its columns: condition, point, p1_cmd, p2_cmd, late\)"):
        log.write({"condition": "a", "point": 2, "oops": 1})
    log.close()
    rows = list(csv.reader((tmp_path / "points.csv").open()))
    assert rows == [columns, ["a", "0", "0.5", "", ""], ["a", "1", "", "", "7"]]  # the refused row never written
    # a resumed file recorded under another declaration is refused when opened
    with pytest.raises(InputError, match=r"lacks the columns \['extra'\] that experiment kind 'toy' declares"):
        DeclaredLog(tmp_path / "points.csv", columns + ["extra"], "experiment kind 'toy'")
    DeclaredLog(tmp_path / "points.csv", columns, "experiment kind 'toy'").close()  # the same one resumes


def test_summarize_gets_a_view_of_the_run(tmp_path):
    from softcli.experiments.kinds.base import RunView

    (tmp_path / "points.csv").write_text("condition,point,x\na,0,1.5\n")
    (tmp_path / "log.csv").write_text("t,condition,x\n0.0,a,1.0\n0.025,a,2.0\n")
    (tmp_path / "run.yaml").write_text("experiment: {name: demo}\nstatus: complete\n")
    run = RunView(tmp_path)
    assert list(run.points["x"]) == [1.5] and list(run.log["x"]) == [1.0, 2.0]
    assert run.record == {"experiment": {"name": "demo"}, "status": "complete"}
    assert run / "log.csv" == tmp_path / "log.csv" and str(run) == str(tmp_path)
    assert RunView.of(run) is run and RunView.of(tmp_path).dir == tmp_path
    assert RunView(tmp_path / "nowhere").record == {}


# ----------------------------------------------------------------------------- the rig contract
def _bare_rig(set_load=None):
    from softcli.rig.base import Rig

    class Bare(Rig):
        name = "bare"

        def close(self): ...
        def vent(self): ...
        def set_pressures(self, p): ...
        def read(self): ...
        def wait(self, s): ...
        def time(self): return 0.0

    if set_load is not None:
        Bare.set_load = set_load
    return Bare()


def test_scripted_loads_is_a_capability_only_a_rig_that_applies_loads_has():
    from softcli.errors import InputError
    from softcli.rig.base import Load, ScriptedLoads, TruthSource, capabilities_of
    from softcli.rig.serial_rig import SerialRig
    from softcli.rig.sim import SimRig

    bare = _bare_rig()
    assert not isinstance(bare, ScriptedLoads) and capabilities_of(bare) == []
    bare.set_load(None)  # removing no load is fine on any rig
    bare.set_load(Load("pulley", grams=0.0))
    with pytest.raises(InputError, match=r"the bare rig cannot apply a load \(pulley, 10 g\): it has no ScriptedLoads"):
        bare.set_load(Load("pulley", grams=10.0))
    assert isinstance(_bare_rig(lambda self, load: None), ScriptedLoads)
    sim, serial = SimRig.__new__(SimRig), SerialRig.__new__(SerialRig)  # the classes, nothing opened
    assert isinstance(sim, ScriptedLoads) and isinstance(sim, TruthSource)
    assert capabilities_of(serial) == ["ScriptedLoads", "DeviceIdentity", "IoCounters"]


def test_a_kind_that_needs_a_capability_refuses_a_rig_without_it():
    from softcli.errors import InputError
    from softcli.experiments.kinds import get_kind

    bare = _bare_rig()
    for name in ("stiffness", "holding", "interaction"):
        with pytest.raises(InputError, match=rf"kind = {name}: its plans need the rig capability ScriptedLoads, which "
                                             r"the bare rig does not have \(it has: none\)"):
            get_kind(name).check_rig(bare)
    get_kind("tracking").check_rig(bare)  # tracking needs none
    get_kind("stiffness").check_rig(_bare_rig(lambda self, load: None))


def test_overrides_a_rig_cannot_honour_are_refused_and_a_rig_must_keep_the_contract(monkeypatch):
    from softcli.errors import InputError
    from softcli.rig import registry
    from softcli.rig.base import RigProtocol, contract_gaps, protocol_members

    with pytest.raises(InputError, match=r"rig: \{effects, tracker\}: the serial rig cannot honour an experiment's "
                                         r"rig: overrides \(only --rig sim takes them\)"):
        registry.make_rig("serial", {"tracker": {"noise_mm": 0.1}, "effects": {}})
    assert {"cfg", "vented", "set_load", "fresh", "__enter__", "frames_skipped"} <= set(protocol_members(RigProtocol))
    assert contract_gaps(_bare_rig()) == []

    class Half:
        name, n_groups, pressure_max_bar = "half", 3, 2.0

    monkeypatch.setitem(registry.RIGS, "half", registry.RigEntry("half", "a rig missing most", lambda *a: Half()))
    with pytest.raises(registry.RigError, match=r"rig 'half' \(.*Half\) does not keep the rig contract "
                                                r"\(rig.base.RigProtocol\): it lacks __enter__, __exit__, cfg, close"):
        registry.make_rig("half")


# ----------------------------------------------------------------------------- the report subscribes
def test_the_report_subscribes_itself_to_finished_runs(monkeypatch, caplog):
    import logging

    from softcli.experiments import hooks, runner

    import softcli.report as report

    assert report.report_finished_run in hooks.report_hooks()  # subscribed when imported
    seen = []
    monkeypatch.setattr(hooks, "REPORT_HOOKS", [seen.append])
    runner.report_subscriber({"run_dir": "r1", "status": "complete"})
    runner.report_subscriber({"run_dir": "r2", "status": "interrupted", "reason": "disk full: no space"})
    assert [r["run_dir"] for r in seen] == ["r1"]  # none on a full disk
    monkeypatch.setattr(hooks, "REPORT_HOOKS", [])
    with caplog.at_level(logging.WARNING, logger="softcli"):
        runner.report_subscriber({"run_dir": "r3", "status": "complete"})
    assert "no report is subscribed to finished runs" in caplog.text and "softcli report r3" in caplog.text
