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

from .completion import complete_device, complete_format  # light: the choices of two options below

__all__ = ["app", "main", "user_errors", "split_vector_options", "text_table", "summary_text"]

app = typer.Typer(
    add_completion=True,
    rich_markup_mode=None,  # help texts are plain: "[bar]" is a unit, not a style tag
    no_args_is_help=True,
    help="softcli: experiment runner for pneumatic soft continuum robots "
         "(Cosserat statics, compliance, inverse solver, benchmarks).",
)

# Negative numbers must work as a person types them (`softcli ik -0.02 0 0.11`): let tokens
# such as "-0.02" through as arguments instead of rejecting them as unknown options.
NUMERIC_ARGS = {"ignore_unknown_options": True}

ConfigOpt = typer.Option(None, "--config", help="Robot config YAML (default ./configs/robot.yaml, else the packaged one).")
VECTOR_OPTIONS = ("--force", "--moment")  # three numbers each, also accepted as one token X,Y,Z
JsonOpt = typer.Option(False, "--json", help="Machine-readable result on stdout, nothing else.")
LiveOpt = typer.Option(False, "--live", help="Serve a live view of the run on 127.0.0.1 (its URL on stderr).")
OperatorOpt = typer.Option(None, "--operator", metavar="NAME", help="Who runs it, recorded in run.yaml (default "
                           "$SOFTCLI_OPERATOR, else the login user).")
VERBOSITY_FLAGS = {"-v": 1, "--verbose": 1, "-q": -1, "--quiet": -1}  # global; accepted anywhere before `--`
_verbosity = 0  # -1 quiet (warnings and errors only), 0 info, 1 debug: set by the root callback


def _configure_logging(verbosity: int) -> None:
    """The `softcli` loggers on stderr: `softcli: message` (info), `softcli: warning: message`, ...;
    -q: warnings and errors only, -v: debug too. Records marked file-only (a run's tracebacks) go
    to run.log alone. Called once per invocation; a second call replaces the handler."""
    import logging

    global _verbosity
    _verbosity = verbosity
    level = logging.WARNING if verbosity < 0 else logging.DEBUG if verbosity > 0 else logging.INFO

    class Handler(logging.Handler):
        softcli_console = True

        def emit(self, record):
            if getattr(record, "softcli_file_only", False):
                return
            try:
                msg = record.getMessage()
                word = "" if record.levelno == logging.INFO else f"{record.levelname.lower()}: "
                sys.stderr.write(f"softcli: {word}{msg}\n")  # sys.stderr now: rich's bar may have replaced it
                sys.stderr.flush()
            except Exception:  # noqa: BLE001 - a closed stderr must not end the run
                pass

    root = logging.getLogger("softcli")
    for h in [h for h in root.handlers if getattr(h, "softcli_console", False)]:
        root.removeHandler(h)
    handler = Handler(level)
    root.addHandler(handler)
    root.setLevel(level)


def _quiet() -> bool:
    """-q: no progress, no spinner, no info lines (warnings and errors still)."""
    return _verbosity < 0


def _hoist_verbosity(argv: list[str]) -> list[str]:
    """-v/-q anywhere before `--` moved in front of the command, where the root callback reads them."""
    front, rest = [], []
    for i, tok in enumerate(argv):
        if tok == "--":
            rest += argv[i:]
            break
        (front if tok in VERBOSITY_FLAGS else rest).append(tok)
    return front + rest


def _fail(msg: str, code: int) -> None:
    from .experiments.integrity import plain_message  # numpy reprs as numbers, no control bytes echoed

    typer.echo(f"softcli: error: {plain_message(msg)}", err=True)
    raise typer.Exit(code)


def user_errors(fn):
    """Turn softcli's and the config's errors into one line on stderr and docs/interfaces.md's exit codes."""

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
        except BrokenPipeError:  # `softcli ... | head`: the reader left; nothing more to say
            import os

            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            sys.exit(0)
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
        # `--show-completion SHELL` / `=SHELL` / `--install-completion SHELL`: that shell's script
        # (softcli.completion); typer's own options, without a shell name, detect the running shell
        from .completion import completion_script, explicit_shell_request, install_completion
        from .errors import InputError

        try:
            request = explicit_shell_request(sys.argv[1:])
        except InputError as e:
            typer.echo(f"softcli: error: {e}", err=True)
            sys.exit(2)
        if request is not None:
            action, shell = request
            if action == "show":
                typer.echo(completion_script(shell))
            else:
                typer.echo(f"{shell} completion installed in {install_completion(shell)}; it takes effect in a new shell")
            sys.exit(0)
        _run(usage_error, click_exception)
    finally:
        _quick_exit_gc()


def _quick_exit_gc() -> None:
    """Collect the garbage now, then freeze what is left so the interpreter's own collections at
    exit skip it.

    Everything has been written and closed by now (every command closes its files and vents its
    rig in its own `finally`). numba's typing and lowering registries leave ~10^5 live objects,
    and the interpreter's shutdown collections over them cost ~0.1 s of a 0.8 s `softcli fk`
    (`softcli bench`, fk_cli_s). `gc.freeze` is CPython's documented way to exempt them.
    """
    import gc

    gc.collect()
    gc.freeze()


def _run(usage_error, click_exception) -> None:
    try:
        code = app(args=_hoist_verbosity(split_vector_options(sys.argv[1:])), prog_name="softcli",
                   standalone_mode=False)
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


