# An experiment over a grid of its parameters and seeds -> softcli sweep experiments/sweeps/experiment.yaml
# Tracking (circle and square, 16 points) at two dwell times x two tracker noise levels x two
# seeds: 8 runs of a few seconds each. One run directory per run in results/experiment-grid/runs/,
# one row per run (its summary.json flattened) in results/experiment-grid/rows/.
task: experiment
name: experiment-grid
experiment: tracking-small.yaml          # relative to this file
axes:                                    # any key of the experiment file (dotted)
  dwell_s: {list: [0.1, 0.3]}
  rig.tracker.noise_mm: {list: [0.1, 0.5]}
  seed: {list: [0, 1]}
report: false                            # true: each run also gets its figures and report.md
