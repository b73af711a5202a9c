"""Experiments that print tables: scripts over the library, run with python -m recordings.experiments.NAME."""
