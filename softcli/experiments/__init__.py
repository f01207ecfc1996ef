"""Experiments: kinds (what to do, validated from YAML; experiments/kinds/) executed by one run engine (runner.py)."""

__all__: list[str] = []
