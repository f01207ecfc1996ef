"""The wheel a lab installs carries softcli's defaults: every config, experiment and data file of
the repository, and an installed softcli finds them without the repository.

The wheel is built here offline (no build isolation) from this checkout, unpacked into a temporary
folder, and imported from there in a fresh process whose working directory has no configs/ or
experiments/ of its own.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ("configs", "experiments", "data")


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    build = tmp_path_factory.mktemp("build")
    # build/ of the checkout is not touched: setuptools builds in a temporary folder of our own
    env = dict(os.environ, PIP_NO_INDEX="1")
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation",
                        "-w", str(out), str(ROOT)], capture_output=True, text=True, timeout=300, env=env,
                       cwd=build)
    if r.returncode != 0:
        pytest.fail(f"pip wheel failed: {r.stderr[-2000:]}")
    (path,) = out.glob("softcli-*.whl")
    return path


def _repo_files():
    files = set()
    for name in SHIPPED:
        for f in (ROOT / name).rglob("*"):
            if f.is_file() and f.suffix in (".yaml", ".yml", ".json", ".csv"):
                files.add(f.relative_to(ROOT).as_posix())
    return files


def test_the_wheel_ships_every_default_file(wheel):
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        shipped = {n.removeprefix("softcli/_data/") for n in names if n.startswith("softcli/_data/")}
        assert z.read("softcli/_data/configs/robot.yaml") == (ROOT / "configs" / "robot.yaml").read_bytes()
    expected = _repo_files()
    assert {"configs/robot.yaml", "configs/rig-sim.yaml", "configs/rig-serial.yaml", "experiments/tracking.yaml",
            "data/thesis/measurements.yaml"} <= expected
    missing = expected - shipped
    assert not missing, f"not in the wheel: {sorted(missing)}"
    assert not any(n.startswith(("tests/", "results/")) for n in names)


def test_an_installed_wheel_finds_its_defaults_outside_the_repository(wheel, tmp_path):
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as z:
        z.extractall(site)
    work = tmp_path / "lab"
    work.mkdir()
    code = ("import json, softcli, softcli.defaults as d, softcli.config as c\n"
            "from softcli.experiments.spec import load_experiment\n"
            "e = d.experiment_file('tracking.yaml')\n"
            "print(json.dumps({'softcli': softcli.__file__, 'root': str(d.PACKAGE_ROOT), 'experiment': str(e),"
            " 'robot': str(d.robot_config()), 'rig': str(d.rig_config('sim')), 'serial': str(d.rig_config('serial')),"
            " 'kind': load_experiment(e).kind, 'packaged': [p.name for p in d.packaged_experiments()],"
            " 'thesis_effects': __import__('softcli.rig.sim', fromlist=['x']).true_robot_config("
            "c.load_rig_sim_config(d.PACKAGE_ROOT / 'configs' / 'rig-sim-thesis.yaml')).to_dict()['effects']}))\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PYTHONPATH"] = str(site)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=work, env=env, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    got = json.loads(r.stdout.strip().splitlines()[-1])
    data = site / "softcli" / "_data"
    assert Path(got["softcli"]).resolve().is_relative_to(site.resolve())  # the unpacked wheel, not this checkout
    assert Path(got["root"]) == data.resolve()
    for key, rel in (("experiment", "experiments/tracking.yaml"), ("robot", "configs/robot.yaml"),
                     ("rig", "configs/rig-sim.yaml"), ("serial", "configs/rig-serial.yaml")):
        assert Path(got[key]) == (data / rel).resolve(), key
    assert got["kind"] == "tracking"
    assert "tracking.yaml" in got["packaged"]
    assert "using the packaged" in r.stderr  # the note that names the packaged file
    # a rig config's `robot:` (configs/robot-thesis.yaml, relative) is found among the packaged files
    import yaml

    assert got["thesis_effects"] == (yaml.safe_load((ROOT / "configs" / "robot-thesis.yaml").read_text()) or {})["effects"]
