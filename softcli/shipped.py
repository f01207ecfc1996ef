"""Where the default files live: the folder holding configs/, experiments/ and data/.

In a clone or an editable install that is the repository; an installed wheel ships a copy inside
the package as softcli/_data (setup.py). Imports nothing of softcli, so the config loader and
softcli.defaults can both read it.
"""
from pathlib import Path

__all__ = ["PACKAGE_ROOT"]

_SHIPPED = Path(__file__).resolve().parent / "_data"
PACKAGE_ROOT = _SHIPPED if (_SHIPPED / "configs").is_dir() else Path(__file__).resolve().parents[1]
