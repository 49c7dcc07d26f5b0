"""The navigation model's engine kinds, importable without numpy or OpenCV.

``a3d.nav.engines`` implements them; the command line offers them as choices, and
building the ``a3d`` parser must not import the engines (``a3d --help`` stays fast).
"""

from __future__ import annotations

ENGINE_KINDS: tuple[str, ...] = ("onnx", "torchscript", "fastest")
# Every command's default: times ONNX Runtime and TorchScript once at load and runs the
# faster of the two at each resolution.
DEFAULT_ENGINE_KIND = "fastest"
