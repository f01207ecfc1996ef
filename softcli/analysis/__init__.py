"""Metrics, identification and diagnosis computed from recorded runs."""
