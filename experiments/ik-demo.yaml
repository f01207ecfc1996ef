# IK demo cases [thesis 4.1.2]: the seed's two large circles. Reachability is the model's:
# unreachable points are driven to the nearest admissible pressures and reported (points.csv
# column reachable = 0, summary unreachable_points), never hidden.
kind: tracking
name: ik-demo
description: IK demo circles r = 0.06 m at z = 0.08 m and r = 0.08 m at z = 0.05 m
dwell_s: 0.2
average_samples: 3
paths:
  - {name: circle-r60-z80, shape: circle, radius_m: 0.06, z_m: 0.08, n: 80}
  - {name: circle-r80-z50, shape: circle, radius_m: 0.08, z_m: 0.05, n: 80}
