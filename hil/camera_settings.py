"""The options of ``a3d hil camera`` as the fields of :class:`CameraSettings` (the
camera's defaults are :class:`~sim.world.camera.CameraConfig`'s and
:class:`~hil.sim_camera.CameraOptions`'), and the camera process they make."""

from __future__ import annotations

from dataclasses import dataclass, field

from a3d.options.settings import default_of, option
from a3d.options.types import (
    BIND_ENDPOINT,
    CONNECT_ENDPOINT,
    NON_NEGATIVE,
    SEED,
    Number,
    count,
    name_or_text_file,
    non_empty,
)
from hil.sim_camera import FRAME_RATE_HZ, HAZE_M, CameraOptions
from sim.world.camera import CameraConfig

APPEARANCE = "appearance"


def _look(help_text: str, kind: Number) -> float | None:
    """An override of the look's value (None: the look's)."""
    return field(default=None, metadata=option(help_text, type=kind, group=APPEARANCE))


@dataclass(frozen=True, kw_only=True)
class CameraSettings:
    route: str = field(
        default="campus",
        metadata=option("shipped route name or route file", type=name_or_text_file("route file")),
    )
    pose_endpoint: str = field(
        default=default_of(CameraOptions, "pose_endpoint"),
        metadata=option("where /sim/vehicle_pose is published (connects)", type=CONNECT_ENDPOINT),
    )
    frame_endpoint: str = field(
        default=default_of(CameraOptions, "frame_endpoint"),
        metadata=option(
            "where to publish /camera/frame (binds; port * = any free port)", type=BIND_ENDPOINT
        ),
    )
    rate_hz: float = field(
        default=default_of(CameraOptions, "rate_hz"),
        metadata=option("frame rate", type=FRAME_RATE_HZ),
    )
    resolution: int = field(
        default=default_of(CameraConfig, "width_px"),
        metadata=option("square image size in px", type=count(16, 4096)),
    )
    fov_deg: float = field(
        default=default_of(CameraConfig, "hfov_deg"),
        metadata=option("horizontal field of view", type=Number(lo=1, hi=179, unit="deg")),
    )
    tilt_deg: float = field(
        default=default_of(CameraConfig, "tilt_down_deg"),
        metadata=option("camera down-tilt", type=Number(lo=-90, hi=90, unit="deg")),
    )
    camera_id: str = field(
        default=default_of(CameraOptions, "camera_id"),
        metadata=option("the frames' camera id", type=non_empty("camera id")),
    )
    seed: int = field(
        default=0,
        metadata=option("ground texture, noise and (with --appearance random) look", type=SEED),
    )
    appearance: str = field(
        default="default",
        metadata=option(
            "a clear day, no haze/noise at all, or a random look from --seed",
            choices=("default", "plain", "random"),
            group=APPEARANCE,
        ),
    )
    haze_m: float | None = _look("haze distance (overrides the look; inf: no haze)", HAZE_M)
    noise: float | None = _look("sensor noise sigma in grey levels", NON_NEGATIVE)
    blur_px: float | None = _look("blur sigma at 448 px", NON_NEGATIVE)
    gain: float | None = _look("illumination gain", NON_NEGATIVE)


def serve_camera(s: CameraSettings) -> None:
    """The camera of ``s`` until SIGINT or SIGTERM; prints its statistics."""
    import asyncio
    import dataclasses
    import signal

    from hil.sim_camera import CameraStats, SimCamera, run_camera
    from sim.world.appearance import named_appearance
    from sim.world.renderer import Renderer
    from sim.world.route_io import load_route

    route = load_route(s.route)
    cam = CameraConfig(
        width_px=s.resolution, height_px=s.resolution, hfov_deg=s.fov_deg, tilt_down_deg=s.tilt_deg
    )
    look = named_appearance(s.appearance, s.seed)
    given = {"haze_m": s.haze_m, "noise": s.noise, "blur_px": s.blur_px, "gain": s.gain}
    look = dataclasses.replace(look, **{k: v for k, v in given.items() if v is not None})
    renderer = Renderer(route, cam, texture_seed=s.seed, noise_seed=s.seed)
    core = SimCamera(renderer, look, s.camera_id)
    opts = CameraOptions(s.pose_endpoint, s.frame_endpoint, s.rate_hz, s.camera_id)

    async def main() -> CameraStats:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        return await run_camera(core, opts, stop)

    stats = asyncio.run(main())
    print(f"a3d hil camera stopped: {stats.summary()}", flush=True)
