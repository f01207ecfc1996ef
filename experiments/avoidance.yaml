# Obstacle avoidance by softening [thesis 4.4.3, 5.3] -> softcli avoid
# Circle R = 25 mm and square side 50 mm in x-y (z = 0.12 m), cylinder r = 20 mm, h = 35 mm at
# (0.04, 0.005) m (circle) or (0.04, -0.002) m (square). Strategies: none (k = 0), region-gated
# softening k_x = k_y = -3 N/m on points 35-65 (circle) or 25-55 (square), and full-path softening.
# The circle starts at 142 deg and the square at the middle of its -x side, so that points 35-65
# and 25-55 face the obstacle, as in the seed's figures.
kind: avoidance
name: avoidance
description: Region-gated softening around a movable cylinder
dwell_s: 0.25
average_samples: 3
softening_n_m: [-3, -3, 0]
strategies: [none, region, full]
runs:
  - path: {name: circle, shape: circle, radius_m: 0.025, z_m: 0.12, n: 80, start_deg: 142}
    obstacle: {centre_m: [0.04, 0.005], radius_m: 0.02, height_m: 0.035}
    region_points: [35, 65]
  - path: {name: square, shape: square, half_side_m: 0.025, z_m: 0.12, n: 80, start: 180}
    obstacle: {centre_m: [0.04, -0.002], radius_m: 0.02, height_m: 0.035}
    region_points: [25, 55]
