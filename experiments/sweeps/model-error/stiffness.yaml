# The model-error benchmark's stiffness protocol (experiments/sweeps/model-error.yaml): directional
# loading at one interior pose per axis, where every true robot of the benchmark can hold the
# reference (the single-group poses of experiments/stiffness.yaml lie on the workspace's edge, which
# a softer or rotated true robot cannot reach). One repeat, two loads: small but each slope has three
# points of 40 averaged samples. The sweep adds each cell's softening gains (a fraction of the TRUE
# robot's smallest admissible gain) to the gains listed here and runs one gain per run, so a gain the
# controller's model refuses is recorded as refused without stopping the others.
kind: stiffness
name: model-error-stiffness
description: Model-error benchmark, directional stiffness at interior poses
law: observer
repeats: 1
hold_s: 2.5                  # each load; the slope uses the mean of the last 1 s (40 samples),
settle_fraction: 0.4         # from 1.5 s after the load change on: docs/control.md's convergence window
configurations:
  - {name: z, pressures_bar: [0.9, 0.3, 0.3], axis: z, gains_n_m: [0, 20], loads_g: [2, 4], load: hanging, scale_loads_with_gain: true}
  - {name: x, pressures_bar: [0.6, 0.2, 0.2], axis: x, gains_n_m: [0, 5], loads_g: [1, 2], scale_loads_with_gain: true}
  - {name: y, pressures_bar: [0.6, 0.2, 0.2], axis: y, gains_n_m: [0, 5], loads_g: [1, 2], scale_loads_with_gain: true}
