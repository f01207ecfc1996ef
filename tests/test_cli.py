"""End-to-end tests of the softcli command line (docs/interfaces.md): commands, JSON shapes, exit codes.

The CLI is run as a user runs it, `python -m softcli ...` in a subprocess (real exit codes, real
stdout/stderr, no traceback), plus typer's CliRunner in-process for the cheap bad-input cases.
Each subprocess costs about a second (numba kernels load from the on-disk cache), so the
subprocess results are cached per module and shared between tests.
"""
from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

REPO = Path(__file__).resolve().parents[1]

# docs/model.md reference table, row (0.5, 0, 0): tip in mm, bending angle in degrees
REF_TIP_MM = (-45.534, 0.0, 108.259)
REF_ANGLE_DEG = 48.2

_CACHE: dict[tuple, subprocess.CompletedProcess] = {}


def softcli(*args: str, cached: bool = True) -> subprocess.CompletedProcess:
    """`python -m softcli ARGS` from the repo root; identical calls are run once per module."""
    key = tuple(args)
    if not cached or key not in _CACHE:
        _CACHE[key] = subprocess.run([sys.executable, "-m", "softcli", *args], capture_output=True,
                                     text=True, cwd=REPO, timeout=120)
    return _CACHE[key]


def one_json(stdout: str) -> dict:
    """stdout holds exactly one JSON object (and nothing else but a trailing newline)."""
    text = stdout.strip()
    assert text, "nothing on stdout"
    assert len(text.splitlines()) == 1, f"more than one line on stdout: {stdout!r}"
    obj = json.loads(text)
    assert isinstance(obj, dict)
    return obj


def one_error_line(stderr: str) -> str:
    """stderr is one line `softcli: error: ...`, no traceback."""
    assert "Traceback" not in stderr, stderr
    lines = [ln for ln in stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one stderr line, got {stderr!r}"
    assert lines[0].startswith("softcli: error:"), lines[0]
    return lines[0]


def finite_matrix(value, shape) -> np.ndarray:
    a = np.asarray(value, dtype=float)
    assert a.shape == shape, (a.shape, shape)
    assert np.all(np.isfinite(a))
    return a


# ----------------------------------------------------------------------------- fk
def test_fk_json_matches_model_md_reference():
    r = softcli("fk", "0.5", "0", "0", "--json")
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    out = one_json(r.stdout)
    for key in ("tip", "rotation", "bending_angle_deg", "compliance", "converged"):
        assert key in out, f"missing key {key!r} in {sorted(out)}"
    assert out["converged"] is True

    tip_mm = finite_matrix(out["tip"], (3,)) * 1e3
    assert np.allclose(tip_mm, REF_TIP_MM, atol=0.01, rtol=0), tip_mm
    assert abs(out["bending_angle_deg"] - REF_ANGLE_DEG) <= 0.05, out["bending_angle_deg"]

    R = finite_matrix(out["rotation"], (3, 3))
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-6, rtol=0)
    assert abs(np.linalg.det(R) - 1.0) < 1e-6
    # the bending angle is the angle between the tip tangent R e3 and the base z axis
    assert math.isclose(math.degrees(math.acos(np.clip(R[2, 2], -1, 1))), out["bending_angle_deg"],
                        abs_tol=1e-6)

    C = finite_matrix(out["compliance"], (6, 6))
    Cff = C[:3, :3]
    assert np.max(np.abs(Cff - Cff.T)) <= 1e-6 * np.max(np.abs(Cff)), Cff
    assert np.all(np.linalg.eigvalsh(0.5 * (Cff + Cff.T)) > 0), "translational block not positive definite"


