"""The house style for figure builders outside report/ (fk, workspace, diagnose, the sweeps), without
importing matplotlib until a figure is drawn: modules that only sometimes draw keep their import cheap."""
from __future__ import annotations

import functools
from pathlib import Path


def styled(build):
    """`build` run under the house style's rcParams (softcli.report.style.styled); matplotlib is
    imported only when it is called."""

    @functools.wraps(build)
    def wrapper(*args, **kwargs):
        from .report.style import styled as _styled

        return _styled(build)(*args, **kwargs)

    return wrapper


def save_all(built, out_dir) -> list[str]:
    """Write [(file name, Figure)] into out_dir in the house style (softcli.report.style.save); their paths."""
    from .report.style import save

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in built:
        path = out_dir / name
        save(fig, path)
        paths.append(str(path))
    return paths
