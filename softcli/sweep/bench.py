"""Sweep throughput benchmark: an atlas of 1e5 poses in-process, on 1 and on 2 local workers.

    python -m softcli.sweep.bench [--poses 100000] [--chunk 2000] [--repeats 2] [--workers 1 2] [--json]

Each configuration runs the same atlas sweep (p1 x p2 x p3 grid, exact compliance at every pose)
through run_sweep into a temporary directory and reads the time its tasks took from sweep.yaml:
from the first task submitted to the last part written, after the cluster started and every
worker loaded the kernels (cluster start-up is reported apart). Medians of `repeats` runs.
Reported: poses/s per configuration, the speed-up and per-core efficiency of N workers over 1,
the overhead per task of Dask over the in-process loop at this chunk size,
(T_1 worker - T_in-process) / tasks, and the utilisation: the tasks' own CPU time over elapsed
time x workers (1.0 = every worker computed all the time; less = the workers waited, for the
scheduler or for a CPU that other processes held). The load average before and after is
printed with them: on a shared machine, measure when it is low.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import yaml

__all__ = ["main", "atlas_file", "measure"]


def atlas_file(directory: Path, poses: int, chunk: int) -> Path:
    """An atlas sweep of about `poses` poses: an n x n x m grid over 0..2 bar."""
    m = 10
    n = max(2, round(math.sqrt(poses / m)))
    text = (f"task: atlas\nname: bench\nchunk_size: {chunk}\nfigures: false\npressures:\n"
            f"  p1_bar: {{grid: [0, 2, {n}]}}\n  p2_bar: {{grid: [0, 2, {n}]}}\n  p3_bar: {{grid: [0, 2, {m}]}}\n")
    p = directory / "bench-atlas.yaml"
    p.write_text(text)
    return p


def measure(sweep: Path, scheduler, workers, out: Path) -> dict:
    from .engine import run_sweep

    t0 = time.perf_counter()
    root = run_sweep(sweep, scheduler=scheduler, workers=workers, out=str(out), progress=False)
    wall = time.perf_counter() - t0
    meta = yaml.safe_load((root / "sweep.yaml").read_text())
    run = meta["runs"][-1]
    n = meta["scheduler"].get("worker_threads", 1)
    return {"elapsed_s": run["elapsed_s"], "poses_per_s": run["items_per_s"], "wall_s": round(wall, 3),
            "task_cpu_s": run["task_cpu_s"], "utilisation": round(run["task_cpu_s"] / (run["elapsed_s"] * n), 3),
            "startup_s": round(wall - run["elapsed_s"], 3), "tasks": meta["tasks"]["total"], "poses": meta["rows"]}


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m softcli.sweep.bench", description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=100_000)
    ap.add_argument("--chunk", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    a = ap.parse_args(argv)
    res = {"machine": f"{platform.node()} ({os.cpu_count()} cores, {platform.processor() or platform.machine()})",
           "load_before": _load(), "chunk": a.chunk}
    with tempfile.TemporaryDirectory(prefix="softcli-bench-") as tmp:
        tmp = Path(tmp)
        f = atlas_file(tmp, a.poses, a.chunk)
        configs = [("in-process", "none", None)] + [(f"{w} worker" + "s" * (w > 1), None, w) for w in a.workers]
        runs = {name: [] for name, _, _ in configs}
        k = 0
        for _ in range(a.repeats):
            for name, sched, w in configs:
                k += 1
                runs[name].append(measure(f, sched, w, tmp / f"out{k}"))
                if not a.json:
                    r = runs[name][-1]
                    print(f"  {name:12s} {r['poses']} poses {r['elapsed_s']:7.2f} s  {r['poses_per_s']:9.0f} poses/s"
                          f"  cpu/elapsed per worker {r['utilisation']:.2f}  (start-up {r['startup_s']:.1f} s)  load {_load()[0]}",
                          file=sys.stderr)
    med = {name: {"poses_per_s": statistics.median(r["poses_per_s"] for r in rs),
                  "elapsed_s": statistics.median(r["elapsed_s"] for r in rs),
                  "startup_s": statistics.median(r["startup_s"] for r in rs),
                  "task_cpu_s": statistics.median(r["task_cpu_s"] for r in rs),
                  "utilisation": statistics.median(r["utilisation"] for r in rs),
                  "tasks": rs[0]["tasks"], "poses": rs[0]["poses"]} for name, rs in runs.items()}
    res["median"] = med
    res["load_after"] = _load()
    one = med.get("1 worker")
    if one:
        for w in a.workers:
            if w > 1:
                m = med[f"{w} workers"]
                res[f"speedup_{w}_workers"] = round(m["poses_per_s"] / one["poses_per_s"], 3)
                res[f"efficiency_{w}_workers"] = round(m["poses_per_s"] / one["poses_per_s"] / w, 3)
        ip = med["in-process"]
        res["overhead_per_task_ms"] = round((one["elapsed_s"] - ip["elapsed_s"]) / one["tasks"] * 1e3, 2)
        res["task_ms_in_process"] = round(ip["elapsed_s"] / ip["tasks"] * 1e3, 2)
    if a.json:
        print(json.dumps(res))
    else:
        print(yaml.safe_dump(res, sort_keys=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
