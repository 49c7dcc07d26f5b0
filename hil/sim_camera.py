"""``a3d hil camera``: the simulated camera as a process.

Subscribes the simulator's ground-truth pose (``/sim/vehicle_pose``, published by the
mock autopilot), renders what the drone's camera sees (:mod:`sim.world.renderer`) at a
fixed rate on absolute deadlines, and publishes ``/camera/frame`` (GRAY8, capture time =
this host's monotonic clock when the frame is rendered, sequence numbers +1 a frame).

:class:`SimCamera` is the pure core (time is an argument); :func:`run_camera` is the
asyncio shell with its life cycle: bind, wait for poses (said once), render on
deadlines (late ticks are skipped and counted, never drifted over), keep rendering the
last pose when poses stop (warned once, and again when they resume), stop cleanly on
SIGINT/SIGTERM.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import logging
import math
import signal
import statistics
from dataclasses import dataclass, field
from typing import Any

from a3d import msgs
from a3d.errors import ConfigError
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
from sim.world.camera import DEFAULT_RATE_HZ

log = logging.getLogger("a3d.hil.camera")

READY = "a3d hil camera ready:"
DEFAULT_POSE_ENDPOINT = "tcp://127.0.0.1:5670"
DEFAULT_FRAME_ENDPOINT = "tcp://127.0.0.1:5681"
# A drone standing on the ground has its camera this high (landing gear).
MIN_CAMERA_ALTITUDE_M = 0.2
STALE_POSE_S = 0.5
FRAME_RATE_HZ = Number(lo=0.1, hi=240.0, unit="Hz")
HAZE_M = Number(lo=0.0, unit="m", allow_inf=True)


@dataclass
class CameraStats:
    frames: int = 0
    skipped_ticks: int = 0  # deadlines missed by more than a period (not rendered)
    max_lag_ms: float = 0.0  # latest a frame started after its deadline
    render_ms: list[float] = field(default_factory=list)
    poses: int = 0
    bad_poses: int = 0

    def summary(self) -> str:
        med = statistics.median(self.render_ms) if self.render_ms else math.nan
        return (
            f"{self.frames} frames, {self.poses} poses ({self.bad_poses} rejected), "
            f"{self.skipped_ticks} ticks skipped, max lag {self.max_lag_ms:.1f} ms, "
            f"median render {med:.2f} ms"
        )


class SimCamera:
    """The camera's logic: latest pose in, Frame messages out. No clock, no sockets."""

    def __init__(self, renderer: Any, appearance: Any, camera_id: str = "sim0") -> None:
        self.renderer = renderer
        self.appearance = appearance
        self.camera_id = camera_id
        self.sequence = 0
        self._pose: Any = None
        self._pose_ns: int | None = None

    @property
    def has_pose(self) -> bool:
        return self._pose is not None

    def pose_age_s(self, now_ns: int) -> float:
        return math.inf if self._pose_ns is None else (now_ns - self._pose_ns) / 1e9

    def on_pose(self, state: msgs.VehicleState, now_ns: int) -> bool:
        """Take a pose; False (and ignored) if it is not a usable pose."""
        from sim.world.camera import DronePose

        p = state.position_ned_m
        values = (p.x, p.y, p.z, state.yaw_rad, state.pitch_rad, state.roll_rad)
        if not state.HasField("position_ned_m") or not all(math.isfinite(v) for v in values):
            return False
        down = min(p.z, -MIN_CAMERA_ALTITUDE_M)
        self._pose = DronePose(p.x, p.y, down, state.yaw_rad, state.pitch_rad, state.roll_rad)
        self._pose_ns = now_ns
        return True

    def frame(self, capture_ns: int) -> msgs.Frame | None:
        """Render the latest pose as a Frame stamped ``capture_ns`` (None: no pose yet)."""
        if self._pose is None:
            return None
        img = self.renderer.render(self._pose, self.appearance, frame_seed=self.sequence)
        h, w = img.shape
        msg = msgs.Frame(
            timestamp_ns=capture_ns,
            camera_id=self.camera_id,
            encoding=msgs.Frame.Encoding.ENCODING_GRAY8,
            width_px=w,
            height_px=h,
            jpeg_quality=0,
            sequence=self.sequence,
            data=img.tobytes(),
        )
        self.sequence += 1
        return msg

    def prefetch(self, tiles: int) -> int:
        if self._pose is None:
            return 0
        return int(self.renderer.prefetch(self._pose, tiles))


