# Model-error benchmark cell (experiments/sweeps/model-error.yaml, docs/model-error.md): the simulated
# rig's true robot is configs/robot.yaml, the controller's model, with its chambers turned -10 deg about the axis.
# Everything not named here is as configs/rig-sim.yaml. Run one protocol on it by hand:
#   softcli hold experiments/sweeps/model-error/hold.yaml --rig-config configs/model-error/chamber-rotation-10.yaml
effects: {chamber_rotation: {angle_deg: -10}}
