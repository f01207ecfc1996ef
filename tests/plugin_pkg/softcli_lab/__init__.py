"""A lab's softcli extensions (a test fixture): the tracker_shear effect, the ramp kind, the lab rig and
the shear-table sweep task, each registered through an entry point of pyproject.toml."""
