"""bidil-drive models: LTC cell, NCP wiring, the paper's networks, preprocessing, model files."""
