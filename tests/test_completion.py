"""Shell completion as a shell asks for it: the scripts of the shell named, and the choices.

`softcli --show-completion zsh` must print zsh's script (not the detected shell's), and the
completions are driven through the protocol the installed scripts use (the _SOFTCLI_COMPLETE
environment variable, in a subprocess, as bash and zsh call it).
"""
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def softcli(*args, env=None, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "softcli", *args], capture_output=True, text=True, cwd=cwd,
                          env={**os.environ, "SHELL": "/bin/bash", **(env or {})}, timeout=60)


@pytest.mark.parametrize("spelling", [["--show-completion", "zsh"], ["--show-completion=zsh"]])
def test_zsh_script_is_zshs_whatever_the_running_shell(spelling):
    res = softcli(*spelling)
    assert res.returncode == 0, res.stderr
    assert res.stdout.startswith("#compdef softcli")
    assert "complete_zsh" in res.stdout and "complete_bash" not in res.stdout


def test_fish_and_bash_scripts_are_theirs():
    fish = softcli("--show-completion", "fish")
    assert fish.returncode == 0 and fish.stdout.startswith("complete --command softcli")
    assert "complete_fish" in fish.stdout and "#compdef" not in fish.stdout
    bash = softcli("--show-completion=bash")
    assert bash.returncode == 0 and "complete -o default -F" in bash.stdout and "complete_bash" in bash.stdout


def test_unknown_shell_is_one_line_exit_2():
    res = softcli("--show-completion", "tcsh")
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr.strip() == "softcli: error: --show-completion 'tcsh': allowed bash, zsh, fish, powershell, pwsh"


def test_install_completion_zsh_installs_zshs(tmp_path):
    res = softcli("--install-completion", "zsh", env={"HOME": str(tmp_path)})
    assert res.returncode == 0, res.stderr
    script = tmp_path / ".zfunc" / "_softcli"
    assert script.read_text().startswith("#compdef softcli") and str(script) in res.stdout
    assert "compinit" in (tmp_path / ".zshrc").read_text()
    assert not (tmp_path / ".bash_completions").exists()


def bash_complete(words: str, cwd=ROOT) -> list[str]:
    parts = words.split(" ")
    res = softcli(env={"_SOFTCLI_COMPLETE": "complete_bash", "COMP_WORDS": words, "COMP_CWORD": str(len(parts) - 1)},
                  cwd=cwd)
    assert res.returncode == 0, res.stderr
    return res.stdout.split()


def test_rig_completes_the_registered_rigs():
    from softcli.rig.registry import rig_names

    assert bash_complete("softcli run --rig ") == rig_names() == ["sim", "serial"]
    assert bash_complete("softcli track --rig se") == ["serial"]


def test_format_and_experiment_files_complete(tmp_path):
    (tmp_path / "mine.yaml").write_text("kind: tracking\n")
    (tmp_path / "notes.txt").write_text("")
    (tmp_path / "experiments").mkdir()
    assert bash_complete("softcli hold --format p", cwd=tmp_path) == ["png", "pdf"]
    assert bash_complete("softcli run ", cwd=tmp_path) == ["experiments/", "mine.yaml"]
    # zsh's protocol too, from the repository: the experiment files under what was typed
    res = softcli(env={"_SOFTCLI_COMPLETE": "complete_zsh", "_TYPER_COMPLETE_ARGS": "softcli run experiments/thesis/tr"})
    assert res.returncode == 0 and '"experiments/thesis/tracking.yaml"' in res.stdout
