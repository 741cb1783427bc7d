"""vmsr training pipeline: simulator data -> ψ, f + π, α -> ONNX models (see tools/README.md)."""

__version__ = "0.1.0"
