"""`softcli soak`: a closed-loop protocol over the device emulators, in real time, for a stated time.

What a lab wants to know before it leaves a robot running for an afternoon: does the serial path
lose tracker frames, does the pressure controller's watchdog ever vent, do retries happen, and does
either side grow in memory? The soak answers it end to end, through the same code a lab runs:

1. it starts `softcli emulate both` as a child process (the Aurora and Teensy emulators backed by
   the simulated rig, following the wall clock), and reads its two port paths;
2. it writes a serial rig config for those ports (no operator prompts) into the soak directory;
3. it runs a closed-loop holding experiment (a circle under the compliance controller, repeated
   until the stated duration is filled) with `--rig serial` through the run engine, so the run
   directory is an ordinary one (run.yaml, log.csv, points.csv, summary.json);
4. meanwhile a sampler records both processes' resident memory every `sample_s`;
5. it then counts, from log.csv, the tracker frames expected (frame numbers from the first to the
   last) against those recorded, the gaps, and reads watchdog events and retries from the run's
   summary and the emulator's own report on exit.

The figures go to soak.json in the soak directory and are printed as a table.
"""
from __future__ import annotations

import datetime as _dt
import json
import math
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import yaml

from .errors import HardwareError, InputError
from .rig.emulate import rss_kb, stop_process
from .serialize import plain, write_atomic

__all__ = ["run_soak", "rss_kb", "frame_gaps", "soak_experiment", "memory_drift_kb", "gaps_against_steal", "refigure"]

TRACKER_HZ = 40.0
EMULATOR_START_S = 60.0  # a cold kernel cache compiles in the emulator's simulated rig first


def frame_gaps(frames) -> dict:
    """Tracker frame numbers as logged -> expected (first to last), recorded, missing, gaps, the
    longest gap [frames], and frames seen twice. A tracker numbers its frames contiguously."""
    f = np.asarray([x for x in frames if np.isfinite(x)], dtype=np.int64)
    if f.size == 0:
        return {"expected": 0, "recorded": 0, "missing": 0, "gaps": 0, "longest_gap_frames": 0, "duplicates": 0}
    d = np.diff(f)
    expected = int(f.max() - f.min() + 1)
    unique = int(np.unique(f).size)
    holes = d[d > 1] - 1
    return {"expected": expected, "recorded": int(f.size), "missing": int(expected - unique),
            "gaps": int(holes.size), "longest_gap_frames": int(holes.max()) if holes.size else 0,
            "duplicates": int(f.size - unique)}


def machine_sample() -> dict:
    """How busy the machine is: the 1-minute load average, and the CPU time since boot that was
    busy (not idle or waiting) and that the hypervisor stole from this virtual machine [s], from
    /proc/stat (absent where there is none). Whether a soak ran on an otherwise idle machine is
    then a record, not a claim."""
    out = {}
    try:
        out["load_1min"] = round(os.getloadavg()[0], 2)
    except (OSError, AttributeError):
        pass
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
        hz = os.sysconf("SC_CLK_TCK")
        steal = v[7] if len(v) > 7 else 0
        out["cpu_busy_s"] = round((sum(v[:8]) - v[3] - v[4] - steal) / hz, 2)
        out["cpu_steal_s"] = round(steal / hz, 2)
    except (OSError, ValueError, IndexError):
        pass
    return out