@dataclass(frozen=True)
class CameraOptions:
    pose_endpoint: str = DEFAULT_POSE_ENDPOINT
    frame_endpoint: str = DEFAULT_FRAME_ENDPOINT
    rate_hz: float = DEFAULT_RATE_HZ
    camera_id: str = "sim0"
    stale_pose_s: float = STALE_POSE_S
    report_every_s: float = 10.0


async def run_camera(core: SimCamera, opts: CameraOptions, stop: asyncio.Event) -> CameraStats:
    """Run until ``stop`` is set; returns the statistics."""
    import time

    import zmq
    import zmq.asyncio

    from a3d.bus import AsyncSubscriber, Publisher
    from a3d.errors import InputError
    from a3d.topics import topic

    stats = CameraStats()
    pose_topic, frame_topic = topic("/sim/vehicle_pose"), topic("/camera/frame")
    actx = zmq.asyncio.Context()
    ctx = zmq.Context()
    try:
        try:
            pub = Publisher(ctx, opts.frame_endpoint)
        except zmq.ZMQError as exc:
            raise ConfigError(f"--frame-endpoint {opts.frame_endpoint}: {exc}") from None
        try:
            sub: AsyncSubscriber[msgs.VehicleState] = AsyncSubscriber(
                actx, opts.pose_endpoint, pose_topic
            )
        except zmq.ZMQError as exc:
            pub.close()
            raise ConfigError(f"--pose-endpoint {opts.pose_endpoint}: {exc}") from None
        print(
            f"{READY} publishing {frame_topic.name} on {pub.endpoint}, "
            f"{pose_topic.name} from {opts.pose_endpoint}, {opts.rate_hz:g} Hz",
            flush=True,
        )

        async def poses() -> None:
            while True:
                try:
                    state = await sub.recv()
                except InputError as exc:
                    stats.bad_poses += 1
                    log.warning("ignored a pose: %s", exc)
                    continue
                if core.on_pose(state, time.monotonic_ns()):
                    stats.poses += 1
                else:
                    stats.bad_poses += 1

        period_ns = round(1e9 / opts.rate_hz)
        pose_task = asyncio.create_task(poses())
        try:
            t0 = time.monotonic_ns()
            k = 0
            said_waiting = said_stale = False
            next_report = t0 + round(opts.report_every_s * 1e9)
            while not stop.is_set():
                deadline = t0 + k * period_ns
                now = time.monotonic_ns()
                if deadline > now:
                    with contextlib.suppress(TimeoutError):
                        await asyncio.wait_for(stop.wait(), (deadline - now) / 1e9)
                    continue
                lag_ns = now - deadline
                if lag_ns >= period_ns:  # missed whole ticks: skip them, keep the grid
                    missed = lag_ns // period_ns
                    stats.skipped_ticks += int(missed)
                    k += int(missed)
                    lag_ns -= missed * period_ns
                stats.max_lag_ms = max(stats.max_lag_ms, lag_ns / 1e6)
                k += 1
                if not core.has_pose:
                    if not said_waiting:
                        log.warning("waiting for %s on %s", pose_topic.name, opts.pose_endpoint)
                        said_waiting = True
                    continue
                age = core.pose_age_s(now)
                if age > opts.stale_pose_s and not said_stale:
                    log.warning("no %s for %.1f s: rendering the last pose", pose_topic.name, age)
                    said_stale = True
                elif age <= opts.stale_pose_s and said_stale:
                    log.warning("%s resumed", pose_topic.name)
                    said_stale = False
                capture = time.monotonic_ns()
                msg = core.frame(capture)
                done = time.monotonic_ns()
                if msg is not None:
                    pub.publish(frame_topic, msg)
                    stats.frames += 1
                    stats.render_ms.append((done - capture) / 1e6)
                    if len(stats.render_ms) > 10_000:
                        del stats.render_ms[:5_000]
                # Idle time before the next deadline goes to the map (one tile ~5 ms).
                if t0 + k * period_ns - time.monotonic_ns() > 12_000_000:
                    core.prefetch(1)
                if done >= next_report:
                    log.info("camera: %s", stats.summary())
                    next_report = done + round(opts.report_every_s * 1e9)
        finally:
            pose_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await pose_task
            sub.close()
            pub.close()
    finally:
        # destroy, not term: a socket whose bind failed is still open and term would wait.
        actx.destroy(linger=0)
        ctx.destroy(linger=0)
    return stats


