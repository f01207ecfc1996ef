"""Shared fixtures: robot configs built from docs/model.md's defaults with one thing changed.

Models are cached per configuration so that each test module does not rebuild them; the
kernels themselves are compiled once per machine (numba cache=True).
"""
import copy
import math
import os

import numpy as np
import pytest
from hypothesis import settings

# The suite is reproducible: hypothesis draws the same examples on every run and machine, so CI
# cannot fail on a draw nobody saw. HYPOTHESIS_PROFILE=explore draws new ones each run (do that
# when changing a solver or a parser).
settings.register_profile("default", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

from softcli.config import default_robot_dict, robot_config_from_dict
from softcli.model import RobotModel


def make_model(steps=None, **changes):
    """RobotModel from the defaults with changes given as section__field=value (robot__length_m=0.2)."""
    d = copy.deepcopy(default_robot_dict())
    for key, value in changes.items():
        section, field = key.split("__")
        d[section][field] = value
    return RobotModel(robot_config_from_dict(d), steps=steps)


@pytest.fixture(scope="session")
def model():
    return RobotModel()


@pytest.fixture(scope="session")
def section():
    """Cross-section of docs/model.md computed here by hand, independently of softcli.model."""
    R, rl, rc, d = 11.5e-3, 5e-3, 2.25e-3, 8.25e-3
    angles = [math.radians(g + o) for g in (0, 120, 240) for o in (-40, 0, 40)]
    Ac = math.pi * rc**2
    A = math.pi * (R**2 - rl**2) - 9 * Ac
    Iyy = math.pi / 4 * (R**4 - rl**4) - sum(math.pi * rc**4 / 4 + Ac * (d * math.cos(a)) ** 2 for a in angles)
    Ixx = math.pi / 4 * (R**4 - rl**4) - sum(math.pi * rc**4 / 4 + Ac * (d * math.sin(a)) ** 2 for a in angles)
    return {"A": A, "Ixx": Ixx, "Iyy": Iyy, "Ac": Ac, "d": d, "L": 0.115, "rho": 1070.0}


def e_model_pa(p_bar):
    """docs/model.md's E(p) written out here, in Pa."""
    return (216.83 + 44.13 * math.tanh(1.414 - 1.113 * p_bar)) * 1e3


def rot_z(deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
