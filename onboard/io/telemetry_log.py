"""What the onboard app logs besides its decisions: vehicle telemetry, interface
counters and topics other processes publish. Each is a task that runs until cancelled;
the app keeps them alive through the landing so the log shows the touchdown."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable

import psutil
import zmq.asyncio

from a3d import msgs
from a3d.bus import AsyncSubscriber
from a3d.clock import Clock
from a3d.errors import ConfigError
from a3d.flight_log import BackgroundFlightLog
from a3d.log_channels import location_fix
from a3d.topics import topic
from onboard.core.observations import InterfaceThroughput
from onboard.io.flight.vehicle import Vehicle


async def periodic(period_s: float, clock: Clock, fn: Callable[[int], None]) -> None:
    """Call ``fn(now_ns)`` every ``period_s`` on absolute deadlines."""
    loop = asyncio.get_running_loop()
    deadline = loop.time()
    while True:
        fn(clock.now_ns())
        deadline += period_s
        await asyncio.sleep(max(0.0, deadline - loop.time()))


async def log_vehicle_state(
    vehicle: Vehicle, log: BackgroundFlightLog, clock: Clock, period_s: float = 0.1
) -> None:
    """``/vehicle/state`` from MAVSDK's telemetry (nothing until real data has come), and
    ``/vehicle/location`` where the autopilot reports a global position."""

    def sample(now: int) -> None:
        st = vehicle.state_message(now)
        if st is not None:
            log.write("/vehicle/state", st)
        pos = vehicle.position.value
        if pos is not None:
            fix = location_fix(
                pos.latitude_deg, pos.longitude_deg, pos.absolute_altitude_m, now + log.offset_ns
            )
            if fix is not None:
                log.write("/vehicle/location", fix, now)

    await periodic(period_s, clock, sample)


async def log_interface(
    iface: str, log: BackgroundFlightLog, clock: Clock, period_s: float = 1.0
) -> None:
    """``/link/sample`` (source ``interface``): what the interface carried, from psutil."""
    counters = psutil.net_io_counters(pernic=True)
    if iface not in counters:
        raise ConfigError(f"no network interface {iface!r}; there are {sorted(counters)}")
    it = InterfaceThroughput()

    def sample(now: int) -> None:
        c = psutil.net_io_counters(pernic=True)[iface]
        tx, _rx = it.update(c.bytes_sent, c.bytes_recv, now)
        if math.isfinite(tx):
            log.write(
                "/link/sample",
                msgs.LinkSample(
                    timestamp_ns=now,
                    bandwidth_mbit_s=tx,
                    rtt_s=math.nan,
                    loss_frac=math.nan,
                    source="interface",
                ),
            )

    await periodic(period_s, clock, sample)


async def record_topic(
    ctx: zmq.asyncio.Context, topic_name: str, endpoint: str, log: BackgroundFlightLog
) -> None:
    """Log everything another process publishes on ``topic_name`` at ``endpoint``."""
    sub: AsyncSubscriber[msgs.VehicleState] = AsyncSubscriber(ctx, endpoint, topic(topic_name))
    try:
        while True:
            log.write(topic_name, await sub.recv())
    finally:
        sub.close()
