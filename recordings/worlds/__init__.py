"""The closed-loop worlds: bidil-sim's synthetic tracks (synthetic/), bidil-replay --closed-loop's
recorded world (recorded/), and the car model both drive (car.py)."""
