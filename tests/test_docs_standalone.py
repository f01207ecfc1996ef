"""The docs stand alone: nothing tracked points outside the repository, and every relative link in
README.md and docs/*.md reaches a file (and heading) that exists in it.

A clone of the project has only its own files; a reference to a design note or a machine path
elsewhere is a dead end for its reader. Fast: plain file reads, one `git ls-files`.
"""
from __future__ import annotations

import re
import subprocess
from pathlib import Path
from urllib.parse import unquote

import pytest

ROOT = Path(__file__).resolve().parents[1]
THIS = Path(__file__).resolve().relative_to(ROOT).as_posix()
FORBIDDEN = (b"shared/design", b"/work/", b"../shared")

FENCE = re.compile(r"^( {0,3})(`{3,}|~{3,}).*?^\1\2[`~]*[ \t]*$", re.M | re.S)
INLINE_CODE = re.compile(r"(`+)(?:(?!\1).)+?\1", re.S)
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HEADING = re.compile(r"^#{1,6}[ \t]+(.+?)[ \t#]*$", re.M)


def tracked_files() -> list[str]:
    try:
        out = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        pytest.skip("git is not available")
    if out.returncode != 0:
        pytest.skip("not a git checkout (an installed copy)")
    return [f for f in out.stdout.decode().split("\0") if f]


def markdown_docs() -> list[Path]:
    return [p for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))] if p.is_file()]


def prose(text: str) -> str:
    """Markdown without code blocks and code spans (a `[x](y)` there is not a link)."""
    return INLINE_CODE.sub("", FENCE.sub("", text))


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link in a heading: its text
    text = re.sub(r"[^\w\- ]", "", text.replace("`", "").lower())
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for h in HEADING.findall(FENCE.sub("", path.read_text(encoding="utf-8"))):
        s = slug(h)
        n = seen.get(s, 0)
        seen[s] = n + 1
        out.add(s if n == 0 else f"{s}-{n}")
    return out


def test_no_tracked_file_mentions_paths_outside_the_repository():
    hits = []
    for name in tracked_files():
        if name == THIS:
            continue
        path = ROOT / name
        if not path.is_file():  # deleted in the work tree, not yet committed
            continue
        for lineno, line in enumerate(path.read_bytes().splitlines(), 1):
            for bad in FORBIDDEN:
                if bad in line:
                    hits.append(f"{name}:{lineno}: {bad.decode()}: {line.decode(errors='replace').strip()[:100]}")
    assert not hits, "references outside the repository:\n" + "\n".join(hits)


def test_every_relative_markdown_link_reaches_a_file_in_the_repository():
    broken = []
    for doc in markdown_docs():
        for target in LINK.findall(prose(doc.read_text(encoding="utf-8"))):
            if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I) or target.startswith("//"):
                continue  # http:, https:, mailto: ...
            file_part, _, fragment = target.partition("#")
            dest = doc if not file_part else (doc.parent / unquote(file_part)).resolve()
            where = f"{doc.relative_to(ROOT)}: ({target})"
            try:
                dest.relative_to(ROOT)
            except ValueError:
                broken.append(f"{where}: leaves the repository")
                continue
            if not dest.exists():
                broken.append(f"{where}: no such file")
            elif fragment and dest.suffix == ".md" and unquote(fragment).lower() not in anchors(dest):
                broken.append(f"{where}: no heading #{fragment} in {dest.relative_to(ROOT)}")
    assert not broken, "broken links:\n" + "\n".join(broken)


def test_the_link_checker_sees_links_and_skips_code():
    """The checker itself: a link in prose is found, one in code is not, anchors follow GitHub."""
    text = "see [a](docs/a.md) and ![f](fig.png)\n```\n[not](code.md)\n```\nand `[no](x.md)` here"
    assert LINK.findall(prose(text)) == ["docs/a.md", "fig.png"]
    assert slug("1. Bending calibration [4.2.2] → `softcli calibrate`") == "1-bending-calibration-422--softcli-calibrate"
    assert slug("JSON shapes (`--json`)") == "json-shapes---json"
