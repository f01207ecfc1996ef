"""Shell completion as a shell asks for it: the scripts of the shell named, and the choices.

`softcli --show-completion zsh` must print zsh's script (not the detected shell's: the entry point
in-process, with SHELL=/bin/bash), and the completions are driven through the protocol the installed
scripts use (the _SOFTCLI_COMPLETE environment variable, in a subprocess, as bash and zsh call it).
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


def main(monkeypatch, capsys, *args, env=None):
    """softcli's entry point in-process (argv as typed): (exit code, stdout, stderr)."""
    from softcli.cli import main as entry

    monkeypatch.setattr(sys, "argv", ["softcli", *args])
    monkeypatch.setenv("SHELL", "/bin/bash")  # the running shell is bash: a named shell must win
    for k, v in (env or {}).items():
        monkeypatch.setenv(k, v)
    try:
        with pytest.raises(SystemExit) as e:
            entry()
    finally:
        import gc

        gc.unfreeze()  # the entry point freezes what is left for a quick exit; this process goes on
    out = capsys.readouterr()
    return e.value.code, out.out, out.err


@pytest.mark.parametrize("spelling", [["--show-completion", "zsh"], ["--show-completion=zsh"]])
def test_zsh_script_is_zshs_whatever_the_running_shell(spelling, monkeypatch, capsys):
    code, out, err = main(monkeypatch, capsys, *spelling)
    assert code == 0, err
    assert out.startswith("#compdef softcli")
    assert "complete_zsh" in out and "complete_bash" not in out


def test_fish_and_bash_scripts_are_theirs(monkeypatch, capsys):
    code, fish, _ = main(monkeypatch, capsys, "--show-completion", "fish")
    assert code == 0 and fish.startswith("complete --command softcli")
    assert "complete_fish" in fish and "#compdef" not in fish
    code, bash, _ = main(monkeypatch, capsys, "--show-completion=bash")
    assert code == 0 and "complete -o default -F" in bash and "complete_bash" in bash


def test_unknown_shell_is_one_line_exit_2(monkeypatch, capsys):
    code, out, err = main(monkeypatch, capsys, "--show-completion", "tcsh")
    assert code == 2 and out == ""
    assert err.strip() == "softcli: error: --show-completion 'tcsh': allowed bash, zsh, fish, powershell, pwsh"


def test_install_completion_zsh_installs_zshs(tmp_path, monkeypatch, capsys):
    code, out, err = main(monkeypatch, capsys, "--install-completion", "zsh", env={"HOME": str(tmp_path)})
    assert code == 0, err
    script = tmp_path / ".zfunc" / "_softcli"
    assert script.read_text().startswith("#compdef softcli") and str(script) in out
    assert "compinit" in (tmp_path / ".zshrc").read_text()
    assert not (tmp_path / ".bash_completions").exists()


def bash_complete(words: str, cwd=ROOT) -> list[str]:
    """What bash's script gets for COMP_WORDS=words (the cursor at its end), from a subprocess."""
    parts = words.split(" ")
    res = softcli(env={"_SOFTCLI_COMPLETE": "complete_bash", "COMP_WORDS": words, "COMP_CWORD": str(len(parts) - 1)},
                  cwd=cwd)
    assert res.returncode == 0, res.stderr
    return res.stdout.split()


def bash_complete_here(monkeypatch, capsys, words: str) -> list[str]:
    """The same protocol through the entry point in-process (cheaper)."""
    code, out, err = main(monkeypatch, capsys, env={"_SOFTCLI_COMPLETE": "complete_bash", "COMP_WORDS": words,
                                                    "COMP_CWORD": str(len(words.split(" ")) - 1)})
    assert code == 0, err
    return out.split()


def test_rig_completes_the_registered_rigs(monkeypatch, capsys):
    from softcli.rig.registry import rig_names

    assert bash_complete("softcli run --rig ") == rig_names() == ["sim", "serial"]
    assert bash_complete_here(monkeypatch, capsys, "softcli track --rig se") == ["serial"]


def test_format_and_experiment_files_complete(tmp_path, monkeypatch, capsys):
    (tmp_path / "mine.yaml").write_text("kind: tracking\n")
    (tmp_path / "notes.txt").write_text("")
    (tmp_path / "experiments").mkdir()
    monkeypatch.chdir(tmp_path)
    assert bash_complete_here(monkeypatch, capsys, "softcli hold --format p") == ["png", "pdf"]
    assert bash_complete_here(monkeypatch, capsys, "softcli run ") == ["experiments/", "mine.yaml"]
    assert bash_complete_here(monkeypatch, capsys, "softcli runs --status c") == ["complete"]
    # zsh's protocol too, from the repository: the experiment files under what was typed
    monkeypatch.chdir(ROOT)
    code, out, _ = main(monkeypatch, capsys, env={"_SOFTCLI_COMPLETE": "complete_zsh",
                                                  "_TYPER_COMPLETE_ARGS": "softcli run experiments/thesis/tr"})
    assert code == 0 and '"experiments/thesis/tracking.yaml"' in out


def test_emulate_and_report_complete_their_choices(monkeypatch, capsys):
    assert bash_complete_here(monkeypatch, capsys, "softcli emulate ") == ["aurora", "teensy", "both"]
    assert bash_complete_here(monkeypatch, capsys, "softcli emulate t") == ["teensy"]
    assert bash_complete_here(monkeypatch, capsys, "softcli report RUN --format ") == ["png", "pdf", "svg"]
