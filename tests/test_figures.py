"""Figures and tables for publication: no text collides, vectors are vectors, overlays leave runs alone,
tables agree with report.md, and the statistics are those scipy and a hand computation give.

Tiny real runs of every kind (few points, short dwells) are made once per session with the real runner on
the simulated rig; every figure of every kind, and every comparison figure, is then drawn and checked
through matplotlib's renderer extents (softcli.report.layout).
"""
from __future__ import annotations

import csv
import hashlib
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from softcli.analysis.metrics import holm, welch_ci, welch_pairs
from softcli.errors import InputError
from softcli.experiments.runner import run_experiment
from softcli.experiments.spec import experiment_from_dict
from softcli.report import build_report, compare_plots, load_run, plots_for
from softcli.report.layout import drawn_texts, layout_problems

LINE = {"name": "line", "shape": "line", "half_length_m": 0.02, "z_m": 0.12, "n": 4, "axis": "x",
        "back_and_forth": False}
TINY = {
    "tracking": {"kind": "tracking", "name": "f-track", "dwell_s": 0.05, "average_samples": 1,
                 "paths": [{"name": "circle", "shape": "circle", "radius_m": 0.025, "z_m": 0.12, "n": 6}]},
    "stiffness": {"kind": "stiffness", "name": "f-stiff", "repeats": 1, "hold_s": 0.3,
                  "configurations": [{"name": "z-p08", "pressures_bar": [0.8, 0, 0], "axis": "z",
                                      "gains_n_m": [0, 20], "loads_g": [2, 4], "load": "hanging",
                                      "scale_loads_with_gain": True},
                                     {"name": "x-p1", "pressures_bar": [0.5, 0, 0], "axis": "x",
                                      "gains_n_m": [0, 5], "loads_g": [1, 2]}]},
    "avoidance": {"kind": "avoidance", "name": "f-avoid", "dwell_s": 0.05, "average_samples": 1,
                  "strategies": ["none", "region", "full"],
                  "runs": [{"path": {"name": "circle", "shape": "circle", "radius_m": 0.025, "z_m": 0.12, "n": 10,
                                     "start_deg": 142},
                            "obstacle": {"centre_m": [0.04, 0.005]}, "region_points": [3, 7]}]},
    "holding": {"kind": "holding", "name": "f-hold", "dwell_s": 0.05, "average_samples": 1, "repeats": 3,
                "paths": [LINE], "load": {"kind": "pulley", "direction": [1, 0, 0]}, "loads_g": [0, 10],
                "gains_n_m": [[0, 0, 0], [2.5, 0, 0], [5, 0, 0]]},
    "interaction": {"kind": "interaction", "name": "f-interact", "pressures_bar": [0.5, 0, 0],
                    "stages": [{"gains_n_m": [10, 0, 0], "axis": "x", "amplitude_n": 0.03, "duration_s": 1.0},
                               {"gains_n_m": [0, 10, 0], "axis": "y", "amplitude_n": 0.03, "duration_s": 1.0},
                               {"gains_n_m": [0, 0, 10], "axis": "z", "amplitude_n": 0.1, "duration_s": 1.0}]},
    "calibration": {"kind": "calibration", "name": "f-calib", "pressure_stop_bar": 0.4, "pressure_step_bar": 0.2,
                    "dwell_s": 0.05, "average_samples": 1},
}


@pytest.fixture(scope="session")
def tiny_runs(tmp_path_factory):
    """{kind: run dir}: one tiny run of every kind (no report yet)."""
    out = {}
    for kind, d in TINY.items():
        base = tmp_path_factory.mktemp(f"fig-{kind}")
        res = run_experiment(experiment_from_dict(d), None, out=str(base), progress=False, report=False)
        assert res["status"] == "complete", res
        out[kind] = Path(res["run_dir"])
    return out


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("figures", "tables", "report.md"))
    return dst


def _digest(d: Path) -> dict:
    return {str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(d.rglob("*")) if p.is_file()}