def split_vector_options(argv: list[str]) -> list[str]:
    """`--force 0,0,-0.1` and `--force=0,0,-0.1` as `--force 0 0 -0.1` (three numbers, one token)."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        name, eq, value = tok.partition("=")
        if name in VECTOR_OPTIONS and eq and "," in value:
            out += [name, *value.split(",")]
        elif tok in VECTOR_OPTIONS and i + 1 < len(argv) and "," in argv[i + 1]:
            out += [tok, *argv[i + 1].split(",")]
            i += 1
        else:
            out.append(tok)
        i += 1
    return out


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
    """The robot model of --config (default ./configs/robot.yaml, else the packaged one)."""
    from . import defaults
    from .model import RobotModel

    return RobotModel.from_file(defaults.robot_config(config), steps=steps)


def _emit_json(obj) -> None:
    """Strict JSON on stdout: a non-finite number is null, never NaN or Infinity."""
    from .serialize import plain

    sys.stdout.write(json.dumps(plain(obj), allow_nan=False) + "\n")


@app.command(context_settings=NUMERIC_ARGS)
@user_errors
def fk(
    pressures: Optional[List[str]] = typer.Argument(None, help="Group pressures P1 P2 ... [bar], one per group "
                                                               "(none for a robot with groups: [])."),
    force: Optional[Tuple[float, float, float]] = typer.Option(None, "--force", help="Tip force FX FY FZ [N], base "
                                                               "frame (or FX,FY,FZ)."),
    moment: Optional[Tuple[float, float, float]] = typer.Option(None, "--moment", help="Tip moment MX MY MZ [N m], "
                                                                "base frame (or MX,MY,MZ)."),
    config: Optional[Path] = ConfigOpt,
    steps: Optional[int] = typer.Option(None, "--steps", min=4, help="RK4 steps (default from the config)."),
    plot: Optional[Path] = typer.Option(None, "--plot", help="Write a centreline figure (PNG) here."),
    as_json: bool = JsonOpt,
):
    """Forward statics: tip pose, bending angle and exact tip compliance for given pressures."""
    p = _numbers(pressures or [], "pressures")
    model = _model(config, steps)
    if len(p) != model.n_groups:
        from .errors import InputError

        raise InputError(f"pressures: give {model.n_groups} numbers [bar], one per group of the robot config, "
                         f"got {len(p)}" + (f" ({' '.join(pressures)})" if pressures else ""))
    r = model.forward(p, force, moment, compliance=True, centreline=plot is not None)
    if not r.converged:
        from .errors import InfeasibleError

        raise InfeasibleError(f"forward solve did not converge at p = {p} bar "
                              f"(residual {r.residual:.3g}); try more --steps or a smaller load")
    if plot is not None:
        from .plots import centreline_figure

        centreline_figure(model, [r], plot, title="Forward statics at p = (" + ", ".join(f"{x:g}" for x in p) + ") bar",
                          forces=[force])
    if as_json:
        _emit_json(r.to_json())
        return
    C = r.compliance
    lengths, _ = model.ellipsoid(C)
    typer.echo(f"pressures      {', '.join(f'{x:g}' for x in p) or 'none (no groups)'} bar")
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
    target: List[str] = typer.Argument(..., help="Tip target X Y Z [m], base frame (z down from the clamp)."),
    force: Optional[Tuple[float, float, float]] = typer.Option(None, "--force", help="Known tip force FX FY FZ [N], "
                                                               "base frame (or FX,FY,FZ)."),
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
        typer.echo(f"pressures      {', '.join(f'{x:.4f}' for x in r.pressures_bar) or 'none (no groups)'} bar")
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

    from . import defaults

    res = run_bench(defaults.robot_config(config), runs=runs, quick=quick, progress=not as_json and not _quiet())
    if as_json:
        _emit_json(res)
        return
    from .bench import format_table

    typer.echo(format_table(res))


# ---- printing --------------------------------------------------------------------------------
def _cell(v) -> str:
    import math

    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "–" if not math.isfinite(v) else f"{v:.4g}"
    return str(v)


def text_table(title: str, headers: list, rows: list) -> str:
    """A plain aligned table (no box, no wrapping: a path or a name stays whole and copyable)."""
    cells = [[_cell(v) for v in r] for r in rows]
    widths = [max([len(str(h))] + [len(r[i]) for r in cells]) for i, h in enumerate(headers)]

    def line(values):
        return "  ".join(v.ljust(w) if i == 0 else v.rjust(w) for i, (v, w) in enumerate(zip(values, widths))).rstrip()

    out = [title] if title else []
    out += [line([str(h) for h in headers]), line(["-" * w for w in widths])]
    out += [line(r) for r in cells] or ["(no rows)"]
    return "\n".join(out)


def _leaf_rows(summary: dict) -> list:
    """Every number in a summary, as (where, metric, value): the table of a kind without its own."""
    rows = []

    def walk(prefix, d):
        for k, v in d.items():
            if isinstance(v, dict):
                walk(f"{prefix} / {k}" if prefix else str(k), v)
            elif isinstance(v, (int, float)) and not isinstance(v, bool):
                rows.append([prefix or "run", k, v])

    walk("", {k: v for k, v in summary.items() if k not in ("status", "reason")})
    return rows


def summary_text(result: dict, kind_name: str | None) -> str:
    """What a finished run prints: its kind's tables, then the status and, on a line of its own,
    the run directory (whole, so it can be copied)."""
    summ = result.get("summary") or {}
    tables = []
    if kind_name:
        from .experiments.kinds import get_kind

        kind = get_kind(kind_name)
        tables = kind.console_tables(summ) if kind is not None else []
    if not tables:
        tables = [("", ["where", "metric", "value"], _leaf_rows(summ))]
    text = "\n\n".join(text_table(title, headers, rows) for title, headers, rows in tables)
    tail = []
    if "tracker_frames_skipped" in summ:
        tail.append(f"tracker frames skipped: {summ['tracker_frames_skipped']}")
    tail.append(f"status: {result.get('status')}")  # why a run stopped goes to stderr, once (_stopped_run)
    tail += ["run directory:", str(result["run_dir"])]
    return text + "\n\n" + "\n".join(tail)


# ---- experiments -------------------------------------------------------------------------------
def _run_file(path: Path, kind: str | None, config, rig, rig_config, out, seed, resume, realtime, as_json, report,
              dry_run=False, allow_unreachable=False, overrides=(), tags=(), live=False, operator=None):
    """Load the experiment (with its KEY=VALUE overrides, softcli.overrides), check its kind, then
    dry-run it or run it. run.yaml records the overrides and tags from the start; a subscriber
    indexes the finished run in the runs catalog of `out` (softcli.catalog)."""
    from .overrides import load_with_overrides, overrides_of, recorded_overrides, tags_of

    overrides = list(overrides or ())
    if resume is not None and not overrides:  # the experiment as first run: its recorded overrides again
        overrides = recorded_overrides(resume)
        if overrides:
            import logging

            logging.getLogger("softcli.cli").info("note: resuming with the overrides %s/run.yaml records: %s",
                                                  resume, " ".join(overrides))
    exp = load_with_overrides(path, overrides, tags)
    if kind is not None and exp.kind != kind:
        from .errors import InputError

        raise InputError(f"{path}: kind = {exp.kind!r}, but this command runs {kind!r} experiments "
                         f"(use `softcli run {path}`)")
    if dry_run:
        return _dry_run(exp, path, config, rig, rig_config, as_json, allow_unreachable)
    from .catalog import index_subscriber
    from . import report as _report  # noqa: F401 - subscribes the report to finished runs (report=True)
    from .experiments.runner import run_experiment

    res = run_experiment(exp, str(path), config, rig, out, seed, resume,
                         progress=_progress(as_json), realtime=realtime,
                         rig_config=rig_config, report=report, allow_unreachable=allow_unreachable,
                         subscribers=[index_subscriber(out)],
                         record={"overrides": overrides_of(exp), "tags": tags_of(exp)}, live=live, operator=operator)
    code = res.pop("exit_code", 0)
    if as_json:
        _emit_json(res)
    else:
        typer.echo(summary_text(res, exp.kind))
    if code:
        _stopped_run(res, code)


def _progress(as_json: bool) -> bool:
    """Progress bars and spinners: on a terminal, without --json or -q."""
    return (not as_json) and (not _quiet()) and sys.stdout.isatty()


def _spinner(as_json: bool) -> bool:
    """A spinner on stderr (softcli.experiments.runtypes.status draws only on a terminal): not with
    --json or -q."""
    return (not as_json) and (not _quiet())


def _dry_run(exp, path, config, rig, rig_config, as_json, allow_unreachable):
    """Validate, solve the inverse statics of every waypoint, estimate the duration; move nothing."""
    from .experiments.preflight import describe_duration, dry_run

    res = dry_run(exp, path, config, rig, rig_config)
    refused = res["all_unreachable"] and not (allow_unreachable or getattr(exp, "allow_unreachable", False))
    if as_json:
        from .overrides import overrides_of

        _emit_json({**res, "overrides": overrides_of(exp), "refused": refused})
    else:
        typer.echo(f"experiment     {res['experiment_file']}  (kind {res['kind']}, name {res['name']})")
        typer.echo(f"robot          {res['robot_file'] or 'built-in defaults'}  ({res['groups']} groups)")
        typer.echo(f"rig            {res['rig']}  {res['rig_file'] or ''}".rstrip())
        from .overrides import overrides_of

        if overrides_of(exp):
            typer.echo(f"overrides      {' '.join(overrides_of(exp))}")
        typer.echo(f"conditions     {len(res['conditions'])}, {res['points']} points")
        typer.echo(f"duration       about {describe_duration(res['estimated_duration_s'])} of rig time "
                   "(the simulated rig is faster unless --realtime)")
        if res["paths"]:
            rows = []
            for p in res["paths"]:
                bad = p["unreachable"]
                shown = ", ".join(str(i) for i in bad[:12]) + (", ..." if len(bad) > 12 else "")
                rows.append([p["path"], p["points"], p["points"] - len(bad), len(bad), p["worst_mm"] if bad else None,
                             shown or "–"])
            typer.echo("")
            typer.echo(text_table("waypoints (inverse statics with this robot, no load)",
                                  ["path", "points", "reachable", "unreachable", "worst miss [mm]", "unreachable points"],
                                  rows))
        typer.echo("")
        if refused:
            typer.echo("none of the waypoints is reachable: `softcli run` refuses this file (exit 3) "
                       "unless --allow-unreachable")
        typer.echo("dry run: nothing moved, no run directory made")
    if refused:
        raise typer.Exit(3)


def _stopped_run(res: dict, code: int) -> None:
    """Why a run stopped: once, on stderr, with how to continue it."""
    from .experiments.integrity import plain_message

    reason = res.get("reason") or res.get("summary", {}).get("reason") or res.get("status")
    again = "" if code == 3 else f" (continue with --resume {res['run_dir']})"
    typer.echo(f"softcli: run stopped: {plain_message(reason)}; data kept in {res['run_dir']}{again}", err=True)
    raise typer.Exit(code)


RigOpt = typer.Option("sim", "--rig", help="A registered rig: sim (default; its true robot is the --config robot "
                                           "unless the rig config names one), serial, or one an installed package "
                                           "registers (entry point softcli.rigs).")
RigConfigOpt = typer.Option(None, "--rig-config", help="Rig YAML (default ./configs/rig-sim.yaml or "
                                                       "./configs/rig-serial.yaml, else the packaged one).")


FormatOpt = typer.Option(None, "--format", help="Figure format of the report: png, pdf or svg (repeat for several; default png).")
DpiOpt = typer.Option(None, "--dpi", min=300, help="Raster resolution of the report's figures (default 300).")


def _figure_options(fmt, dpi) -> None:
    """The report subscriber's figure formats and resolution (read by softcli.report.build_report)."""
    import os

    if fmt:
        allowed = {"png", "pdf", "svg"}
        bad = [f for f in fmt if f.lower() not in allowed]
        if bad:
            from .errors import InputError

            raise InputError(f"--format {bad[0]!r}: allowed png, pdf, svg")
        os.environ["SOFTCLI_FIG_FORMATS"] = ",".join(f.lower() for f in fmt)
    if dpi:
        os.environ["SOFTCLI_FIG_DPI"] = str(dpi)


