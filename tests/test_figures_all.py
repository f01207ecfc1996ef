"""Every figure softcli writes outside the report kinds (tests/test_figures.py covers those): `fk --plot`,
`workspace`, `diagnose --figures` and the atlas, diagnose-study and experiment sweep figures. Each is built
from a small input and checked through matplotlib's renderer extents (softcli.report.layout): no text
overlaps another, lies on a legend or on another panel's frame, or is cut by the canvas; every text is
8 pt or more; the figure is one or two journal columns wide; the PNG it writes is >= 300 dpi. Two
checks of content: `fk --plot --force` draws the load as an arrow along the force onto the rod's end,
and the 3-D view of workspace.png has a z label.
"""
from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from softcli.report.layout import figure_problems, frame_problems
from softcli.report.style import DOUBLE, MAX_HEIGHT, SINGLE


def _check(fig, name: str) -> None:
    problems = figure_problems(fig)
    assert not problems, (name, problems[:6])
    w, h = fig.get_size_inches()
    assert w in (SINGLE, DOUBLE) and h <= MAX_HEIGHT, (name, w, h)


def _png_ok(path) -> None:
    """A PNG softcli wrote: >= 300 dpi, one or two columns wide."""
    from PIL import Image

    with Image.open(path) as im:
        assert min(im.info["dpi"]) >= 299.9 and im.size[0] in (1050, 2100), (path, im.info.get("dpi"), im.size)


@pytest.fixture(scope="module")
def model():
    from softcli import defaults
    from softcli.model import RobotModel

    return RobotModel.from_file(defaults.robot_config(None))


# ----------------------------------------------------------------------------- fk --plot
def test_fk_figure_with_a_tip_force_draws_it_as_an_arrow_onto_the_rod_end(model, tmp_path):
    from matplotlib.text import Annotation

    from softcli.plots import build_centreline_figure, centreline_figure

    F = np.array([0.05, 0.0, 0.1])
    r = model.forward(np.array([0.8, 0.0, 0.0]), F, None, compliance=True, centreline=True)
    r2 = model.forward(np.array([0.3, 0.6, 0.0]), None, None, compliance=True, centreline=True)
    fig = build_centreline_figure(model, [r, r2], "Forward statics at p = (0.8, 0, 0) bar", forces=[F, None])
    _check(fig, "fk")
    side = [ax for ax in fig.axes if ax.get_title().startswith("side view")][0]
    arrows = [c for c in side.get_children() if isinstance(c, Annotation) and c.arrow_patch is not None]
    assert len(arrows) == 1  # one load, one arrow; the unloaded solve has none
    head, tail = np.array(arrows[0].xy), np.array(arrows[0].xyann)
    end = (r.end if r.end is not None else r.centreline[-1, :3]) * 1e3
    assert head == pytest.approx(end[[0, 2]], abs=1e-9)  # onto the rod's end, where the load acts
    d = head - tail
    assert d / np.linalg.norm(d) == pytest.approx(F[[0, 2]] / np.linalg.norm(F[[0, 2]]), abs=1e-9)  # along F (x, z)
    labels = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
    assert any("|F| = 0.112 N" in t for t in labels), labels
    # no force: no arrow; and the written file is a 300 dpi PNG under the name given
    fig0 = build_centreline_figure(model, [r2], "no load")
    assert not [c for ax in fig0.axes for c in ax.get_children() if isinstance(c, Annotation)]
    _png_ok(centreline_figure(model, [r], tmp_path / "fk.png", forces=[F]))


# ----------------------------------------------------------------------------- workspace
def test_workspace_figure(model, tmp_path):
    from softcli.workspace import compute_workspace, workspace_figure, write_workspace

    ws = compute_workspace(model, levels=4)
    _png_ok(write_workspace(ws, tmp_path / "ws")["figure"])
    fig, force = workspace_figure(ws, "Reachable workspace of configs/robot.yaml (3 groups)")
    assert force > 0
    _check(fig, "workspace")
    ax3 = [ax for ax in fig.axes if ax.name == "3d"][0]
    assert ax3.get_zlabel() == "z [mm]" and ax3.get_title()