# ----------------------------------------------------------------------------- layout
@pytest.mark.parametrize("kind", list(TINY))
def test_no_text_overlaps_or_is_cut_in_any_figure(tiny_runs, kind, tmp_path):
    """Every figure of the kind and its comparison figures: no two drawn texts overlap, none lies on a legend,
    none is cut by the canvas; every text is 8 pt or more."""
    run = load_run(tiny_runs[kind])
    other = load_run(_copy(tiny_runs[kind], tmp_path / "other"))
    other.label = "a second run with a long label"
    plots = plots_for(run) + compare_plots(run, [other])
    assert plots
    bad = {}
    for p in plots:
        fig = p.build()
        problems = layout_problems(fig)
        texts, _ = drawn_texts(fig)
        small = [t.get_text()[:30] for t, _ in texts if t.get_fontsize() < 8 - 1e-9]
        if problems or small:
            bad[p.name] = problems[:5] + [f"under 8 pt: {small[:5]}"] * bool(small)
        w, h = fig.get_size_inches()
        assert w in (3.5, 7.0) and h <= 8.5, (p.name, w, h)
    assert not bad, bad


def test_the_checker_sees_a_collision_and_a_cut():
    from softcli.report.style import new_figure

    fig = new_figure(3.5, 2.0)
    ax = fig.add_subplot(1, 1, 1)
    ax.text(0.5, 0.5, "one label", transform=ax.transAxes)
    ax.text(0.52, 0.5, "another label", transform=ax.transAxes)
    ax.text(0.98, 0.2, "running off the right edge of the canvas", transform=fig.transFigure)
    ax.plot([0, 1], [0, 1], label="a line")
    ax.legend(loc="center")
    problems = layout_problems(fig)
    assert any("overlaps" in p for p in problems)
    assert any("cut by the canvas" in p for p in problems)
    assert any("lies on a legend" in p for p in problems)


# ----------------------------------------------------------------------------- formats
def test_pdf_and_svg_are_vectors_and_png_is_300_dpi(tiny_runs, tmp_path):
    from PIL import Image

    out = tmp_path / "vec"
    build_report(tiny_runs["tracking"], out=out, formats=("pdf", "svg", "png"), dpi=300)
    names = {p.stem for p in (out / "figures").glob("*.pdf")}
    assert names and names == {p.stem for p in (out / "figures").glob("*.svg")}
    for pdf in (out / "figures").glob("*.pdf"):
        b = pdf.read_bytes()
        assert b.startswith(b"%PDF") and b"/Subtype /Image" not in b, pdf  # nothing rasterised
    for svg in (out / "figures").glob("*.svg"):
        t = svg.read_text()
        assert "<svg" in t and "<image" not in t and "<path" in t, svg
    for png in (out / "figures").glob("*.png"):
        with Image.open(png) as im:
            assert min(im.info["dpi"]) >= 299.9 and im.size[0] in (1050, 2100), (png, im.size)
    text = (out / "report.md").read_text()
    assert "](figures/tracking-circle.png)" in text and "(figures/tracking-circle.pdf)" in text
    # same data, same bytes: the vector files carry no date
    again = tmp_path / "vec2"
    build_report(tiny_runs["tracking"], out=again, formats=("pdf", "svg"))
    for f in (out / "figures").glob("*.pdf"):
        assert f.read_bytes() == (again / "figures" / f.name).read_bytes(), f.name
    with pytest.raises(InputError, match="allowed png, pdf, svg"):
        build_report(tiny_runs["tracking"], out=tmp_path / "x", formats=("tiff",))
    with pytest.raises(InputError, match="300"):
        build_report(tiny_runs["tracking"], out=tmp_path / "x", dpi=150)


def test_formats_from_the_environment(tiny_runs, tmp_path, monkeypatch):
    monkeypatch.setenv("SOFTCLI_FIG_FORMATS", "svg")
    out = build_report(tiny_runs["calibration"], out=tmp_path / "env").parent
    assert list((out / "figures").glob("*.svg")) and not list((out / "figures").glob("*.png"))