def test_fk_force_with_negative_component_moves_tip_towards_minus_y():
    base = softcli("fk", "0.5", "0", "0", "--json")
    loaded = softcli("fk", "0.5", "0", "0", "--force", "0", "-0.01", "0", "--json")
    assert base.returncode == 0, base.stderr
    assert loaded.returncode == 0, loaded.stderr
    assert "Traceback" not in loaded.stderr
    t0 = np.asarray(one_json(base.stdout)["tip"])
    out = one_json(loaded.stdout)
    assert out["converged"] is True
    t1 = np.asarray(out["tip"])
    dy = t1[1] - t0[1]
    # about 4 N/m lateral stiffness (docs/model.md): 0.01 N moves the tip by roughly 2.5 mm
    assert dy < -1e-4, f"tip y moved by {dy * 1e3:.4f} mm under F_y = -0.01 N"
    assert abs(t1[0] - t0[0]) < abs(dy) and abs(t1[2] - t0[2]) < abs(dy)


# ----------------------------------------------------------------------------- ik
def test_ik_negative_first_coordinate_round_trips_through_fk():
    target = np.array([-0.02, 0.0, 0.12])
    r = softcli("ik", "-0.02", "0", "0.12", "--json")
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    out = one_json(r.stdout)
    for key in ("pressures_bar", "tip", "error_m", "converged"):
        assert key in out, f"missing key {key!r} in {sorted(out)}"
    assert out["converged"] is True
    p = finite_matrix(out["pressures_bar"], (3,))
    assert np.all(p >= 0) and np.all(p <= 2.0), p
    assert out["error_m"] <= 1e-6
    assert np.linalg.norm(np.asarray(out["tip"]) - target) <= 1e-6

    fk = softcli("fk", *(repr(float(x)) for x in p), "--json")
    assert fk.returncode == 0, fk.stderr
    tip = np.asarray(one_json(fk.stdout)["tip"])
    assert np.linalg.norm(tip - target) <= 1e-6, f"fk of ik's pressures is {tip}, target {target}"


def test_ik_unreachable_exits_3_with_one_clear_line():
    r = softcli("ik", "0.2", "0", "0.05")
    assert r.returncode == 3, (r.returncode, r.stdout, r.stderr)
    line = one_error_line(r.stderr)
    assert "not reachable" in line, line
    # the distance to the nearest admissible tip, in mm
    m = re.search(r"(\d+(?:\.\d+)?) mm away", line)
    assert m, line
    assert float(m.group(1)) > 10.0, line


def test_ik_unreachable_json_still_prints_the_result():
    r = softcli("ik", "0.2", "0", "0.05", "--json")
    assert r.returncode == 3, (r.returncode, r.stdout, r.stderr)
    out = one_json(r.stdout)
    assert out["converged"] is False
    assert out["error_m"] > 0.01
    p = finite_matrix(out["pressures_bar"], (3,))
    assert np.all(p >= 0) and np.all(p <= 2.0 + 1e-12), p
    line = one_error_line(r.stderr)
    assert "not reachable" in line
    # the distance in the message is the JSON's error
    assert f"{out['error_m'] * 1e3:.3f} mm" in line, line


# ----------------------------------------------------------------------------- bad input
BAD_INPUT = [
    # (args, substrings the single stderr line must contain)
    (["fk", "0.5", "0", "3"], ["p3", "3", "2 bar"]),
    (["fk", "-0.1", "0", "0"], ["p1", "-0.1"]),
    (["fk", "a", "0", "0"], ["'a'", "not a number"]),
    (["ik", "0", "0"], ["target", "3", "got 2"]),
    (["fk", "0.5", "0", "0", "--config", "/nonexistent.yaml"], ["/nonexistent.yaml", "not found"]),
]


@pytest.mark.parametrize("args,needles", BAD_INPUT, ids=[" ".join(a) for a, _ in BAD_INPUT])
def test_bad_input_in_process(args, needles):
    from softcli.cli import app

    res = CliRunner().invoke(app, args)
    assert res.exit_code == 2, (res.exit_code, res.stdout, res.stderr, res.exception)
    assert isinstance(res.exception, SystemExit), res.exception  # a handled error, not a crash
    assert res.stdout == ""
    line = one_error_line(res.stderr)
    for needle in needles:
        assert needle in line, (needle, line)


