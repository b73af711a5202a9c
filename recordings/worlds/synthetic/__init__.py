"""bidil-sim's world: synthetic tracks (track.py), their renderer (render.py) and the drive (world.py)."""
