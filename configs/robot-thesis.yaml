# The robot identified by `softcli diagnose data/thesis/measurements.yaml` from summary evidence: the thesis model
# (configs/robot.yaml) plus the effects below, fitted on the groups table6-config1, tracking-circle.
# Held-out gap (geometric-mean factor of predicted / measured, over the rows with a steady state): 2.53 before, 1.68 after.
#   stiffness_scale: factor = 3.28 ± 1.15
robot:
  length_m: 0.115
  outer_radius_m: 0.0115
  lumen_radius_m: 0.005
  density_kg_m3: 1070.0
  poisson_ratio: 0.5
  gravity_m_s2:
  - 0.0
  - 0.0
  - 9.81
  pressure_max_bar: 2.0
chambers:
  radius_m: 0.00225
  distance_m: 0.00825
  groups:
  - angle_deg: 0.0
    offsets_deg:
    - -40.0
    - 0.0
    - 40.0
  - angle_deg: 120.0
    offsets_deg:
    - -40.0
    - 0.0
    - 40.0
  - angle_deg: 240.0
    offsets_deg:
    - -40.0
    - 0.0
    - 40.0
modulus:
  law: tanh
  a_kpa: 216.83
  b_kpa: 44.13
  c: 1.414
  d_per_bar: 1.113
  delta_kpa: 0.0
  constant_kpa: null
  pressure: max
solver:
  steps: 24
  tol: 1.0e-09
  max_iter: 50
  shearable: true
  extensible: true
effects:
  stiffness_scale:
    factor: 3.27505