# ----------------------------------------------------------------------------- overlays
def test_cli_overlay_writes_vectors_into_out_with_labels_and_leaves_runs_untouched(tiny_runs, tmp_path):
    from typer.testing import CliRunner

    from softcli.cli import app

    a = _copy(tiny_runs["holding"], tmp_path / "run-a")
    b = _copy(tiny_runs["holding"], tmp_path / "run-b")
    before = (_digest(a), _digest(b))
    out = tmp_path / "X"
    res = CliRunner().invoke(app, ["report", str(a), str(b), "--out", str(out), "--label", "nominal",
                                   "--label", "calibrated", "--format", "pdf"])
    assert res.exit_code == 0, res.output
    assert (_digest(a), _digest(b)) == before, "an input run was written to"
    pdfs = sorted(p.name for p in (out / "figures").glob("*.pdf"))
    assert "compare-summary.pdf" in pdfs and "compare-holding-line.pdf" in pdfs
    assert not list((out / "figures").glob("*.png"))
    text = (out / "report.md").read_text()
    assert "`nominal`" in text and "`calibrated`" in text
    ra, rb = load_run(a), load_run(b)
    ra.label, rb.label = "nominal", "calibrated"
    for p in compare_plots(ra, [rb]):
        fig = p.build()
        labels = [t.get_text() for lg in fig.legends + [ax.get_legend() for ax in fig.axes if ax.get_legend()]
                  for t in lg.get_texts()]
        assert any(t.startswith("nominal") for t in labels) and any(t.startswith("calibrated") for t in labels), \
            (p.name, labels)
        assert not any(a.name in t for t in labels), (p.name, labels)
    # refused: an overlay with no --out, an --out inside an input run, a label count that does not match
    assert CliRunner().invoke(app, ["report", str(a), str(b)]).exit_code == 2
    res = CliRunner().invoke(app, ["report", str(a), str(b), "--out", str(b / "sub")])
    assert res.exit_code == 2 and "inside the input run" in res.output
    assert not (b / "sub").exists()
    assert CliRunner().invoke(app, ["report", str(a), str(b), "--out", str(out), "--label", "one"]).exit_code == 2


def test_compare_summary_draws_each_chart_once(tiny_runs, tmp_path):
    run = load_run(tiny_runs["tracking"])
    other = load_run(_copy(tiny_runs["tracking"], tmp_path / "t2"))
    fig = compare_plots(run, [other])[0].build()
    ylabels = [ax.get_ylabel() for ax in fig.axes]
    assert len(ylabels) == len(set(ylabels)), ylabels  # RMSE vs model equals RMSE here: drawn once


def test_change_says_better_or_worse():
    from softcli.report.compare import change_text

    assert change_text(10.0, 9.3, "RMSE [mm]") == "7.0 % lower (better)"
    assert change_text(10.0, 10.7, "RMSE outside region [mm]") == "7.0 % higher (worse)"
    assert change_text(2.0, 1.0, "compliance [mm/g]") == "50.0 % lower"


# ----------------------------------------------------------------------------- tables
def _md_tables(text: str) -> list[list[list[str]]]:
    out, cur = [], None
    for line in text.splitlines():
        if line.startswith("| "):
            cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
            if cur is None:
                cur = [cells]
            elif not all(re.fullmatch(r":?-+:?", c) for c in cells):
                cur.append(cells)
        elif cur is not None:
            out.append(cur)
            cur = None
    if cur is not None:
        out.append(cur)
    return out


@pytest.mark.parametrize("kind", list(TINY))
def test_every_table_goes_to_csv_and_booktabs_with_the_numbers_of_report_md(tiny_runs, kind, tmp_path):
    out = tmp_path / "t"
    build_report(tiny_runs[kind], out=out)
    md = _md_tables((out / "report.md").read_text())
    csvs = sorted((out / "tables").glob("*.csv"))
    assert len(csvs) == len(md) >= 2, (kind, [c.name for c in csvs], len(md))
    from_csv = []
    for c in csvs:
        with c.open(newline="") as f:
            from_csv.append(list(csv.reader(f)))
        tex = c.with_suffix(".tex").read_text()
        assert "\\toprule" in tex and "\\midrule" in tex and "\\bottomrule" in tex
        assert tex.count("\\\\") == len(from_csv[-1])  # header + one line per row
    key = [tuple(map(tuple, t)) for t in md]
    assert sorted(key) == sorted(tuple(map(tuple, t)) for t in from_csv)
    for t in md:  # every table states its n
        if kind != "calibration" or t[0][0] != "parameter":
            assert t[0][0] == "" or any("n" in h.split() or "n (" in h or h.endswith(": n") for h in t[0]), t[0]


# ----------------------------------------------------------------------------- statistics
def test_holm_by_hand():
    # p = 0.01, 0.04, 0.03, 0.005 (m = 4): sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1 = 0.02, 0.03, 0.06,
    # 0.04; running maximum 0.02, 0.03, 0.06, 0.06; back in the given order:
    assert holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.5, float("nan"), 0.01]) == pytest.approx([0.5, float("nan"), 0.02], nan_ok=True)
    assert holm([0.6, 0.9]) == [1.0, 1.0]  # capped at 1


