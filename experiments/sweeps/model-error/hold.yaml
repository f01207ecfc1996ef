# The model-error benchmark's holding protocol (experiments/sweeps/model-error.yaml): a 40 mm line
# along x at z = 120 mm, out and back (12 waypoints), under 10 g and then 20 g pulled along +x over a
# pulley, with a 5 N/m spring on every axis (the thesis's largest holding gain). One repeat.
kind: holding
name: model-error-hold
description: Model-error benchmark, holding a line under 10 and 20 g
law: observer
dwell_s: 0.5
average_samples: 5
repeats: 1
paths:
  - {name: line, shape: line, half_length_m: 0.02, z_m: 0.12, n: 12, axis: x, back_and_forth: true}
load: {kind: pulley, direction: [1, 0, 0]}
loads_g: [10, 20]
gains_n_m: [[5, 5, 5]]