def register_hil(sub: argparse._SubParsersAction[Any]) -> None:
    p = sub.add_parser(
        "camera",
        help="simulated camera: renders /sim/vehicle_pose into /camera/frame",
        description=(
            "The simulated camera: subscribes the simulator's vehicle pose (the mock "
            "autopilot publishes it), renders the route from it at a fixed rate and "
            "publishes grayscale frames on /camera/frame. Runs until Ctrl-C / SIGTERM."
        ),
    )
    p.add_argument(
        "--route",
        default="campus",
        type=name_or_text_file("route file"),
        help="shipped route name or route file",
    )
    p.add_argument(
        "--pose-endpoint",
        default=DEFAULT_POSE_ENDPOINT,
        type=CONNECT_ENDPOINT,
        help="where /sim/vehicle_pose is published (connects)",
    )
    p.add_argument(
        "--frame-endpoint",
        default=DEFAULT_FRAME_ENDPOINT,
        type=BIND_ENDPOINT,
        help="where to publish /camera/frame (binds; port * = any free port)",
    )
    p.add_argument("--rate-hz", type=FRAME_RATE_HZ, default=DEFAULT_RATE_HZ, help="frame rate")
    p.add_argument(
        "--resolution", type=count(16, 4096), default=448, help="square image size in px"
    )
    p.add_argument(
        "--fov-deg",
        type=Number(lo=1, hi=179, unit="deg"),
        default=90.0,
        help="horizontal field of view",
    )
    p.add_argument(
        "--tilt-deg", type=Number(lo=-90, hi=90, unit="deg"), default=10.0, help="camera down-tilt"
    )
    p.add_argument(
        "--camera-id", default="sim0", type=non_empty("camera id"), help="the frames' camera id"
    )
    p.add_argument(
        "--seed",
        type=SEED,
        default=0,
        help="ground texture, noise and (with --appearance random) look",
    )
    look = p.add_argument_group("appearance")
    look.add_argument(
        "--appearance",
        choices=("default", "plain", "random"),
        default="default",
        help="a clear day, no haze/noise at all, or a random look from --seed",
    )
    look.add_argument(
        "--haze-m", type=HAZE_M, help="haze distance (overrides the look; inf: no haze)"
    )
    look.add_argument("--noise", type=NON_NEGATIVE, help="sensor noise sigma in grey levels")
    look.add_argument("--blur-px", type=NON_NEGATIVE, help="blur sigma at 448 px")
    look.add_argument("--gain", type=NON_NEGATIVE, help="illumination gain")
    p.set_defaults(func=_run)


def _run(ns: argparse.Namespace) -> int:
    import dataclasses

    from sim.world.appearance import named_appearance
    from sim.world.camera import CameraConfig
    from sim.world.renderer import Renderer
    from sim.world.route_io import load_route

    route = load_route(ns.route)
    cam = CameraConfig(
        width_px=ns.resolution,
        height_px=ns.resolution,
        hfov_deg=ns.fov_deg,
        tilt_down_deg=ns.tilt_deg,
    )
    look = named_appearance(ns.appearance, ns.seed)
    overrides = {
        k: getattr(ns, a)
        for k, a in (
            ("haze_m", "haze_m"),
            ("noise", "noise"),
            ("blur_px", "blur_px"),
            ("gain", "gain"),
        )
        if getattr(ns, a) is not None
    }
    look = dataclasses.replace(look, **overrides)
    renderer = Renderer(route, cam, texture_seed=ns.seed, noise_seed=ns.seed)
    core = SimCamera(renderer, look, ns.camera_id)
    opts = CameraOptions(ns.pose_endpoint, ns.frame_endpoint, ns.rate_hz, ns.camera_id)

    async def main() -> CameraStats:
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        return await run_camera(core, opts, stop)

    stats = asyncio.run(main())
    print(f"a3d hil camera stopped: {stats.summary()}", flush=True)
    return 0
