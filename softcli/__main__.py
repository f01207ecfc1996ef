"""`python -m softcli`: the command line (cli.py)."""
from .cli import app

__all__: list[str] = []

app(prog_name="softcli")
