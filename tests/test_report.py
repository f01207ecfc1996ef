"""Reports (softcli.report): small real runs of every kind, then the figures opened and checked.

Each run is made once per module with the real runner on the simulated rig (report=False), then
build_report writes figures/*.png and report.md. The figures are checked as matplotlib objects
(Plot.build() returns the Figure that build_report saves): units on every axis, one line per
series of the data, titles naming the condition, the thesis pressure colours; the files: under
1 MB at >= 300 dpi, every embedded PNG present and every PNG embedded; a copied run reports byte for byte
the same; a broken run directory is one InputError.
"""
from __future__ import annotations

import hashlib
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import LineCollection, PatchCollection
from matplotlib.colors import to_hex
from matplotlib.patches import Circle

from softcli.errors import InputError
from softcli.experiments.runner import run_experiment
from softcli.experiments.spec import experiment_from_dict
from softcli.report import build_report, load_run, plots_for

CIRCLE = {"name": "circle", "shape": "circle", "radius_m": 0.025, "z_m": 0.12, "n": 8}
EXPERIMENTS = {
    "tracking": {"kind": "tracking", "name": "t-track", "dwell_s": 0.1, "average_samples": 2, "paths": [CIRCLE]},
    "stiffness": {"kind": "stiffness", "name": "t-stiff", "repeats": 1, "hold_s": 0.5,
                  "configurations": [{"name": "z-p08", "pressures_bar": [0.8, 0, 0], "axis": "z",
                                      "gains_n_m": [0, 20], "loads_g": [5], "load": "hanging"}]},
    "avoidance": {"kind": "avoidance", "name": "t-avoid", "dwell_s": 0.1, "average_samples": 2,
                  "strategies": ["none", "region"],
                  "runs": [{"path": {"name": "circle", "shape": "circle", "radius_m": 0.025, "z_m": 0.12, "n": 12,
                                     "start_deg": 142},
                            "obstacle": {"centre_m": [0.04, 0.005]}, "region_points": [4, 8]}]},
    "holding": {"kind": "holding", "name": "t-hold", "dwell_s": 0.1, "average_samples": 2, "repeats": 2,
                "paths": [{"name": "line", "shape": "line", "half_length_m": 0.02, "z_m": 0.12, "n": 5, "axis": "x",
                           "back_and_forth": False}],
                "load": {"kind": "pulley", "direction": [1, 0, 0]}, "loads_g": [0, 10],
                "gains_n_m": [[0, 0, 0], [5, 0, 0]]},
    "interaction": {"kind": "interaction", "name": "t-interact", "pressures_bar": [0.5, 0, 0],
                    "stages": [{"gains_n_m": [10, 0, 0], "axis": "x", "amplitude_n": 0.03, "duration_s": 2.0},
                               {"gains_n_m": [0, 0, 10], "axis": "z", "amplitude_n": 0.1, "duration_s": 2.0}]},
    "calibration": {"kind": "calibration", "name": "t-calib", "pressure_stop_bar": 0.4, "pressure_step_bar": 0.2,
                    "dwell_s": 0.15, "average_samples": 2},
}
UNIT = re.compile(r"\[[^\]]+\]")
PRESSURE_HEX = ["#d55e00", "#0072b2", "#009e73"]  # p1 red, p2 blue, p3 green in the Okabe-Ito palette


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """{kind: run dir} with report.md built; made once for the module."""
    out = {}
    for kind, d in EXPERIMENTS.items():
        base = tmp_path_factory.mktemp(kind)
        res = run_experiment(experiment_from_dict(d), None, out=str(base), progress=False, report=False)
        assert res["status"] == "complete", res
        out[kind] = Path(res["run_dir"])
        assert build_report(out[kind]) == out[kind] / "report.md"
    return out


def figures(run_dir):
    """{name: Figure} of a run, built the way build_report builds them."""
    out = {}
    for p in plots_for(load_run(run_dir)):
        out[p.name] = fig = p.build()
        fig.canvas.draw()  # tick labels exist only once drawn
    return out


