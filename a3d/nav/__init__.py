"""The navigation model: DroNet's ResNet-8 with SPP pooling, its engines, its training.

Import what a consumer needs from here; ONNX Runtime and torch load only when an engine
of that kind is made::

    from a3d.nav import load_engine
    engine = load_engine("fastest", threads=1)
    out = engine.infer(frame, 448)
"""

from a3d.nav.engines import ENGINE_KINDS, NavEngine, NavOutput, load_engine
from a3d.nav.preprocess import RESOLUTIONS_PX

__all__ = ["ENGINE_KINDS", "RESOLUTIONS_PX", "NavEngine", "NavOutput", "load_engine"]
