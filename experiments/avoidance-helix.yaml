# Obstacle avoidance on helices [thesis 4.4.3]: cylindrical and square helix, rise 0.5 mm per
# revolution, 15 turns (40 points per turn), the same cylinder. Region gating repeats every turn
# (region_period: 40): points 17-33 of each turn (cylinder) and 10-30 (square: its corners reach further) face the obstacle.
kind: avoidance
name: avoidance-helix
description: Helices past a movable cylinder with and without softening
dwell_s: 0.1
average_samples: 2
softening_n_m: [-3, -3, 0]
strategies: [none, region, full]
runs:
  - path: {name: cylindrical-helix, shape: cylindrical_helix, radius_m: 0.025, z0_m: 0.12, rise_per_turn_m: 0.0005, turns: 15, points_per_turn: 40, start_deg: 142}
    obstacle: {centre_m: [0.04, 0.005], radius_m: 0.02, height_m: 0.035}
    region_points: [17, 33]
    region_period: 40
  - path: {name: square-helix, shape: square_helix, half_side_m: 0.025, z0_m: 0.12, rise_per_turn_m: 0.0005, turns: 15, points_per_turn: 40, start: 180}
    obstacle: {centre_m: [0.04, -0.002], radius_m: 0.02, height_m: 0.035}
    region_points: [10, 30]
    region_period: 40