def machine_load(samples: list, skip_s: float) -> dict | None:
    """Over the samples after `skip_s`: load average (median and largest), the busy CPU (in cores,
    beside this soak's own two processes) and the hypervisor's steal (in cores, and its largest
    over one interval)."""
    rows = [s for s in samples if s.get("t_s", 0) >= skip_s and "load_1min" in s]
    if len(rows) < 2:
        return None
    loads = sorted(s["load_1min"] for s in rows)
    out = {"load_1min_median": loads[len(loads) // 2], "load_1min_max": loads[-1]}
    if all("cpu_steal_s" in s for s in rows):
        span = rows[-1]["t_s"] - rows[0]["t_s"]
        steps = [(b["cpu_steal_s"] - a["cpu_steal_s"]) / max(b["t_s"] - a["t_s"], 1e-9) for a, b in zip(rows, rows[1:])]
        out.update(busy_cores_mean=round((rows[-1]["cpu_busy_s"] - rows[0]["cpu_busy_s"]) / span, 3),
                   steal_cores_mean=round((rows[-1]["cpu_steal_s"] - rows[0]["cpu_steal_s"]) / span, 4),
                   steal_cores_max=round(max(steps), 4))
    return out


def gaps_against_steal(t, frames, samples: list, steal_cores: float = 0.25, offset_s: float = 0.0) -> dict | None:
    """Where the lost frames fell against the hypervisor's steal: each gap (a jump of the frame
    number, at log time t of the frame after it) is put in the sampler's interval that holds it,
    whose steal rate [cores] /proc/stat gives. Returns the gaps and missing frames in intervals
    with at least `steal_cores` stolen, and the mean steal over the intervals with a gap against
    over all intervals (None without steal samples). `offset_s` is the sampler's time at log time 0
    (the run's start, known to the second from run.yaml; the interval is 5 s)."""
    rows = [s for s in samples if "cpu_steal_s" in s and "t_s" in s]
    if len(rows) < 2:
        return None
    ts = np.array([s["t_s"] for s in rows], float)
    steal = np.diff([s["cpu_steal_s"] for s in rows]) / np.maximum(np.diff(ts), 1e-9)
    t, f = np.asarray(t, float), np.asarray(frames, float)
    ok = np.isfinite(t) & np.isfinite(f)
    t, f = t[ok], f[ok]
    jump = np.diff(f) - 1
    at, lost = t[1:][jump > 0], jump[jump > 0]
    k = np.clip(np.searchsorted(ts, at + offset_s, side="right") - 1, 0, steal.size - 1)
    stolen = steal[k] >= steal_cores if k.size else np.zeros(0, bool)
    return {"steal_cores_threshold": steal_cores, "intervals": int(steal.size),
            "intervals_stolen": int((steal >= steal_cores).sum()),
            "gaps": int(at.size), "gaps_in_stolen_intervals": int(stolen.sum()),
            "missing": int(lost.sum()), "missing_in_stolen_intervals": int(lost[stolen].sum()),
            "steal_cores_mean_at_gaps": round(float(steal[k].mean()), 4) if k.size else None,
            "steal_cores_mean": round(float(steal.mean()), 4)}


def memory_drift_kb(samples: list, skip_s: float) -> dict:
    """Per process: the RSS at the first sample after `skip_s` (the start, once the loop runs) and
    the largest and last later ones, in kB; the drift is the largest minus the start."""
    out = {}
    for key in ("host_kb", "emulator_kb"):
        rows = [(s["t_s"], s[key]) for s in samples if s.get(key) is not None]
        later = [r for r in rows if r[0] >= skip_s] or rows
        if not later:
            out[key.replace("_kb", "")] = None
            continue
        start = later[0][1]
        peak = max(v for _, v in later)
        out[key.replace("_kb", "")] = {"start_kb": start, "peak_kb": peak, "end_kb": later[-1][1],
                                       "drift_kb": peak - start}
    return out


def soak_experiment(duration_s: float, dwell_s: float = 0.5, points: int = 20, radius_m: float = 0.02,
                    z_m: float = 0.12, gain_n_m: float = 2.0, law: str | None = None) -> dict:
    """A closed-loop holding experiment long enough to fill `duration_s`: a circle of `points`
    waypoints, each held `dwell_s` under the compliance controller (K_d = gain on x and y),
    repeated. No load (the soak is about the link, not the physics)."""
    per_condition = points * dwell_s
    repeats = max(1, math.ceil(duration_s / per_condition))
    if repeats > 100:  # a condition per repeat is capped at 100 by the schema: lengthen the circle instead
        points = int(math.ceil(duration_s / (100 * dwell_s)))
        repeats = max(1, math.ceil(duration_s / (points * dwell_s)))
    exp = {"kind": "holding", "name": "soak", "description": f"soak: {duration_s:g} s closed loop over the emulators",
           "dwell_s": dwell_s, "average_samples": 3, "repeats": repeats,
           "paths": [{"name": "circle", "shape": "circle", "radius_m": radius_m, "z_m": z_m, "n": points}],
           "load": {"kind": "hanging"}, "loads_g": [0], "gains_n_m": [[gain_n_m, gain_n_m, 0]]}
    if law is not None:
        exp["law"] = law
    return exp


class _Sampler(threading.Thread):
    def __init__(self, emulator_pid: int, every_s: float):
        super().__init__(name="soak-memory", daemon=True)
        self.pid, self.every_s = emulator_pid, every_s
        self.samples: list = []
        self.t0, self.t0_epoch = time.monotonic(), time.time()
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            self.samples.append({"t_s": round(time.monotonic() - self.t0, 2), "host_kb": rss_kb(),
                                 "emulator_kb": rss_kb(self.pid), **machine_sample()})
            self._halt.wait(self.every_s)

    def stop(self) -> None:
        self._halt.set()
        self.join(timeout=2 * self.every_s + 1)


def _start_emulators(seed: int, rig_sim_config, log_path: Path):
    cmd = [sys.executable, "-m", "softcli", "emulate", "both", "--seed", str(seed)]
    if rig_sim_config is not None:
        cmd += ["--rig-config", str(rig_sim_config)]
    err = open(log_path, "w")
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err, text=True, start_new_session=True)
    paths, deadline = [], time.monotonic() + EMULATOR_START_S
    while len(paths) < 2:
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            err.close()
            raise HardwareError(f"softcli emulate both did not start (see {log_path})")
        line = proc.stdout.readline()
        if line.strip():
            paths.append(line.strip())
    return proc, err, paths[0], paths[1]


def _stop_emulators(proc, err) -> None:
    stop_process(proc)
    err.close()


def _serial_config(aurora: str, teensy: str, base=None) -> dict:
    from . import defaults
    from .config import load_rig_serial_config

    cfg = load_rig_serial_config(defaults.rig_config("serial", base)).model_dump()
    cfg["aurora"]["port"], cfg["teensy"]["port"] = aurora, teensy
    cfg["operator_prompts"] = False
    return cfg


def run_soak(duration_s: float, out="results", seed: int = 0, config=None, rig_sim_config=None,
             serial_config=None, dwell_s: float = 0.5, sample_s: float = 5.0, law: str | None = None,
             progress: bool = True) -> dict:
    """Run the soak (see the module docstring); returns the figures (also in SOAK_DIR/soak.json)."""
    from .experiments.runner import run_experiment
    from .experiments.spec import experiment_from_dict

    if not (duration_s > 0 and math.isfinite(duration_s)):
        raise InputError(f"--duration-s = {duration_s}: allowed a positive number of seconds")
    if not 0.1 <= sample_s <= 600:
        raise InputError(f"--sample-s = {sample_s}: allowed 0.1 to 600 s")
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    soak_dir = Path(out) / f"{stamp}-soak"
    soak_dir.mkdir(parents=True, exist_ok=False)
    exp_dict = soak_experiment(duration_s, dwell_s=dwell_s, law=law)
    exp = experiment_from_dict(exp_dict, "soak experiment")
    (soak_dir / "soak-experiment.yaml").write_text(yaml.safe_dump(exp_dict, sort_keys=False))
    proc, err, aurora, teensy = _start_emulators(seed, rig_sim_config, soak_dir / "emulator.log")
    sampler = _Sampler(proc.pid, sample_s)
    t_wall = time.monotonic()
    try:
        rig_cfg = soak_dir / "rig-serial.yaml"
        rig_cfg.write_text(yaml.safe_dump(plain(_serial_config(aurora, teensy, serial_config)), sort_keys=False))
        sampler.start()
        res = run_experiment(exp, str(soak_dir / "soak-experiment.yaml"), config, "serial", str(soak_dir), seed,
                             progress=progress, rig_config=str(rig_cfg), report=False)
    finally:
        wall_s = time.monotonic() - t_wall
        try:
            sampler.stop()
        finally:  # the child emulators never outlive the soak
            _stop_emulators(proc, err)
    return _figures(res, soak_dir, sampler.samples, wall_s, duration_s, sampler.t0_epoch)


def _run_start_epoch(run_dir: Path) -> float | None:
    try:
        start = yaml.safe_load((run_dir / "run.yaml").read_text()).get("start_time")
        return _dt.datetime.fromisoformat(str(start)).timestamp()
    except (OSError, ValueError, TypeError, AttributeError, yaml.YAMLError):
        return None


def refigure(soak_dir) -> dict:
    """A finished soak's figures again from its directory (soak.json's samples and times, the run's
    log, summary and run.yaml, the emulator's report): `python -m softcli.soak SOAK_DIR` rewrites
    soak.json and soak.png, e.g. after the soak learned to count something new."""
    soak_dir = Path(soak_dir)
    old = json.loads((soak_dir / "soak.json").read_text())
    run_dir = Path(old["run_dir"])
    summary = json.loads((run_dir / "summary.json").read_text()) if (run_dir / "summary.json").is_file() else {}
    res = {"run_dir": str(run_dir), "status": old.get("status"), "reason": old.get("reason"), "summary": summary}
    return _figures(res, soak_dir, old["memory_samples"], old["wall_s"], old["duration_s"], old.get("sampler_t0_epoch"))


def _figures(res: dict, soak_dir: Path, samples: list, wall_s: float, duration_s: float,
             sampler_t0_epoch: float | None = None) -> dict:
    import pandas as pd

    run_dir = Path(res["run_dir"])
    log = pd.read_csv(run_dir / "log.csv") if (run_dir / "log.csv").is_file() else pd.DataFrame()
    frame = log["frame"].to_numpy(float) if "frame" in log else np.array([])
    frames = frame_gaps(frame)
    t = log["t"].to_numpy(float) if "t" in log else np.array([])
    rig_s = float(t.max() - t.min()) if t.size else 0.0
    summary = res.get("summary") or {}
    io = summary.get("io") or {}
    emu = _emulator_report(soak_dir / "emulator.log")
    # the first minute is start-up (kernels loaded, the first condition's solves): memory is judged after it
    mem = memory_drift_kb(samples, skip_s=min(60.0, 0.1 * wall_s))
    figures = {
        "run_dir": str(run_dir), "status": res.get("status"), "reason": res.get("reason"),
        "duration_s": duration_s, "wall_s": round(wall_s, 1), "logged_span_s": round(rig_s, 1),
        "tracker_hz": TRACKER_HZ, "frames": frames,
        "frames_expected_at_40hz": int(round(rig_s * TRACKER_HZ)) + 1 if t.size else 0,
        "tracker_frames_skipped": summary.get("tracker_frames_skipped"),
        "io": io, "emulator": emu,
        "watchdog_vents": emu.get("watchdog_vents") if emu else io.get("watchdog_vents"),
        "memory": mem, "memory_samples": samples,
        "machine": machine_load(samples, skip_s=min(60.0, 0.1 * wall_s)),
        "sampler_t0_epoch": sampler_t0_epoch,
        "gaps_against_steal": gaps_against_steal(
            t, frame, samples,
            offset_s=max(0.0, start - sampler_t0_epoch) if (start := _run_start_epoch(run_dir)) and sampler_t0_epoch else 0.0),
    }
    write_atomic(soak_dir / "soak.json", json.dumps(plain(figures), indent=2))
    if len(log):
        soak_figure(figures, log, soak_dir / "soak.png")
    return figures


def soak_figure(fig_data: dict, log, path: Path) -> Path:
    """Two panels over the soak's time: both processes' resident memory [MB], and the tracker
    frames missing so far (cumulative, with the watchdog vents and retries in the title)."""
    import matplotlib

    from .report import style

    samples = fig_data.get("memory_samples") or []
    frames = np.asarray(log["frame"].to_numpy(float))
    t = np.asarray(log["t"].to_numpy(float))
    order = np.argsort(t)
    t, frames = t[order], frames[order]
    missing = np.concatenate([[0], np.cumsum(np.maximum(np.diff(frames) - 1, 0))]) if len(frames) else np.array([])
    with matplotlib.rc_context(style.STYLE):
        fig = style.new_figure(style.DOUBLE, 2.8)
        ax_m, ax_f = fig.subplots(1, 2)
        mem = fig_data.get("memory") or {}
        for key, label, colour in (("host", "host (softcli run)", style.OKABE_ITO["blue"]),
                                   ("emulator", "emulators", style.OKABE_ITO["orange"])):
            start = (mem.get(key) or {}).get("start_kb")
            pts = [(x["t_s"] / 60, (x[f"{key}_kb"] - start) / 1024) for x in samples
                   if x.get(f"{key}_kb") is not None and start is not None]
            if pts:
                ax_m.plot(*zip(*pts), color=colour, label=f"{label}, from {start / 1024:.0f} MB")
        ax_m.axhspan(-5, 5, color=style.OKABE_ITO["bluish green"], alpha=0.12, lw=0, label="within 5 MB")
        ax_m.set_ylim(-8, 8)
        ax_m.set_xlabel("wall time [min]")
        ax_m.set_ylabel("resident memory - start [MB]")
        ax_m.legend(loc="lower right")
        style.set_title(ax_m, "memory of both processes (start: after start-up)")
        ax_f.plot(t / 60, missing, color=style.OKABE_ITO["vermillion"])
        ax_f.set_xlabel("rig time [min]")
        ax_f.set_ylabel("tracker frames missing, cumulative")
        fr = fig_data["frames"]
        style.set_title(ax_f, f"{fr['missing']} of {fr['expected']} frames missing; "
                              f"watchdog vents: {fig_data.get('watchdog_vents')}")
        style.save(fig, path, ("png",))
    return path


def _emulator_report(path: Path) -> dict:
    """The emulator's own last words, if it printed a JSON report on stderr at exit."""
    try:
        lines = path.read_text().splitlines()
    except OSError:
        return {}
    for line in reversed(lines):
        line = line.strip()
        if line.startswith("{") and line.endswith("}"):
            try:
                return json.loads(line)
            except ValueError:
                continue
    return {}


def soak_rows(fig: dict) -> list:
    """The soak's figures as (what, value) rows for a table."""
    fr, mem = fig["frames"], fig["memory"]

    def mb(d, k):
        return None if not d else round(d[k] / 1024, 2)

    return [["status", fig["status"]], ["wall time [s]", fig["wall_s"]], ["logged span [s]", fig["logged_span_s"]],
            ["frames expected (first to last)", fr["expected"]], ["frames recorded", fr["recorded"]],
            ["frames missing", fr["missing"]], ["gaps", fr["gaps"]], ["longest gap [frames]", fr["longest_gap_frames"]],
            ["frames seen twice", fr["duplicates"]], ["watchdog vents", fig["watchdog_vents"]],
            ["retries", (fig["io"] or {}).get("retries")],
            ["longest interval between tracker frames, host [s]", (fig["io"] or {}).get("max_frame_interval_s")],
            ["longest silence to the Teensy while pressurised, host [s]",
             ((fig["io"] or {}).get("teensy") or {}).get("max_silence_s")],
            ["longest turn of the emulators' loops (aurora / teensy) [s]",
             None if not (fig["emulator"] or {}).get("loop_turn_max_s") else
             " / ".join(str(v) for v in fig["emulator"]["loop_turn_max_s"].values())],
            ["machine load average, median / largest",
             None if not fig.get("machine") else f"{fig['machine']['load_1min_median']} / {fig['machine']['load_1min_max']}"],
            ["CPU busy, all processes [cores]", (fig.get("machine") or {}).get("busy_cores_mean")],
            ["hypervisor steal, mean / largest over a sample [cores]",
             None if (fig.get("machine") or {}).get("steal_cores_mean") is None else
             f"{fig['machine']['steal_cores_mean']} / {fig['machine']['steal_cores_max']}"],
            ["host memory start / peak / end [MB]",
             None if not mem.get("host") else f"{mb(mem['host'], 'start_kb')} / {mb(mem['host'], 'peak_kb')} / {mb(mem['host'], 'end_kb')}"],
            ["emulator memory start / peak / end [MB]",
             None if not mem.get("emulator") else f"{mb(mem['emulator'], 'start_kb')} / {mb(mem['emulator'], 'peak_kb')} / {mb(mem['emulator'], 'end_kb')}"]]


if __name__ == "__main__":  # python -m softcli.soak SOAK_DIR: its figures again, from what it recorded
    if len(sys.argv) != 2:
        sys.exit("usage: python -m softcli.soak SOAK_DIR")
    print(json.dumps(plain({k: v for k, v in refigure(sys.argv[1]).items() if k != "memory_samples"}), indent=2))
