# Trajectory holding, line [thesis 4.4.2]: half-length 0.035 m along x, loads 0, 10 and 20 g along +x
# over a pulley, k_x in {0, 1.25, 2.5, 3.75, 5} N/m, 3 repeats. The thesis does not state the line's
# height or its number of points: z = 0.11 m (its tracking height) and 80 points out and back are
# assumed, as in data/thesis/measurements.yaml.
kind: holding
# The controller's model (configs/robot.yaml) cannot reach these waypoints at z = 0.11 m; the thesis
# drove them with that model's IK anyway (nearest admissible pressures), so this file runs them as published.
allow_unreachable: true
# The thesis's own virtual-spring law (the seed law): its steady state is what Tables 5-6 and the holding
# RMSEs measured. (The observer law estimates the tip force from the model; with a model 3x too soft it
# reads the mismatch as a load and runs away, see docs/thesis.md.)
law: seed
name: thesis-holding-line
description: Line under a constant-direction load, stiffening gains (thesis 4.4.2)
reference_data: data/thesis/measurements.yaml
rig: {robot: configs/robot-thesis.yaml}
dwell_s: 0.25
average_samples: 3
repeats: 3
paths:
  - {name: line, shape: line, half_length_m: 0.035, z_m: 0.11, n: 80, axis: x, back_and_forth: true}
load: {kind: pulley, direction: [1, 0, 0]}
loads_g: [0, 10, 20]
gains_n_m: [[0, 0, 0], [1.25, 0, 0], [2.5, 0, 0], [3.75, 0, 0], [5, 0, 0]]