def _experiment_command(name: str, kind: str | None, default: str | None, doc: str):
    from .completion import complete_experiment_file, complete_format, complete_rig

    file_help = ("FILE: the experiment YAML" + (f" (optional: default ./experiments/{default}, else the packaged one)"
                                                 if default else "")
                 + "; then any KEY=VALUE overrides of its fields, validated as the file is: dotted keys into "
                   "lists and mappings (paths.0.radius_m=0.02, paths.circle.n=40), YAML values (gains_n_m=[0,20]).")

    def command(
        arguments: Optional[List[str]] = typer.Argument(None, metavar="FILE|KEY=VALUE", help=file_help,
                                                        autocompletion=complete_experiment_file, show_default=False),
        sets: Optional[List[str]] = typer.Option(None, "--set", metavar="KEY=VALUE",
                                                 help="An override, whatever it looks like (repeat for several); "
                                                      "the same as a bare KEY=VALUE."),
        tag: Optional[List[str]] = typer.Option(None, "--tag", metavar="TAG", help="A free-form tag recorded in run.yaml and "
                                                "searchable with `softcli runs --tag` (repeat for several)."),
        config: Optional[Path] = ConfigOpt,
        rig: str = typer.Option("sim", "--rig", help=RigOpt.help, autocompletion=complete_rig),
        rig_config: Optional[Path] = RigConfigOpt,
        out: Path = typer.Option(Path("results"), "--out", help="Where run directories go."),
        seed: Optional[int] = typer.Option(None, "--seed", help="Random seed (default: the experiment's)."),
        resume: Optional[Path] = typer.Option(None, "--resume", help="Continue RUN_DIR from its first unfinished "
                                              "condition (with the overrides it recorded, unless given again)."),
        realtime: bool = typer.Option(False, "--realtime", help="Simulated rig: keep pace with the wall clock."),
        no_report: bool = typer.Option(False, "--no-report", help="Skip the figures and report.md."),
        dry_run: bool = typer.Option(False, "--dry-run", help="Validate, solve IK for every waypoint, estimate the "
                                                              "duration; move nothing, make no run directory."),
        allow_unreachable: bool = typer.Option(False, "--allow-unreachable",
                                               help="Run even if none of the waypoints is reachable."),
        fmt: Optional[List[str]] = typer.Option(None, "--format", help=FormatOpt.help, autocompletion=complete_format),
        dpi: Optional[int] = DpiOpt,
        live: bool = LiveOpt,
        operator: Optional[str] = OperatorOpt,
        as_json: bool = JsonOpt,
    ):
        from . import defaults
        from .overrides import split_arguments

        experiment, overrides = split_arguments(arguments, sets)
        if experiment is None and default is None:
            from .errors import InputError

            raise InputError(f"give an experiment FILE: softcli {name} FILE [KEY=VALUE]..."
                             + (f" (got only overrides: {' '.join(overrides)})" if overrides else ""))
        _figure_options(fmt, dpi)
        path = Path(experiment) if experiment is not None else defaults.experiment_file(default)
        _run_file(path, kind, config, rig, rig_config, out, seed, resume, realtime, as_json, not no_report,
                  dry_run=dry_run, allow_unreachable=allow_unreachable, overrides=overrides, tags=tag or (),
                  live=live, operator=operator)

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


