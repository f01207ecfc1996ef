# The robot model of docs/model.md: geometry, material, E(p) law, solver settings, effects.
# Units are in the key names. Angles are measured from +x towards +y in the base frame.

robot:                           # single segment, clamped at its base, hanging down
  length_m: 0.115
  outer_radius_m: 0.0115
  lumen_radius_m: 0.005          # 0 = solid section
  density_kg_m3: 1070
  poisson_ratio: 0.5
  gravity_m_s2: [0.0, 0.0, 9.81] # base frame, +z base->tip (the robot hangs)
  pressure_max_bar: 2.0          # per group, gauge; min is 0
chambers:                        # each chamber: angle = group angle + offset; may override radius_m, distance_m
  radius_m: 0.00225              # default for every chamber
  distance_m: 0.00825            # default centre distance from the axis
  groups:                        # group k is driven by pressure p_k; [] = no chambers
    - {angle_deg: 0,   offsets_deg: [-40, 0, 40]}
    - {angle_deg: 120, offsets_deg: [-40, 0, 40]}
    - {angle_deg: 240, offsets_deg: [-40, 0, 40]}
modulus:                         # E(p) = a + b*tanh(c - d*p) + delta  [kPa, p in bar]
  law: tanh                      # tanh | constant
  a_kpa: 216.83
  b_kpa: 44.13
  c: 1.414
  d_per_bar: 1.113
  delta_kpa: 0.0
  constant_kpa: null             # used when law: constant
  pressure: max                  # which scalar of (p1..pn) E depends on: max | mean
solver:                          # Cosserat shooting solver
  steps: 24                      # fixed RK4 steps along the rod (tip error < 2 µm vs 400 steps)
  tol: 1.0e-9                    # shooting tolerance (dimensionless, moment residual * L / EI)
  max_iter: 50
  shearable: true                # false = effectively unshearable (GA scaled by 1e6)
  extensible: true               # false = effectively inextensible (EA scaled by 1e6)
effects: {}                      # filled by calibrate/diagnose; names in docs/interfaces.md