def _categorical(ax, which):
    labels = [t.get_text() for t in (ax.get_xticklabels() if which == "x" else ax.get_yticklabels())]
    labels = [s for s in labels if s]
    return bool(labels) and not all(re.fullmatch(r"[−\-+0-9.,e ×^{}$\\a-z]*", s) and any(c.isdigit() for c in s)
                                    for s in labels)


def check_units(name, fig):
    """Every axes with data: a unit in [..] on each numeric axis label; a title somewhere."""
    sup = fig._suptitle.get_text() if fig._suptitle is not None else ""
    assert sup or all(ax.get_title() for ax in fig.axes if ax.has_data()), f"{name}: no title"
    for ax in fig.axes:
        if not ax.has_data():
            continue
        pairs = [("x", ax.get_xlabel()), ("y", ax.get_ylabel())]
        if hasattr(ax, "get_zlabel"):
            pairs.append(("z", ax.get_zlabel()))
        for which, lab in pairs:
            ticks = (ax.xaxis if which == "x" else ax.yaxis).get_major_ticks() if which != "z" else []
            if ticks and not any(t.label1.get_visible() or t.label2.get_visible() for t in ticks):
                continue  # a panel sharing its axis with the one below (labelled there)
            if which != "z" and _categorical(ax, which) and not UNIT.search(lab):
                continue  # named categories (paths, gains, strategies) need no unit
            assert UNIT.search(lab), f"{name}: {which} label {lab!r} has no unit"


def lines_by_label(ax):
    return {ln.get_label(): ln for ln in ax.get_lines()}


# ----------------------------------------------------------------------------------- per kind
def test_every_figure_has_units_titles_and_is_small(runs):
    for kind, d in runs.items():
        figs = figures(d)
        assert figs, kind
        for name, fig in figs.items():
            check_units(name, fig)
            w, h = fig.get_size_inches()
            assert w in (3.5, 7.0) and h <= 8.5, (name, w, h)  # one or two journal columns
        for png in (d / "figures").glob("*.png"):
            assert png.stat().st_size < 1024 * 1024, (png, png.stat().st_size)
            from PIL import Image

            with Image.open(png) as im:
                assert min(im.info["dpi"]) >= 299.9, (png, im.info.get("dpi"))  # print resolution


def test_report_md_embeds_every_png_and_each_exists(runs):
    for kind, d in runs.items():
        text = (d / "report.md").read_text()
        assert text.startswith("# "), kind
        assert "status: complete" in text and "## Provenance" in text and "| seed |" in text
        embedded = re.findall(r"!\[[^\]]*\]\((figures/[^)]+\.png)\)", text)
        assert embedded, kind
        for rel in embedded:
            assert (d / rel).exists(), (kind, rel)
        on_disk = {f"figures/{p.name}" for p in (d / "figures").glob("*.png")}
        assert on_disk == set(embedded), (kind, on_disk ^ set(embedded))
        assert "could not be drawn" not in text, text


def test_tracking_paths_pressures_and_model(runs):
    d = runs["tracking"]
    figs = figures(d)
    assert {"tracking-circle", "tracking-pressures", "tracking-errors", "tracking-centreline",
            "tracking-ellipsoids"} <= set(figs)
    fig = figs["tracking-circle"]
    assert "circle" in fig._suptitle.get_text()
    top = next(ax for ax in fig.axes if ax.get_title().startswith("top view"))
    lines = lines_by_label(top)
    assert {"desired", "measured", "model (IK solution)"} <= set(lines)
    pts = pd.read_csv(d / "points.csv")
    np.testing.assert_allclose(lines["measured"].get_xdata(), pts["x"] * 1e3)
    np.testing.assert_allclose(lines["desired"].get_ydata(), pts["y_ref"] * 1e3)
    assert any(getattr(ax, "name", "") == "3d" for ax in fig.axes)
    side = next(ax for ax in fig.axes if ax.get_title().startswith("side view"))
    assert side.yaxis_inverted(), "z points down from the clamp"
    err = next(ax for ax in fig.axes if ax.get_title() == "error along the path")
    assert len(lines_by_label(err)["measured − desired"].get_xdata()) == len(pts) == 8
    # pressures: one line per group, thesis colours in order
    pax = figs["tracking-pressures"].axes[0]
    assert "circle" in pax.get_title()
    assert [to_hex(ln.get_color()) for ln in pax.get_lines()] == PRESSURE_HEX
    # centrelines: 8 snapshots of steps+1 nodes each, from the clamp (z = 0) down to about the tip
    side = next(ax for ax in figs["tracking-centreline"].axes if ax.get_title().startswith("side view"))
    cls = [ln for ln in side.get_lines() if len(ln.get_xdata()) > 10 and ln.get_label() not in
           ("desired path", "measured tip")]
    assert len(cls) == 8
    for ln in cls:
        assert abs(ln.get_ydata()[0]) < 1e-9 and ln.get_ydata()[-1] > 100
    # ellipsoids: one shadow per picked point in the top view, the force written in the title
    top = next(ax for ax in figs["tracking-ellipsoids"].axes if ax.get_title().startswith("top view"))
    assert re.search(r"\|F\| = [0-9.]+ N", top.get_title())
    shadows = [ln for ln in top.get_lines() if len(ln.get_xdata()) == 60]
    assert len(shadows) == 8