@app.command("list")
@user_errors
def list_experiments(
    config: Optional[Path] = ConfigOpt,
    as_json: bool = JsonOpt,
):
    """The experiments found here (./*.yaml with a kind:, ./experiments/ and ./experiments/thesis/) and
    packaged: kind, conditions, points, duration."""
    from . import defaults
    from .config import ConfigError, load_robot_config
    from .errors import SoftcliError
    from .experiments import plans
    from .experiments.preflight import describe_duration, estimate_s
    from .experiments.spec import load_experiment
    from .model import RobotModel

    robot_path = defaults.robot_config(config)
    model = RobotModel(load_robot_config(robot_path))
    local = defaults.local_experiments()
    here = Path.cwd().resolve()
    local_rel = {p.resolve().relative_to(here).as_posix() for p in local}  # experiments/thesis/x.yaml, x.yaml
    local_files = {p.resolve() for p in local}
    found = [("local", p) for p in local]
    found += [("packaged", p) for p in defaults.packaged_experiments() if p.resolve() not in local_files]
    rows = []
    for where, path in found:
        shadowed = where == "packaged" and path.resolve().relative_to(
            defaults.PACKAGE_ROOT.resolve()).as_posix() in local_rel
        row = {"file": str(path), "where": where + (" (shadowed by the local file)" if shadowed else ""),
               "kind": None, "name": None, "conditions": None, "points": None, "estimated_duration_s": None,
               "problem": None}
        try:
            exp = load_experiment(path)
            row.update(kind=exp.kind, name=exp.name)
            conds = plans.build(exp, model)
            row.update(conditions=len(conds), points=sum(c.points for c in conds),
                       estimated_duration_s=estimate_s(exp, conds))
        except (ConfigError, SoftcliError) as e:
            row["problem"] = str(e)
        rows.append(row)
    if as_json:
        _emit_json({"robot_file": None if robot_path is None else str(robot_path), "experiments": rows})
        return
    cwd = Path.cwd()

    def shown(p):
        try:
            return str(Path(p).relative_to(cwd))
        except ValueError:
            return str(p)

    table = [[shown(r["file"]), r["where"], r["kind"], r["conditions"], r["points"],
              describe_duration(r["estimated_duration_s"]) if r["estimated_duration_s"] is not None else None]
             for r in rows]
    typer.echo(text_table(f"experiments, built for {shown(robot_path) if robot_path else 'the built-in robot'}",
                          ["file", "found", "kind", "conditions", "points", "rig time"], table))
    for r in rows:
        if r["problem"]:
            typer.echo(f"{shown(r['file'])}: {r['problem']}")
    typer.echo("\nrun one with `softcli run FILE` (`--dry-run` first to check its waypoints); rig time is what the "
               "rig spends, the simulated rig is faster; calibration lists its bending tests only")


