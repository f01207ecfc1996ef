"""The lab rig: softcli's simulated rig under a config of the lab's own (configs/rig-lab.yaml by default)."""
from __future__ import annotations

from softcli.rig.registry import RigEntry


def _make(overrides, seed, realtime, rig_config):
    from softcli.config import load_rig_sim_config
    from softcli.rig.sim import SimRig

    class LabRig(SimRig):
        name = "lab"

    return LabRig(load_rig_sim_config(rig_config), seed=seed, realtime=realtime)


LAB = RigEntry("lab", "the lab's bench: a simulated rig of the lab's own config (configs/rig-lab.yaml)", _make,
               default_config="configs/rig-lab.yaml")
