"""task: shear-table: the measured tip of the default robot at one pressure under each tracker shear.

    task: shear-table
    name: shears
    shears: [0.0, 0.05]
    pressure_bar: 0.5

One task per shear; a row: shear, the true tip x and z, the measured x (softcli.effects.Pipeline)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from softcli.sweep.kinds import Plan, Task, TaskOutput


def load(data: dict, source: str, base_dir: Path) -> Plan:
    from softcli.errors import InputError

    shears = data.get("shears")
    if not isinstance(shears, list) or not shears:
        raise InputError(f"{source}: shears = {shears!r}: a non-empty list of numbers")
    p = float(data.get("pressure_bar", 0.5))
    tasks = [Task(id=f"s{i}", kind="shear-table", params={"shear": float(s)}, payload={"pressure_bar": p})
             for i, s in enumerate(shears)]
    return Plan(kind="shear-table", name=str(data.get("name", "shear-table")), unit="poses", spec=dict(data),
                tasks=tasks, fingerprint_inputs={"pressure_bar": p}, summary=lambda table, plan: {"rows": len(table)})


def run(task: Task) -> TaskOutput:
    from softcli.config import load_robot_config, robot_config_from_dict
    from softcli.effects import Pipeline
    from softcli.model import RobotModel

    effects = {"tracker_shear": {"shear": task.params["shear"]}}
    d = load_robot_config(None).to_dict()
    d["effects"] = effects  # the config accepts the lab's effect like softcli's own
    model = RobotModel(robot_config_from_dict(d))
    P = np.zeros(model.n_groups)
    P[0] = task.payload["pressure_bar"]
    tip = model.forward(P).tip
    meas = Pipeline(robot_config_from_dict(d).effects).measured(tip)[0]
    return TaskOutput(rows=pd.DataFrame([{"shear": task.params["shear"], "x_true": tip[0], "z_true": tip[2],
                                          "x_measured": meas[0]}]))
