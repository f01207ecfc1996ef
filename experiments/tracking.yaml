# Trajectory tracking [thesis 4.2.2-4.2.3] -> softcli track
# The seed tracks at z = 0.11 m. Under docs/model.md's robot that height is out of reach 30 mm from
# the axis (the tip cannot come lower than z = 113.6 mm there with one group, 117.3 mm with two):
# the paths below run at z = 0.12 m, the nearest height where every point is reachable.
# (experiments/ik-demo.yaml keeps the seed's unreachable cases and reports them.)
kind: tracking
name: tracking
description: Circle, square and heart, 80 points each, IK per point, open loop
dwell_s: 0.3
average_samples: 5
paths:
  - {name: circle, shape: circle, radius_m: 0.03, z_m: 0.12, n: 80}
  - {name: square, shape: square, half_side_m: 0.03, z_m: 0.12, n: 80}
  - {name: heart, shape: heart, width_m: 0.06, height_m: 0.055, z_m: 0.12, n: 80}
