"""The world as the HIL camera sees it, rebuilt for the post-flight ground truth.

The same route, camera, texture seed and appearance as ``a3d hil camera`` is started
with by the runner, so a frame rendered here at a pose is the frame the drone's camera
would have delivered there.
"""

from __future__ import annotations

from a3d.nav.engines import NavEngine, load_engine
from sim.flight.spec import FlightSpec
from sim.world.appearance import Appearance, named_appearance
from sim.world.camera import CameraConfig
from sim.world.renderer import Renderer
from sim.world.route import Route

# One runtime, always: "fastest" picks ONNX Runtime or TorchScript per resolution by
# timing them at load, so a loaded machine could pick another one (they differ by ~1e-7)
# and a chaotic closed-loop flight would then end elsewhere. Flights must repeat.
FLIGHT_ENGINE = "onnx"


def ground_truth_world(
    route: Route, spec: FlightSpec, engine: NavEngine | None = None
) -> tuple[Renderer, Appearance, NavEngine]:
    """``engine``: a model already loaded with ``spec.weights`` (else loaded here)."""
    renderer = Renderer(route, CameraConfig(), texture_seed=spec.seed, noise_seed=spec.seed)
    return (
        renderer,
        named_appearance(spec.appearance, spec.seed),
        engine if engine is not None else load_engine(FLIGHT_ENGINE, 1, weights_dir=spec.weights),
    )
