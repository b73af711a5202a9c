"""Experiments that print tables: scripts over the library, run with python -m models.experiments.NAME."""
