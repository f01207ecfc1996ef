# Obstacle avoidance by softening [thesis 4.4.3]: k_x = k_y = -3 N/m on points 25-55 of the square
# and 35-65 of the circle (the thesis's regions), the cylinder r = 20 mm, h = 35 mm at (0.04, 0.005) m
# (circle, cylindrical helix) and (0.04, -0.002) m (square, square helix); the four paths of the
# thesis: circle R = 25 mm, square side 50 mm, and the two helices (rise 0.5 mm per turn, 15 turns).
# Not stated by the thesis, assumed here: the height (the tracking height z = 0.11 m; the helices rise
# from it), 80 points per path or per helix turn, and the helices' region (the planar path's points
# of each turn, region_period 80).
# Strategies: none (k = 0), region-gated softening, full-path softening. The circle starts at 142 deg
# and the square at the middle of its -x side so that those points face the obstacle.
# The thesis reports where the obstacle ended up (data/thesis/measurements.yaml, group avoidance): the
# displacements those positions give are what a run's obstacle displacement compares with
# (docs/thesis.md).
kind: avoidance
# The controller's model (configs/robot.yaml) cannot reach these waypoints at z = 0.11 m; the thesis
# drove them with that model's IK anyway (nearest admissible pressures), so this file runs them as published.
allow_unreachable: true
# The thesis's own virtual-spring law (the seed law): its steady state is what Tables 5-6 and the holding
# RMSEs measured. (The observer law estimates the tip force from the model; with a model 3x too soft it
# reads the mismatch as a load and runs away, see docs/thesis.md.)
law: seed
name: thesis-avoidance
description: Region-gated softening around a movable cylinder (thesis 4.4.3)
reference_data: data/thesis/measurements.yaml
rig: {robot: configs/robot-thesis.yaml}
dwell_s: 0.25
average_samples: 3
softening_n_m: [-3, -3, 0]
strategies: [none, region, full]
runs:
  - path: {name: circle, shape: circle, radius_m: 0.025, z_m: 0.11, n: 80, start_deg: 142}
    obstacle: {centre_m: [0.04, 0.005], radius_m: 0.02, height_m: 0.035}
    region_points: [35, 65]
  - path: {name: square, shape: square, half_side_m: 0.025, z_m: 0.11, n: 80, start: 180}
    obstacle: {centre_m: [0.04, -0.002], radius_m: 0.02, height_m: 0.035}
    region_points: [25, 55]
  - path: {name: cylindrical-helix, shape: cylindrical_helix, radius_m: 0.025, z0_m: 0.11, rise_per_turn_m: 0.0005, turns: 15, points_per_turn: 80, start_deg: 142}
    obstacle: {centre_m: [0.04, 0.005], radius_m: 0.02, height_m: 0.035}
    region_points: [35, 65]
    region_period: 80
  - path: {name: square-helix, shape: square_helix, half_side_m: 0.025, z0_m: 0.11, rise_per_turn_m: 0.0005, turns: 15, points_per_turn: 80, start: 180}
    obstacle: {centre_m: [0.04, -0.002], radius_m: 0.02, height_m: 0.035}
    region_points: [25, 55]
    region_period: 80