def _bad_config(tmp_path: Path) -> Path:
    path = tmp_path / "bad-robot.yaml"
    path.write_text("robot:\n  length_m: -0.1\n", encoding="utf-8")
    return path


def test_bad_config_value_in_process(tmp_path):
    from softcli.cli import app

    res = CliRunner().invoke(app, ["fk", "0.5", "0", "0", "--config", str(_bad_config(tmp_path))])
    assert res.exit_code == 2, (res.exit_code, res.stdout, res.stderr, res.exception)
    line = one_error_line(res.stderr)
    assert "robot.length_m" in line and "-0.1" in line, line


def test_bad_input_as_a_user_types_it(tmp_path):
    """The same errors through a real process: exit code 2, one line, no traceback."""
    r = softcli("fk", "-0.1", "0", "0")
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert r.stdout == ""
    line = one_error_line(r.stderr)
    assert "-0.1" in line and "p1" in line, line

    cfg = _bad_config(tmp_path)
    r = softcli("ik", "0", "0", "0.11", "--config", str(cfg), cached=False)
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert r.stdout == ""
    line = one_error_line(r.stderr)
    assert "robot.length_m" in line and "-0.1" in line and str(cfg) in line, line


# ----------------------------------------------------------------------------- help, start-up
def test_help_lists_commands():
    r = softcli("--help")
    assert r.returncode == 0, r.stderr
    for cmd in ("fk", "ik", "bench"):
        assert any(cmd in line.split() for line in r.stdout.splitlines()), \
            f"{cmd!r} not listed in:\n{r.stdout}"


def test_importing_cli_does_not_import_numba():
    code = ("import sys, softcli.cli; "
            "heavy = [m for m in ('numba', 'scipy', 'matplotlib') if m in sys.modules]; "
            "print(','.join(heavy))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, timeout=60)
    assert r.returncode == 0, r.stderr
    heavy = [m for m in r.stdout.strip().split(",") if m]
    assert "numba" not in heavy, f"importing softcli.cli imported {heavy}"


# ----------------------------------------------------------------------------- plot
def test_fk_plot_writes_a_png(tmp_path):
    png = tmp_path / "fk.png"
    r = softcli("fk", "0.5", "0", "0", "--plot", str(png), cached=False)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    assert png.is_file(), f"no figure at {png}; stdout {r.stdout!r}"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.image as mpimg

    img = mpimg.imread(png)
    assert img.ndim == 3 and img.shape[2] in (3, 4), img.shape
    h, w = img.shape[:2]
    assert w > 500 and h > 100, img.shape


# ----------------------------------------------------------------------------- bench
BENCH_KEYS = ("fk_us", "fk_cold_us", "compliance_us", "ik_us", "control_step_us", "baseline_fk_us",
              "baseline_ik_us", "batch_fk_per_s")


def test_run_bench_quick_has_interfaces_shape():
    from softcli.bench import run_bench

    res = run_bench(None, runs=1, quick=True, progress=False)
    assert isinstance(res, dict)
    json.dumps(res)  # what `softcli bench --json` prints must serialise
    for key in BENCH_KEYS:
        assert key in res, f"missing {key!r} in {sorted(res)}"
        v = res[key]
        assert isinstance(v, (int, float)) and not isinstance(v, bool), (key, v)
        assert math.isfinite(v) and v > 0, (key, v)
    assert isinstance(res.get("machine"), str) and res["machine"].strip(), res.get("machine")
    assert res["baseline_fk_us"] > res["fk_us"], (res["baseline_fk_us"], res["fk_us"])
    # the start-up profile read from -X importtime: the CLI module is a top-level import, numba's
    # share is part of the whole, and the process was not killed by a parse error
    imp = res["fk_cli_imports"]
    names = [k for k, _ in imp["top"]]
    assert "softcli.cli" in names and "softcli.core.kernels" in names, names
    assert 0 < imp["numba_s"] < imp["total_s"] < res["fk_cli_s"] * 3, imp
