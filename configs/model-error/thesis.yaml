# Model-error benchmark cell (experiments/sweeps/model-error.yaml, docs/model-error.md): the simulated
# rig's true robot is the thesis robot as `softcli diagnose data/thesis/measurements.yaml` identified it
# (configs/robot-thesis.yaml: stiffness x3.26, axial stiffness x1.88, modulus +13 kPa), as in
# configs/rig-sim-thesis.yaml; the controller keeps configs/robot.yaml. Everything else as configs/rig-sim.yaml.
#   softcli hold experiments/sweeps/model-error/hold.yaml --rig-config configs/model-error/thesis.yaml
robot: configs/robot-thesis.yaml   # relative to the working directory (the project root)
effects: {}
