"""The closed-loop worlds of bidil-sim (synthetic.py) and bidil-replay --closed-loop (recorded.py), and the camera geometry (geometry.py)."""
