# Trajectory holding [thesis 4.4.2], circle with a vertical load
# Same circle, 20 g hanging from the tip (+z), k_z in {0, 10, 20} N/m.
kind: holding
name: holding-vertical
description: Circle under a hanging weight, vertical stiffening
dwell_s: 0.25
average_samples: 3
repeats: 3
paths:
  - {name: circle, shape: circle, radius_m: 0.025, z_m: 0.12, n: 40}
load: {kind: hanging}
loads_g: [20]
gains_n_m: [[0, 0, 0], [0, 0, 10], [0, 0, 20]]
