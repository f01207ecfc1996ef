# Directional loading, the thesis's softening gains [thesis 4.3, Tables 5 and 6]: k_z = -20 N/m,
# k = -5 N/m, exactly as published.
#
# !!! THIS RUN IS REFUSED before anything moves (exit 2), and that is the result: with
# !!! configs/robot.yaml as the controller's model, K_nat + K_d is not positive definite for
# !!! k_z = -20 N/m at (0.8, 0, 0) and (1.0, 0, 0), nor for k = -5 N/m on y at (0.5, 0, 0) and on x
# !!! at (0, 0.5, 0) (smallest admissible: -4.08 and -4.39 N/m). The thesis ran these gains, so its
# !!! controller's compliance was stiffer than configs/robot.yaml's (docs/thesis.md). The numbers are
# !!! not shrunk to pass; with a controller model that admits them (--config configs/robot-thesis.yaml)
# !!! the file runs as it is.
kind: stiffness
name: thesis-stiffness-softening
description: Thesis Tables 5-6 softening gains (refused on the thesis model's compliance)
reference_data: data/thesis/measurements.yaml
rig: {robot: configs/robot-thesis.yaml}
law: seed
repeats: 3
hold_s: 3.0
settle_fraction: 0.5
configurations:
  - {name: z-p08, pressures_bar: [0.8, 0, 0], axis: z, gains_n_m: [-20, 0], loads_g: [25, 50], load: hanging}
  - {name: z-p10, pressures_bar: [1.0, 0, 0], axis: z, gains_n_m: [-20, 0], loads_g: [25, 50], load: hanging}
  - {name: x-p1, pressures_bar: [0.5, 0, 0], axis: x, gains_n_m: [-5, 0], loads_g: [10, 20, 30]}
  - {name: y-p1, pressures_bar: [0.5, 0, 0], axis: y, gains_n_m: [-5, 0], loads_g: [10, 20, 30]}
  - {name: x-p2, pressures_bar: [0, 0.5, 0], axis: x, gains_n_m: [-5, 0], loads_g: [10, 20, 30]}
  - {name: y-p2, pressures_bar: [0, 0.5, 0], axis: y, gains_n_m: [-5, 0], loads_g: [10, 20, 30]}
