# The simulated rig (--rig sim, the default). It solves its own "true" robot with the solver core
# and adds what a real bench adds: tracker noise and rate, regulator lag and resolution, loads,
# an obstacle, and effects hidden from the model under test (names in docs/interfaces.md).
robot: null                 # the true robot's config file; null = configs/robot.yaml
effects: {}                 # e.g. {modulus_offset: {delta_kpa: -20}, sensor_offset: {offset_mm: [1, 0, 0]}}
tracker:                    # NDI Aurora-like
  rate_hz: 40
  noise_mm: 0.3             # white, RMS per axis
  noise_deg: 0.1            # orientation, RMS per axis
  dropout: 0.0              # probability that a sample is missing
regulator:
  tau_s: 0.03               # first-order lag of each regulator
  resolution_bar: 0.01
obstacle:                   # a cylinder on a surface, axis along z (docs/protocols.md, avoidance)
  enabled: false
  centre_m: [0.04, 0.005]
  radius_m: 0.02
  z_top_m: 0.09             # its end nearer the clamp; it extends height_m further along +z (to 125 mm)
  height_m: 0.035
  mass_g: 17                # light: 50 mN (mu_static m g) starts it sliding
  mu_static: 0.3
  mu_kinetic: 0.25
  contact_stiffness_n_m2: 2.0e4
seed: 0