# ----------------------------------------------------------------------------- diagnose --figures
def _diagnose_inputs(n=96, with_time=True):
    from softcli.analysis.diagnose import Data

    rng = np.random.default_rng(0)
    P = rng.uniform(0, 1.2, (n, 3))
    pos = rng.normal(0, 0.02, (n, 3)) + [0, 0, 0.1]
    start = np.zeros(n, bool)
    start[[0, n // 2]] = True
    t = np.r_[np.arange(n // 2), np.arange(n - n // 2)] * 0.5 if with_time else None
    D = Data("synthetic", n, 3, P, P, "commanded", pos, np.ones(n, bool), t, start, start.copy(),
             np.arange(n) // 4, np.arange(n) // 24, ["a", "b", "c", "d"], None, None, None, with_time)
    return D, pos + rng.normal(0, 0.002, (n, 3)), pos + rng.normal(0, 0.0005, (n, 3))


@pytest.mark.parametrize("with_time", [True, False])
def test_diagnose_residual_figure(with_time, tmp_path):
    from softcli.analysis.diagnose import residual_figure

    D, before, after = _diagnose_inputs(with_time=with_time)
    fig = residual_figure(D, before, after, np.arange(D.n), ["modulus_offset", "viscoelastic_creep"],
                          np.array([0.2, 0.2, 0.3]))
    _check(fig, f"residuals-{with_time}")


def test_diagnose_candidates_figure_and_the_written_files(tmp_path):
    from softcli.analysis.diagnose import _figures, candidates_figure

    names = ["modulus_offset", "regulator_gain", "actuation_lag", "viscoelastic_creep", "stiffness_scale",
             "tip_offset", "chamber_rotation", "sensor_offset", "frame_rotation", "tip_mass"]
    cands = [{"name": nm, "heldout_rmse_mm": 0.5 + 0.2 * i, "significant": i < 2, "heldout_rmse_before_mm": 2.0}
             for i, nm in enumerate(names)]
    _check(candidates_figure(cands, np.array([0.2, 0.2, 0.3])), "candidates")
    D, before, after = _diagnose_inputs(48)
    paths = _figures(D, before, after, np.arange(D.n), [], cands[:3], np.array([0.2, 0.2, 0.3]), tmp_path / "f")
    assert [Path(p).name for p in paths] == ["residuals.png", "candidates.png"]
    for p in paths:
        _png_ok(p)


# ----------------------------------------------------------------------------- sweeps
def test_atlas_sweep_figures(tmp_path):
    from softcli.sweep.kinds import atlas

    data = {"task": "atlas", "name": "tiny-atlas",
            "pressures": {"p1_bar": {"grid": [0, 1.2, 4]}, "p2_bar": {"grid": [0, 1.2, 4]}, "p3_bar": {"list": [0, 0.6]}},
            "axes": {"chambers.distance_m": {"list": [0.0075, 0.009]}}, "chunk_size": 100}
    plan = atlas.load(data, "tiny.yaml", Path(__file__).resolve().parents[1])
    df = pd.concat([atlas.run(t).rows for t in plan.tasks], ignore_index=True)
    built = atlas.build_figures(df, plan)
    assert [n for n, _ in built] == ["atlas-slices.png", "atlas-ellipsoids.png",
                                     "atlas-stiffness-vs-chambers-distance_m.png"]
    for name, fig in built:
        _check(fig, name)
    paths = atlas.figures(df, tmp_path / "out", plan)  # what a sweep writes
    assert sorted(Path(p).name for p in paths) == sorted(n for n, _ in built)
    for p in paths:
        _png_ok(p)



def test_diagnose_study_sweep_figures(tmp_path):
    from softcli.sweep.kinds import diagnose_study

    rng = np.random.default_rng(1)
    vocab = ["actuation_lag", "modulus_offset", "sensor_offset", "stiffness_scale", "viscoelastic_creep"]
    rows = []
    for i in range(40):
        h = vocab[i % len(vocab)] if i % 6 else None
        m = float(rng.uniform(0.1, 2.0))
        named = h if (h and m > 0.5) else ""
        r = {"noise_mm": [0.1, 0.3][i % 2], "n_hidden": int(h is not None), "hidden": h or "", "named": named}
        for v in vocab:
            r[f"hidden_{v}"] = m if v == h else np.nan
            r[f"named_{v}"] = v == named
        rows.append(r)
    df = pd.DataFrame(rows)
    for scale in ("log",):
        plan = SimpleNamespace(spec={"effects": {v: {"magnitude": [0.1, 2.0]} for v in vocab}, "scale": scale},
                               name="study")
        built = diagnose_study.build_figures(df, plan)
        assert [n for n, _ in built] == ["diagnose-confusion.png", "diagnose-detection.png"]
        for name, fig in built:
            _check(fig, f"{scale}-{name}")


def test_experiment_sweep_figures(tmp_path):
    from softcli.sweep.kinds import experiment

    rng = np.random.default_rng(2)
    df = pd.DataFrame({"dwell_s": [0.1, 0.1, 0.3, 0.3] * 2, "rig.tracker.noise_mm": [0.1, 0.5] * 4,
                       "path": ["circle", "line"] * 4,
                       "conditions.circle.rmse_mm": rng.uniform(0.3, 1, 8),
                       "conditions.circle.rmse_vs_model_mm": rng.uniform(0.1, 0.5, 8),
                       "conditions.circle.max_error_mm": rng.uniform(1, 2, 8),
                       "conditions.circle.unreachable_points": [0] * 8, "duration_s": rng.uniform(10, 20, 8),
                       "run_dir": ["x"] * 8})
    plan = SimpleNamespace(spec={"axes": {"dwell_s": 0, "rig.tracker.noise_mm": 0, "path": 0}}, name="experiment-demo")
    built = experiment.build_figures(df, plan)
    assert [n for n, _ in built] == ["experiment-vs-dwell_s.png", "experiment-vs-rig-tracker-noise_mm.png",
                                     "experiment-vs-path.png"]
    for name, fig in built:
        _check(fig, name)
        for ax in fig.axes:
            assert "[" in ax.get_ylabel() or "points" in ax.get_ylabel(), ax.get_ylabel()  # units from the keys


# ----------------------------------------------------------------------------- the checker
def test_frame_check_sees_a_label_on_the_neighbouring_panel():
    """The atlas defect: the right panel's "y [mm]" drawn on the left panel's frame."""
    from softcli.report.style import new_figure

    fig = new_figure(DOUBLE, 2.5)
    fig.set_layout_engine(None)
    a = fig.add_axes([0.1, 0.2, 0.4, 0.7])
    b = fig.add_axes([0.52, 0.2, 0.4, 0.7])
    a.plot([0, 1], [0, 1])
    b.plot([0, 1], [0, 1])
    b.set_ylabel("y [mm]", labelpad=0)
    problems = frame_problems(fig)
    assert any("'y [mm]'" in p and "another panel's frame" in p for p in problems), problems
    fig2 = new_figure(DOUBLE, 2.5)
    for k in (1, 2):
        fig2.add_subplot(1, 2, k).set_ylabel("y [mm]")
    assert frame_problems(fig2) == []


def test_model_error_sweep_figure_from_the_committed_summary(tmp_path):
    """The heat map of docs/model-error.md, from the summary the docs quote: house-style text
    (8 pt in every cell), no label on another, and the PNG a model-error sweep writes."""
    import json

    from softcli.sweep.kinds import model_error

    root = Path(__file__).resolve().parents[1]
    summ = json.loads((root / "data" / "model-error" / "summary.json").read_text())["summary"]
    _check(model_error.build_figure(summ), "model-error")
    _png_ok(model_error.draw(summ, tmp_path / "model-error.png"))
