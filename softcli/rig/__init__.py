"""The rigs: one interface (base.Rig), the simulated and serial rigs, their devices and emulators; registry.RIGS."""

__all__: list[str] = []
