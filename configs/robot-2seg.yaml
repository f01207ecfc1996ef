# A two-segment pneumatic arm (docs/multisegment.md), segment 1 at the clamped base, hanging down.
# Units are in the key names; angles from +x towards +y in the base frame. Groups are numbered
# across the robot: p1..p3 drive segment 1, p4..p6 segment 2 (group k of a segment at its angle_deg).
#
# Dimensions to check (docs/model.md's cross-section: A = pi (R^2 - r_lumen^2) - 9 pi r_c^2):
#   segment 1 = the single-segment robot of configs/robot.yaml: L 115 mm, R 11.5 mm, lumen 5 mm,
#     9 chambers of 2.25 mm radius at 8.25 mm: A = 1.9380e-4 m^2 -> 207.4 g/m x 0.115 m = 23.8 g
#   segment 2, slimmer: L 90 mm, R 9.5 mm, lumen 4 mm, 9 chambers of 1.8 mm radius at 6.75 mm
#     (wall 0.95 mm to the outside, 0.95 mm to the lumen, 1.02 mm between chambers):
#     A = pi (9.5^2 - 4^2) - 9 pi 1.8^2 = 1.4165e-4 m^2 -> 151.6 g/m x 0.090 m = 13.6 g
#   total length 205 mm, total mass 37.5 g (density 1070 kg/m^3, silicone).
robot:
  gravity_m_s2: [0.0, 0.0, 9.81]   # base frame, +z base -> tip (the robot hangs)
  pressure_max_bar: 2.0            # every group, gauge; min is 0
segments:
  - name: proximal
    length_m: 0.115
    outer_radius_m: 0.0115
    lumen_radius_m: 0.005
    density_kg_m3: 1070
    poisson_ratio: 0.5
    chambers:
      radius_m: 0.00225
      distance_m: 0.00825
      groups:                      # p1, p2, p3
        - {angle_deg: 0,   offsets_deg: [-40, 0, 40]}
        - {angle_deg: 120, offsets_deg: [-40, 0, 40]}
        - {angle_deg: 240, offsets_deg: [-40, 0, 40]}
    modulus: {law: tanh, a_kpa: 216.83, b_kpa: 44.13, c: 1.414, d_per_bar: 1.113, delta_kpa: 0.0, pressure: max}
  - name: distal
    length_m: 0.090
    outer_radius_m: 0.0095
    lumen_radius_m: 0.004
    density_kg_m3: 1070
    poisson_ratio: 0.5
    chambers:
      radius_m: 0.0018
      distance_m: 0.00675
      groups:                      # p4, p5, p6
        - {angle_deg: 0,   offsets_deg: [-40, 0, 40]}
        - {angle_deg: 120, offsets_deg: [-40, 0, 40]}
        - {angle_deg: 240, offsets_deg: [-40, 0, 40]}
    modulus: {law: tanh, a_kpa: 216.83, b_kpa: 44.13, c: 1.414, d_per_bar: 1.113, delta_kpa: 0.0, pressure: max}
solver:
  steps: 24                        # RK4 steps per segment
  tol: 1.0e-9
  max_iter: 50
  shearable: true
  extensible: true
