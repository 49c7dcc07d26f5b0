"""The mock autopilot as a process: links, the simulation loop, the pose topic, faults.

The loop runs on absolute deadlines at ``tick_hz``: each tick steps the simulation to
the current time (the airframe integrates in its own fixed steps), sends the streams that
are due and publishes the vehicle pose on ``/sim/vehicle_pose`` every ``pose_every`` ticks.
Received MAVLink is handled the moment it arrives, at the simulation time of its arrival.
The control socket (ZeroMQ REP, :class:`a3d.msgs.AutopilotFault` in, ``...Reply`` out)
injects faults at run time.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import signal
import struct
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import zmq
import zmq.asyncio

from a3d import msgs
from a3d.bus import Publisher
from a3d.errors import ConfigError
from a3d.geo import GeoOrigin
from a3d.msgs.vehicle_pb2 import AutopilotFault, AutopilotFaultReply
from a3d.topics import topic
from hil.autopilot.battery import BatteryConfig
from hil.autopilot.events import MavResult
from hil.autopilot.faults import FaultSchedule, ScheduledFault
from hil.autopilot.links import Link, LinkSpec, make_link
from hil.autopilot.mavlink import MAVLinkMessage, mav
from hil.autopilot.params import ParamTable
from hil.autopilot.protocol import Protocol
from hil.autopilot.px4_modes import to_flight_mode
from hil.autopilot.setpoints import MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED
from hil.autopilot.settings import (
    CONTROL_PORT,
    DEFAULT_BATTERY_FRAC,
    DEFAULT_POSE_RATE_HZ,
    DEFAULT_TICK_HZ,
    POSE_PORT,
    PX4_SITL_HOME,
    local_endpoint,
)
from hil.autopilot.streams import LinkStreams, Reply, StreamSchedule
from hil.autopilot.telemetry import NORMAL_RATES_HZ, ONBOARD_RATES_HZ, SensorNoise, Telemetry
from hil.autopilot.vehicle import MockPx4, StartPose
from sim.dynamics import Multirotor, MultirotorConfig, WindConfig

log = logging.getLogger("a3d.hil.autopilot")

POSE_TOPIC = topic("/sim/vehicle_pose")


@dataclass
class AutopilotConfig:
    links: list[LinkSpec]
    params: ParamTable
    origin: GeoOrigin = PX4_SITL_HOME
    start: StartPose = field(default_factory=StartPose)
    sys_id: int = 1
    seed: int = 0
    wind: WindConfig = field(default_factory=WindConfig)
    noise: SensorNoise = field(default_factory=SensorNoise)
    airframe: MultirotorConfig = field(default_factory=MultirotorConfig)
    battery: BatteryConfig = field(default_factory=BatteryConfig)
    faults: list[ScheduledFault] = field(default_factory=list)
    pose_endpoint: str = local_endpoint(POSE_PORT)
    pose_rate_hz: float = DEFAULT_POSE_RATE_HZ
    control_endpoint: str = local_endpoint(CONTROL_PORT)
    tick_hz: float = DEFAULT_TICK_HZ
    setpoint_trace: Path | None = None
    duration_s: float = math.inf  # stop after this much simulation time (benchmarks)
    initial_battery_frac: float = DEFAULT_BATTERY_FRAC


def write_delimited(f: IO[bytes], msg: msgs.VelocitySetpoint) -> None:
    data = msg.SerializeToString()
    f.write(struct.pack("<I", len(data)) + data)


def read_setpoint_trace(path: Path) -> list[msgs.VelocitySetpoint]:
    """The setpoints a mock received, in order (see ``--setpoint-trace``)."""
    out = []
    data = path.read_bytes()
    i = 0
    while i + 4 <= len(data):
        (n,) = struct.unpack_from("<I", data, i)
        if i + 4 + n > len(data):
            break  # a record cut short by a crash
        out.append(msgs.VelocitySetpoint.FromString(data[i + 4 : i + 4 + n]))
        i += 4 + n
    return out


class AutopilotServer:
    """Owns every resource of one mock autopilot; ``run()`` until stopped."""

    def __init__(self, cfg: AutopilotConfig) -> None:
        self.cfg = cfg
        self._start_ns = time.monotonic_ns()
        airframe = Multirotor(cfg.airframe, cfg.wind, seed=cfg.seed)
        self.px4 = MockPx4(
            cfg.params,
            airframe,
            cfg.origin,
            battery=cfg.battery,
            start=cfg.start,
            schedule=FaultSchedule(cfg.faults),
        )
        self.px4.battery.set_remaining(cfg.initial_battery_frac)
        self.telemetry = Telemetry(cfg.origin, cfg.noise, seed=cfg.seed, unix_time=time.time)
        self.links: dict[str, Link] = {}
        streams: dict[str, LinkStreams] = {}
        for spec in cfg.links:
            if spec.name in self.links:
                raise ConfigError(f"two links are named {spec.name!r}")
            self.links[spec.name] = make_link(spec, cfg.sys_id, 1)
            rates = ONBOARD_RATES_HZ if spec.stream_mode == "onboard" else NORMAL_RATES_HZ
            streams[spec.name] = LinkStreams(
                spec.name, StreamSchedule(rates, self.telemetry.builders)
            )
        self.protocol = Protocol(self.px4, self.telemetry, streams, sys_id=cfg.sys_id)
        self._ctx = zmq.asyncio.Context()
        self._pose_pub: Publisher | None = None
        self._control: zmq.asyncio.Socket | None = None
        self._trace: IO[bytes] | None = None
        self._stop = asyncio.Event()
        self.ticks = 0
        self.late_ticks = 0
        self.max_lag_s = 0.0

    def sim_time_s(self) -> float:
        return (time.monotonic_ns() - self._start_ns) / 1e9

    # --- life cycle -------------------------------------------------------------------------

    async def start(self) -> None:
        for link in self.links.values():
            link.on_message = self._on_message
            await link.start()
        try:
            self._pose_pub = Publisher(self._ctx, self.cfg.pose_endpoint)
        except zmq.ZMQError as exc:
            raise ConfigError(f"--pose-endpoint {self.cfg.pose_endpoint}: {exc}") from None
        if self.cfg.control_endpoint:
            sock = self._ctx.socket(zmq.REP)
            sock.setsockopt(zmq.LINGER, 0)
            try:
                sock.bind(self.cfg.control_endpoint)
            except zmq.ZMQError as exc:
                sock.close(0)
                raise ConfigError(
                    f"--control-endpoint {self.cfg.control_endpoint}: {exc}"
                ) from None
            self._control = sock
        if self.cfg.setpoint_trace is not None:
            try:
                self._trace = open(self.cfg.setpoint_trace, "wb")  # noqa: SIM115 - closed in close()
            except OSError as exc:
                raise ConfigError(
                    f"--setpoint-trace {self.cfg.setpoint_trace}: {exc.strerror}"
                ) from None

    def describe(self) -> str:
        parts = []
        for link in self.links.values():
            port = getattr(link, "local_port", None)
            desc = link.spec.describe()
            if port is not None and link.spec.local_port == 0:
                desc += f" (local port {port})"
            parts.append(f"{link.name}: {desc}")
        parts.append(f"pose: {self._pose_pub.endpoint if self._pose_pub else '-'}")
        parts.append(f"control: {self.cfg.control_endpoint or '-'}")
        return "; ".join(parts)

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        for link in self.links.values():
            link.close()
        if self._pose_pub is not None:
            self._pose_pub.close()
        if self._control is not None:
            self._control.close(0)
        self._ctx.term()
        if self._trace is not None:
            self._trace.close()

    async def run(self) -> None:
        """Tick until ``stop()`` (or ``duration_s``); the caller then calls ``close()``."""
        tasks = [asyncio.create_task(self._tick_loop(), name="tick")]
        if self._control is not None:
            tasks.append(asyncio.create_task(self._control_loop(), name="control"))
        stop = asyncio.create_task(self._stop.wait())
        try:
            done, _ = await asyncio.wait([*tasks, stop], return_when=asyncio.FIRST_COMPLETED)
            for t in done:
                if t is not stop and t.exception() is not None:
                    raise t.exception()  # type: ignore[misc]
        finally:
            for t in [*tasks, stop]:
                t.cancel()
            for t in tasks:
                with contextlib.suppress(asyncio.CancelledError):
                    await t

    # --- the loop ---------------------------------------------------------------------------

    async def _tick_loop(self) -> None:
        period = 1.0 / self.cfg.tick_hz
        pose_every = max(1, round(self.cfg.tick_hz / self.cfg.pose_rate_hz))
        loop = asyncio.get_running_loop()
        next_t = loop.time()
        while True:
            now = loop.time()
            lag = now - next_t
            if lag > period:
                self.late_ticks += 1
                self.max_lag_s = max(self.max_lag_s, lag)
            t = self.sim_time_s()
            if t >= self.cfg.duration_s:
                self.stop()
                return
            self._send(self.protocol.tick(t), t)
            self._log_events()
            if self.ticks % pose_every == 0:
                self._publish_pose(t)
            if self._trace is not None:
                self._trace.flush()  # readable while the mock runs, a tick behind at most
            self.ticks += 1
            # Absolute deadlines: a late tick shortens the next wait instead of drifting.
            next_t += period
            if next_t < now - 10 * period:
                next_t = now  # a long stall (the machine was suspended): skip, do not burst
            await asyncio.sleep(max(0.0, next_t - loop.time()))

    def _send(self, replies: Sequence[Reply], t: float) -> None:
        for r in replies:
            targets = self.links.values() if r.link is None else [self.links[r.link]]
            for link in targets:
                if self.px4.link_up(link.name, t):
                    link.send(r.msg)

    def _on_message(self, link_name: str, msg: MAVLinkMessage) -> None:
        t = self.sim_time_s()
        if not self.px4.link_up(link_name, t):
            return
        if self._trace is not None and msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            self._trace_setpoint(msg)
        self._send(self.protocol.handle(msg, link_name, t), t)

    def _trace_setpoint(self, m: MAVLinkMessage) -> None:
        assert self._trace is not None
        body = m.coordinate_frame in (MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED)
        sp = msgs.VelocitySetpoint(
            timestamp_ns=time.monotonic_ns(),
            forward_m_s=m.vx if body else math.nan,
            right_m_s=m.vy if body else math.nan,
            down_m_s=m.vz,
            yaw_rate_rad_s=m.yaw_rate,
        )
        write_delimited(self._trace, sp)

    def _log_events(self) -> None:
        # On stdout, one line each: what a desk user watches the mock for.
        for ch in self.px4.drain_mode_changes():
            print(
                f"{ch.t_s:8.2f} s  mode {ch.previous.name} -> {ch.current.name} ({ch.reason})",
                flush=True,
            )
        while self.px4.fault_log:
            t, text = self.px4.fault_log.pop(0)
            print(f"{t:8.2f} s  fault {text}", flush=True)

    def _publish_pose(self, t: float) -> None:
        assert self._pose_pub is not None
        px4 = self.px4
        s = px4.airframe.state
        c = px4.commander
        state = msgs.VehicleState(
            timestamp_ns=time.monotonic_ns(),
            position_ned_m=msgs.Vector3(
                x=s.position_ned_m[0], y=s.position_ned_m[1], z=s.position_ned_m[2]
            ),
            velocity_ned_m_s=msgs.Vector3(
                x=s.velocity_ned_m_s[0], y=s.velocity_ned_m_s[1], z=s.velocity_ned_m_s[2]
            ),
            roll_rad=s.roll_rad,
            pitch_rad=s.pitch_rad,
            yaw_rad=s.yaw_rad,
            yaw_rate_rad_s=s.yaw_rate_rad_s,
            flight_mode=to_flight_mode(c.mode) if c else msgs.FlightMode.FLIGHT_MODE_UNKNOWN,
            armed=bool(c and c.armed),
            in_air=not s.on_ground,
            battery_remaining_frac=px4.battery.remaining_frac,
            sim_time_s=t,
        )
        self._pose_pub.publish(POSE_TOPIC, state)

    async def _control_loop(self) -> None:
        assert self._control is not None
        while True:
            frame = await self._control.recv()
            reply = AutopilotFaultReply()
            try:
                fault = AutopilotFault.FromString(frame)
            except Exception as exc:  # a corrupt request must not kill the autopilot
                reply.accepted, reply.message = False, f"not an AutopilotFault: {exc}"
            else:
                t = self.sim_time_s()
                out = self.px4.inject(fault, t)
                reply.accepted = out.result is MavResult.ACCEPTED
                reply.message, reply.sim_time_s = out.text, t
                self._log_events()
            reply.timestamp_ns = time.monotonic_ns()
            await self._control.send(reply.SerializeToString())

    # --- used by the CLI --------------------------------------------------------------------

    def summary(self) -> str:
        c = self.protocol.counters
        return (
            f"{self.ticks} ticks ({self.late_ticks} late, max lag {self.max_lag_s * 1000:.1f} ms); "
            f"{c.received} messages in ({c.bad_data} bad, {c.commands} commands, "
            f"{c.command_retries} retries, {c.setpoints} setpoints, "
            f"{c.setpoints_rejected} rejected)"
        )


async def serve(cfg: AutopilotConfig) -> AutopilotServer:
    """Run a mock until SIGINT/SIGTERM (or its duration); returns it, closed, for its numbers."""
    server = AutopilotServer(cfg)
    loop = asyncio.get_running_loop()
    try:
        await server.start()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, server.stop)
        log.warning("ready: %s", server.describe())
        print(f"a3d hil autopilot ready: {server.describe()}", flush=True)
        await server.run()
    finally:
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(Exception):
                loop.remove_signal_handler(sig)
        server.close()
    return server


__all__ = ["AutopilotConfig", "AutopilotServer", "mav", "read_setpoint_trace", "serve"]