@app.command()
@user_errors
def workspace(
    config: Optional[Path] = ConfigOpt,
    out: Path = typer.Option(Path("workspace"), "--out", help="Directory for workspace.png, workspace.csv and "
                                                              "workspace-compliance.csv."),
    levels: Optional[int] = typer.Option(None, "--levels", min=2, max=201,
                                         help="Pressures per group on the grid (default: at most 4000 solves)."),
    force_n: Optional[float] = typer.Option(None, "--ellipsoid-force", min=0.0,
                                            help="Tip force [N] the compliance ellipsoids are drawn for (default: "
                                                 "a round value that keeps them readable)."),
    as_json: bool = JsonOpt,
):
    """The reachable workspace: tips over a pressure grid, slices, a 3-D view and compliance ellipsoids."""
    from . import defaults
    from .workspace import compute_workspace, write_workspace

    robot_path = defaults.robot_config(config)
    model = _model(robot_path)
    if out.exists() and not out.is_dir():
        from .errors import InputError

        raise InputError(f"--out {out}: is a file, not a directory")
    ws = compute_workspace(model, levels)
    title = (f"Reachable workspace of {robot_path.name if robot_path else 'the built-in robot'}: {model.n_groups} "
             f"groups, 0..{model.pressure_max_bar:g} bar, {len(ws.tips_m)} tips")
    files = write_workspace(ws, out, title, force_n)
    ext = ws.extents_mm()
    res = {"robot_file": None if robot_path is None else str(robot_path), "groups": model.n_groups,
           "levels": ws.levels, "tips": len(ws.tips_m), "unconverged": ws.unconverged, "extents_mm": ext,
           "poses": len(ws.poses), **files}
    if as_json:
        _emit_json(res)
        return
    typer.echo(f"robot          {res['robot_file'] or 'built-in defaults'} ({model.n_groups} groups)")
    typer.echo(f"grid           {ws.levels} pressures per group, {len(ws.tips_m)} converged tips"
               + (f", {ws.unconverged} not converged" if ws.unconverged else ""))
    typer.echo(f"x              {ext['x'][0]:.1f} .. {ext['x'][1]:.1f} mm")
    typer.echo(f"y              {ext['y'][0]:.1f} .. {ext['y'][1]:.1f} mm")
    typer.echo(f"z              {ext['z'][0]:.1f} .. {ext['z'][1]:.1f} mm")
    typer.echo(f"max radius     {ext['max_radius']:.1f} mm from the axis")
    typer.echo(f"ellipsoids     {len(ws.poses)} poses, displacement under |F| = {files['force_n']:g} N")
    typer.echo(f"figure         {files['figure']}")
    typer.echo(f"tips           {files['csv']}")
    typer.echo(f"compliance     {files['compliance_csv']}")


@app.command()
@user_errors
def emulate(
    device: str = typer.Argument(..., help="aurora, teensy, or both (one process, two ports).",
                                 autocompletion=complete_device),
    rig_config: Optional[Path] = typer.Option(None, "--rig-config", help="Simulated rig behind the device (default "
                                              "./configs/rig-sim.yaml, else the packaged one)."),
    serial_config: Optional[Path] = typer.Option(None, "--serial-config", help="Registration to use (default "
                                                 "./configs/rig-serial.yaml, else the packaged one)."),
    link: Optional[Path] = typer.Option(None, "--link", help="File shared by separate aurora/teensy emulator processes."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Random seed of the simulated rig."),
    load_link: Optional[Path] = typer.Option(None, "--load-link", help="Create this file and apply the known "
                                             "loads a serial run writes to it (its rig-serial `load_link:`)."),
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
    from . import defaults

    link_path = None if device == "both" else (link or default_link_path())
    if load_link is not None and device != "both":
        raise InputError(f"--load-link {load_link}: only with `emulate both` (one simulated robot for both ports)")
    backend = make_backend(defaults.rig_config("sim", rig_config), defaults.rig_config("serial", serial_config), seed,
                           link_path, follow_link=device == "aurora", load_link_path=load_link)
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
                                                                   "several (default png; pdf and svg are vectors).",
                                     autocompletion=complete_format),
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
    data: Path = typer.Argument(..., help="CSV of measurements in softcli's columns (a run's log.csv or points.csv, "
                                          "or any file; docs/interfaces.md), or a summary-evidence YAML "
                                          "(e.g. data/thesis/measurements.yaml)."),
    config: Optional[Path] = ConfigOpt,
    write_config: Optional[Path] = typer.Option(None, "--write-config", help="Write the refined robot config here."),
    figures: Optional[Path] = typer.Option(None, "--figures", help="Directory for the residual figures."),
    effects: Optional[str] = typer.Option(None, "--effects", help="Evidence only: candidate effect sets, 'a,b;c'."),
    fit_groups: Optional[str] = typer.Option(None, "--fit-groups", help="Evidence only: the groups fitted (comma-separated)."),
    heldout_groups: Optional[str] = typer.Option(None, "--heldout-groups", help="Evidence only: the groups held out."),
    as_json: bool = JsonOpt,
):
    """Find where model and measurement disagree, name the missing effect, add it, show the gap shrink."""
    from . import defaults
    from .analysis.evidence import is_evidence_file

    if is_evidence_file(data):  # numbers from a paper (slopes, RMSEs), not samples: fit by simulating each
        from .analysis.evidence import diagnose_evidence, text_report

        from .experiments.runtypes import status

        with status(_spinner(as_json), f"diagnose: fitting the effects to {data.name} (simulating each candidate)"):
            res = diagnose_evidence(data, config, write_config=write_config, effects=effects,
                                    fit_groups=fit_groups, heldout_groups=heldout_groups)
        if as_json:
            _emit_json(res)
        else:
            typer.echo(text_report(res))
        return
    from .analysis.diagnose import diagnose as _diagnose

    from .experiments.runtypes import status

    with status(_spinner(as_json), f"diagnose: model against {data.name}, residuals and candidate effects"
                + (", figures" if figures is not None else "")):
        res = _diagnose(data, defaults.robot_config(config), write_config=write_config, figures_dir=figures)
    if as_json:
        _emit_json(res)
        return
    from .analysis.diagnose import report_text

    typer.echo(report_text(res))


