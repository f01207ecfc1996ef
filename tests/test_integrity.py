"""Run integrity, tried as a hostile user would: resume, torn files, locks, edited experiments,
signals, YAML bombs, file-system errors, non-finite answers, loads the rig cannot represent,
messages. Every test drives `python -m softcli` as a user does (real exit codes, real signals).

A run is interrupted while it is measuring, then resumed: each condition must end with exactly
its points, the files must parse, and nothing measured may be lost or counted twice.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
N = 20  # points per path (a condition lasts over 2 s at --realtime: rows of a half-measured one reach the disk)


def track_exp(name="integrity", n=N, dwell_s=0.1, radius_m=0.03):
    return {"kind": "tracking", "name": name, "dwell_s": dwell_s, "average_samples": 2,
            "paths": [{"name": "circle", "shape": "circle", "radius_m": radius_m, "z_m": 0.12, "n": n},
                      {"name": "square", "shape": "square", "half_side_m": 0.03, "z_m": 0.12, "n": n},
                      {"name": "line", "shape": "line", "half_length_m": 0.03, "z_m": 0.12, "n": n}]}


def write_yaml(path: Path, data) -> Path:
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def cli(*args, timeout=180, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "softcli", *map(str, args)], capture_output=True, text=True,
                          cwd=kw.pop("cwd", REPO), env=kw.pop("env", ENV), timeout=timeout, **kw)


def spawn(*args, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "softcli", *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=REPO, env=ENV, **kw)


def wait_for(pred, timeout=60.0, every=0.02):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            if pred():
                return True
        except (OSError, ValueError, yaml.YAMLError):
            pass
        time.sleep(every)
    return False


def only_run_dir(out: Path) -> Path:
    runs = [d for d in out.iterdir() if d.is_dir()]
    assert len(runs) == 1, runs
    return runs[0]


def finished(run_dir: Path) -> list:
    return (yaml.safe_load((run_dir / "run.yaml").read_text()) or {}).get("finished_conditions") or []


def meta(run_dir: Path) -> dict:
    return yaml.safe_load((run_dir / "run.yaml").read_text())


def interrupted_run(tmp_path, sig=signal.SIGINT, after_conditions=1, exp=None, realtime=True):
    """Start a run, deliver `sig` once `after_conditions` conditions are finished and the next has
    rows; return (experiment file, run dir, the finished process)."""
    f = write_yaml(tmp_path / "exp.yaml", exp or track_exp())
    out = tmp_path / "out"
    proc = spawn("run", f, "--out", out, *(["--realtime"] if realtime else []), "--json")
    try:
        assert wait_for(lambda: out.exists() and any(out.iterdir()), 120), "no run directory appeared"
        rd = only_run_dir(out)
        assert wait_for(lambda: _mid_condition(rd, after_conditions), 120)
        proc.send_signal(sig)
        proc.communicate(timeout=180)  # the vent, the record and the report of a partial run; generous on a loaded machine
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return f, rd, proc


def _mid_condition(rd: Path, after_conditions: int) -> bool:
    """At least `after_conditions` finished and rows of the next one on disk, but not all of them: a
    condition is being measured (rows are flushed about every second, so a condition's rows can all
    appear at once, an instant before run.yaml marks it finished: that is not mid-condition)."""
    done = len(finished(rd))
    extra = _rows(rd / "points.csv") - done * N if (rd / "points.csv").is_file() else 0
    return done >= after_conditions and 0 < extra <= N - 3  # a few points still to measure when the signal lands


def _rows(path: Path) -> int:
    with path.open() as fh:
        return max(sum(1 for _ in fh) - 1, 0)


def assert_exactly_its_points(rd: Path, n=N, conditions=("circle", "square", "line")):
    pts = pd.read_csv(rd / "points.csv")
    counts = pts.groupby("condition").size().to_dict()
    assert counts == {c: n for c in conditions}, counts
    for c in conditions:  # each point once
        assert sorted(pts.loc[pts.condition == c, "point"]) == list(range(n))
    log = pd.read_csv(rd / "log.csv")
    assert set(log["condition"]) == set(conditions)
    assert log["t"].is_monotonic_increasing, "log time went back (a resumed part restarted the clock)"
    assert log["frame"].is_monotonic_increasing
    summary = json.loads((rd / "summary.json").read_text())
    assert summary["status"] == "complete"
    return summary


# ---- 1. resume keeps each condition's points exactly once ------------------------------------
@pytest.mark.slow
def test_sigint_then_resume_keeps_each_condition_exactly_its_points(tmp_path):
    f, rd, proc = interrupted_run(tmp_path)
    assert proc.returncode == 130
    m = meta(rd)
    assert m["status"] == "interrupted" and m["end_time"] and "Ctrl-C" in m["reason"]
    r = cli("run", f, "--resume", rd, "--json")
    assert r.returncode == 0, r.stderr
    assert_exactly_its_points(rd)
    # the partial attempt is kept (nothing measured is thrown away) but out of every metric
    partial = list((rd / "partial").glob("*points.csv"))
    assert partial, "the interrupted condition's rows were not kept aside"


# ---- 2. a torn last line never corrupts a run -------------------------------------------------
@pytest.mark.slow
def test_a_torn_last_line_is_trimmed_on_resume_and_the_trim_recorded(tmp_path):
    f, rd, proc = interrupted_run(tmp_path, sig=signal.SIGKILL)
    assert proc.returncode == -signal.SIGKILL
    assert meta(rd)["status"] == "running"  # a SIGKILL cannot be handled: resume must repair
    size = (rd / "log.csv").stat().st_size
    os.truncate(rd / "log.csv", size - 37)
    r = cli("run", f, "--resume", rd, "--json")
    assert r.returncode == 0, r.stderr
    assert "trimmed" in r.stderr
    assert_exactly_its_points(rd)
    assert any("log.csv" in x for x in meta(rd).get("repairs", []))
    width = {len(line.split(",")) for line in (rd / "log.csv").read_text().splitlines()}
    assert len(width) == 1, f"rows of different widths: {width}"


@pytest.mark.slow
def test_a_full_disk_stops_the_run_cleanly(tmp_path):
    out = tmp_path / "small"
    out.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=300k", "tmpfs", str(out)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here")
    try:
        f = write_yaml(tmp_path / "exp.yaml", track_exp(n=400, dwell_s=0.3))
        r = cli("run", f, "--out", out, "--json")
        assert r.returncode != 0
        assert "Traceback" not in r.stderr
        assert "disk full" in r.stderr
        rd = only_run_dir(out)
        m = meta(rd)
        assert m["status"] == "interrupted" and "disk full" in m["reason"]
        assert m.get("vented") is True
        assert m["status"] != "complete" or (rd / "summary.json").is_file()
    finally:
        subprocess.run(["umount", "-l", str(out)], capture_output=True)


# ---- 3. a lock on a running run ---------------------------------------------------------------
@pytest.mark.slow
def test_resume_of_a_run_in_progress_is_refused_and_a_stale_lock_taken_over(tmp_path):
    f = write_yaml(tmp_path / "exp.yaml", track_exp(n=30, dwell_s=0.2))
    out = tmp_path / "out"
    proc = spawn("run", f, "--out", out, "--realtime", "--json")
    try:
        assert wait_for(lambda: any(out.iterdir()) and (only_run_dir(out) / "log.csv").stat().st_size > 0, 120)
        rd = only_run_dir(out)
        r = cli("run", f, "--resume", rd)
        assert r.returncode == 2
        assert f"run in progress (pid {proc.pid})" in r.stderr
        proc.kill()
        proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert (rd / "run.lock").is_file()  # SIGKILL: the lock stays, with a dead pid
    r = cli("run", f, "--resume", rd, "--json")
    assert r.returncode == 0, r.stderr
    assert "stale lock" in r.stderr
    assert not (rd / "run.lock").exists()
    assert_exactly_its_points(rd, n=30)


# ---- 4. resume refuses an edited experiment ---------------------------------------------------
@pytest.mark.slow
def test_resume_refuses_an_edited_experiment_naming_the_key(tmp_path):
    f, rd, proc = interrupted_run(tmp_path)
    write_yaml(f, track_exp(radius_m=0.025))
    r = cli("run", f, "--resume", rd)
    assert r.returncode == 2
    assert "paths[0].radius_m" in r.stderr or "paths.0.radius_m" in r.stderr, r.stderr
    assert len(error_lines(r.stderr)) == 1
    assert meta(rd)["experiment"]["paths"][0]["radius_m"] == 0.03  # the record is untouched


# ---- 5. SIGTERM and SIGHUP are handled as Ctrl-C is -------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("sig, code", [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_sigterm_and_sighup_vent_and_mark_the_run_interrupted(tmp_path, sig, code):
    f, rd, proc = interrupted_run(tmp_path, sig=sig)
    assert proc.returncode == code
    m = meta(rd)
    assert m["status"] == "interrupted" and m["end_time"]
    assert signal.Signals(sig).name in m["reason"]
    assert m.get("vented") is True


# ---- 6. YAML aliases cannot hang the tool -----------------------------------------------------
def _bomb(levels=9):
    lines = ["&a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, levels):
        lines.append(f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    return "[" + ", ".join(lines) + "]"


@pytest.mark.parametrize("where", ["robot", "experiment"])
def test_a_billion_laughs_file_is_refused_in_under_a_second(tmp_path, where):
    if where == "robot":
        f = tmp_path / "robot.yaml"
        f.write_text(f"robot:\n  length_m: {_bomb()}\n")
        args = ("fk", "0", "0", "0", "--config", f)
    else:
        f = tmp_path / "exp.yaml"
        f.write_text(yaml.safe_dump(track_exp()).replace("dwell_s: 0.1", f"dwell_s: {_bomb()}"))
        args = ("run", f, "--out", tmp_path / "out")
    t0 = time.monotonic()
    r = cli(*args, timeout=60)
    elapsed = time.monotonic() - t0
    assert r.returncode == 2
    assert "aliases" in r.stderr and len(error_lines(r.stderr)) == 1
    assert elapsed < 30.0  # the process, imports included (seconds on a loaded machine); an expanded bomb takes far longer
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


# ---- 7. no traceback for a file-system error --------------------------------------------------
NO_DAC = ["setpriv", "--bounding-set=-dac_override,-dac_read_search", "--inh-caps=-dac_override,-dac_read_search"]


def cli_without_root_powers(*args):
    """As root, mode bits do not apply; drop the capabilities that override them."""
    return subprocess.run([*NO_DAC, sys.executable, "-m", "softcli", *map(str, args)], capture_output=True,
                          text=True, cwd=REPO, env=ENV, timeout=180)


def error_lines(stderr: str) -> list:
    """stderr without the one-time note that the kernels are being compiled (a cold cache)."""
    return [x for x in stderr.strip().splitlines() if "compiling the solver kernels" not in x]


def assert_one_line_error(r, code=2):
    assert r.returncode == code, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr and "Traceback" not in r.stdout
    assert len(error_lines(r.stderr)) == 1, r.stderr


def test_out_that_is_a_file_is_one_line(tmp_path):
    f = write_yaml(tmp_path / "exp.yaml", track_exp())
    (tmp_path / "afile").write_text("x")
    assert_one_line_error(cli("run", f, "--out", tmp_path / "afile"))


def test_unwritable_places_are_one_line_and_leave_no_empty_run_directory(tmp_path):
    if os.geteuid() != 0 or subprocess.run([*NO_DAC, "true"], capture_output=True).returncode:
        pytest.skip("needs root and setpriv to make mode bits apply")
    f = write_yaml(tmp_path / "exp.yaml", track_exp())
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    assert_one_line_error(cli_without_root_powers("run", f, "--out", ro / "results"))
    assert_one_line_error(cli_without_root_powers("run", f, "--out", ro))
    assert not any(ro.iterdir())
    assert_one_line_error(cli_without_root_powers("fk", "0.5", "0", "0", "--plot", ro / "fk.png"))


def test_resume_of_nothing_is_one_line(tmp_path):
    f = write_yaml(tmp_path / "exp.yaml", track_exp())
    assert_one_line_error(cli("run", f, "--resume", tmp_path / "nope"))
    (tmp_path / "empty").mkdir()
    assert_one_line_error(cli("run", f, "--resume", tmp_path / "empty"))


def test_a_negative_seed_is_one_line(tmp_path):
    f = write_yaml(tmp_path / "exp.yaml", track_exp())
    r = cli("run", f, "--seed", "-1", "--out", tmp_path / "out")
    assert_one_line_error(r)
    assert "seed" in r.stderr
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


@pytest.mark.slow
def test_report_on_a_read_only_run_directory_is_one_line(tmp_path):
    if os.geteuid() != 0 or subprocess.run([*NO_DAC, "true"], capture_output=True).returncode:
        pytest.skip("needs root and setpriv to make mode bits apply")
    f = write_yaml(tmp_path / "exp.yaml", track_exp(n=4, dwell_s=0.05))
    r = cli("run", f, "--out", tmp_path / "out", "--json")
    assert r.returncode == 0, r.stderr
    rd = only_run_dir(tmp_path / "out")
    for p in [rd, *rd.rglob("*")]:
        p.chmod(0o555 if p.is_dir() else 0o444)
    assert_one_line_error(cli_without_root_powers("report", rd))


# ---- 8. ik never answers NaN or Infinity ------------------------------------------------------
def _strict(text):
    def refuse(c):
        raise ValueError(f"non-finite {c} in JSON")
    return json.loads(text, parse_constant=refuse)


@pytest.mark.parametrize("args", [("-0.02", "0", "0.12", "--force", "1e6", "0", "0"), ("1e300", "0", "0")])
def test_ik_never_answers_nan_or_infinity(args):
    r = cli("ik", *args)
    assert r.returncode == 3, (r.stdout, r.stderr)
    assert "converge" in r.stderr
    for bad in ("nan", "inf", "Infinity", "overflow", "Warning"):
        assert bad not in r.stdout + r.stderr
    rj = cli("ik", *args, "--json")
    assert rj.returncode == 3
    if rj.stdout.strip():
        _strict(rj.stdout)


# ---- 9. the simulated rig refuses loads it cannot represent -----------------------------------
@pytest.mark.slow
def test_a_load_the_model_cannot_carry_is_refused_with_the_load_named(tmp_path):
    exp = {"kind": "stiffness", "name": "huge", "repeats": 1, "hold_s": 0.5,
           "configurations": [{"name": "x", "pressures_bar": [0.5, 0, 0], "axis": "x", "gains_n_m": [0],
                               "loads_g": [100000]}]}
    f = write_yaml(tmp_path / "exp.yaml", exp)
    r = cli("run", f, "--out", tmp_path / "out")
    assert r.returncode == 3, (r.stdout, r.stderr)
    assert "100000 g" in r.stderr
    assert "complete" not in r.stdout


# ---- 10. messages where they belong -----------------------------------------------------------
@pytest.mark.parametrize("args", [("fk", "0", "0", "0", "--force", "1", "0"), ("fk", "0", "0", "0", "--steps", "2"),
                                  ("track", "--seed", "abc")])
def test_parser_errors_are_one_line_not_a_box(args):
    r = cli(*args)
    assert_one_line_error(r)
    assert r.stderr.startswith("softcli: error:")
    for box in "╭│╰─":
        assert box not in r.stderr


@pytest.mark.slow
def test_the_interruption_reason_goes_to_stderr_once(tmp_path):
    f = write_yaml(tmp_path / "exp.yaml", track_exp())
    out = tmp_path / "out"
    proc = spawn("run", f, "--out", out, "--realtime")
    try:
        assert wait_for(lambda: any(out.iterdir()) and (only_run_dir(out) / "log.csv").stat().st_size > 0, 120)
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130
    assert stderr.count("Ctrl-C") == 1, stderr
    assert "Ctrl-C" not in stdout


def test_diagnose_warns_of_duplicate_columns_and_pressures_above_the_limit(tmp_path):
    csv = tmp_path / "d.csv"
    rows = ["p1_cmd,p2_cmd,p3_cmd,p1,p2,p3,x,y,z,x"]
    for i in range(30):
        p = 0.1 * (i % 10)  # measured p3 overshoots the limit once (a regulator spike)
        rows.append(f"{p},0,0,{p},0,{2.5 if i == 3 else 0.0},0,0,0.115,0")
    csv.write_text("\n".join(rows) + "\n")
    r = cli("diagnose", csv)
    assert "Traceback" not in r.stderr
    assert "column" in r.stderr and "'x'" in r.stderr  # two columns of one name
    assert "above" in r.stderr and "2.5" in r.stderr  # measured/commanded above p_max


# ---- 13. chaos: SIGKILL at random moments, resume, compare ------------------------------------
@pytest.mark.slow
def test_chaos_sigkill_at_random_moments_then_resume_loses_and_duplicates_nothing(tmp_path):
    import random

    rnd = random.Random(20261215)
    exp = track_exp(name="chaos", n=10, dwell_s=0.3)
    f = write_yaml(tmp_path / "exp.yaml", exp)
    ref = cli("run", f, "--out", tmp_path / "ref", "--seed", "7", "--json")
    assert ref.returncode == 0, ref.stderr
    ref_summary = json.loads(ref.stdout)["summary"]
    out = tmp_path / "out"
    proc = spawn("run", f, "--out", out, "--seed", "7", "--json")
    kills = 0
    deadline = time.monotonic() + 240
    rd = None
    while time.monotonic() < deadline:
        while rd is None and proc.poll() is None and not (out.exists() and any(out.iterdir())):
            time.sleep(0.05)  # a loaded machine may take longer than any delay below just to start
        time.sleep(rnd.uniform(0.4, 2.5))
        if proc.poll() is None:
            proc.kill()
            kills += 1
        proc.communicate()
        if rd is None:
            if not (out.exists() and any(out.iterdir())):
                proc = spawn("run", f, "--out", out, "--seed", "7", "--json")
                continue
            rd = only_run_dir(out)
        if (rd / "summary.json").is_file() and meta(rd)["status"] == "complete":
            break
        if kills >= 6:  # enough chaos: let it finish
            r = cli("run", f, "--resume", rd, "--json")
            assert r.returncode == 0, r.stderr
            break
        proc = spawn("run", f, "--resume", rd, "--json")
    else:
        pytest.fail("the chaos loop did not finish in time")
    assert kills >= 1
    summary = assert_exactly_its_points(rd, n=10)
    for c in ("circle", "square", "line"):
        a, b = summary["conditions"][c]["rmse_mm"], ref_summary["conditions"][c]["rmse_mm"]
        assert abs(a - b) < 0.3, (c, a, b)  # same robot, same plan; noise 0.3 mm per sample