def test_stiffness_lines_per_gain_table_and_settling(runs):
    d = runs["stiffness"]
    figs = figures(d)
    ax = figs["stiffness-deflection"].axes[0]
    assert "z-p08" in ax.get_title()
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert len(legend) == 2 and legend[0].startswith("0: ") and legend[1].startswith("20: ")
    assert ax.get_legend().get_title().get_text() == "k_z [N/m]: slope [mm/g]"
    ax = figs["stiffness-compliance"].axes[0]
    assert len(ax.get_lines()) == 2 + 1  # measured, expected, the k = 0 marker line
    ax = figs["stiffness-settling"].axes[0]
    traces = [ln.get_label() for ln in ax.get_lines() if not ln.get_label().startswith("_")]
    assert len(traces) == 2
    # each gain's own loads (scaled with the gain) in its legend entry, not the first gain's for all
    pts = pd.read_csv(d / "points.csv")
    for lab, k in zip(traces, (0, 20)):
        loads = sorted(set(pts[pts.gain_n_m == k].load_g.round(6)))
        assert lab == f"{k}: " + ", ".join(f"{x:.3g}" for x in loads), (lab, loads)
    ax = figs["stiffness-pressures"].axes[0]
    cols = {to_hex(ln.get_color()) for ln in ax.get_lines() if ln.get_label() != "_nolegend_"}
    assert set(PRESSURE_HEX) <= cols
    text = (d / "report.md").read_text()
    assert "Compliance along the z-axis" in text and "variation" in text and "+0.00 %" in text
    assert "n (repeats)" in text


def test_avoidance_obstacle_contour_and_strategies(runs):
    d = runs["avoidance"]
    figs = figures(d)
    fig = figs["avoidance-circle"]
    assert len(fig.axes) == 2
    pts = pd.read_csv(d / "points.csv")
    for ax, strat in zip(fig.axes, ("no regulation", "region-gated softening")):
        assert strat in ax.get_title() and "obstacle moved" in ax.get_title()
        circles = [p for p in ax.patches if isinstance(p, Circle)]
        assert len(circles) == 2  # initial and final obstacle
        assert all(abs(c.get_radius() - 20.0) < 1e-9 for c in circles)
        swept = [c for c in ax.collections if isinstance(c, PatchCollection)]
        assert len(swept) == 1 and len(swept[0].get_paths()) == 12, "one outer-contour circle per measured tip"
        rings = [c for c in ax.collections if isinstance(c, LineCollection)]
        assert len(rings) == 1 and len(rings[0].get_segments()) <= 12
        lines = lines_by_label(ax)
        assert {"desired", "measured"} <= set(lines)
        cond = "circle-none" if strat.startswith("no") else "circle-region"
        np.testing.assert_allclose(lines["measured"].get_xdata(), pts[pts.condition == cond]["x"] * 1e3)
    met = figs["avoidance-circle-metrics"]
    assert len([ln for ln in met.axes[0].get_lines()]) == 2
    assert len(met.axes[3].patches) == 4  # RMSE outside + whole path, per strategy
    pr = figs["avoidance-circle-pressures"]
    assert [to_hex(ln.get_color()) for ln in pr.axes[0].get_lines()] == PRESSURE_HEX


