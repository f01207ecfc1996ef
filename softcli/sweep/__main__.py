"""`python -m softcli.sweep SWEEP.yaml ...`: the sweep command without the softcli CLI."""
import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
