# Workspace and compliance atlas across chamber distances -> softcli sweep experiments/sweeps/atlas.yaml
# 16^3 pressure sets x 3 designs = 12 288 forward solves with exact compliance (a few seconds on
# two cores). Rows: one per pose and design, in results/atlas/rows/*.parquet.
task: atlas
name: atlas
description: Which chamber distance gives the widest stiffness range?
pressures:                               # one axis per pressure group [bar]
  p1_bar: {grid: [0, 2, 16]}
  p2_bar: {grid: [0, 2, 16]}
  p3_bar: {grid: [0, 2, 16]}
axes:                                    # any robot config key (dotted), and tip loads load.fx_n ...
  chambers.distance_m: {list: [0.0075, 0.00825, 0.009]}
chunk_size: 2048                         # poses per task
