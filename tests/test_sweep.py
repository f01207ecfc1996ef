"""softcli sweep (issue 13): the same rows in-process, on a LocalCluster and on a real dask
scheduler with two workers; resume after SIGKILL; failed tasks recorded; bad files in one line.

Clusters listen on 127.0.0.1 only, on free ports, and every process a test starts is stopped by
that test (in `finally`).
"""
import math
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

from softcli.errors import InfeasibleError, InputError
from softcli.model import RobotModel
from softcli.sweep import load_sweep, main, read_results, run_sweep
from softcli.sweep.kinds import atlas, diagnose_study

ROOT = Path(__file__).resolve().parents[1]

SMALL_ATLAS = """
task: atlas
name: {name}
pressures:
  p1_bar: {{grid: [0, 1.2, {n}]}}
  p2_bar: {{list: [0, 0.6]}}
  p3_bar: {{list: [0]}}
axes:
  chambers.distance_m: {{list: [0.0078, 0.0088]}}
  load.fx_n: {{list: [0.0, 0.01]}}
chunk_size: {chunk}
figures: false
"""


def write(tmp_path: Path, text: str, name="sweep.yaml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for_port(port: int, timeout: float = 90.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            return
        except OSError:
            time.sleep(0.1)
    raise AssertionError(f"nothing listens on 127.0.0.1:{port} after {timeout:g} s")


def stop_group(proc: subprocess.Popen, sig=signal.SIGTERM, timeout=20):
    """Stop a process started with start_new_session=True, and what it started."""
    if proc.poll() is None:
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small atlas run in-process (no Dask): the rows every other way must reproduce."""
    d = tmp_path_factory.mktemp("ref")
    f = write(d, SMALL_ATLAS.format(name="small", n=7, chunk=5))
    root = run_sweep(f, scheduler="none", out=str(d / "out"), progress=False)
    return f, read_results(root)


# ------------------------------------------------------------------------------ what rows hold
def test_atlas_rows_match_a_direct_solve_and_the_threefold_symmetry(reference):
    _, df = reference
    assert len(df) == 7 * 2 * 2 * 2 and not df.duplicated(["chambers.distance_m", "load.fx_n", "pose"]).any()
    assert df["converged"].all()
    cfg_d = 0.0078
    row = df[(df["chambers.distance_m"] == cfg_d) & (df["load.fx_n"] == 0.01) & (df["pose"] == 9)].iloc[0]
    from softcli.config import default_robot_dict, robot_config_from_dict

    d = default_robot_dict()
    d["chambers"]["distance_m"] = cfg_d
    m = RobotModel(robot_config_from_dict(d))
    r = m.forward([row["p1_bar"], row["p2_bar"], row["p3_bar"]], [0.01, 0, 0], warm=False, compliance=True)
    assert np.allclose([row["x"], row["y"], row["z"]], r.tip, atol=1e-9)
    w = row[["c1_m_per_n", "c2_m_per_n", "c3_m_per_n"]].to_numpy(float)
    V = np.array([[row[f"e{k}{a}"] for a in "xyz"] for k in (1, 2, 3)]).T
    assert np.all(np.diff(w) <= 0)
    assert np.allclose((V * w) @ V.T, 0.5 * (r.compliance[:3, :3] + r.compliance[:3, :3].T), rtol=1e-7, atol=1e-12)
    # group 2 sits 120 degrees from group 1: p = (0, a, 0) is p = (a, 0, 0) turned by 120 degrees
    m.reset()
    a = m.forward([0.6, 0, 0], compliance=True)
    b = df[(df["chambers.distance_m"] == cfg_d) & (df["load.fx_n"] == 0.0) & (df["p1_bar"] == 0.0)
           & (df["p2_bar"] == 0.6)].iloc[0]
    c, s = math.cos(math.radians(120)), math.sin(math.radians(120))
    turned = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ a.tip
    assert np.allclose([b["x"], b["y"], b["z"]], turned, atol=1e-8)
    ea = np.sort(np.linalg.eigvalsh(0.5 * (a.compliance[:3, :3] + a.compliance[:3, :3].T)))[::-1]
    assert np.allclose(b[["c1_m_per_n", "c2_m_per_n", "c3_m_per_n"]].to_numpy(float), ea, rtol=1e-6)


# ---------------------------------------------------------------------- three ways, same rows
def test_local_cluster_gives_the_rows_of_the_in_process_run(reference, tmp_path):
    f, ref = reference
    root = run_sweep(f, scheduler=None, workers=2, out=str(tmp_path), progress=False)
    meta = yaml.safe_load((root / "sweep.yaml").read_text())
    assert meta["status"] == "complete" and meta["scheduler"]["kind"] == "LocalCluster"
    assert meta["scheduler"]["workers"] == 2 and len(meta["workers"]) == 2
    pd.testing.assert_frame_equal(read_results(root), ref)


def test_dask_scheduler_and_two_dask_workers_give_the_same_rows(reference, tmp_path):
    f, ref = reference
    dask = Path(sys.executable).parent / "dask"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    port = free_port()
    addr = f"tcp://127.0.0.1:{port}"
    procs = []
    try:
        procs.append(subprocess.Popen([str(dask), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                       "--no-dashboard"], env=env, cwd=tmp_path, start_new_session=True,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        wait_for_port(port)  # a loaded machine starts a scheduler in more than the sweep's 5 s connect check
        for i in range(2):
            procs.append(subprocess.Popen(
                [str(dask), "worker", addr, "--nworkers", "1", "--nthreads", "1", "--host", "127.0.0.1",
                 "--no-dashboard", "--name", f"w{i}"], env=env, cwd=tmp_path, start_new_session=True,
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        root = run_sweep(f, scheduler=addr, workers=2, out=str(tmp_path / "out"), progress=False)
        meta = yaml.safe_load((root / "sweep.yaml").read_text())
        assert meta["scheduler"] == {"kind": "scheduler", "address": addr, "worker_threads": 2, "workers": 2}
        assert {w["address"].split(":")[1] for w in meta["workers"]} == {"//127.0.0.1"}
        pd.testing.assert_frame_equal(read_results(root), ref)
    finally:
        for p in reversed(procs):
            stop_group(p)


# ----------------------------------------------------------------------------------- resuming
def test_resume_after_sigkill_neither_duplicates_nor_loses_rows(tmp_path):
    f = write(tmp_path, SMALL_ATLAS.format(name="killed", n=400, chunk=40))
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, "-m", "softcli.sweep", str(f), "--scheduler", "none", "--out", str(out),
                             "--no-progress"], env=env, cwd=tmp_path, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    rows = out / "killed" / "rows"
    total = 2 * 2 * 800 // 40
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and proc.poll() is None:
            if rows.is_dir() and len(list(rows.glob("*.parquet"))) >= 3:
                break
            time.sleep(0.01)
        assert proc.poll() is None, f"the sweep ended before it could be killed: {proc.stderr.read()}"
        stop_group(proc, signal.SIGKILL)
    finally:
        stop_group(proc, signal.SIGKILL)
        proc.stderr.close()
    kept = {p.stem for p in rows.glob("*.parquet")}
    assert 3 <= len(kept) < total
    assert yaml.safe_load((out / "killed" / "sweep.yaml").read_text())["status"] == "running"
    root = run_sweep(f, scheduler="none", out=str(out), progress=False)
    meta = yaml.safe_load((root / "sweep.yaml").read_text())
    assert meta["status"] == "complete" and meta["tasks"]["skipped_finished"] == len(kept)
    df = read_results(root)
    assert len(df) == 2 * 2 * 800
    assert not df.duplicated(["chambers.distance_m", "load.fx_n", "pose"]).any()
    assert not list(rows.glob(".*"))  # no temporary part left behind
    fresh = read_results(run_sweep(f, scheduler="none", out=str(tmp_path / "fresh"), progress=False))
    pd.testing.assert_frame_equal(df, fresh)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_and_sigint_stop_cleanly_keeping_finished_tasks(tmp_path, sig):
    f = write(tmp_path, SMALL_ATLAS.format(name="stopped", n=400, chunk=40))
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, "-m", "softcli.sweep", str(f), "--scheduler", "none", "--out", str(out),
                             "--no-progress"], env=env, cwd=tmp_path, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    rows = out / "stopped" / "rows"
    try:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and proc.poll() is None:
            if rows.is_dir() and len(list(rows.glob("*.parquet"))) >= 2:
                break
            time.sleep(0.01)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=30)
    finally:
        stop_group(proc, signal.SIGKILL)
    assert proc.returncode == 130, err
    lines = [x for x in err.strip().splitlines() if "compiling the solver kernels" not in x]  # a cold cache's note
    assert len(lines) == 1 and "interrupted" in err
    meta = yaml.safe_load((out / "stopped" / "sweep.yaml").read_text())
    assert meta["status"] == "interrupted" and meta["end_time"]
    kept = len(list(rows.glob("*.parquet")))
    assert meta["tasks"]["done"] == kept and 2 <= kept < meta["tasks"]["total"]


def test_a_task_that_raises_is_recorded_the_sweep_goes_on_and_a_rerun_retries_it(tmp_path, monkeypatch):
    f = write(tmp_path, SMALL_ATLAS.format(name="flaky", n=7, chunk=5))
    real = atlas.solve_chunk

    def flaky(model, P, F, M):
        if P[0, 0] == 0.0 and P[0, 1] == 0.0 and F[0] == 0.01:
            raise FloatingPointError("the solver met a NaN")
        return real(model, P, F, M)

    monkeypatch.setattr(atlas, "solve_chunk", flaky)
    with pytest.raises(InfeasibleError, match="tasks failed") as ei:
        run_sweep(f, scheduler="none", out=str(tmp_path), progress=False)
    assert "\n" not in str(ei.value)
    meta = yaml.safe_load((tmp_path / "flaky" / "sweep.yaml").read_text())
    assert meta["status"] == "failed" and meta["tasks"]["failed"] == 2
    assert {x["error"] for x in meta["failed"]} == {"FloatingPointError: the solver met a NaN"}
    assert meta["tasks"]["done"] == meta["tasks"]["total"] - 2
    monkeypatch.setattr(atlas, "solve_chunk", real)
    root = run_sweep(f, scheduler="none", out=str(tmp_path), progress=False)
    assert len(read_results(root)) == 7 * 2 * 2 * 2


def test_another_sweep_into_the_same_directory_is_refused(tmp_path, reference):
    f = write(tmp_path, SMALL_ATLAS.format(name="same", n=3, chunk=5))
    run_sweep(f, scheduler="none", out=str(tmp_path / "o"), progress=False)
    g = write(tmp_path, SMALL_ATLAS.format(name="same", n=4, chunk=5), "other.yaml")
    with pytest.raises(InputError, match="holds another sweep"):
        run_sweep(g, scheduler="none", out=str(tmp_path / "o"), progress=False)


# ---------------------------------------------------------------------------------- bad files
BAD = [
    ("task: atlass\n", "task = 'atlass': allowed atlas, experiment, diagnose-study"),
    (SMALL_ATLAS.format(name="b", n=3, chunk=5).replace("chunk_size: 5", "chunk_size: 0"), "chunk_size = 0"),
    (SMALL_ATLAS.format(name="b", n=3, chunk=5).replace("p3_bar: {list: [0]}", "p3_bar: {list: [3]}"),
     "pressures.p3_bar = 3: allowed 0 to 2 bar"),
    (SMALL_ATLAS.format(name="b", n=3, chunk=5).replace("  p3_bar: {list: [0]}\n", ""), "pressures.p3_bar: missing"),
    (SMALL_ATLAS.format(name="b", n=3, chunk=5).replace("chambers.distance_m", "chambers.distnce_m"), "distnce_m"),
    (SMALL_ATLAS.format(name="b", n=3, chunk=5).replace("{grid: [0, 1.2, 3]}", "{grid: [0, 1.2]}"),
     "pressures.p1_bar.grid = [0, 1.2]: must be [start, stop, num]"),
    (SMALL_ATLAS.format(name="b", n=3, chunk=5).replace("load.fx_n", "load.fw_n"), "load.fw_n: unknown load"),
    (SMALL_ATLAS.format(name="b", n=3, chunk=5).replace("chunk_size: 5", "chunk_sise: 5"), "unknown key 'chunk_sise'"),
    ("task: diagnose-study\ndatasets: 3\neffects: {tip_mas: {magnitude: [1, 2]}}\n", "effects.tip_mas: unknown effect"),
    ("task: diagnose-study\ndatasets: 3\neffects: {tip_mass: {magnitude: [2, 1]}}\n", "effects.tip_mass.magnitude"),
    ("task: experiment\nexperiment: nowhere.yaml\n", "experiment = 'nowhere.yaml': file not found"),
]


@pytest.mark.parametrize("text,needle", BAD, ids=[b[1][:30] for b in BAD])
def test_a_bad_sweep_file_fails_in_one_line_naming_the_field(tmp_path, capsys, text, needle):
    f = write(tmp_path, text)
    with pytest.raises(InputError) as ei:
        load_sweep(f)
    msg = str(ei.value)
    assert "\n" not in msg and needle in msg and str(f) in msg, msg
    assert main([str(f), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and needle in err


def test_shipped_sweep_files_validate():
    for name in ("atlas", "experiment", "diagnose-study"):
        plan = load_sweep(ROOT / "experiments" / "sweeps" / f"{name}.yaml")
        assert plan.tasks and plan.kind == name.replace("diagnose-study", "diagnose-study")


# ------------------------------------------------------------------------ the study's tables
def test_confusion_counts_an_effect_named_beside_a_hidden_one_as_confusion_only_when_not_hidden():
    df = pd.DataFrame({
        "hidden": ["tip_mass", "tip_mass", "tip_mass,modulus_offset", "", "modulus_offset"],
        "named": ["tip_mass", "modulus_offset", "modulus_offset,tip_mass", "tip_mass", ""],
    })
    frac, count = diagnose_study.confusion(df, ["modulus_offset", "tip_mass"])
    assert count["tip_mass"] == 3 and count["modulus_offset"] == 2 and count["none"] == 1
    assert frac.loc["tip_mass", "tip_mass"] == pytest.approx(2 / 3)
    assert frac.loc["tip_mass", "modulus_offset"] == pytest.approx(1 / 3)  # dataset 2 only
    assert frac.loc["modulus_offset", "modulus_offset"] == pytest.approx(1 / 2)
    assert frac.loc["modulus_offset", "none"] == pytest.approx(1 / 2)
    assert frac.loc["none", "tip_mass"] == 1.0


def test_detection_threshold_of_a_sharp_step_lies_at_the_step():
    m = np.geomspace(0.1, 10, 60)
    df = pd.DataFrame({"noise_mm": 0.3, "hidden_tip_mass": m, "named_tip_mass": m > 1.0,
                       "error_tip_mass": np.nan})
    thr = diagnose_study.thresholds(df, ["tip_mass"])["tip_mass"]["0.3"]["threshold"]
    assert 0.85 < thr < 1.15


def test_detection_threshold_of_a_noisy_logistic_comes_back():
    rng = np.random.default_rng(3)
    m = np.exp(rng.uniform(np.log(0.05), np.log(20), 400))
    p = 1 / (1 + np.exp(-3.0 * (np.log(m) - np.log(0.5))))  # 50 % at 0.5
    df = pd.DataFrame({"noise_mm": 0.3, "hidden_tip_mass": m, "named_tip_mass": rng.random(400) < p,
                       "error_tip_mass": np.nan})
    thr = diagnose_study.thresholds(df, ["tip_mass"])["tip_mass"]["0.3"]["threshold"]
    assert 0.4 < thr < 0.62


# ------------------------------------------------------------- issue 21: parts, schedulers, lost clusters
def test_a_corrupt_or_empty_part_is_redone_with_a_note_naming_it(reference, tmp_path, capsys):
    """Parts are verified when a rerun skips them (size, sha256 and row count recorded when written):
    a 0-byte part and one with bytes overwritten are set aside, named, and their tasks run again."""
    f, ref = reference
    root = run_sweep(f, scheduler="none", out=str(tmp_path), progress=False)
    parts = sorted((root / "rows").glob("*.parquet"))
    assert len(parts) >= 3 and all(p.with_name(p.name + ".json").is_file() for p in parts)
    empty, flipped = parts[0], parts[-1]
    empty.write_bytes(b"")
    data = bytearray(flipped.read_bytes())
    data[len(data) // 2] ^= 0xFF  # same size, one byte changed: only the checksum can tell
    flipped.write_bytes(bytes(data))
    capsys.readouterr()
    assert main([str(f), "--scheduler", "none", "--out", str(tmp_path), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert str(empty) in err and "0 bytes" in err, err
    assert str(flipped) in err and "checksum" in err, err
    assert "Traceback" not in err
    pd.testing.assert_frame_equal(read_results(root), ref)
    meta = yaml.safe_load((root / "sweep.yaml").read_text())
    assert meta["status"] == "complete" and meta["tasks"]["skipped_finished"] == len(parts) - 2
    assert len(list((root / "bad-parts").glob("*.parquet.*"))) >= 2  # kept, never read


@pytest.mark.parametrize("addr", ["tcp//127.0.0.1:8786", "127.0.0.1", "tcp://127.0.0.1:99999", "tcp://a b:1"])
def test_a_malformed_scheduler_address_is_one_line_exit_2(tmp_path, capsys, addr):
    f = write(tmp_path, SMALL_ATLAS.format(name="addr", n=3, chunk=5))
    assert main([str(f), "--scheduler", addr, "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and repr(addr) in err[0] and "tcp://HOST:PORT" in err[0], err
    assert not (tmp_path / "o").exists()


def test_an_unreachable_scheduler_is_a_fast_exit_4_and_no_running_sweep(tmp_path, capsys):
    f = write(tmp_path, SMALL_ATLAS.format(name="gone", n=3, chunk=5))
    addr = f"tcp://127.0.0.1:{free_port()}"  # nothing listens there
    t0 = time.monotonic()
    assert main([str(f), "--scheduler", addr, "--out", str(tmp_path / "o"), "--no-progress"]) == 4
    assert time.monotonic() - t0 < 10  # the connect check's own limit is 5 s; refused is immediate
    err = capsys.readouterr().err
    assert addr in err and "--scheduler none" in err, err
    meta = tmp_path / "o" / "gone" / "sweep.yaml"
    assert not meta.exists() or yaml.safe_load(meta.read_text())["status"] != "running"


def test_every_worker_lost_is_reported_within_30_s(tmp_path):
    """A LocalCluster on 127.0.0.1 (its scheduler) with one worker process of its own, SIGKILLed while
    the sweep runs: the sweep stops with exit-4 ClusterLost instead of waiting, sweep.yaml says why."""
    import threading

    from distributed import LocalCluster

    from softcli.sweep import engine

    f = write(tmp_path, SMALL_ATLAS.format(name="lost", n=400, chunk=20))
    dask = Path(sys.executable).parent / "dask"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    cluster = LocalCluster(n_workers=0, processes=True, host="127.0.0.1", scheduler_port=0, dashboard_address=None)
    worker = None
    killed = {}
    try:
        worker = subprocess.Popen([str(dask), "worker", cluster.scheduler_address, "--no-nanny", "--nthreads", "1",
                                   "--host", "127.0.0.1", "--no-dashboard"], env=env, cwd=tmp_path,
                                  start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        from distributed import Client

        with Client(cluster.scheduler_address, timeout="30s") as c:  # a loaded machine starts a worker slowly
            c.wait_for_workers(1, timeout=150)
        rows = tmp_path / "o" / "lost" / "rows"

        def kill_when_working():
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline and not (rows.is_dir() and any(rows.glob("*.parquet"))):
                time.sleep(0.05)
            killed["t"] = time.monotonic()
            stop_group(worker, signal.SIGKILL)

        threading.Thread(target=kill_when_working, daemon=True).start()
        with pytest.raises(engine.ClusterLost, match="every worker .* was lost") as e:
            run_sweep(f, scheduler=cluster.scheduler_address, out=str(tmp_path / "o"), progress=False)
        waited = time.monotonic() - killed["t"]
        assert e.value.exit_code == 4
        assert waited < 30, f"reported {waited:.0f} s after the last worker died"
        meta = yaml.safe_load((tmp_path / "o" / "lost" / "sweep.yaml").read_text())
        assert meta["status"] == "interrupted" and "was lost" in meta["reason"]
    finally:
        if worker is not None:
            stop_group(worker, signal.SIGKILL)
        cluster.close()
