# Trajectory holding [thesis 4.4.2], circle in-plane
# Circle R = 0.025 m in x-y (z = 0.12 m); an in-plane load of 10 or 20 g on a string over a pulley
# at a fixed point, so its direction follows the pose; k_x = k_y in {0, 1.25, 2.5, 3.75, 5} N/m.
kind: holding
name: holding-circle
description: Circle under a load whose direction follows the pose
dwell_s: 0.25
average_samples: 3
repeats: 3
paths:
  - {name: circle, shape: circle, radius_m: 0.025, z_m: 0.12, n: 40}
load: {kind: pulley_point, point_m: [0.3, 0.0, 0.12]}
loads_g: [10, 20]
gains_n_m: [[0, 0, 0], [1.25, 1.25, 0], [2.5, 2.5, 0], [3.75, 3.75, 0], [5, 5, 0]]
