# Which effects can my data tell apart, and down to what size? -> softcli sweep experiments/sweeps/diagnose-study.yaml
# 12 simulated datasets (bending sweep + circle and square tracking, steady-state points), each with
# one or two effects hidden at a random size, at 0.3 mm tracker noise, each diagnosed: about a
# minute on two cores. Raise `datasets` (200 is a good first study) and add noise levels for a real one.
task: diagnose-study
name: diagnose-study
seed: 0
datasets: 12
effects:                                 # hidden vocabulary: magnitude range [unit of each effect]
  sensor_offset: {magnitude: [0.1, 3.0]}        # |offset| mm, random direction
  frame_rotation: {magnitude: [0.1, 4.0]}       # |yaw| deg, random sign
  modulus_offset: {magnitude: [1.0, 40.0]}      # |delta| kPa, random sign
  chamber_rotation: {magnitude: [0.2, 8.0]}     # |angle| deg, random sign
  regulator_gain: {magnitude: [0.003, 0.1]}     # |gain - 1|, random sign
  tip_mass: {magnitude: [0.1, 6.0]}             # grams
scale: log                               # magnitudes drawn log-uniformly over each range
per_dataset: [1, 2]                      # effects hidden at once
none_fraction: 0.1                       # datasets with nothing hidden
axes:
  noise_mm: {list: [0.3]}                # tracker noise, mm RMS per axis
data: {bending_step_bar: 0.25, tracking_points: 20, dwell_s: 0.3, average_samples: 5, table: points}
