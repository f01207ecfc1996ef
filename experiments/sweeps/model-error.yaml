# The model-error benchmark (issue 20, docs/model-error.md) -> softcli sweep experiments/sweeps/model-error.yaml --workers 2
# The compliance laws, each knowing only configs/robot.yaml, on true robots that differ from it: one run
# per cell x protocol x law on the simulated rig (one per stiffness gain), run directories kept in
# results/model-error/runs/. Adding a law is one value of `laws:`.
task: model-error
name: model-error
description: Compliance laws on true robots that differ from the controller's model
model: null                                   # the controller's model: configs/robot.yaml
cells:                                        # the true robots: rig-sim configs (hidden effects, robot)
  exact: ../../configs/model-error/exact.yaml # the baseline: true robot == model
  stiffness-x0.33: ../../configs/model-error/stiffness-x0.33.yaml
  stiffness-x3.3: ../../configs/model-error/stiffness-x3.3.yaml
  chamber-rotation+10: ../../configs/model-error/chamber-rotation+10.yaml
  chamber-rotation-10: ../../configs/model-error/chamber-rotation-10.yaml
  regulator-gain-0.8: ../../configs/model-error/regulator-gain-0.8.yaml
  regulator-gain-1.2: ../../configs/model-error/regulator-gain-1.2.yaml
  tip-mass-10g: ../../configs/model-error/tip-mass-10g.yaml
  actuation-lag: ../../configs/model-error/actuation-lag.yaml
  thesis: ../../configs/model-error/thesis.yaml  # the identified thesis robot (configs/robot-thesis.yaml)
baseline: exact
protocols:                                    # relative to this file
  stiffness: model-error/stiffness.yaml       # z, x, y at interior poses; gains 0 and stiffening, + softening
  hold: model-error/hold.yaml                 # a line under 10 g and 20 g, 5 N/m
  track: model-error/track.yaml               # three laps of a circle, 5 N/m; scored from lap 2
laws: [seed, observer, adaptive]
softening_fractions: [0.5]                    # k = 0.5 x the TRUE robot's smallest admissible gain
runaway_mm: 20                                # > 20 mm from where the commanded spring puts the tip
oracle: true                                  # + hold and track per cell and law with the controller's model
                                              #   made exact (the cell's robot and hidden static effects)
