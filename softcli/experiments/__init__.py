"""Experiments: plans (what to do, validated from YAML) executed by one run engine (runner.py)."""
