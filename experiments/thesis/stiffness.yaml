# Directional loading as the thesis published it [thesis 4.3, Tables 5 and 6] -> softcli run
# The thesis's loads (25/50 g hung from the tip; 10/20/30 g over a pulley along +x or +y), its
# configurations and 3 repeats, and its gains that the controller's model admits. The robot is the
# thesis robot as identified from its own measurements (configs/robot-thesis.yaml, through `rig:`
# below); the controller knows only the thesis model (configs/robot.yaml, the default --config).
#
# !!! THE THESIS'S SOFTENING GAINS ARE NOT IN THIS FILE: k_z = -20 N/m and k = -5 N/m (x, y) are
# !!! refused by the controller on configs/robot.yaml (K_nat + K_d not positive definite at some or all
# !!! of their configurations: docs/thesis.md lists where, with the smallest admissible gains). They are
# !!! kept, unchanged, in stiffness-softening.yaml, which the run refuses before anything moves (exit 2).
#
# Hold: 10 s under each load, the deflection the mean of the last 5 s: the thesis's deflection settles
# within about 5 s (Section 4.3.2, Fig. 22(e)).
#
# Law: the thesis's own (`law: seed`, its virtual-spring iteration), as published. With configs/robot.yaml's
# compliance (C_ff about 0.2 m/N laterally) its loop gain C_ff K_d reaches 1 at k = 5 N/m, so at the
# lateral gains it oscillates or runs to the bounds: that is what the thesis's law does with the thesis's
# model, and the run shows it (docs/thesis.md). The observer law (softcli's default) is no closer: it
# reads a model 3x too soft as a load (slopes that grow with k or go negative). Loads are not scaled.
kind: stiffness
name: thesis-stiffness
description: Thesis Tables 5-6 protocol (admissible gains) on the identified thesis robot
reference_data: data/thesis/measurements.yaml
rig: {robot: configs/robot-thesis.yaml}
law: seed
repeats: 3
hold_s: 10.0
settle_fraction: 0.5
configurations:
  - {name: z-p08, pressures_bar: [0.8, 0, 0], axis: z, gains_n_m: [0, 20, 40], loads_g: [25, 50], load: hanging}
  - {name: z-p10, pressures_bar: [1.0, 0, 0], axis: z, gains_n_m: [0, 20, 40], loads_g: [25, 50], load: hanging}
  - {name: x-p1, pressures_bar: [0.5, 0, 0], axis: x, gains_n_m: [0, 5, 10], loads_g: [10, 20, 30]}
  - {name: y-p1, pressures_bar: [0.5, 0, 0], axis: y, gains_n_m: [0, 5, 10], loads_g: [10, 20, 30]}
  - {name: x-p2, pressures_bar: [0, 0.5, 0], axis: x, gains_n_m: [0, 5, 10], loads_g: [10, 20, 30]}
  - {name: y-p2, pressures_bar: [0, 0.5, 0], axis: y, gains_n_m: [0, 5, 10], loads_g: [10, 20, 30]}
