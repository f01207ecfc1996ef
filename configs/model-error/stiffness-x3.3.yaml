# Model-error benchmark cell (experiments/sweeps/model-error.yaml, docs/model-error.md): the simulated
# rig's true robot is configs/robot.yaml, the controller's model, with every elastic stiffness (and the fluid loads) x3.3: about as much stiffer as the thesis robot.
# Everything not named here is as configs/rig-sim.yaml. Run one protocol on it by hand:
#   softcli hold experiments/sweeps/model-error/hold.yaml --rig-config configs/model-error/stiffness-x3.3.yaml
effects: {stiffness_scale: {factor: 3.3}}
