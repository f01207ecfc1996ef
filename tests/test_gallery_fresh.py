"""The committed gallery against a fresh one (issue 25): every number docs/gallery.md and
docs/statistics.md quote, and so the data of every gallery figure, is what the protocols give
on the current code. A manual check, skipped unless SOFTCLI_ACCEPTANCE=1 (six full protocols:
about 3.5 min on this 2-core machine, outside the suite's budget; the suite's own gallery test
checks the same pipeline on the reduced protocols). Run with

    SOFTCLI_ACCEPTANCE=1 python -m pytest -q tests/test_gallery_fresh.py

It fails on a stale gallery: the one committed before 2026-12-17 quoted p = 0.025 for a pair a
fresh run puts at 0.480, and drew `measured − model` equal to `measured − desired`."""
import json
import os
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(os.environ.get("SOFTCLI_ACCEPTANCE") != "1",
                                reason="manual acceptance check (SOFTCLI_ACCEPTANCE=1)")

DOCS = Path(__file__).resolve().parents[1] / "docs"


def test_the_committed_gallery_is_a_fresh_one(tmp_path):
    from softcli.report.gallery import GALLERY, build_gallery

    fresh = build_gallery(tmp_path / "docs", reduced=False, runs_dir=tmp_path / "runs")
    committed = json.loads((DOCS / "gallery" / "gallery.json").read_text())
    assert committed["reduced"] is False
    assert committed["numbers"].keys() == fresh["numbers"].keys()
    for name, q in committed["numbers"].items():
        f = fresh["numbers"][name]
        assert f["value"] == pytest.approx(q["value"], rel=1e-6, abs=1e-9), name
        assert f["text"] == q["text"], name  # what the page prints
    for _, name in GALLERY:
        assert (DOCS / "gallery" / f"{name}.png").is_file(), name
    # the pages themselves: what a fresh build writes, but for the runs' names and times
    for page in ("gallery.md", "statistics.md"):
        assert (tmp_path / "docs" / page).read_text() == (DOCS / page).read_text(), page
