"""The navigation model's engine kinds, importable without numpy or OpenCV.

``a3d.nav.engines`` implements them; the command line offers them as choices, and
building the ``a3d`` parser must not import the engines (``a3d --help`` stays fast).
"""

from __future__ import annotations

ENGINE_KINDS: tuple[str, ...] = ("onnx", "torchscript", "fastest")
