"""Units at the edge: the conversions every layer agrees on (SI inside, bar and grams outside)."""
from __future__ import annotations

__all__ = ["BAR", "G_ACC", "grams_to_newtons"]

BAR = 1e5  # Pa per bar (gauge pressure)
G_ACC = 9.81  # m/s^2: a weight of m grams is m * 9.81e-3 N (the protocols' convention)


def grams_to_newtons(grams: float) -> float:
    return grams * 1e-3 * G_ACC
