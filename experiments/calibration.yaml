# Bending calibration [thesis 4.2.2] -> softcli calibrate
# Each group alone, then each pair of groups at equal pressure, 0 -> 2.0 bar in 0.1 bar steps;
# the bending angle (tip tangent from base +z) is averaged over the last samples of each dwell.
kind: calibration
name: calibration
description: Bending-angle tests (3 single-group, 3 dual-group) for E(p) identification
pressure_start_bar: 0.0
pressure_stop_bar: 2.0
pressure_step_bar: 0.1
single: true
dual: true
dwell_s: 1.0
average_samples: 10
# refinement of Delta E on the circle, cross-validation on the square and the heart (softcli calibrate)
refine_path: {name: circle, shape: circle, radius_m: 0.03, z_m: 0.12, n: 80}
refine_delta_kpa: [0, -15, -30, -45]
validate_paths:
  - {name: square, shape: square, half_side_m: 0.03, z_m: 0.12, n: 80}
  - {name: heart, shape: heart, width_m: 0.06, height_m: 0.055, z_m: 0.12, n: 80}
# absolute stiffness (softcli calibrate): known weights at the tip, open loop, at three poses; x, y over a
# pulley, z hanging. Fits stiffness_scale (and axial_stiffness_scale where the data see it) given E(p).
# On the simulated rig the rig applies them; on hardware the operator hangs each weight when asked.
loaded:
  poses_bar: [[0, 0, 0], [0.8, 0, 0], [1.0, 1.0, 1.0]]
  loads_g: [0, 10, 20]
  directions: [x, y, z]
  hold_s: 1.0
  repeats: 1
