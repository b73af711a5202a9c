"""The recording formats: Udacity driving logs (read and write) and comma.ai logs (read).

The low layer of the project: it imports nothing from models, server or the rest of
recordings, and models and server import nothing else of recordings (tests/test_layers.py).
"""
