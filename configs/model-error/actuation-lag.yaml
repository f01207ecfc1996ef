# Model-error benchmark cell (experiments/sweeps/model-error.yaml, docs/model-error.md): the simulated
# rig's true robot is configs/robot.yaml, the controller's model, with a hidden first-order lag of 0.1 s between the regulators and the chambers (the regulators' own is 0.03 s).
# Everything not named here is as configs/rig-sim.yaml. Run one protocol on it by hand:
#   softcli hold experiments/sweeps/model-error/hold.yaml --rig-config configs/model-error/actuation-lag.yaml
effects: {actuation_lag: {tau_s: 0.1}}
