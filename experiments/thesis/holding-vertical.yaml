# Trajectory holding, circle with a vertical load [thesis 4.4.2]: the same circle under 20 g hung from
# the tip (+z), k_z in {0, 10, 20} N/m, 3 repeats (z = 0.11 m and 80 points assumed).
kind: holding
# The controller's model (configs/robot.yaml) cannot reach these waypoints at z = 0.11 m; the thesis
# drove them with that model's IK anyway (nearest admissible pressures), so this file runs them as published.
allow_unreachable: true
# The thesis's own virtual-spring law (the seed law): its steady state is what Tables 5-6 and the holding
# RMSEs measured. (The observer law estimates the tip force from the model; with a model 3x too soft it
# reads the mismatch as a load and runs away, see docs/thesis.md.)
law: seed
name: thesis-holding-vertical
description: Circle under a hanging weight, vertical stiffening (thesis 4.4.2)
reference_data: data/thesis/measurements.yaml
rig: {robot: configs/robot-thesis.yaml}
dwell_s: 0.25
average_samples: 3
repeats: 3
paths:
  - {name: circle, shape: circle, radius_m: 0.025, z_m: 0.11, n: 80}
load: {kind: hanging}
loads_g: [20]
gains_n_m: [[0, 0, 0], [0, 0, 10], [0, 0, 20]]
