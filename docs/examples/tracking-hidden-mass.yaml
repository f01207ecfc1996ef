# Trajectory tracking on the simulated rig, with a 4 g mass at the tip that the model does not know
# (the worked example of README.md and docs/diagnose.md)
kind: tracking
name: tracking-hidden-mass
dwell_s: 0.3
average_samples: 5
paths:
  - {name: circle, shape: circle, radius_m: 0.03, z_m: 0.12, n: 80}
  - {name: square, shape: square, half_side_m: 0.03, z_m: 0.12, n: 80}
  - {name: heart, shape: heart, width_m: 0.06, height_m: 0.055, z_m: 0.12, n: 80}
rig:
  effects:
    tip_mass: {grams: 4}      # hidden from the model under test (configs/robot.yaml has none)
