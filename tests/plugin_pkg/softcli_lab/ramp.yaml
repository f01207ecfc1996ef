# The lab's ramp on softcli's simulated rig, with its tracker shear hidden (the gallery's protocol).
kind: ramp
name: ramp-gallery
steps: 4
p_max_bar: 1.0
dwell_s: 0.1
average_samples: 2
rig:
  effects: {tracker_shear: {shear: 0.05}}
  tracker: {noise_mm: 0.0, noise_deg: 0.0}
