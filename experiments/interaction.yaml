# Active interaction [thesis 4.4.1] -> softcli interact
# Pose p = (0.5, 0, 0); K = diag(10,0,0), diag(0,10,0), diag(0,0,10) in turn, each with a push
# along its own axis: +push, release, -push, release (about 25 s in all). On the simulated rig
# the push is a scripted force profile; on hardware it is a finger.
kind: interaction
name: interaction
description: Scripted perturbations at a fixed pose with stiffness in one axis at a time
pressures_bar: [0.5, 0, 0]
stages:
  - {gains_n_m: [10, 0, 0], axis: x, amplitude_n: 0.03, duration_s: 8.4}
  - {gains_n_m: [0, 10, 0], axis: y, amplitude_n: 0.03, duration_s: 8.4}
  - {gains_n_m: [0, 0, 10], axis: z, amplitude_n: 0.1, duration_s: 8.4}
