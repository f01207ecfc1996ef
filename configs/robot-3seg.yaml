# A three-segment pneumatic arm (docs/multisegment.md): configs/robot-2seg.yaml's two segments and a
# third, slimmer one at the tip. Groups are numbered across the robot: p1..p3 segment 1 (at the base),
# p4..p6 segment 2, p7..p9 segment 3.
#
# Dimensions to check (A = pi (R^2 - r_lumen^2) - 9 pi r_c^2, density 1070 kg/m^3):
#   segment 1: L 115 mm, R 11.5 mm, lumen 5 mm, chambers 2.25 mm at 8.25 mm: A = 1.9380e-4 m^2, 23.8 g
#   segment 2: L  90 mm, R  9.5 mm, lumen 4 mm, chambers 1.80 mm at 6.75 mm: A = 1.4165e-4 m^2, 13.6 g
#   segment 3: L  70 mm, R  7.5 mm, lumen 3 mm, chambers 1.40 mm at 5.25 mm: A = 0.9302e-4 m^2,  7.0 g
#     (walls 0.85 mm to the outside and to the lumen, 0.79 mm between chambers)
#   total length 275 mm, total mass 44.4 g.
robot:
  gravity_m_s2: [0.0, 0.0, 9.81]
  pressure_max_bar: 2.0
segments:
  - name: proximal
    length_m: 0.115
    outer_radius_m: 0.0115
    lumen_radius_m: 0.005
    density_kg_m3: 1070
    chambers:
      radius_m: 0.00225
      distance_m: 0.00825
      groups:                      # p1, p2, p3
        - {angle_deg: 0,   offsets_deg: [-40, 0, 40]}
        - {angle_deg: 120, offsets_deg: [-40, 0, 40]}
        - {angle_deg: 240, offsets_deg: [-40, 0, 40]}
  - name: middle
    length_m: 0.090
    outer_radius_m: 0.0095
    lumen_radius_m: 0.004
    density_kg_m3: 1070
    chambers:
      radius_m: 0.0018
      distance_m: 0.00675
      groups:                      # p4, p5, p6
        - {angle_deg: 0,   offsets_deg: [-40, 0, 40]}
        - {angle_deg: 120, offsets_deg: [-40, 0, 40]}
        - {angle_deg: 240, offsets_deg: [-40, 0, 40]}
  - name: distal
    length_m: 0.070
    outer_radius_m: 0.0075
    lumen_radius_m: 0.003
    density_kg_m3: 1070
    chambers:
      radius_m: 0.0014
      distance_m: 0.00525
      groups:                      # p7, p8, p9
        - {angle_deg: 60,  offsets_deg: [-40, 0, 40]}
        - {angle_deg: 180, offsets_deg: [-40, 0, 40]}
        - {angle_deg: 300, offsets_deg: [-40, 0, 40]}
solver:
  steps: 24                        # RK4 steps per segment
  tol: 1.0e-9
  max_iter: 50
