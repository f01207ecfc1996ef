# The model-error benchmark's tracking protocol (experiments/sweeps/model-error.yaml): three laps of a
# circle of radius 25 mm at z = 120 mm (a helix that does not rise), 12 waypoints a lap, no load, under
# the compliance controller with a 5 N/m spring on every axis. The benchmark's tracking RMSE is over
# laps 2 and 3 (an adapting law has had one lap to learn).
kind: holding
name: model-error-track
description: Model-error benchmark, three laps of a circle under the controller
law: observer
dwell_s: 0.5
average_samples: 5
repeats: 1
paths:
  - {name: circle, shape: cylindrical_helix, radius_m: 0.025, z0_m: 0.12, rise_per_turn_m: 0, turns: 3, points_per_turn: 12}
load: {kind: pulley, direction: [1, 0, 0]}
loads_g: [0]
gains_n_m: [[5, 5, 5]]
