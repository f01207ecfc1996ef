"""Interaction's summary is the push's: rows a serial rig queued before the push (the pressures
rising from the previous stage, no force on the tip) enter neither the compliance nor the maximum
displacement. A synthetic log whose answer is known by construction."""
import numpy as np
import pandas as pd

from softcli.experiments.kinds import get_kind


def test_rows_before_the_push_are_not_the_push(tmp_path):
    t_settle = np.arange(0, 0.5, 0.025)
    t_push = np.arange(0.5, 2.5, 0.025)
    f_push = 0.03 * np.sin(np.pi * (t_push - 0.5) / 2.0)
    compliance_m_per_n = 0.080  # 80 mm/N
    rows = []
    for t in t_settle:  # the tip rising 40 mm towards its reference, no force yet
        rows.append({"t": t, "condition": "stage1-x", "x": 0.04 * (1 - t / 0.5), "x_ref": 0.0, "fx": 0.0})
    for t, f in zip(t_push, f_push):
        rows.append({"t": t, "condition": "stage1-x", "x": compliance_m_per_n * f, "x_ref": 0.0, "fx": f})
    pd.DataFrame(rows).to_csv(tmp_path / "log.csv", index=False)
    pts = pd.DataFrame([{"condition": "stage1-x", "expected_mm_per_n": 80.0}])
    out = get_kind("interaction").summarize(None, pts, tmp_path)["stages"]["stage1-x"]
    assert abs(out["compliance_mm_per_n"] - 80.0) < 1e-6
    assert abs(out["max_displacement_mm"] - 0.080 * 0.03 * 1e3) < 1e-6  # 2.4 mm, not the 40 mm rise
