"""The packed arrays the solver core reads, `geo` and `elaw`: one name for every slot.

This module is the physics contract between softcli.model (which packs a validated config), the
static effects of softcli.effects (which change the packed robot), softcli.analysis.calibration
(which edits the modulus between solves) and the numba kernels of softcli.core.kernels (which
unpack them). Nothing else indexes `geo` or `elaw` by number (tests/test_layout_gravity.py greps
the package for it).

  geo  (GEO_SIZE floats, SI)
    GEO_L                     rod length L [m]
    GEO_KSE .. GEO_KSE + 2    kse_hat: K_se = E * kse_hat (shear x, shear y, axial) [m^2]
    GEO_KBT .. GEO_KBT + 2    kbt_hat: K_bt = E * kbt_hat (bending x, bending y, torsion) [m^4]
    GEO_W .. GEO_W + 2        w = rho A g: the rod's weight per length in the base frame [N/m],
                              along the robot's gravity vector

  elaw (ELAW_SIZE floats; docs/model.md's E(p) = a + b tanh(c - d p) + delta, kPa and bar)
    ELAW_KIND      LAW_TANH or LAW_CONSTANT
    ELAW_A, ELAW_B, ELAW_C, ELAW_D    the tanh law's a [kPa], b [kPa], c [-], d [1/bar]
    ELAW_DELTA     delta [kPa] (the modulus_offset effect adds to it)
    ELAW_CONSTANT  the constant law's E [kPa]
    ELAW_PMODE     PMODE_MAX or PMODE_MEAN: which scalar of the group pressures E depends on

The integers are plain module-level constants, which numba compiles into the kernels as
constants (no lookup at run time). Because numba's on-disk cache is keyed on the kernels' own
source file only, kernels.py records the `signature()` it was written against and refuses to
import against another: changing a slot here means editing that line too, which invalidates the
cache.

Python code takes blocks with the slices GEO_KSE_S, GEO_KBT_S, GEO_STIFF_S (kse_hat and kbt_hat,
the six elastic stiffnesses over E) and GEO_W_S; `pack_geo` and `pack_elaw` build the arrays.
"""
from __future__ import annotations

import numpy as np

__all__ = ["GEO_L", "GEO_KSE", "GEO_KSE_AXIAL", "GEO_KBT", "GEO_W", "GEO_SIZE",
           "GEO_KSE_S", "GEO_KBT_S", "GEO_STIFF_S", "GEO_W_S",
           "ELAW_KIND", "ELAW_A", "ELAW_B", "ELAW_C", "ELAW_D", "ELAW_DELTA", "ELAW_CONSTANT", "ELAW_PMODE",
           "ELAW_SIZE", "LAW_TANH", "LAW_CONSTANT", "PMODE_MAX", "PMODE_MEAN",
           "pack_geo", "pack_elaw", "signature"]

# ---- geo ------------------------------------------------------------------------------------
GEO_L = 0
GEO_KSE = 1          # first of 3: kse_hat (shear x, shear y, axial)
GEO_KSE_AXIAL = 3    # kse_hat's axial entry: K_se[2,2] = E A
GEO_KBT = 4          # first of 3: kbt_hat (bending x, bending y, torsion)
GEO_W = 7            # first of 3: rho A g, the weight per length along the robot's gravity
GEO_SIZE = 10

GEO_KSE_S = slice(GEO_KSE, GEO_KSE + 3)
GEO_KBT_S = slice(GEO_KBT, GEO_KBT + 3)
GEO_STIFF_S = slice(GEO_KSE, GEO_KBT + 3)  # the six stiffnesses over E: kse_hat then kbt_hat
GEO_W_S = slice(GEO_W, GEO_W + 3)

# ---- elaw -----------------------------------------------------------------------------------
ELAW_KIND = 0
ELAW_A = 1
ELAW_B = 2
ELAW_C = 3
ELAW_D = 4
ELAW_DELTA = 5
ELAW_CONSTANT = 6
ELAW_PMODE = 7
ELAW_SIZE = 8

LAW_TANH = 0.0
LAW_CONSTANT = 1.0
PMODE_MAX = 0.0
PMODE_MEAN = 1.0


def pack_geo(length_m: float, kse_hat, kbt_hat, weight_n_m) -> np.ndarray:
    """geo of a rod: its length [m], kse_hat (3), kbt_hat (3) and weight per length (3) [N/m]."""
    geo = np.zeros(GEO_SIZE)
    geo[GEO_L] = length_m
    geo[GEO_KSE_S] = kse_hat
    geo[GEO_KBT_S] = kbt_hat
    geo[GEO_W_S] = weight_n_m
    return geo


def pack_elaw(law: str, a_kpa: float = 0.0, b_kpa: float = 0.0, c: float = 0.0, d_per_bar: float = 0.0,
              delta_kpa: float = 0.0, constant_kpa: float = 0.0, pressure: str = "max") -> np.ndarray:
    """elaw of a validated modulus law: `law` "tanh" or "constant", `pressure` "max" or "mean"."""
    elaw = np.zeros(ELAW_SIZE)
    elaw[ELAW_KIND] = LAW_CONSTANT if law == "constant" else LAW_TANH
    elaw[ELAW_A], elaw[ELAW_B], elaw[ELAW_C], elaw[ELAW_D] = a_kpa, b_kpa, c, d_per_bar
    elaw[ELAW_DELTA] = delta_kpa
    elaw[ELAW_CONSTANT] = constant_kpa
    elaw[ELAW_PMODE] = PMODE_MAX if pressure == "max" else PMODE_MEAN
    return elaw


def signature() -> str:
    """Every slot and code of the layout, as one line (kernels.py keeps the copy it was written for)."""
    names = [n for n in __all__ if n.isupper() and not n.endswith("_S")]
    return " ".join(f"{n}={globals()[n]!r}" for n in names)