def test_holding_paths_rmse_welch_and_model(runs):
    d = runs["holding"]
    figs = figures(d)
    assert {"holding-line-0g", "holding-line-10g", "holding-line-rmse", "holding-line-pressures",
            "holding-line-centreline", "holding-line-ellipsoids"} <= set(figs)
    top = next(ax for ax in figs["holding-line-10g"].axes if ax.get_title().startswith("top view"))
    labels = set(lines_by_label(top))
    assert {"desired", "k_x = 0 N/m", "k_x = 5 N/m", "baseline 0 g, k_x = 0 N/m"} <= labels
    rm = figs["holding-line-rmse"]
    bars = rm.axes[0]
    assert "0 g" in bars.get_title() and len(bars.patches) == 2
    # 2 repeats per gain: too few to test, and the figure says so instead of printing a p-value
    assert [t.get_text() for t in rm.axes[2].texts] == ["n<3"]
    pr = figs["holding-line-pressures"]  # lowest and highest gain in two panels: p2 never hides under p3
    assert [len(ax.get_lines()) for ax in pr.axes] == [3, 3] and "10 g" in pr._suptitle.get_text()
    assert len({(ln.get_linestyle(), ln.get_marker()) for ln in pr.axes[0].get_lines()}) == 3
    ell = figs["holding-line-ellipsoids"]
    top = next(ax for ax in ell.axes if ax.get_title().startswith("top view"))
    assert any(ln.get_label().startswith("commanded k_x = 5") for ln in top.get_lines())
    text = (d / "report.md").read_text()
    assert "Welch" in text and "k=0/0/0" in text and "Holm" in text and "not tested (n < 3 per group)" in text


def test_interaction_and_calibration(runs):
    figs = figures(runs["interaction"])
    fig = figs["interaction-time"]
    assert len(fig.axes) == 6  # force, displacement, pressures per stage
    assert "stage1-x" in fig.axes[0].get_title() and "k_x = 10 N/m" in fig.axes[0].get_title()
    assert [to_hex(ln.get_color()) for ln in fig.axes[2].get_lines()] == PRESSURE_HEX
    comp = figs["interaction-compliance"].axes[1]
    assert {"samples"} <= set(lines_by_label(comp)) and any(k.startswith("expected") for k in lines_by_label(comp))
    figs = figures(runs["calibration"])
    fig = figs["calibration-angles"]
    titles = [ax.get_title() for ax in fig.axes]
    assert any(t.startswith("single-chamber") for t in titles) and any(t.startswith("dual-chamber") for t in titles)
    single = fig.axes[0]
    assert len(single.get_lines()) == 6  # three tests x (measured, model)
    assert [to_hex(ln.get_color()) for ln in single.get_lines()[::2]] == PRESSURE_HEX


# ----------------------------------------------------------------------------------- files
def _digest(d):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted((d / "figures").glob("*.png"))}


def test_copied_run_reports_the_same(runs, tmp_path):
    src = runs["tracking"]
    dst = tmp_path / "elsewhere" / src.name
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("figures", "report.md"))
    build_report(dst)
    assert _digest(dst) == _digest(src)
    assert (dst / "report.md").read_text() == (src / "report.md").read_text()


def test_broken_run_dirs_raise_one_input_error(tmp_path, runs):
    with pytest.raises(InputError, match="no such directory"):
        build_report(tmp_path / "nope")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match="no run.yaml"):
        build_report(empty)
    bad = tmp_path / "bad"
    shutil.copytree(runs["tracking"], bad)
    (bad / "run.yaml").write_text("experiment: [unclosed\n")
    with pytest.raises(InputError, match="not valid YAML"):
        build_report(bad)
    nopts = tmp_path / "nopts"
    shutil.copytree(runs["tracking"], nopts)
    (nopts / "points.csv").unlink()
    with pytest.raises(InputError, match="points.csv: missing"):
        build_report(nopts)
    kind = tmp_path / "kind"
    shutil.copytree(runs["tracking"], kind)
    (kind / "run.yaml").write_text("experiment: {kind: juggling, name: x}\n")
    with pytest.raises(InputError, match="juggling"):
        build_report(kind)
    with pytest.raises(InputError, match="cannot be overlaid"):
        build_report(runs["tracking"], others=[runs["stiffness"]])
    from softcli.report import main

    assert main([str(empty)]) == 2