def test_welch_matches_scipy_with_its_confidence_interval():
    from scipy import stats

    a = [10.8, 11.5, 10.1, 11.0]
    b = [8.2, 7.1, 9.0]
    r = stats.ttest_ind(a, b, equal_var=False)
    ci = r.confidence_interval(0.95)  # of mean(a) - mean(b)
    row = welch_pairs({"a": a, "b": b})[0]
    assert row["t"] == pytest.approx(r.statistic, rel=1e-12) and row["p"] == pytest.approx(r.pvalue, rel=1e-12)
    assert row["df"] == pytest.approx(r.df, rel=1e-12)
    assert (row["diff"], row["ci_low"], row["ci_high"]) == pytest.approx((np.mean(b) - np.mean(a), -ci.high, -ci.low))
    assert welch_ci(a, b) == pytest.approx((row["diff"], row["ci_low"], row["ci_high"]))
    assert row["tested"] and row["p_holm"] == row["p"] and row["family"] == 1 and row["correction"] == "holm"


def test_welch_pairs_holm_family_and_the_n_rule():
    rng = np.random.default_rng(3)
    groups = {"k=0": rng.normal(10, 1, 5), "k=1": rng.normal(9, 1, 5), "k=2": rng.normal(7, 1, 5),
              "k=3": [6.0, 6.5]}
    rows = welch_pairs(groups)
    tested = [r for r in rows if r["tested"]]
    assert len(rows) == 6 and len(tested) == 3  # every pair with k=3 (n = 2) is not tested
    assert all(r["why"] == "n < 3 per group" and math.isnan(r["p_holm"]) for r in rows if not r["tested"])
    assert [r["p_holm"] for r in tested] == pytest.approx(holm([r["p"] for r in tested]))
    assert all(r["family"] == 3 for r in rows)


def test_holding_report_shows_holm_p_and_effect_sizes_with_cis(tiny_runs, tmp_path):
    out = tmp_path / "h"
    build_report(tiny_runs["holding"], out=out)
    text = (out / "report.md").read_text()
    assert "Holm-corrected" in text and "95 % Welch confidence interval" in text
    tests = [t for t in _md_tables(text) if t[0][:3] == ["load", "a", "b"]][0]
    head = tests[0]
    assert {"n (a, b)", "b − a [mm]", "95 % CI [mm]", "df", "p (Holm)"} <= set(head)
    run = load_run(tiny_runs["holding"])
    from softcli.report.holding import Holding, per_repeat_rmse

    H = Holding(run)
    expect = welch_pairs(per_repeat_rmse(run, H, "line", 10.0))
    got = [r for r in tests[1:] if r[0] == "10 g"]
    assert len(got) == 3
    from softcli.report.rundata import fmt, fmt_p

    for row, w in zip(got, expect):
        cells = dict(zip(head, row))
        assert cells["n (a, b)"] == "3, 3"
        assert cells["b − a [mm]"] == fmt(w["diff"]) and cells["p (Holm)"] == fmt_p(w["p_holm"])
        assert cells["95 % CI [mm]"] == f"[{fmt(w['ci_low'])}, {fmt(w['ci_high'])}]"
        lo, hi = w["ci_low"], w["ci_high"]
        assert lo <= w["diff"] <= hi


# ----------------------------------------------------------------------------- gallery
def test_gallery_quotes_the_numbers_its_runs_produced(tmp_path):
    import json

    from softcli.report.gallery import GALLERY, build_gallery

    docs, runs = tmp_path / "docs", tmp_path / "runs"
    data = build_gallery(docs, reduced=True, runs_dir=runs)
    md = (docs / "gallery.md").read_text() + (docs / "statistics.md").read_text()
    saved = json.loads((docs / "gallery" / "gallery.json").read_text())
    assert saved["numbers"].keys() == data["numbers"].keys() and saved["reduced"] is True
    assert len(saved["numbers"]) >= 20
    for name, q in saved["numbers"].items():
        s = json.loads((Path(data["run_dirs"][q["protocol"]]) / "summary.json").read_text())
        for k in q["summary_path"]:
            s = s[k]
        assert s == pytest.approx(q["value"], rel=1e-12), name  # the number the run produced
        assert q["text"] in md, (name, q["text"])  # ... and the page quotes it
    for kind, name in GALLERY:
        assert (docs / "gallery" / f"{name}.png").read_bytes()[:4] == b"\x89PNG", name
        assert f"](gallery/{name}.png)" in md, name
    assert "{" not in md.replace("`{", "").replace("{}", ""), "a template field was left unfilled"
