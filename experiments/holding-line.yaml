# Trajectory holding [thesis 4.4.2], line -> softcli hold
# Line along x, half-length 0.035 m (z = 0.12 m: see tracking.yaml), loads 0, 10, 20 g along +x
# through a pulley, k_x in {0, 1.25, 2.5, 3.75, 5} N/m, 3 repeats; pairwise Welch t-tests.
kind: holding
name: holding-line
description: Line under a constant-direction load, stiffening gains
dwell_s: 0.25
average_samples: 3
repeats: 3
paths:
  - {name: line, shape: line, half_length_m: 0.035, z_m: 0.12, n: 40, axis: x, back_and_forth: true}
load: {kind: pulley, direction: [1, 0, 0]}
loads_g: [0, 10, 20]
gains_n_m: [[0, 0, 0], [1.25, 0, 0], [2.5, 0, 0], [3.75, 0, 0], [5, 0, 0]]
