"""The waypoint paths of experiment files: `softcli.paths`, re-exported here.

The generators moved down to softcli/paths.py so that analysis (which predicts tracking runs from
their paths) need not import experiments; kinds and older code keep importing them from here.
"""
from __future__ import annotations

from ..paths import (SHAPES, circle, cylindrical_helix, heart, line, make_path, path_length, square,
                     square_helix)

__all__ = ["circle", "square", "heart", "line", "cylindrical_helix", "square_helix", "path_length", "SHAPES",
           "make_path"]
