# Model-error benchmark cell (experiments/sweeps/model-error.yaml, docs/model-error.md): the simulated
# rig's true robot is configs/robot.yaml, the controller's model, with every elastic stiffness (and the fluid loads) x0.33: three times softer under a tip load.
# Everything not named here is as configs/rig-sim.yaml. Run one protocol on it by hand:
#   softcli hold experiments/sweeps/model-error/hold.yaml --rig-config configs/model-error/stiffness-x0.33.yaml
effects: {stiffness_scale: {factor: 0.33}}
