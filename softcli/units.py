"""Units at the edge: the conversions every layer agrees on (SI inside, bar and grams outside).

Gravity has one home inside a model: the robot's gravity vector (robot.gravity_m_s2 of the config,
possibly turned by a static effect; RobotModel.gravity_m_s2 once built). The rod's weight, tip
masses and hung loads (softcli.rig.base.Load) all use it. G_ACC is standard gravity's size: the
default of robot.gravity_m_s2 is (0, 0, G_ACC), and the protocols' grams <-> newtons convention
at the edges ("m grams weigh m * 9.81e-3 N") uses it.
"""
from __future__ import annotations

__all__ = ["BAR", "G_ACC", "grams_to_newtons", "gravity_vector"]

BAR = 1e5  # Pa per bar (gauge pressure)
G_ACC = 9.81  # m/s^2: a weight of m grams is m * 9.81e-3 N (the protocols' convention)


def grams_to_newtons(grams: float) -> float:
    return grams * 1e-3 * G_ACC


def gravity_vector(gravity=G_ACC) -> np.ndarray:
    """A gravity vector [m/s^2] (3,) as given, or a bare number g as (0, 0, g): the default robot
    hangs along +z, base to tip."""
    import numpy as np  # here: this module is imported where numpy is not (the CLI's start-up)

    g = np.asarray(gravity, dtype=float)
    if g.ndim == 0:
        return np.array([0.0, 0.0, float(g)])
    return g.reshape(3)
