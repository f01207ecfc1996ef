"""Extension without forking (issue 23): a package outside softcli adds an effect, an experiment kind, a rig
and a sweep task through entry points alone, and the commands accept all four.

The package is tests/plugin_pkg (softcli_lab, with its own pyproject.toml declaring the entry points). It
is registered as pip would install it, without a network or a build: a temporary directory holds its
.dist-info (METADATA and the entry_points.txt its pyproject declares), and PYTHONPATH names that
directory and the package's folder. One subprocess (tests/plugin_pkg/session.py) then runs `softcli
list`, `run --dry-run`, `run`, `report`, `diagnose`, `sweep` and the gallery in one interpreter; the main
test process never sees the plugin (its registries stay softcli's own).

The checks are against what the plugin's effect does in closed form (a tracker shear s: measured
x = x + s z), not against numbers the code under test produced: the lab rig's runs show s, the sweep's
rows show s z, diagnose with the effect in the robot config sees no disagreement beyond the noise.

Also here, in this process: a registration missing a declaration fails at load with a message naming
the declaration and the entry point (effects, kinds, rigs, sweep tasks), and the effect vocabulary is
read at call time (an effect defined after import is in the config's vocabulary).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from importlib.metadata import EntryPoint
from pathlib import Path

import numpy as np
import pytest

PKG = Path(__file__).resolve().parent / "plugin_pkg"
SHEAR = 0.04  # session.py hides this shear on the lab rig


def _dist_info(where: Path) -> Path:
    """The package's .dist-info as an installer writes it: its metadata and the entry points of its pyproject."""
    project = tomllib.loads((PKG / "pyproject.toml").read_text())["project"]
    d = where / f"{project['name'].replace('-', '_')}-{project['version']}.dist-info"
    d.mkdir(parents=True)
    (d / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {project['name']}\nVersion: {project['version']}\n")
    lines = []
    for group, eps in project["entry-points"].items():
        lines.append(f"[{group}]")
        lines += [f"{name} = {value}" for name, value in eps.items()]
        lines.append("")
    (d / "entry_points.txt").write_text("\n".join(lines))
    return d


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    site = tmp_path_factory.mktemp("site")
    _dist_info(site)
    work = tmp_path_factory.mktemp("lab")
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=os.pathsep.join(
        [str(site), str(PKG), os.environ.get("PYTHONPATH", "")]).rstrip(os.pathsep))
    p = subprocess.run([sys.executable, str(PKG / "session.py"), str(work)], env=env, capture_output=True, text=True,
                       timeout=900)
    assert p.returncode == 0, p.stderr[-4000:]
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("SESSION ")][-1]
    return json.loads(line[len("SESSION "):]), work


def _ok(out, key):
    r = out[key]
    assert r["code"] == 0 and r["error"] is None, (key, r)
    return r["json"]


def test_list_and_dry_run_accept_the_plugin_kind_and_rig(session):
    out, work = session
    rows = {Path(r["file"]).name: r for r in _ok(out, "list")["experiments"]}
    ramp = rows["lab-ramp.yaml"]
    assert ramp["kind"] == "ramp" and ramp["problem"] is None
    assert ramp["conditions"] == 1 and ramp["points"] == 5  # the plugin's plan: one condition of `steps` points
    dry = _ok(out, "dry_run")
    assert dry["kind"] == "ramp" and dry["rig"] == "lab" and dry["points"] == 5
    # the lab rig's declared default config, found in the working directory
    assert Path(dry["rig_file"]).resolve() == (work / "configs" / "rig-lab.yaml").resolve()
    assert out["runs_after_dry_run"] == []  # a dry run makes no run directory


def test_run_on_the_plugin_rig_shows_the_plugin_effect(session):
    out, work = session
    res = _ok(out, "run")
    assert res["status"] == "complete"
    record = out["run_yaml"]
    assert "rig-lab.yaml" in record  # the lab rig's declared default config was found here and used
    # the rig hides tracker_shear s: measured x - true x = s z at every step (0.05 mm noise, 4 samples)
    m = res["summary"]["conditions"]["ramp"]
    assert m["shear_x_per_z"] == pytest.approx(SHEAR, abs=2e-3)


def test_report_builds_the_plugin_kinds_figures(session):
    out, _ = session
    assert out["report"]["code"] == 0, out["report"]
    assert "ramp-tip.png" in out["report_files"] and "report.md" in out["report_files"]


def test_diagnose_accepts_the_plugin_effect(session):
    out, _ = session
    with_effect = _ok(out, "diagnose_shear")  # a robot config holding the lab's effect at the rig's value
    without = _ok(out, "diagnose")
    # the model with the effect predicts the rig to the noise (0.05 mm per axis); without, x is s z off
    assert with_effect["rmse_before_mm"] < 0.2
    assert without["rmse_before_mm"] > 0.5 * SHEAR * 80  # z is over 0.08 m on the ramp: |s z| > 3.2 mm in x
    assert "tracker_shear" in [c["name"] for c in without["candidates"]]  # in the vocabulary diagnose fits
    # and it names the lab's effect, at the rig's value (0.05 mm noise: the slope is known to ~1e-4)
    found = {e["name"]: e["parameters"] for e in without["effects"]}
    assert without["verdict"] == "effect" and list(found) == ["tracker_shear"], without["message"]
    assert found["tracker_shear"]["shear"] == pytest.approx(SHEAR, abs=2e-3)
    assert without["rmse_after_mm"] < 0.2