@app.command()
@user_errors
def calibrate(
    arguments: Optional[List[str]] = typer.Argument(
        None, metavar="FILE|KEY=VALUE", show_default=False,
        autocompletion=lambda incomplete: __import__("softcli.completion", fromlist=["x"]).complete_experiment_file(
            incomplete),
        help="Calibration experiment (default ./experiments/calibration.yaml, else the packaged one); then any "
             "KEY=VALUE overrides of its fields, validated as the file is (dotted keys: refine_path.radius_m=0.02)."),
    sets: Optional[List[str]] = typer.Option(None, "--set", metavar="KEY=VALUE",
                                             help="An override, whatever it looks like (repeat for several)."),
    tag: Optional[List[str]] = typer.Option(None, "--tag", metavar="TAG", help="A free-form tag recorded in the "
                                            "bending run's run.yaml, searchable with `softcli runs --tag` (repeat)."),
    config: Optional[Path] = ConfigOpt,
    rig: str = RigOpt,
    rig_config: Optional[Path] = RigConfigOpt,
    out: Path = typer.Option(Path("results"), "--out", help="Where run directories go."),
    seed: Optional[int] = typer.Option(None, "--seed", help="Random seed (default: the experiment's)."),
    write_config: Path = typer.Option(Path("configs/robot.calibrated.yaml"), "--write-config", help="Calibrated robot config to write."),
    no_report: bool = typer.Option(False, "--no-report", help="Skip the figures and report.md."),
    live: bool = LiveOpt,
    operator: Optional[str] = OperatorOpt,
    as_json: bool = JsonOpt,
):
    """Bending tests, E(p) identification, absolute stiffness from known tip loads, Delta E refinement on the circle, cross-validation; writes the calibrated config."""
    from . import defaults
    from . import report as _report  # noqa: F401 - subscribes the report to finished runs
    from .experiments.calibrate import calibrate as _calibrate
    from .experiments.kinds import get_kind
    from .overrides import load_with_overrides, overrides_of, split_arguments, tags_of

    experiment, overrides = split_arguments(arguments, sets)
    path = Path(experiment) if experiment is not None else defaults.experiment_file(
        get_kind("calibration").default_file)
    exp = load_with_overrides(path, overrides, tag or ())
    res = _calibrate(exp, config, rig, str(out), seed, progress=_progress(as_json),
                     write_config=str(write_config), rig_config=rig_config, report=not no_report,
                     exp_path=str(path), record={"overrides": overrides_of(exp), "tags": tags_of(exp)},
                     live=live, operator=operator)
    code = res.pop("exit_code", 0)
    absolute = res.get("absolute_stiffness")
    if isinstance(absolute, dict) and not absolute.get("calibrated"):  # said plainly, whatever the output format
        typer.echo(f"softcli: absolute stiffness was not calibrated: {absolute.get('reason')}", err=True)
    if as_json:
        _emit_json(res)
    else:
        typer.echo(calibration_text(res))
    if code:
        _stopped_run(res, code)


def calibration_text(res: dict) -> str:
    """What `softcli calibrate` prints: the bending tests (angles as the report draws them), the
    law, each path's RMSE before and after, every warning, and the run directory on its own line."""
    out = [summary_text({**res, "run_dir": res["run_dir"]}, "calibration").rsplit("\n\nstatus:", 1)[0]]
    m = res.get("modulus") or {}
    if m:
        out.append("E(p) = {a_kpa:.2f} + {b_kpa:.2f} tanh({c:.3f} - {d_per_bar:.3f} p) {delta_kpa:+.2f} kPa".format(**m))
    before, after = res.get("rmse_before_mm") or {}, res.get("rmse_after_mm") or {}
    if before:
        rows = []
        for name, b in before.items():
            a = after.get(name)
            change = None if a is None or not b else 100.0 * (a / b - 1.0)
            rows.append([name, b, a, change, (res.get("noise_floor_by_path_mm") or {}).get(name)])
        out.append(text_table("tracking RMSE with the nominal model (before) and the calibrated one (after)",
                              ["path", "before [mm]", "after [mm]", "change [%]", "noise floor [mm]"], rows))
    warnings = res.get("warnings", [])
    lines = [f"warnings: {len(warnings)}"] + [f"warning: {w}" for w in warnings] + [f"note: {n}" for n in res.get("notes", [])]
    if res.get("config_written"):
        lines.append(f"calibrated config: {res['config_written']}")
    lines += [f"status: {res.get('status')}", "run directory:", str(res["run_dir"])]
    out.append("\n".join(lines))
    return "\n\n".join(out)


