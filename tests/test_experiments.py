"""The protocols' numbers on the default simulated rig (noise on), through the real runner."""
import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

from softcli.experiments.runner import run_experiment
from softcli.experiments.spec import experiment_from_dict, load_experiment

ROOT = Path(__file__).resolve().parents[1]


def run(d, tmp_path):
    res = run_experiment(experiment_from_dict(copy.deepcopy(d)), None, out=str(tmp_path), progress=False, report=False)
    assert res["status"] == "complete"
    return res["summary"]


@pytest.mark.parametrize("path", sorted((ROOT / "experiments").glob("*.yaml")), ids=lambda p: p.name)
def test_every_experiment_file_validates_and_builds_its_plan(path):
    from softcli.experiments import plans
    from softcli.model import RobotModel

    exp = load_experiment(path)
    conds = plans.build(exp, RobotModel())
    assert conds and len({c.id for c in conds}) == len(conds)


def test_region_gated_softening_spares_the_obstacle_that_plain_tracking_pushes(tmp_path):
    d = yaml.safe_load((ROOT / "experiments" / "avoidance.yaml").read_text())
    d["runs"] = d["runs"][:1]  # the circle
    s = run(d, tmp_path)["conditions"]
    assert s["circle-none"]["obstacle_displacement_mm"] > 5.0
    assert s["circle-region"]["obstacle_displacement_mm"] < 1.0
    # thesis Fig. 41: outside the region, gating tracks better than softening the whole path
    assert s["circle-region"]["rmse_outside_region_mm"] < s["circle-full"]["rmse_outside_region_mm"]


def test_region_gating_on_the_square_helix_spares_the_obstacle(tmp_path):
    """The square helix's corners reach furthest into the cylinder (4 of its 15 turns here)."""
    d = yaml.safe_load((ROOT / "experiments" / "avoidance-helix.yaml").read_text())
    d["runs"] = [r for r in d["runs"] if r["path"]["shape"] == "square_helix"]
    d["runs"][0]["path"]["turns"] = 4
    d["strategies"] = ["none", "region"]
    s = run(d, tmp_path)["conditions"]
    assert s["square-helix-none"]["obstacle_displacement_mm"] > 5.0
    assert s["square-helix-region"]["obstacle_displacement_mm"] < 1.0


def test_holding_rmse_falls_with_the_gain_and_is_at_the_noise_floor_without_load(tmp_path):
    d = yaml.safe_load((ROOT / "experiments" / "holding-line.yaml").read_text())
    d.update(repeats=1, loads_g=[0, 10], gains_n_m=[[0, 0, 0], [2.5, 0, 0], [5, 0, 0]])
    d["paths"][0]["n"] = 16
    s = run(d, tmp_path)["paths"]["line"]
    loaded = s["10g"]["rmse_mm"]
    assert loaded["k=0/0/0"] > loaded["k=2.5/0/0"] > loaded["k=5/0/0"]
    # no load: 3 averaged samples of 0.3 mm/axis noise -> a 3D noise floor of ~0.3 mm
    assert all(v < 0.3 + 1.0 for v in s["0g"]["rmse_mm"].values())


def test_default_stiffness_file_is_monotonic_and_within_10_percent_of_K_nat_plus_K_d(tmp_path):
    """Every configuration and gain of experiments/stiffness.yaml (one repeat): including the gains
    above K_nat on their axis (k_z = 40 against ~7 N/m, k = 10 against ~4 N/m), at poses where two
    groups sit at 0 bar and the spring asks some of them to go negative."""
    d = yaml.safe_load((ROOT / "experiments" / "stiffness.yaml").read_text())
    d["repeats"] = 1
    s = run(d, tmp_path)["configurations"]
    assert set(s) == {c["name"] for c in d["configurations"]}
    ratios = {(c, g): v["achieved_over_expected"] for c, cs in s.items() for g, v in cs["gains"].items()}
    assert len(ratios) == sum(len(c["gains_n_m"]) for c in d["configurations"])
    for cs in s.values():
        assert cs["monotonic"]
    bad = {k: round(r, 3) for k, r in ratios.items() if not abs(r - 1) < 0.10}
    assert not bad, bad
