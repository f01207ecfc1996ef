"""`python -m softcli.sweep SWEEP.yaml ...`: the sweep command without the softcli CLI."""
import sys

from .cli import main

__all__: list[str] = []

if __name__ == "__main__":
    sys.exit(main())
