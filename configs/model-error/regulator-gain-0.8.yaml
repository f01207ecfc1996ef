# Model-error benchmark cell (experiments/sweeps/model-error.yaml, docs/model-error.md): the simulated
# rig's true robot is configs/robot.yaml, the controller's model, but the regulators deliver 0.8 x the commanded pressure (and report the command).
# Everything not named here is as configs/rig-sim.yaml. Run one protocol on it by hand:
#   softcli hold experiments/sweeps/model-error/hold.yaml --rig-config configs/model-error/regulator-gain-0.8.yaml
effects: {regulator_gain: {gain: 0.8}}
