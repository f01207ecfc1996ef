"""Words that are true: every relative link and every project file named in docs/, the README and
the configs' and experiments' comments exists, and none of them points outside the repository."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted([ROOT / "README.md", *(ROOT / "docs").rglob("*.md")])
COMMENTED = sorted([*(ROOT / "configs").rglob("*.yaml"), *(ROOT / "experiments").rglob("*.yaml")])

LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
# a project path as prose names it: a top folder of the repository, then a file with an extension
TOP = ("configs", "experiments", "docs", "softcli", "tests", "data", "scripts", ".ci")
NAMED = re.compile(r"(?<![\w./-])((?:%s)/[\w./-]*\w\.(?:ya?ml|md|py|png|json|csv|txt|svg|pdf))" % "|".join(map(re.escape, TOP)))
GENERATED = ("results/",)  # run outputs a reader makes, not files of the repository
# files the docs tell a reader to make: a command's output, or a new file an example asks for
TO_BE_MADE = {"configs/robot.calibrated.yaml": "written by softcli calibrate --write-config",
              "softcli/experiments/kinds/toy.py": "the new kind of docs/architecture.md's example",
              "configs/rig-replay.yaml": "the config of docs/architecture.md's hypothetical replay rig"}


def _relative_links(path: Path):
    text = path.read_text(encoding="utf-8")
    text = re.sub(r"```.*?```", "", text, flags=re.S)  # code blocks show commands and outputs, not links
    for target in LINK.findall(text):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue  # a URL or an anchor in the same page
        yield target.split("#", 1)[0]


def _named_files(text: str):
    for m in NAMED.finditer(text):
        name = m.group(1)
        if "<" in name or "*" in name or name in TO_BE_MADE or any(name.startswith(g) for g in GENERATED):
            continue
        yield name


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_relative_links_resolve(doc):
    broken = [t for t in _relative_links(doc) if t and not (doc.parent / t).exists()]
    assert not broken, f"{doc.relative_to(ROOT)}: links to missing files: {broken}"


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_files_named_in_docs_exist(doc):
    text = doc.read_text(encoding="utf-8")
    # a module may be named from the package's root (experiments/runner.py for softcli/experiments/runner.py)
    missing = sorted({n for n in _named_files(text)
                      if not any((base / n).exists() for base in (ROOT, doc.parent, ROOT / "softcli"))})
    assert not missing, f"{doc.relative_to(ROOT)} names files that do not exist: {missing}"


@pytest.mark.parametrize("path", COMMENTED, ids=lambda p: str(p.relative_to(ROOT)))
def test_files_named_in_config_comments_exist(path):
    comments = "\n".join(line.split("#", 1)[1] for line in path.read_text(encoding="utf-8").splitlines() if "#" in line)
    missing = sorted({n for n in _named_files(comments) if not (ROOT / n).exists()})
    assert not missing, f"{path.relative_to(ROOT)}: comments name files that do not exist: {missing}"


@pytest.mark.parametrize("path", DOCS + COMMENTED, ids=lambda p: str(p.relative_to(ROOT)))
def test_nothing_points_outside_the_repository(path):
    text = path.read_text(encoding="utf-8")
    assert not re.search(r"(?<![\w-])(shared/|\.\./shared|design/(MODEL|INTERFACES|PROTOCOLS|STYLE)\.md)", text), \
        f"{path.relative_to(ROOT)} points to the developers' design files, which users do not have"


DESIGN = re.compile(r"(?<![\w/-])(shared/|\.\./shared|(?:design/)?(MODEL|INTERFACES|PROTOCOLS|STYLE)\.md)")


@pytest.mark.parametrize("path", sorted((ROOT / "softcli").rglob("*.py")), ids=lambda p: str(p.relative_to(ROOT)))
def test_the_code_points_to_the_projects_docs_not_the_design_files(path):
    """Docstrings, comments and messages name docs/model.md, docs/interfaces.md, docs/protocols.md:
    the developers' MODEL.md, INTERFACES.md, PROTOCOLS.md and STYLE.md are not in the repository."""
    hits = [f"{i}: {line.strip()}" for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
            if DESIGN.search(line)]
    assert not hits, f"{path.relative_to(ROOT)} names the design files: {hits[:3]}"


def test_the_checks_can_fail(tmp_path):
    doc = tmp_path / "x.md"
    doc.write_text("see [the model](nowhere.md) and `configs/none-such.yaml`, [web](https://example.org)\n")
    assert list(_relative_links(doc)) == ["nowhere.md"]
    assert DESIGN.search("as MODEL.md says") and DESIGN.search("see design/INTERFACES.md")
    assert not DESIGN.search("as docs/model.md says")
    assert list(_named_files(doc.read_text())) == ["configs/none-such.yaml"]
