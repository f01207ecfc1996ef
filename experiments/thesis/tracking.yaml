# Trajectory tracking as the thesis published it [thesis 4.2.2-4.2.3]: circle r = 30 mm, square of
# half side 30 mm and heart 60 x 55 mm, 80 points each, at z = 0.11 m, IK per point, open loop.
# The controller's model (configs/robot.yaml) says some of these points are out of reach (the
# circle by 3.6-7.2 mm); its IK then drives them to the nearest admissible pressures and points.csv
# marks them (reachable = 0). The robot is the identified thesis robot (rig: below).
kind: tracking
# The controller's model (configs/robot.yaml) cannot reach these waypoints at z = 0.11 m; the thesis
# drove them with that model's IK anyway (nearest admissible pressures), so this file runs them as published.
allow_unreachable: true
name: thesis-tracking
description: Circle, square and heart at z = 0.11 m, 80 points each, open loop (thesis 4.2)
reference_data: data/thesis/measurements.yaml
rig: {robot: configs/robot-thesis.yaml}
dwell_s: 0.3
average_samples: 5
paths:
  - {name: circle, shape: circle, radius_m: 0.03, z_m: 0.11, n: 80}
  - {name: square, shape: square, half_side_m: 0.03, z_m: 0.11, n: 80}
  - {name: heart, shape: heart, width_m: 0.06, height_m: 0.055, z_m: 0.11, n: 80}
