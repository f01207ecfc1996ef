# The experiment swept by experiment.yaml: tracking.yaml's circle and square with 16 points each.
kind: tracking
name: tracking-small
description: Circle and square, 16 points each, IK per point, open loop
dwell_s: 0.3
average_samples: 5
paths:
  - {name: circle, shape: circle, radius_m: 0.03, z_m: 0.12, n: 16}
  - {name: square, shape: square, half_side_m: 0.03, z_m: 0.12, n: 16}