def test_interrupted_run_without_points_still_reports(tmp_path, runs):
    d = tmp_path / "stopped"
    d.mkdir()
    shutil.copy(runs["tracking"] / "run.yaml", d / "run.yaml")
    (d / "points.csv").write_text("")
    (d / "log.csv").write_text("")
    text = build_report(d).read_text()
    assert "No steady-state points" in text


def test_missing_summary_is_recomputed(tmp_path, runs):
    d = tmp_path / runs["tracking"].name
    shutil.copytree(runs["tracking"], d, ignore=shutil.ignore_patterns("figures", "report.md", "summary.json"))
    text = build_report(d).read_text()
    assert "recomputed" in text and "| circle | 8 |" in text


def test_compare_overlays_runs(runs, tmp_path):
    a = tmp_path / "a"
    shutil.copytree(runs["tracking"], a, ignore=shutil.ignore_patterns("figures", "report.md"))
    b = tmp_path / "b"
    shutil.copytree(a, b, ignore=shutil.ignore_patterns("figures", "report.md"))
    pts = pd.read_csv(b / "points.csv")
    pts["x"] += 0.001  # a run 1 mm off in x
    pts.to_csv(b / "points.csv", index=False)
    out = tmp_path / "cmp"
    build_report(a, others=[b], out=out)
    text = (out / "report.md").read_text()
    assert "## Comparison" in text and "compare-tracking-circle.png" in text
    from softcli.report import compare_plots

    figs = {p.name: p.build() for p in compare_plots(load_run(a), [load_run(b)])}
    top = figs["compare-tracking-circle"].axes[0]
    measured = [ln for ln in top.get_lines() if ln.get_label() != "desired"]
    assert len(measured) == 2
    np.testing.assert_allclose(measured[1].get_xdata() - measured[0].get_xdata(), 1.0, atol=1e-9)
    assert sorted(out.glob("figures/compare-*.png")) and not list(a.glob("figures/compare-*"))


def test_calibration_identification_and_unfolded_angles(runs, tmp_path):
    import json

    from softcli.report.calibration import unfold

    d = tmp_path / "cal"
    shutil.copytree(runs["calibration"], d, ignore=shutil.ignore_patterns("figures", "report.md"))
    s = json.loads((d / "summary.json").read_text())
    s["identification"] = {"points": [{"condition": "single-1", "test": "single", "pressure_bar": 0.2, "e_kpa": 250.0},
                                      {"condition": "dual-12", "test": "dual", "pressure_bar": 0.4, "e_kpa": 249.0}],
                           "fit": {"a_kpa": 216.8, "b_kpa": 44.1, "c": 1.41, "d_per_bar": 1.11, "delta_kpa": -15.0}}
    s["calibration"] = {"a_kpa": 216.8, "b_kpa": 44.1, "c": 1.41, "d_per_bar": 1.11, "delta_kpa": -15.0,
                        "rmse_before_mm": {"circle": 5.5}, "rmse_after_mm": {"circle": 3.1},
                        "reduction_pct": {"circle": 43.6}, "noise_floor_mm": 0.5}
    (d / "summary.json").write_text(json.dumps(s))
    text = build_report(d).read_text()
    assert "calibration-tracking.png" in text and "43.6 % better" in text and "E* single [kPa]" in text
    figs = figures(d)
    ax = figs["calibration-modulus"].axes[0]
    labels = set(lines_by_label(ax))
    assert {"identified E, single tests", "identified E, dual tests", "fit (summary.json identification)"} <= labels
    assert len(figs["calibration-tracking"].axes[0].patches) == 2
    # acos(R33) folds at 180 deg: a test that keeps bending is unfolded, measured on the model's branch
    p = np.array([0.0, 1.0, 2.0, 3.0])
    tm, t, folded = unfold(p, [0.0, 120.0, 170.0, 150.0], [0.5, 119.0, 171.0, 151.0])
    assert folded and tm.tolist() == [0.0, 120.0, 170.0, 210.0] and t.tolist() == [0.5, 119.0, 171.0, 209.0]
