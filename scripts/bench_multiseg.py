"""Manual timing of the multi-segment solver (issue 24; not a test: timings are never asserted).

    nice -n 19 python scripts/bench_multiseg.py [--repeat 200]

Prints the warm forward solve of n = 1, 2, 3 segments (MultiSegModel; the single-segment RobotModel
beside it), its ratio to the single-segment time over n (the issue's target: at most 1.2), and the
warm inverse of the two-segment robot along a path (target: at most 100 us). A warm solve here is
the next point of a slow trajectory: each call's pressures differ from the last by 1e-3 bar.
"""
import argparse
import json
import time
from pathlib import Path

import numpy as np

from softcli.model import RobotModel
from softcli.multiseg import MultiSegModel, load_multiseg_config

ROOT = Path(__file__).resolve().parents[1]


def _best_of(fn, n, rounds=5):
    best = np.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        for k in range(n):
            fn(k)
        best = min(best, (time.perf_counter() - t0) / n)
    return best


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=200)
    n = ap.parse_args().repeat
    out = {}
    single = RobotModel()
    base = np.array([0.4, 0.1, 0.0])
    single.forward(base)
    out["single_RobotModel_forward_us"] = 1e6 * _best_of(lambda k: single.forward(base + 1e-3 * (k % 7)), n)
    models = {1: MultiSegModel(), 2: MultiSegModel(load_multiseg_config(ROOT / "configs/robot-2seg.yaml")),
              3: MultiSegModel(load_multiseg_config(ROOT / "configs/robot-3seg.yaml"))}
    for S, m in models.items():
        P = np.tile(base, S)
        m.forward(P)
        out[f"multiseg_{S}_forward_us"] = 1e6 * _best_of(lambda k: m.forward(P + 1e-3 * (k % 7)), n)
        out[f"multiseg_{S}_ratio_to_single_over_n"] = out[f"multiseg_{S}_forward_us"] / (
            S * out["single_RobotModel_forward_us"])
    two = models[2]
    tips = [two.forward(np.array([0.4, 0.1, 0, 0.1, 0.4, 0]) + 1e-3 * k).tip for k in range(40)]
    two.reset()
    two.inverse(tips[0])
    out["multiseg_2_inverse_warm_us"] = 1e6 * _best_of(lambda k: two.inverse(tips[k % 40]), min(n, 40), rounds=3)
    single.inverse(single.forward(base).tip)
    st = [single.forward(base + 1e-3 * k).tip for k in range(40)]
    out["single_RobotModel_inverse_warm_us"] = 1e6 * _best_of(lambda k: single.inverse(st[k % 40]), min(n, 40))
    print(json.dumps({k: round(v, 3) for k, v in out.items()}, indent=1))


if __name__ == "__main__":
    main()
