"""The README's command table says exactly which options each command takes: every command of the
CLI has a row, and each row names exactly its command's options (read from the Typer app)."""
from __future__ import annotations

import re
from pathlib import Path

import typer

from softcli.cli import app

ROOT = Path(__file__).resolve().parents[1]


def _readme_rows() -> dict:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    section = text.split("## Commands\n", 1)[1].split("\n## ", 1)[0]
    shared = section.split("`[experiment options]` are", 1)[1].split("\n\n", 1)[0]
    experiment_options = set(re.findall(r"`(--[a-z-]+)", shared))
    rows = {}
    for line in section.splitlines():
        m = re.match(r"\| `softcli ([a-z-]+)(.*?)` \|", line)
        if not m:
            continue
        name, synopsis = m.group(1), m.group(2)
        opts = set(re.findall(r"(--[a-z][a-z-]*)", synopsis))
        if "[experiment options]" in synopsis:
            opts |= experiment_options
        rows[name] = opts
    return rows


def _cli_options() -> dict:
    cmd = typer.main.get_command(app)
    return {name: {o for p in sub.params for o in p.opts if o.startswith("--") and o != "--help"}
            for name, sub in cmd.commands.items()}


def test_every_command_has_a_row_naming_exactly_its_options():
    rows, cli = _readme_rows(), _cli_options()
    assert set(rows) == set(cli), f"README rows {sorted(set(rows) ^ set(cli))} differ from the CLI's commands"
    wrong = {name: {"README only": sorted(rows[name] - cli[name]), "CLI only": sorted(cli[name] - rows[name])}
             for name in cli if rows[name] != cli[name]}
    assert not wrong, wrong


def test_the_check_reads_the_options(monkeypatch):
    rows = _readme_rows()
    assert {"--rig", "--set", "--tag", "--json"} <= rows["track"]
    assert "--config" not in rows["report"] and "--json" not in rows["emulate"]
