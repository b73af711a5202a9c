"""bidil-replay --closed-loop's world: a recording warped to where the car would be (world.py), the camera geometry (geometry.py) and the road estimated from the recording (road.py)."""
