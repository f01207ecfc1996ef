# Directional loading as the thesis published it [thesis 4.3, Tables 5 and 6], under the adaptive law
# -> softcli run experiments/thesis/stiffness-adaptive.yaml --rig-config configs/rig-sim-thesis.yaml
# The robot is the thesis robot as identified from its own measurements (configs/robot-thesis.yaml, through
# `rig:` below, about 3.3x stiffer than the model); the controller knows only the thesis model
# (configs/robot.yaml, the default --config). The thesis's loads (25/50 g hung from the tip; 10/20/30 g over
# a pulley along +x or +y), its configurations, 3 repeats, 10 s holds and its gains, unscaled.
#
# `law: adaptive` (docs/control.md) measures the robot's natural compliance from each load change (the
# pressures held for probe_s while the tip deflects) and holds the virtual spring K_nat,true + K_d with the
# measured K_nat; the slopes are to be compared with K_nat,true + K_d of configs/robot-thesis.yaml at the
# pose the loop holds (the summary's expected_mm_per_g is the controller's model's, 3x too soft).
#
# Softening gains, where the TRUE robot admits them: the thesis's k = -5 N/m laterally (K_nat,true is
# 10-190 N/m there; the controller's model, 4-17 N/m, would refuse it at two of the four axis/pose pairs,
# so `gain_check: measured` has the adaptive law check them on the stiffness it measures instead).
# The thesis's k_z = -20 N/m is not here:
# on the true robot K_nat + K_d is indefinite at (1.0, 0, 0) (smallest eigenvalue -3.3 N/m), and at
# (0.8, 0, 0) it leaves 3.8 mm/g along z: 95-190 mm under 25-50 g, beyond the spring's 50 mm excursion bound.
kind: stiffness
name: thesis-stiffness-adaptive
description: Thesis Tables 5-6 protocol under the adaptive law, on the identified thesis robot
reference_data: data/thesis/measurements.yaml
rig: {robot: configs/robot-thesis.yaml}
law: adaptive
gain_check: measured   # the softening gains are checked on the stiffness the law measures (below)
repeats: 3
hold_s: 10.0
settle_fraction: 0.5
configurations:
  - {name: z-p08, pressures_bar: [0.8, 0, 0], axis: z, gains_n_m: [0, 20, 40], loads_g: [25, 50], load: hanging}
  - {name: z-p10, pressures_bar: [1.0, 0, 0], axis: z, gains_n_m: [0, 20, 40], loads_g: [25, 50], load: hanging}
  - {name: x-p1, pressures_bar: [0.5, 0, 0], axis: x, gains_n_m: [-5, 0, 5, 10], loads_g: [10, 20, 30]}
  - {name: y-p1, pressures_bar: [0.5, 0, 0], axis: y, gains_n_m: [-5, 0, 5, 10], loads_g: [10, 20, 30]}
  - {name: x-p2, pressures_bar: [0, 0.5, 0], axis: x, gains_n_m: [-5, 0, 5, 10], loads_g: [10, 20, 30]}
  - {name: y-p2, pressures_bar: [0, 0.5, 0], axis: y, gains_n_m: [-5, 0, 5, 10], loads_g: [10, 20, 30]}
