"""An effect that leaves out its magnitude: defining it fails (tests/test_plugins.py loads it by an entry point)."""
from softcli.effects import EffectSpec, Parameter


class NoMagnitude(EffectSpec):
    name, kind = "nomagnitude", "sensor"
    doc = "declares everything but its magnitude"
    parameters = (Parameter("k", None, 0.0),)
    labels, lower, upper, scale, step, starts = ("k",), (-1.0,), (1.0,), (0.1,), (1e-6,), ((0.0,),)
