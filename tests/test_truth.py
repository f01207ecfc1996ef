"""softcli.analysis.truth: K_nat,true + K_d along one axis, against the Sherman-Morrison closed form
C_aa / (1 + k C_aa) of the true robot's own compliance, and NaN exactly where 1 + k C_aa <= 0."""
from pathlib import Path

import numpy as np
import pytest

from softcli.analysis.truth import markdown_table, true_expected
from softcli.config import load_robot_config
from softcli.model import RobotModel

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("axis,P", [("x", [0.5, 0, 0]), ("y", [0.0, 0.5, 0]), ("z", [0.8, 0, 0])])
def test_true_expected_is_the_closed_form(axis, P):
    model = RobotModel(load_robot_config(ROOT / "configs" / "robot-thesis.yaml"))
    C = model.forward(P, compliance=True, warm=False).compliance[:3, :3]
    C = 0.5 * (C + C.T)
    a = "xyz".index(axis)
    for k in (0.0, 5.0, 40.0, -0.5 / C[a, a]):
        assert true_expected(model, P, axis, k) == pytest.approx(C[a, a] / (1 + k * C[a, a]) * 9.81, rel=1e-9)
    assert np.isnan(true_expected(model, P, axis, -1.01 / C[a, a]))


def test_markdown_table_rows():
    judged = {"rows": [{"configuration": "x-p1", "gain_n_m": -5.0, "slope_mm_per_g": 0.82441, "true_mm_per_g": 0.82071,
                        "slope_over_true": 0.82441 / 0.82071, "model_mm_per_g": None}]}
    assert markdown_table(judged).splitlines()[-1] == "| x-p1 | -5 | 0.8244 | 0.8207 | 1.005 | (indefinite) |"


def test_docs_control_quotes_the_committed_judgement():
    import json

    d = json.loads((ROOT / "data" / "control" / "thesis-adaptive.json").read_text())
    md = (ROOT / "docs" / "control.md").read_text()
    block = md.split("<!-- thesis-adaptive", 1)[1].split("-->", 1)[1].strip().split("\n\n", 1)[0]
    assert block == markdown_table(d)
    assert f"Every slope is within {d['worst_deviation_pct']:.1f} % of K_nat,true + K_d (r^2 >= {d['min_r2']:.3f})" in md
    assert d["worst_deviation_pct"] < 15.0  # issue 20's acceptance on the thesis robot
    assert all(abs(r["slope_over_true"] - r["slope_mm_per_g"] / r["true_mm_per_g"]) < 1e-12 for r in d["rows"])
