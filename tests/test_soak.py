"""softcli soak: its counting (frames, gaps, memory drift) on sequences whose answer is known, the
experiment it builds, and a short real soak over `softcli emulate both`."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from softcli.experiments.kinds import get_kind
from softcli.experiments.plans import build
from softcli.experiments.spec import experiment_from_dict
from softcli.model import RobotModel
from softcli.config import load_robot_config
from softcli.soak import (frame_gaps, gaps_against_steal, machine_load, machine_sample, memory_drift_kb, rss_kb,
                          soak_experiment)

ROOT = Path(__file__).resolve().parents[1]


def test_frame_gaps_counts_holes_and_repeats():
    assert frame_gaps(range(100, 140))["missing"] == 0
    f = list(range(0, 10)) + list(range(13, 21)) + [20] + list(range(25, 30))
    g = frame_gaps(f)
    # 0..29 expected; 10-12 and 21-24 missing (7 frames, 2 gaps, the longest 4); 20 seen twice
    assert g["expected"] == 30 and g["recorded"] == len(f)
    assert g["missing"] == 7 and g["gaps"] == 2 and g["longest_gap_frames"] == 4 and g["duplicates"] == 1


def test_gaps_are_put_in_the_sampler_interval_that_holds_them():
    # samples every 5 s; steal 0.1 core in [0, 5), 0.8 in [5, 10), 0 in [10, 15)
    samples = [{"t_s": 0.0, "cpu_steal_s": 0.0}, {"t_s": 5.0, "cpu_steal_s": 0.5},
               {"t_s": 10.0, "cpu_steal_s": 4.5}, {"t_s": 15.0, "cpu_steal_s": 4.5}]
    t = np.arange(0, 15, 0.025)  # 40 Hz of log time
    f = np.arange(t.size, dtype=float)
    f[int(6.0 * 40):] += 2   # 2 frames lost at t = 6 s (the stolen interval)
    f[int(12.0 * 40):] += 1  # 1 lost at t = 12 s
    t, f = t[:-3], f[:-3]
    g = gaps_against_steal(t, f, samples)
    assert g["gaps"] == 2 and g["missing"] == 3 and g["intervals"] == 3 and g["intervals_stolen"] == 1
    assert g["gaps_in_stolen_intervals"] == 1 and g["missing_in_stolen_intervals"] == 2
    assert g["steal_cores_mean_at_gaps"] == pytest.approx(0.4) and g["steal_cores_mean"] == pytest.approx(0.3)
    # the sampler started 4 s before the run: log time 6 s is sampler time 10 s, not stolen
    g = gaps_against_steal(t, f, samples, offset_s=4.0)
    assert g["gaps_in_stolen_intervals"] == 0
    assert gaps_against_steal(t, f, [{"t_s": 0.0}]) is None


def test_frame_gaps_by_hand():
    f = [0, 1, 2, 5, 6, 6, 7, 10]
    g = frame_gaps(f)
    # expected 0..10 = 11 frames; seen {0,1,2,5,6,7,10} = 7 -> 4 missing (3, 4, 8, 9); two gaps
    assert g == {"expected": 11, "recorded": 8, "missing": 4, "gaps": 2, "longest_gap_frames": 2, "duplicates": 1}
    assert frame_gaps([])["expected"] == 0
    assert frame_gaps([np.nan, 3.0, 4.0])["missing"] == 0


def test_memory_drift_after_start_up():
    samples = [{"t_s": t, "host_kb": 1000.0 + (500 if t < 10 else 0) + t, "emulator_kb": 2000.0}
               for t in range(0, 100, 5)]
    m = memory_drift_kb(samples, skip_s=10)
    assert m["host"]["start_kb"] == 1010.0 and m["host"]["peak_kb"] == 1095.0
    assert m["host"]["drift_kb"] == pytest.approx(85.0)
    assert m["emulator"]["drift_kb"] == 0.0


def test_machine_load_by_hand():
    """Steal and busy CPU as rates over the samples after start-up, worked by hand."""
    samples = [{"t_s": 0, "load_1min": 9.0, "cpu_busy_s": 0.0, "cpu_steal_s": 0.0},  # start-up: skipped
               {"t_s": 10, "load_1min": 1.0, "cpu_busy_s": 100.0, "cpu_steal_s": 1.0},
               {"t_s": 20, "load_1min": 3.0, "cpu_busy_s": 105.0, "cpu_steal_s": 1.5},
               {"t_s": 30, "load_1min": 2.0, "cpu_busy_s": 110.0, "cpu_steal_s": 1.6}]
    m = machine_load(samples, skip_s=5)
    assert m["load_1min_median"] == 2.0 and m["load_1min_max"] == 3.0
    assert m["busy_cores_mean"] == pytest.approx(0.5)     # 10 s of CPU in 20 s
    assert m["steal_cores_mean"] == pytest.approx(0.03)   # 0.6 s stolen in 20 s
    assert m["steal_cores_max"] == pytest.approx(0.05)    # 0.5 s in the first 10 s
    live = machine_sample()
    assert live.get("load_1min", 0) >= 0 and live.get("cpu_steal_s", 0) >= 0


def test_rss_of_this_process_is_plausible():
    kb = rss_kb()
    if kb is None:
        pytest.skip("no /proc here")
    assert 10_000 < kb < 10_000_000
    assert rss_kb(2**22 + 12345) is None  # no such process


@pytest.mark.parametrize("duration", [30.0, 3600.0, 7 * 3600.0])
def test_soak_experiment_fills_the_duration(duration):
    d = soak_experiment(duration)
    exp = experiment_from_dict(d, "soak")
    model = RobotModel(load_robot_config(ROOT / "configs" / "robot.yaml"))
    conds = build(exp, model)
    est = get_kind("holding").estimate_s(exp, conds)
    assert duration <= est <= duration + 0.5 * len(conds[0:1]) * conds[0].points + 60
    assert all(c.points == conds[0].points for c in conds)


@pytest.mark.slow
def test_short_soak_over_the_emulators(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    out = subprocess.run([sys.executable, "-m", "softcli", "soak", "--duration-s", "6", "--dwell-s", "0.3",
                          "--sample-s", "1", "--out", str(tmp_path), "--json"],
                         capture_output=True, text=True, timeout=240, cwd=tmp_path, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    fig = json.loads(out.stdout)
    assert fig["status"] == "complete"
    fr = fig["frames"]
    assert fr["recorded"] >= 0.9 * 6 * 40
    # the tracker's frame numbers advance at 40 Hz of the logged span
    assert abs(fr["expected"] - fig["frames_expected_at_40hz"]) <= 0.05 * fr["expected"] + 2
    soak_json = next(tmp_path.glob("*-soak/soak.json"))
    assert (soak_json.parent / "soak.png").stat().st_size > 10_000  # the figure of memory and missing frames
    assert json.loads(soak_json.read_text())["frames"] == fr
    assert fig["memory"]["emulator"]["start_kb"] > 0
    # the emulator's own count on exit: it heard the loop, and its watchdog never vented
    assert fig["emulator"]["teensy_commands"] >= fr["recorded"] / 2
    assert fig["watchdog_vents"] == 0


def _table(md: str, marker: str = "<!-- soak-figures") -> dict:
    """The `| what | value |` rows after a soak-figures marker of docs/soak.md."""
    block = md.split(marker, 1)[1].split("\n\n", 1)[0]
    rows = {}
    for line in block.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 2 and cells[0] not in ("what", "---"):
            rows[cells[0]] = cells[1]
    return rows


def test_docs_quote_the_committed_soak():
    md = (ROOT / "docs" / "soak.md").read_text()
    d = json.loads((ROOT / "data" / "soak" / "soak-1h.json").read_text())
    rows, fr, mem, io = _table(md), d["frames"], d["memory"], d["io"]
    assert rows["status"] == d["status"] == "complete"
    assert rows["logged span"] == f"{d['logged_span_s']} s"
    assert int(rows["tracker frames expected (first to last)"]) == fr["expected"]
    assert int(rows["frames recorded"]) == fr["recorded"]
    assert int(rows["frames missing"]) == fr["missing"] == d["tracker_frames_skipped"]
    assert int(rows["gaps"]) == fr["gaps"]
    assert rows["longest gap"] == f"{fr['longest_gap_frames']} frames"
    assert int(rows["watchdog vents (the emulator's count)"]) == d["emulator"]["watchdog_vents"] == d["watchdog_vents"]
    assert rows["retries (Teensy / Aurora)"] == f"{io['teensy']['retries']} / {io['aurora']['retries']}"
    assert int(rows["SETR exchanges (set and read in one)"]) == io["teensy"]["setr"]
    assert rows["host memory drift after start-up"] == f"{mem['host']['drift_kb']:.0f} kB"
    assert rows["emulator memory drift after start-up"] == f"{mem['emulator']['drift_kb']:.0f} kB"
    # the prose's figures, from the same record
    assert f"{100 * fr['missing'] / fr['expected']:.2f} %" in md
    assert f"{io['teensy']['setr']:,}".replace(",", " ") in md
    short = json.loads((ROOT / "data" / "soak" / "soak-2min-loaded.json").read_text())["frames"]
    assert (f"<!-- soak-2min --> {short['missing']} of {short['expected']} frames, in gaps of at most "
            f"{short['longest_gap_frames']} frame") in md
    # the record is what the soak's own counting makes of its memory samples
    again = memory_drift_kb(d["memory_samples"], skip_s=60.0)
    assert again["host"]["drift_kb"] == mem["host"]["drift_kb"]


def test_docs_quote_the_second_soak_and_where_it_stalled():
    md = (ROOT / "docs" / "soak.md").read_text()
    d = json.loads((ROOT / "data" / "soak" / "soak-1h-attributed.json").read_text())
    rows, fr, io, emu, mem = _table(md, "<!-- soak-figures-2"), d["frames"], d["io"], d["emulator"], d["memory"]
    assert rows["status"] == d["status"]
    _assert_link_rows(rows, d)
    assert rows["host: keep-alive thread's latest wake-up"] == f"{io['teensy']['keepalive_late_max_s']} s"
    turns = emu["loop_turn_max_s"]
    assert rows["emulators: longest loop turn (Aurora / Teensy)"] == f"{turns['aurora']} / {turns['teensy']} s"
    assert rows["host memory drift after start-up"] == f"{mem['host']['drift_kb']:.0f} kB"
    assert f"{100 * fr['missing'] / fr['expected']:.2f} %" in md
    # the prose's reading of where the stall lived follows from the record: the host's silence
    # passed the 0.5 s watchdog while no emulator loop stalled for half as long
    assert io["teensy"]["max_silence_s"] > 0.5 and max(turns.values()) < 0.25
    assert again_drift(d) == mem["host"]["drift_kb"]


def _assert_link_rows(rows: dict, d: dict) -> None:
    """The rows every soak table of docs/soak.md quotes from its record: span, frames, vents, retries
    and the host's longest pauses."""
    fr, io, emu = d["frames"], d["io"], d["emulator"]
    assert rows["logged span"] == f"{d['logged_span_s']} s"
    assert int(rows["tracker frames expected (first to last)"]) == fr["expected"]
    assert int(rows["frames missing"]) == fr["missing"] and int(rows["gaps"]) == fr["gaps"]
    assert rows["longest gap"] == f"{fr['longest_gap_frames']} frames"
    assert int(rows["watchdog vents (the emulator's count)"]) == emu["watchdog_vents"] == d["watchdog_vents"]
    assert rows["retries (Teensy / Aurora)"] == f"{io['teensy']['retries']} / {io['aurora']['retries']}"
    assert rows["host: longest interval between tracker frames"] == f"{io['max_frame_interval_s']} s"
    assert rows["host: longest silence to the pressurised Teensy"] == f"{io['teensy']['max_silence_s']} s"


