# Trajectory holding, circle with an in-plane load [thesis 4.4.2]: R = 0.025 m in x-y, 10 or 20 g
# on a string over a pulley whose direction follows the pose, k_x = k_y in {0, 1.25, 2.5, 3.75, 5} N/m.
# Not stated by the thesis, assumed as in data/thesis/measurements.yaml: z = 0.11 m, 80 points, the
# pulley at (0.3, 0, 0.11) m.
kind: holding
# The controller's model (configs/robot.yaml) cannot reach these waypoints at z = 0.11 m; the thesis
# drove them with that model's IK anyway (nearest admissible pressures), so this file runs them as published.
allow_unreachable: true
# The thesis's own virtual-spring law (the seed law): its steady state is what Tables 5-6 and the holding
# RMSEs measured. (The observer law estimates the tip force from the model; with a model 3x too soft it
# reads the mismatch as a load and runs away, see docs/thesis.md.)
law: seed
name: thesis-holding-circle
description: Circle under a load whose direction follows the pose (thesis 4.4.2)
reference_data: data/thesis/measurements.yaml
rig: {robot: configs/robot-thesis.yaml}
dwell_s: 0.25
average_samples: 3
repeats: 3
paths:
  - {name: circle, shape: circle, radius_m: 0.025, z_m: 0.11, n: 80}
load: {kind: pulley_point, point_m: [0.3, 0.0, 0.11]}
loads_g: [10, 20]
gains_n_m: [[0, 0, 0], [1.25, 1.25, 0], [2.5, 2.5, 0], [3.75, 3.75, 0], [5, 5, 0]]
