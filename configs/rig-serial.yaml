# The real rig (--rig serial): an NDI Aurora tracker and the Teensy pressure controller.
# `softcli emulate aurora` and `softcli emulate teensy` print pseudo-terminal paths to put here
# (or pass --rig-config with a copy) to run any experiment end to end without hardware.
aurora:
  port: /dev/ttyUSB0
  baud: 115200            # after COMM; the tracker starts at 9600
  timeout_s: 0.5
  mode: tx                # tx (text) or bx (binary)
  max_missing_frames: 20  # a tool missing this long stops the run (vented, data kept)
  max_retries_per_s: 3    # a CRC error or a lost reply is resent, at most this often in any second
teensy:
  port: /dev/ttyACM0
  baud: 115200
  timeout_s: 0.2
  watchdog_ms: 500        # the device vents when no command arrives within this time
  max_retries_per_s: 3    # a garbled or lost reply is resent (same command), at most this often in any second
groups: 3
pressure_max_bar: 2.0     # refused if above what the device reports
# tracker frame -> robot base frame (4x4, translation in metres); measure it with
# softcli.rig.aurora.fit_registration from >= 3 known tip poses
registration:
  - [1, 0, 0, 0]
  - [0, 1, 0, 0]
  - [0, 0, 1, 0]
  - [0, 0, 0, 1]
operator_prompts: true    # ask the operator to hang each known load and press Enter (pressures held meanwhile)
# emulators only: the file `softcli emulate both --load-link FILE` created; known loads then reach the
# simulated robot through it (no operator prompt). Leave null on a real bench.
load_link: null
