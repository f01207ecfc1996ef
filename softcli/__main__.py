"""`python -m softcli`: the command line (cli.py)."""
from .cli import main

__all__: list[str] = []

main()
