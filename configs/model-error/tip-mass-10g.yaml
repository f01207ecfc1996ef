# Model-error benchmark cell (experiments/sweeps/model-error.yaml, docs/model-error.md): the simulated
# rig's true robot is configs/robot.yaml, the controller's model, with an unmodelled 10 g mass at the tip.
# Everything not named here is as configs/rig-sim.yaml. Run one protocol on it by hand:
#   softcli hold experiments/sweeps/model-error/hold.yaml --rig-config configs/model-error/tip-mass-10g.yaml
effects: {tip_mass: {grams: 10}}
