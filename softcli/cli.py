"""softcli's commands: parse, load config, call the library, print. No physics here.

Start-up must stay fast (`softcli --help` well under a second): numba, scipy and matplotlib are
imported inside the commands that need them, never at module level.
"""
from __future__ import annotations

import functools
import json
import sys
from pathlib import Path
from typing import List, Optional, Tuple

import typer

__all__ = ["app", "main", "user_errors"]

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="softcli: experiment runner for pneumatic soft continuum robots "
         "(Cosserat statics, compliance, inverse solver, benchmarks).",
)

# Negative numbers must work as a person types them (`softcli ik -0.02 0 0.11`): let tokens
# such as "-0.02" through as arguments instead of rejecting them as unknown options.
NUMERIC_ARGS = {"ignore_unknown_options": True}

ConfigOpt = typer.Option(None, "--config", help="Robot config YAML (default configs/robot.yaml).")
JsonOpt = typer.Option(False, "--json", help="Machine-readable result on stdout, nothing else.")


def _fail(msg: str, code: int) -> None:
    typer.echo(f"softcli: error: {msg}", err=True)
    raise typer.Exit(code)


def user_errors(fn):
    """Turn softcli's and the config's errors into one line on stderr and INTERFACES.md's exit codes."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from .config import ConfigError
        from .errors import SoftcliError

        try:
            return fn(*args, **kwargs)
        except ConfigError as e:
            _fail(str(e), 2)
        except SoftcliError as e:
            _fail(str(e), e.exit_code)
        except KeyboardInterrupt:
            _fail("interrupted", 130)
        except OSError as e:  # a file or directory the user named: unwritable, missing, a file, full
            import errno

            where = e.filename if e.filename is not None else "file system"
            _fail(f"{where}: {e.strerror or e}", 4 if e.errno in (errno.ENOSPC, errno.EDQUOT) else 2)

    return wrapper


def main() -> None:
    """The `softcli` entry point: the app, with the parser's usage errors as one line like every
    other error (`softcli: error: ...`, exit 2) instead of a box."""
    # the parser's exception classes, whether typer vendors click (>= 0.16) or imports it
    click_classes = {c.__name__: c for c in typer.BadParameter.__mro__}
    usage_error, click_exception = click_classes["UsageError"], click_classes["ClickException"]
    try:
        code = app(prog_name="softcli", standalone_mode=False)
    except usage_error as e:
        msg = " ".join(e.format_message().split())
        cmd = f" (see `{e.ctx.command_path} --help`)" if getattr(e, "ctx", None) is not None else ""
        typer.echo(f"softcli: error: {msg}{cmd}", err=True)
        sys.exit(2)
    except typer.Abort:
        typer.echo("softcli: error: interrupted", err=True)
        sys.exit(130)
    except click_exception as e:
        typer.echo(f"softcli: error: {' '.join(e.format_message().split())}", err=True)
        sys.exit(e.exit_code)
    sys.exit(code if isinstance(code, int) else 0)


def _check_writable(directory: Path, what: str) -> None:
    """Refuse at once, in one line, a directory that cannot take a file (before any work)."""
    import tempfile

    from .errors import InputError

    try:
        with tempfile.NamedTemporaryFile(dir=directory, prefix=".softcli-probe-"):
            pass
    except OSError as e:
        raise InputError(f"{directory}: {what} is not writable ({e.strerror or e})") from None


def _numbers(values: List[str], what: str, count: Optional[int] = None) -> List[float]:
    out = []
    for v in values:
        try:
            out.append(float(v))
        except ValueError:
            from .errors import InputError

            raise InputError(f"{what} = {v!r}: not a number (unknown option?)") from None
    if count is not None and len(out) != count:
        from .errors import InputError

        raise InputError(f"{what}: give {count} numbers, got {len(out)} ({' '.join(values)})")
    return out


def _model(config: Optional[Path], steps: Optional[int] = None):
    from .model import RobotModel

    return RobotModel.from_file(config, steps=steps)


def _emit_json(obj) -> None:
    """Strict JSON on stdout: a non-finite number is null, never NaN or Infinity."""
    from .serialize import plain

    sys.stdout.write(json.dumps(plain(obj), allow_nan=False) + "\n")


@app.command(context_settings=NUMERIC_ARGS)
@user_errors
def fk(
    pressures: List[str] = typer.Argument(..., help="Group pressures P1 P2 P3 [bar] (one per group)."),
    force: Optional[Tuple[float, float, float]] = typer.Option(None, "--force", help="Tip force FX FY FZ [N], base frame."),
    moment: Optional[Tuple[float, float, float]] = typer.Option(None, "--moment", help="Tip moment MX MY MZ [N m]."),
    config: Optional[Path] = ConfigOpt,
    steps: Optional[int] = typer.Option(None, "--steps", min=4, help="RK4 steps (default from the config)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Write a centreline figure (PNG) here."),
    as_json: bool = JsonOpt,
):
    """Forward statics: tip pose, bending angle and exact tip compliance for given pressures."""
    p = _numbers(pressures, "pressures")
    model = _model(config, steps)
    r = model.forward(p, force, moment, compliance=True, centreline=plot is not None)
    if not r.converged:
        from .errors import InfeasibleError

        raise InfeasibleError(f"forward solve did not converge at p = {p} bar "
                              f"(residual {r.residual:.3g}); try more --steps or a smaller load")
    if plot is not None:
        from .plots import centreline_figure

        centreline_figure(model, [r], plot, title="Forward statics at p = (" + ", ".join(f"{x:g}" for x in p) + ") bar")
    if as_json:
        _emit_json(r.to_json())
        return
    C = r.compliance
    lengths, _ = model.ellipsoid(C)
    typer.echo(f"pressures      {', '.join(f'{x:g}' for x in p)} bar")
    typer.echo(f"tip            x {r.tip[0] * 1e3:9.3f}  y {r.tip[1] * 1e3:9.3f}  z {r.tip[2] * 1e3:9.3f} mm")
    typer.echo(f"bending angle  {r.bending_angle_deg:.2f} deg")
    typer.echo(f"base wrench    F ({', '.join(f'{x:.4g}' for x in r.base_force)}) N   "
               f"M ({', '.join(f'{x:.4g}' for x in r.base_moment)}) N m")
    typer.echo("compliance     translational block [mm/N]:")
    for row in C[:3, :3] * 1e3:
        typer.echo("               " + "  ".join(f"{x:9.3f}" for x in row))
    typer.echo(f"ellipsoid      semi-axes sqrt(mm/N): {', '.join(f'{x:.3f}' for x in lengths * 1e3 ** 0.5)}")
    if plot is not None:
        typer.echo(f"figure         {plot}")


@app.command(context_settings=NUMERIC_ARGS)
@user_errors
def ik(
    target: List[str] = typer.Argument(..., help="Tip target X Y Z [m], base frame."),
    force: Optional[Tuple[float, float, float]] = typer.Option(None, "--force", help="Known tip force FX FY FZ [N]."),
    config: Optional[Path] = ConfigOpt,
    steps: Optional[int] = typer.Option(None, "--steps", min=4, help="RK4 steps (default from the config)."),
    as_json: bool = JsonOpt,
):
    """Inverse statics: pressures within bounds that put the tip at X Y Z (exit 3 if unreachable)."""
    t = _numbers(target, "target", 3)
    model = _model(config, steps)
    import numpy as np

    with np.errstate(all="ignore"):  # a target or load far out of range: judged below, not warned about
        r = model.inverse(t, tip_force=force, warm=False)
    finite = all(np.all(np.isfinite(v)) for v in (r.pressures_bar, r.tip, r.error_m))
    if not finite or r.error_m > 1e3:
        from .errors import InfeasibleError

        load = "" if force is None else f" under a tip force of ({', '.join(f'{x:g}' for x in force)}) N"
        raise InfeasibleError(f"inverse solve did not converge for target ({', '.join(f'{x:g}' for x in t)}) m{load}: "
                              f"no finite equilibrium found; the target or load is far outside what this robot can do")
    if as_json:
        _emit_json(r.to_json())
    else:
        typer.echo(f"pressures      {', '.join(f'{x:.4f}' for x in r.pressures_bar)} bar")
        typer.echo(f"tip            x {r.tip[0] * 1e3:9.3f}  y {r.tip[1] * 1e3:9.3f}  z {r.tip[2] * 1e3:9.3f} mm")
        typer.echo(f"error          {r.error_m * 1e3:.6f} mm  ({'converged' if r.converged else 'NOT reached'})")
    if not r.converged:
        from .errors import InfeasibleError

        bounds = ", ".join(f"p{i + 1}" for i in r.at_bounds) or "none"
        raise InfeasibleError(
            f"target ({', '.join(f'{x:g}' for x in t)}) m is not reachable within 0..{model.pressure_max_bar:g} bar: "
            f"nearest admissible tip is {r.error_m * 1e3:.3f} mm away (groups at a bound: {bounds})")


@app.command()
@user_errors
def bench(
    config: Optional[Path] = ConfigOpt,
    runs: int = typer.Option(5, "--runs", min=1, help="Independent runs; each figure is the median over runs of per-run medians."),
    quick: bool = typer.Option(False, "--quick", help="Fewer samples (a smoke test, not a measurement)."),
    as_json: bool = JsonOpt,
):
    """Solver and control-loop timings beside a plain-scipy baseline (medians, several runs)."""
    from .bench import run_bench

    res = run_bench(config, runs=runs, quick=quick, progress=not as_json)
    if as_json:
        _emit_json(res)
        return
    from .bench import format_table

    typer.echo(format_table(res))


# ---- experiments -------------------------------------------------------------------------------
EXPERIMENTS_DIR = Path(__file__).resolve().parents[1] / "experiments"


def _summary_table(result: dict) -> str:
    """One screen: the run directory, its status and the headline metric of each condition."""
    from rich.console import Console
    from rich.table import Table

    summ = result["summary"]
    table = Table(title=f"{result['run_dir']}  [{result['status']}]", show_lines=False)
    table.add_column("condition")
    table.add_column("metric")
    table.add_column("value", justify="right")

    def walk(prefix, d, depth=0):
        for k, v in d.items():
            if isinstance(v, dict) and depth < 3:
                walk(f"{prefix}{k} / " if prefix or depth else f"{k} / ", v, depth + 1)
            elif isinstance(v, (int, float)) and not isinstance(v, bool):
                table.add_row(prefix.rstrip(" /"), k, f"{v:.4g}")

    walk("", {k: v for k, v in summ.items() if k not in ("status", "reason")})
    console = Console(width=110, record=True)
    with console.capture() as cap:
        console.print(table)
    return cap.get()


def _run_file(path: Path, kind: str | None, config, rig, rig_config, out, seed, resume, realtime, as_json, report):
    from .experiments.runner import run_experiment
    from .experiments.spec import load_experiment

    exp = load_experiment(path)
    if kind is not None and exp.kind != kind:
        from .errors import InputError

        raise InputError(f"{path}: kind = {exp.kind!r}, but this command runs {kind!r} experiments "
                         f"(use `softcli run {path}`)")
    res = run_experiment(exp, str(path), config, rig, out, seed, resume,
                         progress=(not as_json) and sys.stdout.isatty(), realtime=realtime,
                         rig_config=rig_config, report=report)
    code = res.pop("exit_code", 0)
    if as_json:
        _emit_json(res)
    else:
        typer.echo(_summary_table(res))
    if code:
        _stopped_run(res, code)


def _stopped_run(res: dict, code: int) -> None:
    """Why a run stopped: once, on stderr, with how to continue it."""
    reason = res.get("reason") or res.get("summary", {}).get("reason") or res.get("status")
    again = "" if code == 3 else f" (continue with --resume {res['run_dir']})"
    typer.echo(f"softcli: run stopped: {reason}; data kept in {res['run_dir']}{again}", err=True)
    raise typer.Exit(code)


def _experiment_command(name: str, kind: str | None, default: str | None, doc: str):
    def command(
        experiment: Optional[Path] = typer.Argument(None if default else ..., help="Experiment YAML" + (f" (default experiments/{default})" if default else "")),
        config: Optional[Path] = ConfigOpt,
        rig: str = typer.Option("sim", "--rig", help="sim (default) or serial."),
        rig_config: Optional[Path] = typer.Option(None, "--rig-config", help="Rig YAML (default configs/rig-sim.yaml or configs/rig-serial.yaml)."),
        out: Path = typer.Option(Path("results"), "--out", help="Where run directories go."),
        seed: Optional[int] = typer.Option(None, "--seed", help="Random seed (default: the experiment's)."),
        resume: Optional[Path] = typer.Option(None, "--resume", help="Continue RUN_DIR from its first unfinished condition."),
        realtime: bool = typer.Option(False, "--realtime", help="Simulated rig: keep pace with the wall clock."),
        no_report: bool = typer.Option(False, "--no-report", help="Skip the figures and report.md."),
        as_json: bool = JsonOpt,
    ):
        path = experiment if experiment is not None else EXPERIMENTS_DIR / default
        _run_file(path, kind, config, rig, rig_config, out, seed, resume, realtime, as_json, not no_report)

    command.__doc__ = doc
    app.command(name)(user_errors(command))


def _kind_commands() -> None:
    """One command per registered experiment kind that declares one (experiments/kinds/)."""
    from .experiments.kinds import declarations  # read from the kind files, not imported: --help stays fast

    for kind in declarations():
        if kind["command"]:
            _experiment_command(kind["command"], kind["name"], kind["default_file"], kind["help"])


_experiment_command("run", None, None, "Run any experiment file; dispatches on its `kind:`.")
_kind_commands()


@app.command()
@user_errors
def emulate(
    device: str = typer.Argument(..., help="aurora, teensy, or both (one process, two ports)."),
    rig_config: Optional[Path] = typer.Option(None, "--rig-config", help="Simulated rig behind the device (default configs/rig-sim.yaml)."),
    serial_config: Optional[Path] = typer.Option(None, "--serial-config", help="Registration to use (default configs/rig-serial.yaml)."),
    link: Optional[Path] = typer.Option(None, "--link", help="File shared by separate aurora/teensy emulator processes."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Random seed of the simulated rig."),
):
    """Serve a pseudo-terminal that speaks the device's serial protocol, backed by the simulated rig.

    Prints the port path (e.g. /dev/pts/7) as the first line of stdout, then serves until
    SIGINT or SIGTERM. Run `emulate aurora` and `emulate teensy` side by side (they share a link
    file), or `emulate both`, and put the paths in a copy of configs/rig-serial.yaml.
    """
    from .errors import InputError
    from .rig.emulate import default_link_path, make_backend, run_forever, serve

    if device not in ("aurora", "teensy", "both"):
        raise InputError(f"device = {device!r}: allowed aurora, teensy, both")
    link_path = None if device == "both" else (link or default_link_path())
    backend = make_backend(rig_config, serial_config, seed, link_path, follow_link=device == "aurora")
    run_forever(serve(device, backend))


@app.command()
@user_errors
def report(
    run_dirs: List[Path] = typer.Argument(..., help="RUN_DIR [RUN_B ...]: one run, or runs to overlay on the first."),
    out: Optional[Path] = typer.Option(None, "--out", help="Write the report here (needed to overlay runs; never "
                                                           "inside an input run). Default: the run directory."),
    label: Optional[List[str]] = typer.Option(None, "--label", help="Legend label of each run, once per run, in order "
                                                                    "(default: the run directory names)."),
    fmt: Optional[List[str]] = typer.Option(None, "--format", help="Figure format, png, pdf or svg; repeat for "
                                                                   "several (default png; pdf and svg are vectors)."),
    dpi: Optional[int] = typer.Option(None, "--dpi", help="Resolution of the PNG figures [dots per inch], >= 300 "
                                                          "(default 300)."),
):
    """(Re)build the figures, tables and report.md of finished runs, from their recorded data alone."""
    from .errors import InputError
    from .report import build_report

    for d in run_dirs:
        if not (d / "run.yaml").is_file():
            raise InputError(f"{d}: not a run directory (no run.yaml)")
    if out is None:
        _check_writable(run_dirs[0], "the report's run directory")
    path = build_report(run_dirs[0], others=tuple(run_dirs[1:]), out=out, labels=label or None,
                        formats=tuple(fmt) if fmt else None, dpi=dpi)
    typer.echo(str(path))


@app.command()
@user_errors
def diagnose(
    data: Path = typer.Argument(..., help="CSV in the measurement columns of INTERFACES.md (log.csv, points.csv, ...)."),
    config: Optional[Path] = ConfigOpt,
    write_config: Optional[Path] = typer.Option(None, "--write-config", help="Write the refined robot config here."),
    figures: Optional[Path] = typer.Option(None, "--figures", help="Directory for the residual figures."),
    as_json: bool = JsonOpt,
):
    """Find where model and measurement disagree, name the missing effect, add it, show the gap shrink."""
    from .analysis.diagnose import diagnose as _diagnose

    res = _diagnose(data, config, write_config=write_config, figures_dir=figures)
    if as_json:
        _emit_json(res)
        return
    from .analysis.diagnose import report_text

    typer.echo(report_text(res))


@app.command()
@user_errors
def calibrate(
    experiment: Optional[Path] = typer.Argument(None, help="Calibration experiment (default experiments/calibration.yaml)."),
    config: Optional[Path] = ConfigOpt,
    rig: str = typer.Option("sim", "--rig", help="sim (default) or serial."),
    rig_config: Optional[Path] = typer.Option(None, "--rig-config", help="Rig YAML (default configs/rig-sim.yaml or configs/rig-serial.yaml)."),
    out: Path = typer.Option(Path("results"), "--out", help="Where run directories go."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Random seed (default: the experiment's)."),
    write_config: Path = typer.Option(Path("configs/robot.calibrated.yaml"), "--write-config", help="Calibrated robot config to write."),
    no_report: bool = typer.Option(False, "--no-report", help="Skip the figures and report.md."),
    as_json: bool = JsonOpt,
):
    """Bending tests, E(p) identification, Delta E refinement on the circle, cross-validation; writes the calibrated config."""
    from .experiments.calibrate import calibrate as _calibrate
    from .experiments.spec import load_experiment

    from .experiments.kinds import get_kind

    path = experiment if experiment is not None else EXPERIMENTS_DIR / get_kind("calibration").default_file
    exp = load_experiment(path)
    res = _calibrate(exp, config, rig, str(out), seed, progress=(not as_json) and sys.stdout.isatty(),
                     write_config=str(write_config), rig_config=rig_config, report=not no_report,
                     exp_path=str(path))
    code = res.pop("exit_code", 0)
    if as_json:
        _emit_json(res)
    else:
        typer.echo(_summary_table(res))
        m = res.get("modulus") or {}
        if m:
            typer.echo("E(p) = {a_kpa:.2f} + {b_kpa:.2f} tanh({c:.3f} - {d_per_bar:.3f} p) + {delta_kpa:.2f} kPa".format(**m))
        for path_name, before in (res.get("rmse_before_mm") or {}).items():
            after = (res.get("rmse_after_mm") or {}).get(path_name)
            typer.echo(f"RMSE {path_name:8s} {before:.2f} -> {after:.2f} mm")
        for w in res.get("warnings", []) + res.get("notes", []):
            typer.echo(f"note: {w}")
        if res.get("config_written"):
            typer.echo(f"calibrated config: {res['config_written']}")
    if code:
        raise typer.Exit(code)

@app.callback(invoke_without_command=True)
def _root(version: bool = typer.Option(False, "--version", help="Print the version and exit.")):
    if version:
        from . import __version__

        typer.echo(f"softcli {__version__}")
        raise typer.Exit(0)
