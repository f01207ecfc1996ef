# Directional loading [thesis 4.3] -> softcli stiffness-test
# 3 repeats; compliance = slope of deflection vs load [mm/g]; variation ratio vs k = 0 (tables 5-6).
#
# Our robot (docs/model.md) is far softer than the seed's: K_nat is about 4-6 N/m laterally and about
# 7 N/m along z at these poses, so the seed's numbers do not fit it:
# - gains: the seed's k_z = -20 N/m makes K_nat + K_d indefinite (the smallest admissible k_z is
#   -7.3 N/m at p = (0.8,0,0), -5.1 N/m at (1.0,0,0)); laterally the seed's -5 N/m is admissible at
#   two of the four axis/pose pairs only (limits -5.66, -4.08, -4.39, -5.16 N/m). Softening gains
#   that close to the limit leave a spring of < 1 N/m, so -3 N/m (z) and -2 N/m (x, y) are used.
# - loads: the seed's 25/50 g (z) and 10/20/30 g (x, y) would ask for 35-200 mm of deflection, far
#   beyond the pressures' authority (the controller bounds the spring's excursion at 30 mm), so the
#   loads are scaled to 2/4 g (z) and 1/2/3 g (x, y): < 15 mm at the softest gain.
# - stiffening gains: with the same loads, k = 10-40 N/m deflect < 1-2 mm, about the regulators'
#   resolution (0.01 bar ~ 0.5 mm), which biases the slope by up to 60 %; each gain's loads are
#   therefore scaled by C_nat / C_desired (scale_loads_with_gain: true; points.csv records the load).
# The seed's gains and loads remain valid input on a stiffer robot.
kind: stiffness
name: stiffness
description: Weights x gains x configurations -> compliance table
law: adaptive   # docs/control.md; `law: observer` holds K_nat + K_d only when the model is right
repeats: 3
hold_s: 3.0
settle_fraction: 0.5
configurations:
  - {name: z-p08, pressures_bar: [0.8, 0, 0], axis: z, gains_n_m: [-3, 0, 20, 40], loads_g: [2, 4], load: hanging, scale_loads_with_gain: true}
  - {name: z-p10, pressures_bar: [1.0, 0, 0], axis: z, gains_n_m: [-3, 0, 20, 40], loads_g: [2, 4], load: hanging, scale_loads_with_gain: true}
  - {name: x-p1, pressures_bar: [0.5, 0, 0], axis: x, gains_n_m: [-2, 0, 5, 10], loads_g: [1, 2, 3], scale_loads_with_gain: true}
  - {name: y-p1, pressures_bar: [0.5, 0, 0], axis: y, gains_n_m: [-2, 0, 5, 10], loads_g: [1, 2, 3], scale_loads_with_gain: true}
  - {name: x-p2, pressures_bar: [0, 0.5, 0], axis: x, gains_n_m: [-2, 0, 5, 10], loads_g: [1, 2, 3], scale_loads_with_gain: true}
  - {name: y-p2, pressures_bar: [0, 0.5, 0], axis: y, gains_n_m: [-2, 0, 5, 10], loads_g: [1, 2, 3], scale_loads_with_gain: true}
