"""What the command lines default to, importable without torch (the mock simulator's clients
need the names, not the networks)."""

from pathlib import Path

DEFAULT_MODEL = Path(__file__).resolve().parent / "pretrained" / "cnn_dncp_v2.pt"  # what bidil-drive serves by default
BACKENDS = ("auto", "torch", "onnxruntime")  # bidil-drive --backend
