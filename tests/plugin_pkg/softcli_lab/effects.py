"""tracker_shear: the tracker's x axis leans towards z (a sheared registration): x_meas = x + shear * z."""
from __future__ import annotations

import numpy as np

from softcli.effects import EffectSpec, Magnitude, Parameter


class TrackerShear(EffectSpec):
    name, kind, chain = "tracker_shear", "sensor", 2  # after softcli's own sensor effects
    doc = "the tracker's registration sheared: measured x = x + shear * z (positions only)"
    parameters = (Parameter("shear", None, 0.0, rule={"ge": -0.5, "le": 0.5}),)
    labels, lower, upper, scale, step, starts = ("shear",), (-0.5,), (0.5,), (0.01,), (1e-6,), ((0.0,),)
    magnitude = Magnitude("|shear|", 0.05, lambda m, r: {"shear": m if r.random() < 0.5 else -m},
                          lambda p: abs(p["shear"]))

    def to_params(self, x, r):
        return {"shear": r(x[0], 6)}

    def to_measured(self, params, pos, rot):
        pos = np.array(pos, float)
        pos[..., 0] = pos[..., 0] + float(params.get("shear", 0.0)) * pos[..., 2]
        return pos, rot

    def from_measured(self, params, pos):
        pos = np.array(pos, float)
        pos[..., 0] = pos[..., 0] - float(params.get("shear", 0.0)) * pos[..., 2]
        return pos
