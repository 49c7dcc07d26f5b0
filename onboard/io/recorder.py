"""``a3d onboard record``: log a flight the app does not command (a demonstration).

A pilot flies the vehicle by RC (or a ground station's joystick) in any mode; this
records into one MCAP flight log what a dataset needs (``a3d model dataset --from-log``):
the camera's frames (``/camera/image``, at most ``max_frame_rate_hz``), the vehicle's
pose and mode (``/vehicle/state`` at 10 Hz, ``/vehicle/location`` where there is a
global position, ``/vehicle/mode`` at every change) and the pilot's setpoints where
MAVLink reports them (``/pilot/setpoint``: PX4's POSITION_TARGET_LOCAL_NED, the
velocity and yaw rate its position controller is following in Position mode, turned into
the body frame with the heading of the same moment, as the app's own
``/control/setpoint``). Topics other processes publish are logged with ``record``.

It commands nothing: no arming, no mode change, no setpoint (MAVSDK connects as a
companion computer and sends its heartbeat only). It ends on SIGINT/SIGTERM, at
``max_s``, when the camera stays dead, or (``end_on_landing``) once the vehicle has
flown and is down and disarmed again.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import signal
import time
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zmq.asyncio

from a3d import msgs
from a3d.clock import MonotonicClock
from a3d.errors import A3DError, ConfigError
from a3d.flight_log import BackgroundFlightLog, FlightLogWriter
from onboard.core.camera_faults import CAMERA_TIMEOUT_S, CameraFaults
from onboard.io.camera import CameraError, open_camera
from onboard.io.guarded_task import spawn_guarded
from onboard.io.telemetry_log import log_vehicle_state, record_topic

log = logging.getLogger(__name__)

PILOT_SETPOINT_TOPIC = "/pilot/setpoint"
FIRST_FRAME_TIMEOUT_S = 30.0
RECORD_MODE = "record"  # the log's metadata "mode": a demonstration, not an app flight
# POSITION_TARGET_TYPEMASK: bits 3-5 set = vx, vy, vz ignored; bit 11 = yaw rate ignored.
_IGNORE_VELOCITY = 0b111 << 3
_IGNORE_YAW_RATE = 1 << 11
_BODY_FRAMES = (8, 9, 12)  # MAV_FRAME_BODY_NED, BODY_OFFSET_NED, BODY_FRD
_LOCAL_FRAMES = (1, 7, 20, 21)  # LOCAL_NED, LOCAL_OFFSET_NED, LOCAL_FRD, LOCAL_FLU
_FLU = 21


@dataclass(frozen=True)
class RecordConfig:
    connect_url: str = "udpin://0.0.0.0:14540"
    camera: str = "opencv:0"
    log_path: Path = Path("logs/demonstration.mcap")
    log_frames: str = "png"
    max_frame_rate_hz: float = 15.0
    record: tuple[tuple[str, str], ...] = ()
    max_s: float | None = None
    end_on_landing: bool = True
    camera_timeout_s: float = CAMERA_TIMEOUT_S
    metadata: tuple[tuple[str, str], ...] = ()

    def __post_init__(self) -> None:
        if self.log_frames not in ("png", "jpeg"):
            raise ConfigError(
                "a demonstration needs its frames: --log-frames png or jpeg, "
                f"not {self.log_frames!r}"
            )
        if not (self.max_frame_rate_hz > 0 and math.isfinite(self.max_frame_rate_hz)):
            raise ConfigError(f"--max-frame-rate-hz must be > 0, got {self.max_frame_rate_hz}")


def pilot_setpoint(
    fields: dict[str, Any], yaw_rad: float | None, now_ns: int
) -> msgs.VelocitySetpoint | None:
    """A POSITION_TARGET_LOCAL_NED's velocity as a body-frame setpoint (forward, right,
    down, yaw rate clockwise), or None when it carries no velocity or a local one comes
    before any heading is known (it cannot be turned into the body frame)."""
    mask = int(fields.get("type_mask", 0))
    if mask & _IGNORE_VELOCITY:
        return None
    try:
        vx, vy, vz = (float(fields[k]) for k in ("vx", "vy", "vz"))
    except (KeyError, TypeError, ValueError):
        return None
    frame = int(fields.get("coordinate_frame", 1))
    if frame == _FLU:  # x forward/north, y left/west, z up: to FRD/NED
        vy, vz = -vy, -vz
    if frame in _BODY_FRAMES:
        fwd, right = vx, vy
    elif frame in _LOCAL_FRAMES:
        if yaw_rad is None or not math.isfinite(yaw_rad):
            return None
        c, s = math.cos(yaw_rad), math.sin(yaw_rad)
        fwd, right = c * vx + s * vy, -s * vx + c * vy
    else:
        return None
    yaw_rate = math.nan if mask & _IGNORE_YAW_RATE else float(fields.get("yaw_rate", math.nan))
    if frame == _FLU:
        yaw_rate = -yaw_rate
    if not all(math.isfinite(v) for v in (fwd, right, vz)):
        return None
    return msgs.VelocitySetpoint(
        timestamp_ns=now_ns,
        forward_m_s=fwd,
        right_m_s=right,
        down_m_s=vz,
        yaw_rate_rad_s=yaw_rate,
        decision_capture_time_ns=0,  # the pilot's, no decision of ours
        hover=False,
        altitude_m=math.nan,
    )


@dataclass
class FlightEnd:
    """Whether a demonstration is over: the vehicle flew, then is down and disarmed."""

    flew: bool = False

    def update(self, in_air: bool | None, armed: bool | None) -> bool:
        if in_air:
            self.flew = True
            return False
        return self.flew and in_air is False and armed is False


@dataclass
class RecordStats:
    frames: int = 0
    frames_skipped: int = 0  # above the frame rate
    pilot_setpoints: int = 0
    mode_changes: int = 0
    camera_faults: int = 0
    exit_reason: str = ""


class Recorder:
    """The record-only app: a camera, a MAVSDK link that commands nothing, a log."""

    def __init__(self, cfg: RecordConfig, vehicle_factory: Callable[[], Any] | None = None) -> None:
        self.cfg = cfg
        self.clock = MonotonicClock()
        self.stats = RecordStats()
        self._stop = asyncio.Event()
        self._tasks: list[asyncio.Task[None]] = []
        self._zctx = zmq.asyncio.Context()
        self._vehicle_factory = vehicle_factory
        self.vehicle: Any = None
        self.camera: Any = None
        self.log: BackgroundFlightLog | None = None

    def stop(self, reason: str) -> None:
        if not self._stop.is_set():
            self.stats.exit_reason = reason
            log.info("recording stops: %s", reason)
            self._stop.set()

    async def run(self) -> int:
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, self.stop, f"signal {signal.Signals(sig).name}")
        code = 0
        try:
            await self._start()
            waiters = [asyncio.ensure_future(self._stop.wait())]
            done, _ = await asyncio.wait(waiters, timeout=self.cfg.max_s)
            if not done:
                self.stop(f"time limit {self.cfg.max_s:g} s")
            for w in waiters:
                w.cancel()
        except A3DError as exc:
            log.error("%s", exc)
            self.stats.exit_reason = self.stats.exit_reason or str(exc)
            code = 2
        finally:
            await self._shutdown()
        return code

    async def _start(self) -> None:
        cfg = self.cfg
        meta = {
            "mode": RECORD_MODE,
            "camera": cfg.camera,
            "connect_url": cfg.connect_url,
            **dict(cfg.metadata),
        }
        self.log = BackgroundFlightLog(FlightLogWriter(cfg.log_path, metadata=meta))
        for topic_name, endpoint in cfg.record:
            self._spawn(record_topic(self._zctx, topic_name, endpoint, self.log), "record")
        self.camera = open_camera(cfg.camera)
        await self.camera.start()
        if self._vehicle_factory is not None:
            self.vehicle = self._vehicle_factory()
        else:
            from onboard.io.flight.mavsdk_vehicle import MavsdkVehicle

            self.vehicle = MavsdkVehicle()
        await self.vehicle.connect(cfg.connect_url)
        log.info("connected to %s: recording, commanding nothing", cfg.connect_url)
        self.vehicle.subscribe_mavlink("POSITION_TARGET_LOCAL_NED", self._on_position_target)
        self._spawn(self._states(), "vehicle state")
        self._spawn(self._modes(), "modes")
        self._spawn(self._frames(), "frames")

    async def _states(self) -> None:
        assert self.log is not None
        await log_vehicle_state(self.vehicle, self.log, self.clock)

    async def _modes(self) -> None:
        """``/vehicle/mode`` at every change, and the end of the flight."""
        assert self.log is not None
        v = self.vehicle
        previous = msgs.FlightMode.FLIGHT_MODE_UNKNOWN
        end = FlightEnd()
        seen = (-1, -1, -1)
        while True:
            counts = (v.flight_mode.count, v.in_air.count, v.armed.count)
            if counts != seen:
                seen = counts
                mode = v.flight_mode.value
                if mode is not None and mode != previous:
                    self.log.write(
                        "/vehicle/mode",
                        msgs.FlightModeChange(
                            timestamp_ns=self.clock.now_ns(),
                            previous=previous,
                            current=mode,
                            reason="the pilot's (recorded, not commanded)",
                        ),
                    )
                    self.stats.mode_changes += 1
                    previous = mode
                if end.update(v.in_air.value, v.armed.value) and self.cfg.end_on_landing:
                    self.stop("the vehicle flew and is down and disarmed")
                    return
            await asyncio.sleep(0.05)

    async def _frames(self) -> None:
        assert self.log is not None
        faults = CameraFaults()
        seq = -1
        period_ns = round(1e9 / self.cfg.max_frame_rate_hz)
        last_ns: int | None = None
        while True:
            # The first frame may take a camera's start-up (on the ground, nothing waits).
            timeout_s = self.cfg.camera_timeout_s if seq >= 0 else FIRST_FRAME_TIMEOUT_S
            try:
                frame = await self.camera.next_frame(seq, timeout_s)
            except CameraError as exc:
                self.stats.camera_faults += 1
                log.warning("%s", exc)
                if faults.on_timeout():
                    raise
                continue
            faults.on_frame()
            seq = frame.sequence
            # A small tolerance: a camera at exactly the rate must not lose every other frame.
            if last_ns is not None and frame.capture_time_ns - last_ns < 0.9 * period_ns:
                self.stats.frames_skipped += 1
                continue
            last_ns = frame.capture_time_ns
            self.log.write_frame(frame.capture_time_ns, frame.image, self.cfg.log_frames)
            self.stats.frames += 1

    def _on_position_target(self, fields: dict[str, Any], received_ns: int) -> None:
        if self.log is None:
            return
        att = self.vehicle.attitude_rad.value
        sp = pilot_setpoint(fields, None if att is None else att[2], received_ns)
        if sp is not None:
            self.log.write(PILOT_SETPOINT_TOPIC, sp)
            self.stats.pilot_setpoints += 1

    def _spawn(self, coro: Coroutine[Any, Any, Any], name: str) -> asyncio.Task[None]:
        return spawn_guarded(coro, name, self.stop, self._tasks)

    async def _shutdown(self) -> None:
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t
        if self.vehicle is not None:
            with contextlib.suppress(Exception):
                self.vehicle.close()
        if self.camera is not None:
            with contextlib.suppress(Exception):
                await self.camera.close()
        if self.log is not None:
            s = self.stats
            self.log.add_metadata(
                "a3d.record",
                {
                    "frames": str(s.frames),
                    "frames_skipped": str(s.frames_skipped),
                    "pilot_setpoints": str(s.pilot_setpoints),
                    "mode_changes": str(s.mode_changes),
                    "camera_faults": str(s.camera_faults),
                    "exit_reason": s.exit_reason,
                },
            )
            self.log.close()
        self._zctx.term()


def run_recorder(cfg: RecordConfig) -> int:
    t = time.monotonic()
    rec = Recorder(cfg)
    code = asyncio.run(rec.run())
    s = rec.stats
    print(
        f"onboard record: {s.frames} frames, {s.pilot_setpoints} pilot setpoints, "
        f"{s.mode_changes} mode changes in {time.monotonic() - t:.1f} s; "
        f"ended: {s.exit_reason or 'done'}; log {cfg.log_path}",
        flush=True,
    )
    return code
