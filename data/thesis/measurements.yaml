# The thesis robot's published measurements, as summary evidence for softcli.analysis.evidence.
#
# Facts only: every number below is one the thesis reports from its physical robot (or, for the
# solver timings, from its own software), with the conditions needed to predict it, its unit and
# where it is reported. Nothing here is fitted or derived by softcli.
#
# Conventions (softcli's, see README "Experiments"):
#  - pressures_bar: commanded gauge pressures (p1, p2, p3) of the three groups (0 deg, 120 deg, 240 deg);
#  - loads in grams (force = grams * 9.81e-3 N); gains in N/m; lengths in m unless the key says mm;
#  - +z points from the clamped base to the tip (the robot hangs), so a hanging weight pulls along +z;
#  - delta_e_kpa: the uniform offset the thesis added to its bending-test fit of E(p) (e_law_fit
#    below) in the model that computed the pressures; -30 is the law of configs/robot.yaml;
#  - compliance_slope: slope of tip deflection along `axis` against the load [mm/g], the load
#    along +axis (lateral: over a pulley; z: a weight hung from the tip), gain k on that axis only,
#    the thesis's virtual-spring controller running with its own (nominal) model;
#  - tracking_rmse / holding_rmse: RMSE of the measured tip against the desired waypoints [mm].
#  - `group:` names the table/experiment an entry belongs to (for choosing fit and held-out sets).
schema: softcli-evidence/1
description: Measurements of the pneumatic soft continuum robot of the thesis (single segment, 3 groups)
e_law_fit: {a_kpa: 246.83, b_kpa: 44.13, c: 1.414, d_per_bar: 1.113}   # thesis, Eq. 24 (bending tests)
notes:
  - "Table 5, configuration 2, k_z = -20: the table gives 0.25 mm/g with a variation ratio of 20.83 %, but 0.25 / 0.16 is +56.25 %; a ratio of 20.83 % would mean 0.193 mm/g. Which of the two is the misprint is not known."
  - "Section 4.3.2's text for Table 5 names the gains k_z = -5 and k_z = 10 for the compliances 0.13 / 0.06 (configuration 1) and 0.25 / 0.08 (configuration 2); Table 5 and the protocol give k_z = -20 and k_z = 40. The entries use the table's gains."
  - "Section 4.3.2 reports that at k_z = 0 under the 50 g weight p1 settled at about 0.5 bar, although the z configurations are stated as p1 = 0.8 and 1.0 bar."
  - "The compliance slopes are the thesis's load-displacement slopes from the mean of three repeats; whether the line was forced through the unloaded point is not stated."
  - "Only the circle RMSEs at delta_e_kpa = 0 (5.52 mm) and -30 (3.09 mm) are stated as numbers; the -15 and -45 kPa values appear only in a figure (Fig. 18(d)) and are not given here."
  - "The holding experiments do not state the height z of the line and circle; the tracking height 0.11 m is assumed (z_assumed: true). The line and circle holding runs are taken as 80 waypoints (the text refers to points near index 20, 40 and 60)."
  - "Circle holding with in-plane load: the thesis says the pulley's force direction varies with the robot pose; the pulley's position is not stated. A fixed pulley point 0.3 m out along +x in the plane of the circle is assumed (point_assumed: true)."
  - "Bending-angle errors: the thesis does not say whether the mean is of absolute or signed errors, nor whether they belong to E(p) or E*(p); Section 5.1 calls the model that overestimates single-group bending the final model, so delta_e_kpa = -30 is assumed."
  - "Holding RMSE: the thesis calls the circle under 20 g in-plane load a 3D RMSE; the others are taken as the same 3D (Euclidean) RMSE."
  - "Solver timings are of the thesis's software on an Intel Core i7-13700K workstation (Windows 11), not measurements of the robot; carried as context."
