"""softcli: experiment runner for pneumatic soft continuum robots."""
__version__ = "0.1.0"
