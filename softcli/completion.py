"""Shell completion: the scripts for an explicitly named shell, and the choices of softcli's options.

`softcli --show-completion zsh` (or `=zsh`) prints zsh's script and `--install-completion fish`
installs fish's; without a shell name, typer's own options detect the running shell. The
choice functions below are given to options as `autocompletion=`; each takes what was typed so far
and returns the completions (light: no numpy, no pydantic, so a <TAB> answers at once).
"""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["SHELLS", "PROG", "COMPLETE_VAR", "explicit_shell_request", "completion_script", "install_completion",
           "complete_rig", "complete_device", "complete_format", "complete_experiment_file", "complete_status",
           "complete_kind"]

SHELLS = ("bash", "zsh", "fish", "powershell", "pwsh")
PROG = "softcli"
COMPLETE_VAR = "_SOFTCLI_COMPLETE"
DEVICES = ("aurora", "teensy", "both")
FORMATS = ("png", "pdf", "svg")


def explicit_shell_request(argv: list[str]) -> tuple[str, str] | None:
    """("show" | "install", shell) when argv starts with --show-completion / --install-completion
    followed by a shell name (`--show-completion zsh` or `--show-completion=zsh`); None otherwise
    (typer's options then detect the shell). An unknown shell name raises InputError."""
    if not argv:
        return None
    first = argv[0]
    for action in ("show", "install"):
        opt = f"--{action}-completion"
        if first == opt and len(argv) > 1 and not argv[1].startswith("-"):
            shell = argv[1]
        elif first.startswith(opt + "="):
            shell = first.partition("=")[2]
        else:
            continue
        if shell not in SHELLS:
            from .errors import InputError

            raise InputError(f"{opt} {shell!r}: allowed {', '.join(SHELLS)}")
        return action, shell
    return None


def completion_script(shell: str) -> str:
    from typer._completion_shared import get_completion_script

    return get_completion_script(prog_name=PROG, complete_var=COMPLETE_VAR, shell=shell)


def install_completion(shell: str) -> Path:
    """Install `shell`'s completion script where typer puts it (e.g. ~/.zfunc/_softcli); the path."""
    from typer._completion_shared import install

    _, path = install(shell=shell, prog_name=PROG, complete_var=COMPLETE_VAR)
    return Path(path)


def _starting(choices, incomplete: str) -> list[str]:
    return [c for c in choices if c.startswith(incomplete or "")]


def complete_rig(incomplete: str = "") -> list[str]:
    """`--rig`: the names of the rig registry (softcli.rig.registry)."""
    from .rig.registry import rig_names

    return _starting(rig_names(), incomplete)


def complete_device(incomplete: str = "") -> list[str]:
    """`softcli emulate DEVICE`."""
    return _starting(DEVICES, incomplete)


def complete_format(incomplete: str = "") -> list[str]:
    """`--format` of the report's figures."""
    return _starting(FORMATS, incomplete)


def complete_status(incomplete: str = "") -> list[str]:
    from .catalog import STATUSES

    return _starting(STATUSES, incomplete)


def complete_kind(incomplete: str = "") -> list[str]:
    from .experiments.kinds import declarations

    return _starting([d["name"] for d in declarations()], incomplete)


def complete_experiment_file(incomplete: str = "") -> list[str]:
    """Experiment files: the YAML files and folders under what was typed (here: ./*.yaml,
    experiments/, experiments/thesis/ ...), and, when nothing here matches, the packaged ones."""
    incomplete = incomplete or ""
    if "=" in incomplete:  # a KEY=VALUE override being typed: no file to offer
        return []
    head, _, _ = incomplete.rpartition("/")
    base = Path(os.path.expanduser(head)) if head else Path(".")
    out = []
    try:
        entries = sorted(base.iterdir())
    except OSError:
        entries = []
    for p in entries:
        shown = f"{head}/{p.name}" if head else p.name
        if not shown.startswith(incomplete) or (p.name.startswith(".") and not incomplete.rpartition("/")[2].startswith(".")):
            continue
        if p.is_dir():
            out.append(shown + "/")
        elif p.suffix in (".yaml", ".yml"):
            out.append(shown)
    if not any(not o.endswith("/") for o in out):
        from .defaults import PACKAGE_ROOT

        packaged = sorted((PACKAGE_ROOT / "experiments").glob("*.yaml")) + sorted(
            (PACKAGE_ROOT / "experiments" / "thesis").glob("*.yaml"))
        out += [str(p) for p in packaged if str(p).startswith(incomplete)]
    return out