evidence:
  # ---------------------------------------------------------------- Table 6: lateral compliance
  # configuration 1: p = (0.5, 0, 0); configuration 2: p = (0, 0.5, 0); loads 10, 20, 30 g along +axis
  - {id: t6-c1-x-km5, group: table6-config1, kind: compliance_slope, pressures_bar: [0.5, 0, 0], axis: x, gain_n_m: -5, loads_g: [10, 20, 30], load: pulley, delta_e_kpa: -30, value: 1.59, unit: mm/g, source: "thesis, Table 6"}
  - {id: t6-c1-x-k0, group: table6-config1, kind: compliance_slope, pressures_bar: [0.5, 0, 0], axis: x, gain_n_m: 0, loads_g: [10, 20, 30], load: pulley, delta_e_kpa: -30, value: 0.62, unit: mm/g, source: "thesis, Table 6"}
  - {id: t6-c1-x-k5, group: table6-config1, kind: compliance_slope, pressures_bar: [0.5, 0, 0], axis: x, gain_n_m: 5, loads_g: [10, 20, 30], load: pulley, delta_e_kpa: -30, value: 0.43, unit: mm/g, source: "thesis, Table 6"}
  - {id: t6-c1-x-k10, group: table6-config1, kind: compliance_slope, pressures_bar: [0.5, 0, 0], axis: x, gain_n_m: 10, loads_g: [10, 20, 30], load: pulley, delta_e_kpa: -30, value: 0.33, unit: mm/g, source: "thesis, Table 6"}
  - {id: t6-c1-y-km5, group: table6-config1, kind: compliance_slope, pressures_bar: [0.5, 0, 0], axis: y, gain_n_m: -5, loads_g: [10, 20, 30], load: pulley, delta_e_kpa: -30, value: 1.55, unit: mm/g, source: "thesis, Table 6"}
  - {id: t6-c1-y-k0, group: table6-config1, kind: compliance_slope, pressures_bar: [0.5, 0, 0], axis: y, gain_n_m: 0, loads_g: [10, 20, 30], load: pulley, delta_e_kpa: -30, value: 0.70, unit: mm/g, source: "thesis, Table 6"}
  - {id: t6-c1-y-k5, group: table6-config1, kind: compliance_slope, pressures_bar: [0.5, 0, 0], axis: y, gain_n_m: 5, loads_g: [10, 20, 30], load: pulley, delta_e_kpa: -30, value: 0.55, unit: mm/g, source: "thesis, Table 6"}
  - {id: t6-c1-y-k10, group: table6-config1, kind: compliance_slope, pressures_bar: [0.5, 0, 0], axis: y, gain_n_m: 10, loads_g: [10, 20, 30], load: pulley, delta_e_kpa: -30, value: 0.40, unit: mm/g, source: "thesis, Table 6"}
  - {id: t6-c2-x-km5, group: table6-config2, kind: compliance_slope, pressures_bar: [0, 0.5, 0], axis: x, gain_n_m: -5, loads_g: [10, 20, 30], load: pulley, delta_e_kpa: -30, value: 1.29, unit: mm/g, source: "thesis, Table 6"}
  - {id: t6-c2-x-k0, group: table6-config2, kind: compliance_slope, pressures_bar: [0, 0.5, 0], axis: x, gain_n_m: 0, loads_g: [10, 20, 30], load: pulley, delta_e_kpa: -30, value: 0.67, unit: mm/g, source: "thesis, Table 6"}
  - {id: t6-c2-x-k5, group: table6-config2, kind: compliance_slope, pressures_bar: [0, 0.5, 0], axis: x, gain_n_m: 5, loads_g: [10, 20, 30], load: pulley, delta_e_kpa: -30, value: 0.54, unit: mm/g, source: "thesis, Table 6"}
  - {id: t6-c2-x-k10, group: table6-config2, kind: compliance_slope, pressures_bar: [0, 0.5, 0], axis: x, gain_n_m: 10, loads_g: [10, 20, 30], load: pulley, delta_e_kpa: -30, value: 0.39, unit: mm/g, source: "thesis, Table 6"}
  - {id: t6-c2-y-km5, group: table6-config2, kind: compliance_slope, pressures_bar: [0, 0.5, 0], axis: y, gain_n_m: -5, loads_g: [10, 20, 30], load: pulley, delta_e_kpa: -30, value: 0.98, unit: mm/g, source: "thesis, Table 6"}
  - {id: t6-c2-y-k0, group: table6-config2, kind: compliance_slope, pressures_bar: [0, 0.5, 0], axis: y, gain_n_m: 0, loads_g: [10, 20, 30], load: pulley, delta_e_kpa: -30, value: 0.60, unit: mm/g, source: "thesis, Table 6"}
  - {id: t6-c2-y-k5, group: table6-config2, kind: compliance_slope, pressures_bar: [0, 0.5, 0], axis: y, gain_n_m: 5, loads_g: [10, 20, 30], load: pulley, delta_e_kpa: -30, value: 0.42, unit: mm/g, source: "thesis, Table 6"}
  - {id: t6-c2-y-k10, group: table6-config2, kind: compliance_slope, pressures_bar: [0, 0.5, 0], axis: y, gain_n_m: 10, loads_g: [10, 20, 30], load: pulley, delta_e_kpa: -30, value: 0.31, unit: mm/g, source: "thesis, Table 6"}
  # variation ratios of Table 6 (compliance at k relative to k = 0 on the same axis and configuration)
  - {id: t6-c1-x-km5-ratio, group: table6-ratios, kind: compliance_variation, pressures_bar: [0.5, 0, 0], axis: x, gain_n_m: -5, value: 156.45, unit: percent, source: "thesis, Table 6"}
  - {id: t6-c1-x-k5-ratio, group: table6-ratios, kind: compliance_variation, pressures_bar: [0.5, 0, 0], axis: x, gain_n_m: 5, value: -30.65, unit: percent, source: "thesis, Table 6"}
  - {id: t6-c1-x-k10-ratio, group: table6-ratios, kind: compliance_variation, pressures_bar: [0.5, 0, 0], axis: x, gain_n_m: 10, value: -46.77, unit: percent, source: "thesis, Table 6"}
  - {id: t6-c1-y-km5-ratio, group: table6-ratios, kind: compliance_variation, pressures_bar: [0.5, 0, 0], axis: y, gain_n_m: -5, value: 121.43, unit: percent, source: "thesis, Table 6"}
  - {id: t6-c1-y-k5-ratio, group: table6-ratios, kind: compliance_variation, pressures_bar: [0.5, 0, 0], axis: y, gain_n_m: 5, value: -21.43, unit: percent, source: "thesis, Table 6"}
  - {id: t6-c1-y-k10-ratio, group: table6-ratios, kind: compliance_variation, pressures_bar: [0.5, 0, 0], axis: y, gain_n_m: 10, value: -42.86, unit: percent, source: "thesis, Table 6"}
  - {id: t6-c2-x-km5-ratio, group: table6-ratios, kind: compliance_variation, pressures_bar: [0, 0.5, 0], axis: x, gain_n_m: -5, value: 92.53, unit: percent, source: "thesis, Table 6"}
  - {id: t6-c2-x-k5-ratio, group: table6-ratios, kind: compliance_variation, pressures_bar: [0, 0.5, 0], axis: x, gain_n_m: 5, value: -19.40, unit: percent, source: "thesis, Table 6"}
  - {id: t6-c2-x-k10-ratio, group: table6-ratios, kind: compliance_variation, pressures_bar: [0, 0.5, 0], axis: x, gain_n_m: 10, value: -41.79, unit: percent, source: "thesis, Table 6"}
  - {id: t6-c2-y-km5-ratio, group: table6-ratios, kind: compliance_variation, pressures_bar: [0, 0.5, 0], axis: y, gain_n_m: -5, value: 63.33, unit: percent, source: "thesis, Table 6"}
  - {id: t6-c2-y-k5-ratio, group: table6-ratios, kind: compliance_variation, pressures_bar: [0, 0.5, 0], axis: y, gain_n_m: 5, value: -30.00, unit: percent, source: "thesis, Table 6"}
  - {id: t6-c2-y-k10-ratio, group: table6-ratios, kind: compliance_variation, pressures_bar: [0, 0.5, 0], axis: y, gain_n_m: 10, value: -48.33, unit: percent, source: "thesis, Table 6"}
  # ---------------------------------------------------------------- Table 5: vertical compliance
  # configuration 1: p = (0.8, 0, 0); configuration 2: p = (1.0, 0, 0); 25 and 50 g hung from the tip (+z)
  - {id: t5-c1-z-km20, group: table5, kind: compliance_slope, pressures_bar: [0.8, 0, 0], axis: z, gain_n_m: -20, loads_g: [25, 50], load: hanging, delta_e_kpa: -30, value: 0.13, unit: mm/g, source: "thesis, Table 5"}
  - {id: t5-c1-z-k0, group: table5, kind: compliance_slope, pressures_bar: [0.8, 0, 0], axis: z, gain_n_m: 0, loads_g: [25, 50], load: hanging, delta_e_kpa: -30, value: 0.10, unit: mm/g, source: "thesis, Table 5"}
  - {id: t5-c1-z-k20, group: table5, kind: compliance_slope, pressures_bar: [0.8, 0, 0], axis: z, gain_n_m: 20, loads_g: [25, 50], load: hanging, delta_e_kpa: -30, value: 0.08, unit: mm/g, source: "thesis, Table 5"}
  - {id: t5-c1-z-k40, group: table5, kind: compliance_slope, pressures_bar: [0.8, 0, 0], axis: z, gain_n_m: 40, loads_g: [25, 50], load: hanging, delta_e_kpa: -30, value: 0.06, unit: mm/g, source: "thesis, Table 5"}
  - {id: t5-c2-z-km20, group: table5, kind: compliance_slope, pressures_bar: [1.0, 0, 0], axis: z, gain_n_m: -20, loads_g: [25, 50], load: hanging, delta_e_kpa: -30, value: 0.25, unit: mm/g, source: "thesis, Table 5", note: "the table's ratio (20.83 %) does not match 0.25 / 0.16; see the file's notes"}
  - {id: t5-c2-z-k0, group: table5, kind: compliance_slope, pressures_bar: [1.0, 0, 0], axis: z, gain_n_m: 0, loads_g: [25, 50], load: hanging, delta_e_kpa: -30, value: 0.16, unit: mm/g, source: "thesis, Table 5"}
  - {id: t5-c2-z-k20, group: table5, kind: compliance_slope, pressures_bar: [1.0, 0, 0], axis: z, gain_n_m: 20, loads_g: [25, 50], load: hanging, delta_e_kpa: -30, value: 0.11, unit: mm/g, source: "thesis, Table 5"}
  - {id: t5-c2-z-k40, group: table5, kind: compliance_slope, pressures_bar: [1.0, 0, 0], axis: z, gain_n_m: 40, loads_g: [25, 50], load: hanging, delta_e_kpa: -30, value: 0.08, unit: mm/g, source: "thesis, Table 5"}
  - {id: t5-c1-z-km20-ratio, group: table5-ratios, kind: compliance_variation, pressures_bar: [0.8, 0, 0], axis: z, gain_n_m: -20, value: 30.00, unit: percent, source: "thesis, Table 5"}
  - {id: t5-c1-z-k20-ratio, group: table5-ratios, kind: compliance_variation, pressures_bar: [0.8, 0, 0], axis: z, gain_n_m: 20, value: -20.00, unit: percent, source: "thesis, Table 5"}
  - {id: t5-c1-z-k40-ratio, group: table5-ratios, kind: compliance_variation, pressures_bar: [0.8, 0, 0], axis: z, gain_n_m: 40, value: -40.00, unit: percent, source: "thesis, Table 5"}
  - {id: t5-c2-z-km20-ratio, group: table5-ratios, kind: compliance_variation, pressures_bar: [1.0, 0, 0], axis: z, gain_n_m: -20, value: 20.83, unit: percent, source: "thesis, Table 5", note: "inconsistent with 0.25 / 0.16 mm/g (+56.25 %)"}
  - {id: t5-c2-z-k20-ratio, group: table5-ratios, kind: compliance_variation, pressures_bar: [1.0, 0, 0], axis: z, gain_n_m: 20, value: -31.25, unit: percent, source: "thesis, Table 5"}
  - {id: t5-c2-z-k40-ratio, group: table5-ratios, kind: compliance_variation, pressures_bar: [1.0, 0, 0], axis: z, gain_n_m: 40, value: -50.00, unit: percent, source: "thesis, Table 5"}
  # ---------------------------------------------------------------- tracking (open loop: pressures from the model's IK)
  - {id: track-circle-de0, group: tracking-circle, kind: tracking_rmse, path: {shape: circle, radius_m: 0.030, z_m: 0.11, n: 80}, delta_e_kpa: 0, value: 5.52, unit: mm, source: "thesis, Section 4.2.2"}
  - {id: track-circle-de-30, group: tracking-circle, kind: tracking_rmse, path: {shape: circle, radius_m: 0.030, z_m: 0.11, n: 80}, delta_e_kpa: -30, value: 3.09, unit: mm, source: "thesis, Section 4.2.2"}
  - {id: track-square, group: tracking-validation, kind: tracking_rmse, path: {shape: square, half_side_m: 0.030, z_m: 0.11, n: 80}, delta_e_kpa: -30, value: 3.02, unit: mm, source: "thesis, Section 4.2.3"}
  - {id: track-heart, group: tracking-validation, kind: tracking_rmse, path: {shape: heart, width_m: 0.060, height_m: 0.055, z_m: 0.11, n: 80}, delta_e_kpa: -30, value: 2.84, unit: mm, source: "thesis, Section 4.2.3", note: "the thesis gives the heart as about 180 mm long; softcli's heart of 60 x 55 mm is 193 mm long"}
  # ---------------------------------------------------------------- bending-angle tests (0 to 2.0 bar in 0.1 bar steps)
  - {id: bend-single, group: bending, kind: bending_angle_error, actuation: single, pressures_max_bar: 2.0, step_bar: 0.1, delta_e_kpa: -30, value: 12.61, unit: deg, source: "thesis, Section 4.2.2 and Fig. 18(a)", note: "mean error of the model's bending angle against the measured one, one group pressurised at a time; the model overestimates the bending (Section 5.1)"}
  - {id: bend-dual, group: bending, kind: bending_angle_error, actuation: dual, pressures_max_bar: 2.0, step_bar: 0.1, delta_e_kpa: -30, value: 3.38, unit: deg, source: "thesis, Section 4.2.2", note: "mean error of the model's bending angle against the measured one, two groups at equal pressure"}
  # ---------------------------------------------------------------- trajectory holding under load (Section 4.4.2)
  # line: half-length 0.035 m along x, load over a pulley along +x, gain k_x
  - {id: hold-line-10g-k0, group: holding-k0, kind: holding_rmse, path: {shape: line, half_length_m: 0.035, z_m: 0.11, n: 80, axis: x, back_and_forth: true}, z_assumed: true, load: {kind: pulley, direction: [1, 0, 0]}, load_g: 10, gains_n_m: [0, 0, 0], delta_e_kpa: -30, value: 10.8, unit: mm, source: "thesis, Section 4.4.2 and Fig. 29"}
  - {id: hold-line-10g-k5, group: holding-gain, kind: holding_rmse, path: {shape: line, half_length_m: 0.035, z_m: 0.11, n: 80, axis: x, back_and_forth: true}, z_assumed: true, load: {kind: pulley, direction: [1, 0, 0]}, load_g: 10, gains_n_m: [5, 0, 0], delta_e_kpa: -30, value: 5.9, unit: mm, source: "thesis, Section 4.4.2 and Fig. 29"}
  - {id: hold-line-20g-k0, group: holding-k0, kind: holding_rmse, path: {shape: line, half_length_m: 0.035, z_m: 0.11, n: 80, axis: x, back_and_forth: true}, z_assumed: true, load: {kind: pulley, direction: [1, 0, 0]}, load_g: 20, gains_n_m: [0, 0, 0], delta_e_kpa: -30, value: 20.7, unit: mm, source: "thesis, Section 4.4.2 and Fig. 29"}
  - {id: hold-line-20g-k5, group: holding-gain, kind: holding_rmse, path: {shape: line, half_length_m: 0.035, z_m: 0.11, n: 80, axis: x, back_and_forth: true}, z_assumed: true, load: {kind: pulley, direction: [1, 0, 0]}, load_g: 20, gains_n_m: [5, 0, 0], delta_e_kpa: -30, value: 13.0, unit: mm, source: "thesis, Section 4.4.2 and Fig. 29"}
  # circle R = 0.025 m in x-y, in-plane load whose direction follows the pose, k_x = k_y
  - {id: hold-circle-10g-k0, group: holding-k0, kind: holding_rmse, path: {shape: circle, radius_m: 0.025, z_m: 0.11, n: 80}, z_assumed: true, load: {kind: pulley_point, point_m: [0.3, 0, 0.11]}, point_assumed: true, load_g: 10, gains_n_m: [0, 0, 0], delta_e_kpa: -30, value: 11.93, unit: mm, source: "thesis, Section 4.4.2 and Fig. 32"}
  - {id: hold-circle-10g-k5, group: holding-gain, kind: holding_rmse, path: {shape: circle, radius_m: 0.025, z_m: 0.11, n: 80}, z_assumed: true, load: {kind: pulley_point, point_m: [0.3, 0, 0.11]}, point_assumed: true, load_g: 10, gains_n_m: [5, 5, 0], delta_e_kpa: -30, value: 6.69, unit: mm, source: "thesis, Section 4.4.2 and Fig. 32"}
  - {id: hold-circle-20g-k0, group: holding-k0, kind: holding_rmse, path: {shape: circle, radius_m: 0.025, z_m: 0.11, n: 80}, z_assumed: true, load: {kind: pulley_point, point_m: [0.3, 0, 0.11]}, point_assumed: true, load_g: 20, gains_n_m: [0, 0, 0], delta_e_kpa: -30, value: 22.27, unit: mm, source: "thesis, Section 4.4.2 and Fig. 32"}
  - {id: hold-circle-20g-k3.75, group: holding-gain, kind: holding_rmse, path: {shape: circle, radius_m: 0.025, z_m: 0.11, n: 80}, z_assumed: true, load: {kind: pulley_point, point_m: [0.3, 0, 0.11]}, point_assumed: true, load_g: 20, gains_n_m: [3.75, 3.75, 0], delta_e_kpa: -30, value: 14.33, unit: mm, source: "thesis, Section 4.4.2 and Fig. 32", note: "the lowest RMSE of the 20 g series"}
  - {id: hold-circle-20g-k5, group: holding-gain, kind: holding_rmse, path: {shape: circle, radius_m: 0.025, z_m: 0.11, n: 80}, z_assumed: true, load: {kind: pulley_point, point_m: [0.3, 0, 0.11]}, point_assumed: true, load_g: 20, gains_n_m: [5, 5, 0], delta_e_kpa: -30, value: 15.32, unit: mm, source: "thesis, Section 4.4.2 and Fig. 32"}
  # the same circle under a 20 g weight hung from the tip (+z), gain k_z
  - {id: hold-vertical-20g-k0, group: holding-k0, kind: holding_rmse, path: {shape: circle, radius_m: 0.025, z_m: 0.11, n: 80}, z_assumed: true, load: {kind: hanging}, load_g: 20, gains_n_m: [0, 0, 0], delta_e_kpa: -30, value: 9.19, unit: mm, source: "thesis, Section 4.4.2 and Fig. 35"}
  - {id: hold-vertical-20g-k10, group: holding-gain, kind: holding_rmse, path: {shape: circle, radius_m: 0.025, z_m: 0.11, n: 80}, z_assumed: true, load: {kind: hanging}, load_g: 20, gains_n_m: [0, 0, 10], delta_e_kpa: -30, value: 8.02, unit: mm, source: "thesis, Section 4.4.2 and Fig. 35"}
  - {id: hold-vertical-20g-k20, group: holding-gain, kind: holding_rmse, path: {shape: circle, radius_m: 0.025, z_m: 0.11, n: 80}, z_assumed: true, load: {kind: hanging}, load_g: 20, gains_n_m: [0, 0, 20], delta_e_kpa: -30, value: 7.30, unit: mm, source: "thesis, Section 4.4.2 and Fig. 35"}
  # Welch t-test p-values the text states as numbers (others are given only as p < 0.001 or p < 0.05)
  - {id: hold-line-20g-p-k3.75-k5, group: holding-statistics, kind: p_value, experiment: holding-line, load_g: 20, compared_gains_n_m: [3.75, 5], value: 0.85, unit: "1", source: "thesis, Section 4.4.2"}
  - {id: hold-circle-20g-p-k3.75-k5, group: holding-statistics, kind: p_value, experiment: holding-circle, load_g: 20, compared_gains_n_m: [3.75, 5], value: 0.15, unit: "1", source: "thesis, Section 4.4.2"}
  - {id: hold-vertical-p-k0-k10, group: holding-statistics, kind: p_value, experiment: holding-vertical, load_g: 20, compared_gains_n_m: [0, 10], value: 0.16, unit: "1", source: "thesis, Section 4.4.2"}
  - {id: hold-vertical-p-k10-k20, group: holding-statistics, kind: p_value, experiment: holding-vertical, load_g: 20, compared_gains_n_m: [10, 20], value: 0.44, unit: "1", source: "thesis, Section 4.4.2"}
  # pressures the text reads off its figures (commanded, bar)
  - {id: hold-line-20g-p-idx20-k0, group: holding-pressures, kind: pressure_level, experiment: holding-line, load_g: 20, gains_n_m: [0, 0, 0], waypoint: 20, value: [1.04, 0.57, 0.54], unit: bar, source: "thesis, Section 4.4.2 and Fig. 30"}
  - {id: hold-line-20g-p-idx20-k5, group: holding-pressures, kind: pressure_level, experiment: holding-line, load_g: 20, gains_n_m: [5, 0, 0], waypoint: 20, value: [1.09, 0.48, 0.45], unit: bar, source: "thesis, Section 4.4.2 and Fig. 30"}
  - {id: hold-line-20g-p-idx60-k0, group: holding-pressures, kind: pressure_level, experiment: holding-line, load_g: 20, gains_n_m: [0, 0, 0], waypoint: 60, value: [0.41, 0.98, 0.94], unit: bar, source: "thesis, Section 4.4.2 and Fig. 30"}
  - {id: hold-line-20g-p-idx60-k5, group: holding-pressures, kind: pressure_level, experiment: holding-line, load_g: 20, gains_n_m: [5, 0, 0], waypoint: 60, value: [0.51, 0.96, 0.92], unit: bar, source: "thesis, Section 4.4.2 and Fig. 30"}
  - {id: hold-circle-20g-p1-idx40-k0, group: holding-pressures, kind: pressure_level, experiment: holding-circle, load_g: 20, gains_n_m: [0, 0, 0], waypoint: 40, group_index: 1, value: 0.37, unit: bar, source: "thesis, Section 4.4.2 and Fig. 33", note: "p1 only, at the waypoint on the +x axis"}
  - {id: hold-circle-20g-p1-idx40-k5, group: holding-pressures, kind: pressure_level, experiment: holding-circle, load_g: 20, gains_n_m: [5, 5, 0], waypoint: 40, group_index: 1, value: 0.50, unit: bar, source: "thesis, Section 4.4.2 and Fig. 33", note: "p1 only; p2 and p3 change by about 0.07 bar around their extremes"}
  - {id: stiff-z-k0-p1, group: stiffness-pressures, kind: pressure_level, experiment: stiffness-z, load_g: 50, gains_n_m: [0, 0, 0], group_index: 1, value: 0.5, unit: bar, source: "thesis, Section 4.3.2 and Fig. 22(c)-(d)", note: "approximate ('about 0.5 bar'); see the file's notes"}
  - {id: stiff-z-settling, group: stiffness-timing, kind: settling_time, experiment: stiffness-z, pressures_bar: [1.0, 0, 0], load_g: 50, value: 5, unit: s, source: "thesis, Section 4.3.2 and Fig. 22(e)", note: "the deflection settles within about 5 s for every k_z"}
  # ---------------------------------------------------------------- obstacle avoidance (Section 4.4.3)
  # cylinder r = 20 mm, h = 35 mm; paths: circle R = 25 mm, square side 50 mm, helices rise 0.5 mm/turn, 15 turns
  - {id: obst-circle-initial, group: avoidance, kind: obstacle_position, path_shape: circle, state: initial, value: [0.040, 0.005], unit: m, source: "thesis, Section 4.4.3 and Fig. 37(a)"}
  - {id: obst-circle-pushed-1, group: avoidance, kind: obstacle_position, path_shape: circle, state: displaced, strategy: none, trial: 1, value: [0.048, 0.001], unit: m, source: "thesis, Section 4.4.3 and Fig. 37(a)"}
  - {id: obst-circle-pushed-2, group: avoidance, kind: obstacle_position, path_shape: circle, state: displaced, strategy: none, trial: 2, value: [0.050, 0.001], unit: m, source: "thesis, Section 4.4.3 and Fig. 37(a)"}
  - {id: obst-circle-pushed-3, group: avoidance, kind: obstacle_position, path_shape: circle, state: displaced, strategy: none, trial: 3, value: [0.050, 0.000], unit: m, source: "thesis, Section 4.4.3 and Fig. 37(a)"}
  - {id: obst-circle-softened, group: avoidance, kind: obstacle_position, path_shape: circle, state: unmoved, strategy: region, softening_n_m: -3, region_points: [35, 65], value: [0.040, 0.005], unit: m, source: "thesis, Section 4.4.3 and Fig. 37(b)"}
  - {id: obst-square-initial, group: avoidance, kind: obstacle_position, path_shape: square, state: initial, value: [0.040, -0.002], unit: m, source: "thesis, Section 4.4.3 and Fig. 37(c)"}
  - {id: obst-square-pushed-1, group: avoidance, kind: obstacle_position, path_shape: square, state: displaced, strategy: none, trial: 1, value: [0.051, -0.017], unit: m, source: "thesis, Section 4.4.3 and Fig. 37(c)"}
  - {id: obst-square-pushed-2, group: avoidance, kind: obstacle_position, path_shape: square, state: displaced, strategy: none, trial: 2, value: [0.051, -0.016], unit: m, source: "thesis, Section 4.4.3 and Fig. 37(c)"}
  - {id: obst-square-pushed-3, group: avoidance, kind: obstacle_position, path_shape: square, state: displaced, strategy: none, trial: 3, value: [0.052, -0.017], unit: m, source: "thesis, Section 4.4.3 and Fig. 37(c)"}
  - {id: obst-square-softened, group: avoidance, kind: obstacle_position, path_shape: square, state: unmoved, strategy: region, softening_n_m: -3, region_points: [25, 55], value: [0.040, -0.002], unit: m, source: "thesis, Section 4.4.3 and Fig. 37(d), Fig. 38"}
  - {id: obst-helix-initial, group: avoidance, kind: obstacle_position, path_shape: cylindrical_helix, state: initial, value: [0.040, 0.005], unit: m, source: "thesis, Section 4.4.3 and Fig. 39(a)"}
  - {id: obst-helix-pushed-1, group: avoidance, kind: obstacle_position, path_shape: cylindrical_helix, state: displaced, strategy: none, trial: 1, value: [0.049, 0.001], unit: m, source: "thesis, Section 4.4.3 and Fig. 39(a)"}
  - {id: obst-helix-pushed-2, group: avoidance, kind: obstacle_position, path_shape: cylindrical_helix, state: displaced, strategy: none, trial: 2, value: [0.048, 0.000], unit: m, source: "thesis, Section 4.4.3 and Fig. 39(a)"}
  - {id: obst-helix-pushed-3, group: avoidance, kind: obstacle_position, path_shape: cylindrical_helix, state: displaced, strategy: none, trial: 3, value: [0.051, 0.000], unit: m, source: "thesis, Section 4.4.3 and Fig. 39(a)"}
  - {id: obst-square-helix-initial, group: avoidance, kind: obstacle_position, path_shape: square_helix, state: initial, value: [0.040, -0.002], unit: m, source: "thesis, Section 4.4.3 and Fig. 40(a)"}
  - {id: obst-square-helix-pushed-1, group: avoidance, kind: obstacle_position, path_shape: square_helix, state: displaced, strategy: none, trial: 1, value: [0.051, -0.018], unit: m, source: "thesis, Section 4.4.3 and Fig. 40(a)"}
  - {id: obst-square-helix-pushed-2, group: avoidance, kind: obstacle_position, path_shape: square_helix, state: displaced, strategy: none, trial: 2, value: [0.050, -0.017], unit: m, source: "thesis, Section 4.4.3 and Fig. 40(a)"}
  - {id: obst-square-helix-pushed-3, group: avoidance, kind: obstacle_position, path_shape: square_helix, state: displaced, strategy: none, trial: 3, value: [0.053, -0.018], unit: m, source: "thesis, Section 4.4.3 and Fig. 40(a)"}
  # ---------------------------------------------------------------- solver timings (Tables 3 and 4; the thesis's software)
  - {id: time-fk-matlab, group: timings, kind: solver_time, solver: forward, implementation: MATLAB, value: 30, unit: ms, source: "thesis, Table 3"}
  - {id: time-fk-cpp, group: timings, kind: solver_time, solver: forward, implementation: C++, value: 0.1, unit: ms, source: "thesis, Table 3"}
  - {id: time-fk-mex, group: timings, kind: solver_time, solver: forward, implementation: MEX, value: 0.3, unit: ms, source: "thesis, Table 3"}
  - {id: time-ik-matlab, group: timings, kind: solver_time, solver: inverse, implementation: MATLAB, value: 40, unit: ms, source: "thesis, Table 4", note: "per trajectory point"}
  - {id: time-ik-cpp, group: timings, kind: solver_time, solver: inverse, implementation: C++, value: 0.2, unit: ms, source: "thesis, Table 4"}
  - {id: time-ik-mex, group: timings, kind: solver_time, solver: inverse, implementation: MEX, value: 0.4, unit: ms, source: "thesis, Table 4"}
  - {id: control-rate, group: timings, kind: control_rate, value: 1000, unit: Hz, source: "thesis, Section 6", note: "real-time computation rate of the control loop (the abstract says more than 1 kHz)"}