def again_drift(d: dict) -> float:
    return memory_drift_kb(d["memory_samples"], skip_s=60.0)["host"]["drift_kb"]


def test_docs_quote_the_idle_hour_and_where_its_frames_went():
    md = (ROOT / "docs" / "soak.md").read_text()
    d = json.loads((ROOT / "data" / "soak" / "soak-1h-idle.json").read_text())
    rows, fr, io, emu, mem, m = (_table(md, "<!-- soak-figures-3"), d["frames"], d["io"], d["emulator"], d["memory"],
                                 d["machine"])
    g = d["gaps_against_steal"]
    assert rows["status"] == d["status"] == "complete"
    _assert_link_rows(rows, d)
    assert rows["host memory drift after start-up"] == f"{mem['host']['drift_kb']:.0f} kB"
    assert rows["emulator memory drift after start-up"] == f"{mem['emulator']['drift_kb']:.0f} kB"
    assert rows["machine load average, median / largest"] == f"{m['load_1min_median']} / {m['load_1min_max']}"
    assert rows["CPU busy, all processes"] == f"{m['busy_cores_mean']} cores"
    assert rows["hypervisor steal, mean / largest over 5 s"] == f"{m['steal_cores_mean']} / {m['steal_cores_max']} cores"
    assert rows["5-s intervals with >= 0.25 core stolen"] == f"{g['intervals_stolen']} of {g['intervals']}"
    assert rows["gaps in those intervals"] == f"{g['gaps_in_stolen_intervals']} of {g['gaps']}"
    assert rows["mean steal where a gap fell / overall"] == f"{g['steal_cores_mean_at_gaps']} / {g['steal_cores_mean']} cores"
    # the record is what the soak's own counting makes of its samples (the same machine figures)
    assert machine_load(d["memory_samples"], skip_s=60.0) == m
    assert again_drift(d) == mem["host"]["drift_kb"]
    # the prose's reading: gaps fall where the hypervisor steals, several times as often per interval
    per_stolen = g["gaps_in_stolen_intervals"] / g["intervals_stolen"]
    per_other = (g["gaps"] - g["gaps_in_stolen_intervals"]) / (g["intervals"] - g["intervals_stolen"])
    assert per_stolen > 3 * per_other
    assert f"{per_stolen / per_other:.1f} times" in md
    assert f"{100 * fr['missing'] / fr['expected']:.3f} %" in md
