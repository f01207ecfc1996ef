# Directional loading [thesis 4.3] -> softcli stiffness-test
# 3 repeats; compliance = slope of deflection vs load [mm/g]; variation ratio vs k = 0 (tables 5-6).
# Gains: the seed's k_z = -20 N/m makes K_nat + K_d indefinite on our model (smallest admissible
# k_z is -7.3 N/m at p = (0.8,0,0) and -5.1 N/m at (1.0,0,0)), so -5 N/m is used instead.
# Lateral: the smallest admissible gains are -5.66 (x at (0.5,0,0)) and -5.16 N/m (y at (0,0.5,0)),
# where the seed's -5 N/m is kept, but -4.08 (y at (0.5,0,0)) and -4.39 N/m (x at (0,0.5,0)),
# where -4 N/m is used instead. Loads are the seed's; on our robot (K_nat ~ 4 N/m laterally) the
# softest gains drive the regulators to their bounds under 20-30 g: the summary says so.
kind: stiffness
name: stiffness
description: Weights x gains x configurations -> compliance table
law: observer
repeats: 3
hold_s: 2.0
settle_fraction: 0.5
configurations:
  - {name: z-p08, pressures_bar: [0.8, 0, 0], axis: z, gains_n_m: [-5, 0, 20, 40], loads_g: [25, 50], load: hanging}
  - {name: z-p10, pressures_bar: [1.0, 0, 0], axis: z, gains_n_m: [-5, 0, 20, 40], loads_g: [25, 50], load: hanging}
  - {name: x-p1, pressures_bar: [0.5, 0, 0], axis: x, gains_n_m: [-5, 0, 5, 10], loads_g: [10, 20, 30]}
  - {name: y-p1, pressures_bar: [0.5, 0, 0], axis: y, gains_n_m: [-4, 0, 5, 10], loads_g: [10, 20, 30]}
  - {name: x-p2, pressures_bar: [0, 0.5, 0], axis: x, gains_n_m: [-4, 0, 5, 10], loads_g: [10, 20, 30]}
  - {name: y-p2, pressures_bar: [0, 0.5, 0], axis: y, gains_n_m: [-5, 0, 5, 10], loads_g: [10, 20, 30]}
