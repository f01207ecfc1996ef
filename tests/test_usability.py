"""softcli used as a researcher uses it: from a directory of their own, with their own files and robot.

Every test drives `python -m softcli` in a subprocess whose working directory is a fresh tmp
directory (not the repository), so what is found locally and what falls back to the packaged
files is what a user gets. Checks are against physics or against what the user wrote, never
against numbers the command printed for itself.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
ROBOT = yaml.safe_load((REPO / "configs" / "robot.yaml").read_text())
G_ACC = 9.81


def cli(cwd: Path, *args, timeout=600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "softcli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, env=ENV, timeout=timeout)


def write_yaml(path: Path, data) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def robot(groups=None, **robot_keys) -> dict:
    d = json.loads(json.dumps(ROBOT))
    d["robot"].update(robot_keys)
    if groups is not None:
        d["chambers"]["groups"] = groups
    return d


FOUR_GROUPS = [{"angle_deg": a, "offsets_deg": [-30, 0, 30]} for a in (0, 90, 180, 270)]


def robot4() -> dict:
    d = robot(FOUR_GROUPS)
    d["chambers"]["radius_m"] = 0.0018  # four groups of three chambers fit round the lumen
    return d


def small_tracking(n=6, name="mine", **extra) -> dict:
    return {"kind": "tracking", "name": name, "dwell_s": 0.1, "average_samples": 3, **extra,
            "paths": [{"name": "circle", "shape": "circle", "radius_m": 0.03, "z_m": 0.12, "n": n}]}


def run_dirs(cwd: Path) -> list[Path]:
    out = cwd / "results"
    return sorted(d for d in out.iterdir() if d.is_dir()) if out.is_dir() else []


def printed_run_dir(cwd: Path, stdout: str) -> Path:
    """The run directory is printed whole on the last line of stdout."""
    last = stdout.strip().splitlines()[-1]
    d = cwd / last
    assert (d / "run.yaml").is_file(), f"last stdout line {last!r} is not a run directory"
    return d


def one_error(stderr: str) -> str:
    lines = [ln for ln in stderr.splitlines() if ln.startswith("softcli: error:")]
    assert "Traceback" not in stderr, stderr
    assert len(lines) == 1, stderr
    return lines[0]


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# ----------------------------------------------------------------------------- 1. default files
def test_local_files_are_used_and_recorded(tmp_path):
    exp = write_yaml(tmp_path / "experiments" / "tracking.yaml", small_tracking(n=10, name="tracking"))
    rig = yaml.safe_load((REPO / "configs" / "rig-sim.yaml").read_text())
    rig["tracker"]["noise_mm"] = 3.0
    rig_file = write_yaml(tmp_path / "configs" / "rig-sim.yaml", rig)
    rob = robot()
    rob["modulus"]["a_kpa"] = 230.0  # a local edit: recorded as the robot that ran
    rob_file = write_yaml(tmp_path / "configs" / "robot.yaml", rob)
    r = cli(tmp_path, "track", "--no-report", "--json")
    assert r.returncode == 0, r.stderr
    assert "note:" not in r.stderr, r.stderr  # nothing fell back to the packaged files
    res = json.loads(r.stdout)
    run_dir = Path(tmp_path / res["run_dir"])
    meta = yaml.safe_load((run_dir / "run.yaml").read_text())
    assert res["summary"]["conditions"]["circle"]["points"] == 10  # the local experiment's, not the packaged 80
    assert meta["rig"]["tracker"]["noise_mm"] == 3.0 and meta["robot"]["modulus"]["a_kpa"] == 230.0
    # 3 mm RMS per axis, 3 samples averaged: the RMSE is about 3 mm, far above the packaged 0.3 mm rig's
    assert res["summary"]["conditions"]["circle"]["rmse_mm"] > 1.5
    for key, f in (("experiment", exp), ("robot", rob_file), ("rig", rig_file), ("rig_true_robot", rob_file)):
        assert meta["files"][key] == {"path": str(f.resolve()), "sha256": sha256(f)}, key
    # the fingerprint a resume compares is over the experiment, robot and rig as run: not the files' places
    from softcli.experiments.integrity import fingerprint

    assert meta["fingerprint"] == fingerprint(meta["experiment"], meta["robot"], meta["rig"])


def test_packaged_files_are_a_fallback_with_a_note(tmp_path):
    r = cli(tmp_path, "fk", "0", "0", "0")
    assert r.returncode == 0, r.stderr
    notes = [ln for ln in r.stderr.splitlines() if "note:" in ln]
    assert len(notes) == 1 and str(REPO / "configs" / "robot.yaml") in notes[0], r.stderr
    # a local robot of 0.2 m replaces it: unpressurised it hangs straight, its tip ~0.2 m below the clamp
    write_yaml(tmp_path / "configs" / "robot.yaml", robot(length_m=0.2))
    r = cli(tmp_path, "fk", "0", "0", "0", "--json")
    assert r.returncode == 0 and "note:" not in r.stderr, r.stderr
    tip = json.loads(r.stdout)["tip"]
    assert abs(tip[0]) < 1e-9 and abs(tip[1]) < 1e-9 and abs(tip[2] - 0.2) < 0.005, tip


# ----------------------------------------------------------------------------- 2. your own robot
def test_four_group_robot_end_to_end(tmp_path):
    cfg = write_yaml(tmp_path / "my-robot4.yaml", robot4())
    p4 = [0.5, 0, 0, 0]
    files = {
        "track": small_tracking(n=12, name="track4"),
        "stiffness-test": {"kind": "stiffness", "name": "stiff4", "repeats": 2, "hold_s": 1.0,
                           "configurations": [{"name": "x", "pressures_bar": p4, "axis": "x", "gains_n_m": [0, 5],
                                               "loads_g": [1, 2]}]},
        "hold": {"kind": "holding", "name": "hold4", "dwell_s": 0.1, "average_samples": 2, "repeats": 2,
                 "paths": [{"name": "line", "shape": "line", "half_length_m": 0.02, "z_m": 0.12, "n": 5, "axis": "x"}],
                 "load": {"kind": "pulley", "direction": [1, 0, 0]}, "loads_g": [10], "gains_n_m": [[0, 0, 0], [3, 0, 0]]},
        "interact": {"kind": "interaction", "name": "interact4", "pressures_bar": p4,
                     "stages": [{"gains_n_m": [10, 0, 0], "axis": "x", "amplitude_n": 0.03, "duration_s": 2.0}]},
        "avoid": {"kind": "avoidance", "name": "avoid4", "dwell_s": 0.1, "average_samples": 2, "strategies": ["none", "region"],
                  "runs": [{"path": {"name": "circle", "shape": "circle", "radius_m": 0.025, "z_m": 0.12, "n": 8},
                            "obstacle": {"centre_m": [0.04, 0.005]}, "region_points": [2, 5]}]},
    }
    dirs = {}
    for command, exp in files.items():
        f = write_yaml(tmp_path / f"{command}.yaml", exp)
        r = cli(tmp_path, command, f, "--config", cfg, "--no-report")
        assert r.returncode == 0, (command, r.stderr)
        dirs[command] = printed_run_dir(tmp_path, r.stdout)
        meta = yaml.safe_load((dirs[command] / "run.yaml").read_text())
        assert meta["status"] == "complete"
        assert meta["files"]["rig_true_robot"]["path"] == str(cfg.resolve())
    pts = pd.read_csv(dirs["track"] / "points.csv")
    assert "p4_cmd" in pts.columns
    # the rig's true robot is this robot: what is left is tracker noise and rounding, well under a millimetre
    assert (pts["model_error_mm"] < 1.5).all(), pts["model_error_mm"].max()
    cal = write_yaml(tmp_path / "cal4.yaml", {"kind": "calibration", "name": "cal4", "pressure_stop_bar": 1.0,
                                              "pressure_step_bar": 0.2, "dual": False, "dwell_s": 0.2,
                                              "average_samples": 3})
    r = cli(tmp_path, "calibrate", cal, "--config", cfg, "--write-config", tmp_path / "cal.yaml", "--no-report")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "cal.yaml").is_file()
    r = cli(tmp_path, "diagnose", dirs["track"] / "points.csv", "--config", cfg, "--json")
    assert r.returncode == 0, r.stderr
    r = cli(tmp_path, "report", dirs["stiffness-test"])
    assert r.returncode == 0, r.stderr
    assert (dirs["stiffness-test"] / "report.md").is_file()


def test_three_group_experiment_on_a_four_group_robot_is_refused_before_anything(tmp_path):
    cfg = write_yaml(tmp_path / "my-robot4.yaml", robot4())
    r = cli(tmp_path, "stiffness-test", "--config", cfg)  # the packaged file's pressures are for 3 groups
    assert r.returncode == 2, r.stderr
    assert "configuration" in one_error(r.stderr)
    # a rig config that names its own (3-group) true robot: the reason, and no run directory
    rig = yaml.safe_load((REPO / "configs" / "rig-sim.yaml").read_text())
    rig["robot"] = str(REPO / "configs" / "robot.yaml")
    rig_file = write_yaml(tmp_path / "rig3.yaml", rig)
    f = write_yaml(tmp_path / "t.yaml", small_tracking())
    r = cli(tmp_path, "track", f, "--config", cfg, "--rig-config", rig_file)
    assert r.returncode == 2
    line = one_error(r.stderr)
    assert "the rig has 3 pressure groups" in line and "4" in line, line
    r = cli(tmp_path, "track", f, "--rig", "bogus")
    assert r.returncode == 2 and "--rig 'bogus'" in one_error(r.stderr)
    assert run_dirs(tmp_path) == []


def test_robot_without_groups(tmp_path):
    cfg = write_yaml(tmp_path / "rod.yaml", robot([]))
    r = cli(tmp_path, "fk", "--config", cfg, "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    # a plain rod hanging under its own weight: straight down, a little longer than its 115 mm
    assert abs(out["tip"][0]) < 1e-12 and 0.115 <= out["tip"][2] < 0.117, out["tip"]
    r = cli(tmp_path, "ik", "0", "0", "0.110", "--config", cfg)
    assert r.returncode == 3 and "not reachable" in one_error(r.stderr)
    r = cli(tmp_path, "track", write_yaml(tmp_path / "t.yaml", small_tracking()), "--config", cfg)
    assert r.returncode == 2 and "no pressure groups" in one_error(r.stderr)
    assert run_dirs(tmp_path) == []


# ----------------------------------------------------------------------------- 4. what happened
def test_stiffness_and_hold_print_their_tables(tmp_path):
    f = write_yaml(tmp_path / "s.yaml", {
        "kind": "stiffness", "name": "s", "repeats": 2, "hold_s": 1.0,
        "configurations": [{"name": "x-p1", "pressures_bar": [0.5, 0, 0], "axis": "x", "gains_n_m": [0, 5],
                            "loads_g": [1, 2]}]})
    r = cli(tmp_path, "stiffness-test", f, "--no-report")
    assert r.returncode == 0, r.stderr
    rows = [ln.split() for ln in r.stdout.splitlines() if ln.startswith("x-p1")]
    assert len(rows) == 2, r.stdout
    for row in rows:
        mm_n, mm_g = float(row[2]), float(row[3])
        assert mm_n > 0 and math.isclose(mm_n, mm_g * 1e3 / G_ACC, rel_tol=2e-3), row  # one quantity, two units
    summary = json.loads((printed_run_dir(tmp_path, r.stdout) / "summary.json").read_text())
    natural = summary["configurations"]["x-p1"]["gains"]["0"]
    # the natural compliance measured agrees with the model's exact compliance at that pose
    fk = json.loads(cli(tmp_path, "fk", "0.5", "0", "0", "--json").stdout)
    assert math.isclose(natural["compliance_mm_per_n"], fk["compliance"][0][0] * 1e3, rel_tol=0.2)

    f = write_yaml(tmp_path / "h.yaml", {
        "kind": "holding", "name": "h", "dwell_s": 0.1, "average_samples": 2, "repeats": 2,
        "paths": [{"name": "line", "shape": "line", "half_length_m": 0.02, "z_m": 0.12, "n": 5, "axis": "x"}],
        "load": {"kind": "pulley", "direction": [1, 0, 0]}, "loads_g": [0, 10], "gains_n_m": [[0, 0, 0], [3, 0, 0]]})
    r = cli(tmp_path, "hold", f, "--no-report")
    assert r.returncode == 0, r.stderr
    rows = [ln.split() for ln in r.stdout.splitlines() if ln.startswith("line")]
    assert len(rows) == 4, r.stdout  # 2 loads x 2 gains
    assert all(float(row[3]) > 0 for row in rows)


def test_tracking_model_error_is_the_model_prediction_error(tmp_path):
    """Coarse regulators and no tracker noise: the tip misses the targets by the rounding of the
    pressures, while the model, given the pressures reached, predicts the tip exactly."""
    rig = yaml.safe_load((REPO / "configs" / "rig-sim.yaml").read_text())
    rig["tracker"]["noise_mm"] = 0.0
    rig["tracker"]["noise_deg"] = 0.0
    rig["regulator"]["resolution_bar"] = 0.1
    write_yaml(tmp_path / "configs" / "rig-sim.yaml", rig)
    f = write_yaml(tmp_path / "t.yaml", small_tracking(n=8, dwell_s=0.4))
    r = cli(tmp_path, "track", f, "--no-report", "--json")
    assert r.returncode == 0, r.stderr
    c = json.loads(r.stdout)["summary"]["conditions"]["circle"]
    assert c["rmse_mm"] > 0.3, c
    assert c["model_rmse_mm"] < 0.05, c


def test_calibrate_angles_unfold_past_180_as_the_report(tmp_path):
    f = write_yaml(tmp_path / "cal.yaml", {"kind": "calibration", "name": "cal", "pressure_start_bar": 0.0,
                                           "pressure_stop_bar": 2.0, "pressure_step_bar": 0.25, "dual": False,
                                           "dwell_s": 0.2, "average_samples": 3})
    r = cli(tmp_path, "calibrate", f, "--write-config", tmp_path / "c.yaml", "--no-report")
    assert r.returncode == 0, r.stderr
    row = next(ln.split() for ln in r.stdout.splitlines() if ln.startswith("single-1"))
    printed = float(row[1])
    # the true angle at 2 bar in group 1 (the simulated rig's robot is this one): the tip tangent
    # turned about y, away from group 1 (towards -x), past 180 deg
    from softcli.config import load_robot_config
    from softcli.model import RobotModel

    t = RobotModel(load_robot_config(REPO / "configs" / "robot.yaml")).forward([2.0, 0, 0]).rotation[:, 2]
    true = math.degrees(math.atan2(-t[0], t[2])) % 360.0
    assert true > 180.0 and abs(printed - true) < 2.0, (printed, true)
    assert "warnings:" in r.stdout


def test_verdict_warns_on_any_worse_path():
    from types import SimpleNamespace

    from softcli.experiments.calibrate import Tracked, verdict_warnings

    path = lambda name: SimpleNamespace(name=name)  # noqa: E731
    t = Tracked(final_mod={}, final_dict={}, paths=[path("circle"), path("square")],
                before={"rmse_mm": {"circle": 2.0, "square": 1.00}}, after={"rmse_mm": {"circle": 0.6, "square": 1.07}},
                floors={"circle": {"total_mm": 0.5}, "square": {"total_mm": 0.5}})
    exp = SimpleNamespace(refine_path=path("circle"))
    w = verdict_warnings(exp, t)
    assert any("square" in x and "worse" in x and "+7.0 %" in x for x in w), w
    assert not any("circle" in x and "worse" in x for x in w), w


# ----------------------------------------------------------------------------- 5. before you run
def test_list_shows_local_and_packaged_experiments(tmp_path):
    write_yaml(tmp_path / "experiments" / "mine.yaml", small_tracking(n=7))
    r = cli(tmp_path, "list", "--json")
    assert r.returncode == 0, r.stderr
    rows = {Path(x["file"]).name + ":" + x["where"].split()[0]: x for x in json.loads(r.stdout)["experiments"]}
    mine = rows["mine.yaml:local"]
    assert mine["kind"] == "tracking" and mine["conditions"] == 1 and mine["points"] == 7
    assert math.isclose(mine["estimated_duration_s"], 7 * max(0.1, 3 / 40))  # dwell or the samples, per point
    assert "tracking.yaml:packaged" in rows and rows["tracking.yaml:packaged"]["points"] == 240
    r = cli(tmp_path, "list")
    assert r.returncode == 0 and "experiments/mine.yaml" in r.stdout


def test_dry_run_and_the_all_unreachable_refusal(tmp_path):
    # a line across x at z = 0.12: its ends (+-200 mm, twice the robot's length away) are out of reach
    # of a 115 mm robot, its middle (within 50 mm of the axis) is not
    spec = {"name": "line", "shape": "line", "half_length_m": 0.2, "z_m": 0.12, "n": 9, "axis": "x",
            "back_and_forth": False}
    f = write_yaml(tmp_path / "line.yaml", {"kind": "tracking", "name": "line", "paths": [spec]})
    r = cli(tmp_path, "run", f, "--dry-run", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    bad = d["paths"][0]["unreachable"]
    x = np.linspace(-0.2, 0.2, 9)
    assert {i for i in range(9) if abs(x[i]) > 0.15} <= set(bad), (bad, x)
    assert not {i for i in range(9) if abs(x[i]) < 0.05} & set(bad), (bad, x)
    assert d["points"] == 9 and run_dirs(tmp_path) == []
    # a long robot hangs below every waypoint at z = 0.12: none is reachable
    long_robot = write_yaml(tmp_path / "long.yaml", robot(length_m=0.2))
    t = write_yaml(tmp_path / "t.yaml", small_tracking())
    r = cli(tmp_path, "run", t, "--dry-run", "--config", long_robot)
    assert r.returncode == 3 and "nothing moved" in r.stdout, (r.stdout, r.stderr)
    r = cli(tmp_path, "track", t, "--config", long_robot)
    assert r.returncode == 3 and "--allow-unreachable" in one_error(r.stderr)
    assert run_dirs(tmp_path) == []
    r = cli(tmp_path, "track", t, "--config", long_robot, "--allow-unreachable", "--no-report", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["summary"]["conditions"]["circle"]["unreachable_points"] == 6


def test_workspace_figure_and_csv(tmp_path):
    r = cli(tmp_path, "workspace", "--levels", "7", "--json")
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    png = Path(tmp_path / res["figure"])
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    df = pd.read_csv(tmp_path / res["csv"])
    assert len(df) + res["unconverged"] == 7 ** 3
    rest = df[(df[["p1_bar", "p2_bar", "p3_bar"]] == 0).all(axis=1)].iloc[0]
    assert abs(rest["x"]) < 1e-9 and abs(rest["y"]) < 1e-9 and 0.115 <= rest["z"] < 0.117
    # every group at full pressure stretches the rod straight down the most: no tip is farther from the clamp
    full = df[(df[["p1_bar", "p2_bar", "p3_bar"]] == 2.0).all(axis=1)].iloc[0]
    assert abs(full["x"]) < 1e-9 and abs(full["y"]) < 1e-9 and full["z"] > rest["z"]
    assert (np.sqrt(df["x"] ** 2 + df["y"] ** 2 + df["z"] ** 2) <= full["z"] + 1e-6).all()
    # three groups 120 deg apart: the workspace is symmetric under a 120 deg turn (p1, p2, p3) -> (p3, p1, p2)
    key = lambda a, b, c: df[(np.isclose(df.p1_bar, a)) & (np.isclose(df.p2_bar, b)) & (np.isclose(df.p3_bar, c))]  # noqa: E731
    a, b = key(2 / 3, 1 / 3, 0).iloc[0], key(0, 2 / 3, 1 / 3).iloc[0]
    c, s = math.cos(math.radians(120)), math.sin(math.radians(120))
    assert math.isclose(c * a.x - s * a.y, b.x, abs_tol=1e-6) and math.isclose(s * a.x + c * a.y, b.y, abs_tol=1e-6)
    comp = pd.read_csv(tmp_path / res["compliance_csv"])
    assert len(comp) == res["poses"] >= 7 and (comp["axis1_mm_per_n"] > comp["axis3_mm_per_n"]).all()


# ----------------------------------------------------------------------------- 6. the ecosystem
def test_completion_and_a_fast_help(tmp_path):
    r = cli(tmp_path, "--show-completion", "bash")
    assert r.returncode == 0, r.stderr
    assert "_SOFTCLI_COMPLETE" in r.stdout, r.stdout
    env = dict(ENV, _SOFTCLI_COMPLETE="complete_bash", COMP_WORDS="softcli tra", COMP_CWORD="1")
    r = subprocess.run([sys.executable, "-m", "softcli"], capture_output=True, text=True, cwd=tmp_path, env=env,
                       timeout=60)
    assert "track" in r.stdout, (r.stdout, r.stderr)
    best = min(_timed(tmp_path) for _ in range(3))
    assert best < 2.0, best  # well under a second on an idle machine; the bound leaves room for a busy one


def _timed(cwd) -> float:
    t = time.perf_counter()
    r = cli(cwd, "--help")
    assert r.returncode == 0
    return time.perf_counter() - t


def test_help_states_units_and_force_takes_commas(tmp_path):
    assert "[bar]" in cli(tmp_path, "fk", "--help").stdout
    assert "[N]" in cli(tmp_path, "fk", "--help").stdout
    assert "[m]" in cli(tmp_path, "ik", "--help").stdout
    a = cli(tmp_path, "fk", "0.5", "0", "0", "--force", "0,0,-0.005", "--json")
    b = cli(tmp_path, "fk", "0.5", "0", "0", "--force", "0", "0", "-0.005", "--json")
    c = cli(tmp_path, "fk", "0.5", "0", "0", "--json")
    assert a.returncode == b.returncode == 0, (a.stderr, b.stderr)
    ta, tb, tc = (np.array(json.loads(x.stdout)["tip"]) for x in (a, b, c))
    assert np.allclose(ta, tb)
    # a small push up (-z, 5 mN) moves the tip by the exact compliance times the force (first order)
    C = np.array(json.loads(c.stdout)["compliance"])
    assert np.allclose(ta - tc, C[:3, 2] * -0.005, rtol=0.05, atol=2e-6)
    assert cli(tmp_path, "fk", "0.5", "0", "0", "--force", "0,0,-0.1").returncode == 0
    r = cli(tmp_path, "fk", "0.5", "0", "0", "--force", "0,0")
    assert r.returncode == 2 and "--force" in one_error(r.stderr)


def test_import_softcli_is_light_and_exports_the_api():
    code = ("import sys, softcli; heavy = [m for m in ('numba', 'scipy', 'pandas', 'matplotlib', 'pydantic') "
            "if m in sys.modules]; names = [softcli.RobotModel, softcli.load_robot_config, softcli.run_experiment, "
            "softcli.load_run, softcli.diagnose, softcli.calibrate]; print(','.join(heavy))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, env=ENV, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "", f"import softcli imported {r.stdout.strip()}"


def test_api_run_builds_its_report_without_importing_the_report_package(tmp_path):
    """softcli.run_experiment(..., report=True) writes report.md: the report subscribes to finished
    runs when imported, and the API imports it for the caller (experiments never import the report)."""
    code = ("import softcli\n"
            "exp = softcli.experiment_from_dict({'kind': 'tracking', 'name': 'tiny', 'dwell_s': 0.02, 'average_samples': 1,"
            " 'paths': [{'name': 'circle', 'shape': 'circle', 'radius_m': 0.03, 'z_m': 0.12, 'n': 2}]}, 'tiny')\n"
            "r = softcli.run_experiment(exp, None, out='res', progress=False)\n"
            "print(r['status'], r['run_dir'])\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=ENV, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    status, run_dir = r.stdout.strip().splitlines()[-1].split(" ", 1)
    assert status == "complete"
    assert (tmp_path / run_dir / "report.md").is_file(), sorted(p.name for p in (tmp_path / run_dir).iterdir())


def test_api_doc_example_runs(tmp_path):
    text = (REPO / "docs" / "api.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 2
    script = tmp_path / "notebook.py"
    script.write_text("\n".join(blocks))
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, cwd=tmp_path, env=ENV,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "complete" in r.stdout and "modulus_offset" in r.stdout, r.stdout
