"""A stiffness run judged against the true robot: K_nat,true + K_d where the loop held the tip.

The stiffness summary's `expected_mm_per_g` is what the *controller's* model predicts, which on a
robot that differs from it (the thesis's, 3.3x stiffer than configs/robot.yaml) is the wrong yardstick:
the adaptive law is meant to reach K_nat,true + K_d. This module computes that yardstick from a
run's points.csv and the true robot's config: for each configuration and gain, the compliance of
K_nat,true + K_d along the loaded axis, K_nat,true the inverse of the true robot's symmetric
translational tip compliance at the pressures the loop held unloaded (the mean over the repeats of
the load-0 rows), in mm/g.

    python -m softcli.analysis.truth RUN_DIR TRUE_ROBOT.yaml OUT.json
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

__all__ = ["true_expected", "judge_run", "markdown_table"]

AXES = "xyz"
MM_PER_G_PER_M_PER_N = 9.81  # m/N -> mm/g, as the stiffness kind converts (a gram weighs 9.81 mN)


def true_expected(model, pressures_bar, axis: str, gain_n_m: float) -> float:
    """Compliance [mm/g] of K_nat,true + K_d along `axis` (K_d = gain on that axis) at these pressures;
    NaN where K_nat,true + K_d is not positive definite."""
    fr = model.forward(np.asarray(pressures_bar, float), compliance=True, warm=False)
    C = 0.5 * (fr.compliance[:3, :3] + fr.compliance[:3, :3].T)
    K = np.linalg.inv(C)
    ax = AXES.index(axis)
    K[ax, ax] += gain_n_m
    if np.linalg.eigvalsh(K).min() <= 0:
        return float("nan")
    return float(np.linalg.inv(K)[ax, ax] * MM_PER_G_PER_M_PER_N)


def judge_run(run_dir, true_robot) -> dict:
    """Per configuration and gain: the run's pooled slope, the true robot's K_nat + K_d compliance
    and the controller model's (the robot run.yaml records), both at the pressures the loop held
    unloaded, in mm/g (None where K_nat + K_d is not positive definite), and slope / true."""
    import pandas as pd
    import yaml

    from ..config import load_robot_config, robot_config_from_dict
    from ..model import RobotModel

    run_dir = Path(run_dir)
    pts = pd.read_csv(run_dir / "points.csv")
    summary = json.loads((run_dir / "summary.json").read_text())["configurations"]
    model = RobotModel(load_robot_config(true_robot))
    controller = RobotModel(robot_config_from_dict(yaml.safe_load((run_dir / "run.yaml").read_text())["robot"]))
    rows = []
    for (cfg, k), df in pts.groupby(["configuration", "gain_n_m"], sort=False):
        unloaded = df[df["load_g"] == 0]
        P = unloaded[[c for c in df.columns if c.startswith("p") and c.endswith("_cmd")]].mean().to_numpy()
        axis = str(df["axis"].iloc[0])
        s = summary[cfg]["gains"][f"{k:g}"]
        true = true_expected(model, P, axis, float(k))
        expected_model = true_expected(controller, P, axis, float(k))
        rows.append({"configuration": cfg, "axis": axis, "gain_n_m": float(k), "slope_mm_per_g": s["compliance_mm_per_g"],
                     "r2": s["r2"], "true_mm_per_g": true, "slope_over_true": s["compliance_mm_per_g"] / true,
                     "model_mm_per_g": expected_model if np.isfinite(expected_model) else None,
                     "held_pressures_bar": [float(x) for x in P]})
    ratios = [r["slope_over_true"] for r in rows if np.isfinite(r["slope_over_true"])]
    return {"run": run_dir.name, "true_robot": str(true_robot), "rows": rows,
            "worst_deviation_pct": float(100 * max(abs(x - 1) for x in ratios)) if ratios else None,
            "min_r2": float(min(r["r2"] for r in rows)) if rows else None}


def markdown_table(judged: dict) -> str:
    """The rows as docs/control.md shows them."""
    out = ["| configuration | k [N/m] | slope [mm/g] | true [mm/g] | slope / true | model [mm/g] |",
           "|---|---|---|---|---|---|"]
    for r in judged["rows"]:
        model = "(indefinite)" if r["model_mm_per_g"] is None else f"{r['model_mm_per_g']:.3f}"
        out.append(f"| {r['configuration']} | {r['gain_n_m']:g} | {r['slope_mm_per_g']:.4f} | {r['true_mm_per_g']:.4f} | "
                   f"{r['slope_over_true']:.3f} | {model} |")
    return "\n".join(out)


if __name__ == "__main__":  # python -m softcli.analysis.truth RUN_DIR TRUE_ROBOT.yaml OUT.json
    run, robot, out = sys.argv[1:4]
    judged = judge_run(run, robot)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    Path(out).write_text(json.dumps(judged, indent=1))
    print(markdown_table(judged))
    print(f"worst deviation {judged['worst_deviation_pct']:.1f} %, min r2 {judged['min_r2']:.4f}")