def test_sweep_runs_the_plugin_task(session):
    out, work = session
    _ok(out, "sweep")
    import pandas as pd

    parts = [work / f for f in out["sweep_files"] if Path(f).parent.name == "rows" and f.endswith(".parquet")]
    assert len(parts) == 3, out["sweep_files"]  # one part per task: one task per shear
    df = pd.concat([pd.read_parquet(f) for f in parts], ignore_index=True)
    assert sorted(df["shear"]) == [-0.1, 0.0, 0.05]
    # the lab's effect through softcli's pipeline in the task: measured x = x + s z, exactly
    np.testing.assert_allclose(df["x_measured"] - df["x_true"], df["shear"] * df["z_true"], rtol=0, atol=1e-12)
    assert (df["z_true"] > 0.05).all()  # so that s z is far from 0


def test_gallery_runs_the_plugin_kinds_entry(session):
    out, _ = session
    assert ["ramp", "ramp-tip"] in out["gallery_entries"]
    assert ["tracking", "tracking-circle"] in out["gallery_entries"]  # softcli's own entries stay
    assert out["gallery_cli"]["code"] == 0, out["gallery_cli"]
    assert "1 figures" in out["gallery_cli"]["text"]
    bad = out["gallery_bad_kind"]  # one line naming the value and the kinds allowed, the lab's among them
    assert bad["code"] == 2 and bad["error"] is None, bad
    line, = (bad["stderr"] or bad["text"]).strip().splitlines()
    assert "--kind 'no-such-kind'" in line and "ramp" in line and "tracking" in line, line
    g = out["gallery"]
    assert g["figures"] == ["gallery/ramp-tip.png"]
    # its protocol hides tracker_shear 0.05 on softcli's simulated rig through `rig:` overrides, no noise
    metrics = g["summary"].get("metrics", g["summary"])
    assert metrics["conditions"]["ramp"]["shear_x_per_z"] == pytest.approx(0.05, abs=1e-4)


# ----------------------------------------------------------------------------- in this process
def _entry_point(name, value, group):
    return EntryPoint(name=name, value=value, group=group)


@pytest.fixture
def broken(monkeypatch):
    """The package's folder importable (its broken.py: registrations that leave a declaration out)."""
    monkeypatch.syspath_prepend(str(PKG))
    yield
    for m in [m for m in sys.modules if m.startswith("softcli_lab")]:
        del sys.modules[m]


@pytest.mark.parametrize("group, value, says", [
    ("softcli.effects", "softcli_lab.broken_effect:NoMagnitude", "magnitude"),
    ("softcli.kinds", "softcli_lab.broken:NoColumns", "columns"),
    ("softcli.kinds", "softcli_lab.broken:HalfGallery", "gallery_figures"),
    ("softcli.rigs", "softcli_lab.broken:NOT_AN_ENTRY", "RigEntry"),
    ("softcli.rigs", "softcli_lab.broken:NO_HELP", "help"),
    ("softcli.sweep_tasks", "softcli_lab.broken", "run()"),
])
def test_a_registration_missing_a_declaration_fails_naming_it(broken, group, value, says):
    from softcli.registry import PluginError, registry

    reg = registry(group)
    name = value.rsplit(":", 1)[-1].lower() if ":" in value else "broken-task"
    ep = _entry_point(name, value, group)
    before = dict(reg.items())
    with pytest.raises(PluginError) as e:
        reg.add_entry_point(ep)
    msg = str(e.value)
    assert says in msg and value in msg and group in msg, msg
    assert "\n" not in msg
    assert dict(reg.items()) == before  # nothing half-registered


def test_effect_vocabulary_is_read_at_call_time():
    """An effect defined after softcli was imported is in the config's vocabulary, diagnose-study's
    magnitudes and the pipeline, and leaves them when removed."""
    from softcli import config, effects as fx
    from softcli.sweep.kinds.diagnose_study import MAGNITUDE

    class LateScale(fx.EffectSpec):
        name, kind = "late_test_scale", "sensor"
        doc = "a test's throw-away effect: measured positions x factor"
        parameters = (fx.Parameter("factor", None, 1.0, rule={"gt": 0}),)
        labels, lower, upper, scale, step, starts = ("factor",), (0.5,), (2.0,), (0.01,), (1e-6,), ((1.0,),)
        magnitude = fx.Magnitude("|factor - 1|", 0.1, lambda m, r: {"factor": 1 + m}, lambda p: abs(p["factor"] - 1))

        def to_measured(self, params, pos, rot):
            return pos * params["factor"], rot

    try:
        cfg = config.robot_config_from_dict({"effects": {"late_test_scale": {"factor": 1.5}}})
        assert cfg.effects == {"late_test_scale": {"factor": 1.5}}
        assert "late_test_scale" in fx.NAMES and "late_test_scale" in config.EFFECT_PARAMETERS
        assert MAGNITUDE["late_test_scale"][0] == "|factor - 1|"
        pos = np.array([0.01, -0.02, 0.15])
        np.testing.assert_allclose(fx.Pipeline(cfg.effects).measured(pos)[0], 1.5 * pos)
        with pytest.raises(config.ConfigError, match="factor"):
            config.robot_config_from_dict({"effects": {"late_test_scale": {"factor": -1}}})
    finally:
        fx.EFFECTS.remove("late_test_scale")
    assert "late_test_scale" not in fx.NAMES
    with pytest.raises(config.ConfigError, match="late_test_scale"):
        config.robot_config_from_dict({"effects": {"late_test_scale": {"factor": 1.5}}})