@app.command()
@user_errors
def sweep(
    sweep_file: Path = typer.Argument(..., metavar="SWEEP", help="Sweep YAML (task: atlas | experiment | diagnose-study; see experiments/sweeps/)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="Dask scheduler ADDRESS of an existing cluster, or 'none' to run in-process (default: a local cluster)."),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, help="Workers of the local cluster (default: one per core)."),
    out: Path = typer.Option(Path("results"), "--out", help="Where the sweep directory goes."),
    as_json: bool = JsonOpt,
):
    """Many solves or runs at once on Dask: workspace/compliance atlases, experiment grids, diagnose studies."""
    from .sweep import run_sweep

    path = run_sweep(sweep_file, scheduler=scheduler, workers=workers, out=str(out),
                     progress=(not as_json) and (not _quiet()) and sys.stderr.isatty())
    if as_json:
        _emit_json({"sweep_dir": str(path)})
    else:
        typer.echo(str(path))


@app.command()
@user_errors
def gallery(
    directory: Path = typer.Argument(Path("docs"), metavar="DIR", help="Where gallery.md, statistics.md and gallery/ go (default docs)."),
    reduced: bool = typer.Option(False, "--reduced", help="Shortened protocols (a quick look, not the published figures)."),
    runs: Optional[Path] = typer.Option(None, "--runs", help="Keep the protocol runs here (default: a temporary directory)."),
    kind: Optional[List[str]] = typer.Option(None, "--kind", help="Only this kind's gallery entry (repeatable; a "
                                             "plugin's kind too): its figures and gallery.json, not the two pages."),
):
    """Run the protocols on the simulated rig and regenerate the gallery: its figures and every number it quotes."""
    from .report.gallery import build_gallery, gallery_kinds

    if kind:
        known = list(gallery_kinds())
        bad = [k for k in kind if k not in known]
        if bad:
            from .errors import InputError

            raise InputError(f"--kind {bad[0]!r}: no gallery entry; allowed {', '.join(known)}")
    d = build_gallery(directory, reduced=reduced, runs_dir=runs, kinds=tuple(kind) if kind else None)
    pages = f"{directory / 'gallery.md'}: " if not kind else f"{directory / 'gallery'} ({', '.join(kind)}): "
    typer.echo(f"{pages}{len(d.get('figures', []))} figures, {len(d.get('numbers', []))} numbers")


@app.command()
@user_errors
def soak(
    duration_s: float = typer.Option(3600.0, "--duration-s", help="How long the closed loop runs [s] (default one hour)."),
    out: Path = typer.Option(Path("results"), "--out", help="Where the soak directory goes (default results/)."),
    seed: int = typer.Option(0, "--seed", help="Random seed of the simulated rig behind the emulators."),
    config: Optional[Path] = ConfigOpt,
    rig_config: Optional[Path] = typer.Option(None, "--rig-config", help="Simulated rig behind the emulators "
                                              "(default ./configs/rig-sim.yaml, else the packaged one)."),
    dwell_s: float = typer.Option(0.5, "--dwell-s", help="Time at each waypoint of the soak's circle [s]."),
    sample_s: float = typer.Option(5.0, "--sample-s", help="How often both processes' memory is sampled [s]."),
    law: Optional[str] = typer.Option(None, "--law", help="Control law of the soak's loop (default: the experiments' default)."),
    as_json: bool = JsonOpt,
):
    """Closed loop over `softcli emulate both` in real time: frames expected and recorded, gaps,
    watchdog vents, retries, host and emulator memory (soak.json in the soak directory)."""
    from .soak import run_soak, soak_rows

    fig = run_soak(duration_s, out=out, seed=seed, config=config, rig_sim_config=rig_config, dwell_s=dwell_s,
                   sample_s=sample_s, law=law, progress=_progress(as_json))
    if as_json:
        _emit_json({k: v for k, v in fig.items() if k != "memory_samples"})
    else:
        typer.echo(text_table(f"soak over the emulators ({fig['run_dir']})", ["", "value"], soak_rows(fig)))
    if fig["status"] != "complete":
        _fail(f"soak stopped: {fig.get('reason')}", 4)


@app.command()
@user_errors
def thesis(
    from_json: bool = typer.Option(False, "--from-json", help="Re-render from the committed JSON; no fit."),
    check: bool = typer.Option(False, "--check", help="Write nothing; exit 2 if the documents or the config "
                                                      "differ from what the JSON renders."),
    json_path: Path = typer.Option(Path("data/thesis/identification.json"), "--json-out", help="The JSON written (or read)."),
    write_config: Path = typer.Option(Path("configs/robot-thesis.yaml"), "--write-config", help="The identified robot config."),
    as_json: bool = JsonOpt,
):
    """The thesis's robot from its measurements: identification, readings of its contradicted conditions,
    checks of the documents' claims; writes the JSON, the identified config and docs/thesis.md's and the
    README's generated blocks (run from the repository's root)."""
    from .thesis import run as _run

    def say(msg):
        if not as_json and not _quiet():
            typer.echo(f"  {msg}", err=True)

    res = _run(json_path=str(json_path), config_path=str(write_config), from_json=from_json, check=check,
               progress=say)
    if as_json:
        _emit_json(res)
    elif check:
        typer.echo("up to date" if not res["stale"] else "stale: " + ", ".join(res["stale"]))
    else:
        typer.echo("wrote " + (", ".join(res["written"]) or "nothing (all up to date)"))
    if check and res["stale"]:
        _fail("generated blocks or the config differ from " + str(json_path) + ": " + ", ".join(res["stale"])
              + " (run `softcli thesis --from-json`)", 2)


@app.command(context_settings={"ignore_unknown_options": False})
@user_errors
def runs(
    action: Optional[List[str]] = typer.Argument(None, metavar="show RUN|compare RUN_A RUN_B",
                                                 help="Nothing: list the runs that pass the filters, newest first. "
                                                      "`show RUN`: one run's record and metrics. `compare A B`: two "
                                                      "runs' metrics and differing settings. RUN: a run directory, "
                                                      "its name, or a unique prefix of its name."),
    out: Path = typer.Option(Path("results"), "--out", "--results", help="The results folder (where the runs went)."),
    kind: Optional[str] = typer.Option(None, "--kind", help="Only runs of this experiment kind.",
                                       autocompletion=lambda incomplete: __import__(
                                           "softcli.completion", fromlist=["x"]).complete_kind(incomplete)),
    robot: Optional[str] = typer.Option(None, "--robot", help="Only runs of this robot config (its file name or "
                                        "stem, e.g. robot-thesis; built-in for none)."),
    tag: Optional[List[str]] = typer.Option(None, "--tag", metavar="TAG", help="Only runs with this tag (repeat: all)."),
    since: Optional[str] = typer.Option(None, "--since", metavar="DATE", help="Only runs started on or after DATE "
                                        "(YYYY-MM-DD, or an ISO 8601 time)."),
    until: Optional[str] = typer.Option(None, "--until", metavar="DATE", help="Only runs started on or before DATE "
                                        "(a date includes its whole day)."),
    status: Optional[str] = typer.Option(None, "--status", help="complete, interrupted, running, stopped (killed "
                                         "while running: --resume it) or unreadable.",
                                         autocompletion=lambda incomplete: __import__(
                                             "softcli.completion", fromlist=["x"]).complete_status(incomplete)),
    where: Optional[List[str]] = typer.Option(None, "--where", metavar="METRIC<VALUE",
                                              help="A metric threshold, METRIC<VALUE, <=, >, >=, = or != (quote it; "
                                                   "repeat: all). METRIC: a summary.json key, dotted, or its last "
                                                   "part(s), e.g. rmse_mm; every metric so named must pass."),
    limit: Optional[int] = typer.Option(None, "--limit", min=1, help="At most this many runs (the newest)."),
    as_json: bool = JsonOpt,
):
    """The runs catalog: list, filter, show and compare past runs (an SQLite index of the run
    directories, <results>/.softcli-runs.sqlite, refreshed from them whenever it is read)."""
    import time

    from . import catalog
    from .errors import InputError

    words = list(action or [])
    verb = words[0] if words else None
    if verb == "show":
        if len(words) != 2:
            raise InputError("runs show: give one RUN (a run directory or its name)")
        d = catalog.show(out, words[1])
        if as_json:
            _emit_json(d)
            return
        fields = ["run", "name", "kind", "robot", "robot_file", "rig", "status", "reason", "start_time", "end_time",
                  "operator", "host", "seed", "tags", "overrides", "experiment_file", "softcli_version", "fingerprint"]
        rows = [[k, ", ".join(d[k]) if isinstance(d.get(k), list) else d.get(k)] for k in fields
                if d.get(k) not in (None, [], "")]
        typer.echo(text_table(f"run {d['run']}", ["field", "value"], rows))
        typer.echo("")
        typer.echo(text_table("metrics (summary.json)", ["metric", "value"], [[k, v] for k, v in d["metrics"].items()]))
        typer.echo("\nrun directory:\n" + d["run_dir"])
        return
    if verb == "compare":
        if len(words) != 3:
            raise InputError("runs compare: give two runs, RUN_A RUN_B")
        c = catalog.compare(out, words[1], words[2])
        if as_json:
            _emit_json(c)
            return
        fields = [k for k in c["a"] if k != "fingerprint"]
        show_v = (lambda v: ", ".join(v) if isinstance(v, list) else v)
        typer.echo(text_table("", ["", "A", "B"], [[k, show_v(c["a"][k]), show_v(c["b"][k])] for k in fields]))
        typer.echo(f"same experiment as run (fingerprint): {'yes' if c['same_experiment'] else 'no'}\n")
        typer.echo(text_table("metrics", ["metric", "A", "B", "B - A"],
                              [[m["metric"], m["a"], m["b"], m["b_minus_a"]] for m in c["metrics"]]))
        if c["settings"]:
            typer.echo("")
            typer.echo(text_table("settings that differ (run.yaml)", ["setting", "A", "B"],
                                  [[x["setting"], str(x["a"]), str(x["b"])] for x in c["settings"]]))
        return
    if verb is not None:
        raise InputError(f"runs {verb!r}: allowed nothing (list), show RUN, compare RUN_A RUN_B")
    t0 = time.perf_counter()
    rows = catalog.query(out, kind=kind, robot=robot, tags=tag or (), since=since, until=until, status=status,
                         where=where or (), limit=limit)
    elapsed = time.perf_counter() - t0
    if as_json:
        _emit_json({"results": str(out), "index": str(catalog.db_path(out)), "runs": rows, "query_s": elapsed})
        return
    table = [[r["run"], r["kind"], r["robot"], r["rig"], r["status"], (r["start_time"] or "").replace("T", " "),
              ", ".join(r["tags"]) or None] for r in rows]
    typer.echo(text_table(f"runs in {out}", ["run", "kind", "robot", "rig", "status", "started", "tags"], table))
    typer.echo(f"\n{len(rows)} run{'' if len(rows) == 1 else 's'} ({elapsed:.2f} s); "
               "`softcli runs show RUN`, `softcli runs compare A B`")


@app.callback(invoke_without_command=True)
def _root(version: bool = typer.Option(False, "--version", help="Print the version and exit."),
          verbose: bool = typer.Option(False, "-v", "--verbose", help="Debug messages too (every command; "
                                       "a run's run.log has them whatever the console shows)."),
          quiet: bool = typer.Option(False, "-q", "--quiet", help="Warnings and errors only: no progress, "
                                     "spinners or info lines.")):
    if verbose and quiet:
        typer.echo("softcli: error: -v and -q: give one of them, not both", err=True)
        raise typer.Exit(2)
    _configure_logging(1 if verbose else -1 if quiet else 0)
    if version:
        from .version import __version__

        typer.echo(f"softcli {__version__}")
        raise typer.Exit(0)
