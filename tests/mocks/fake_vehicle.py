"""A fake vehicle behind the flight controller's :class:`~onboard.io.flight.vehicle.Vehicle`
contract, for tests in virtual time: it obeys mode commands like PX4 (OFFBOARD only
with a setpoint streaming, Hold/Land on request), reports its mode on a heartbeat, and
records every setpoint with the time it arrived. Faults: a pilot takeover, a dead link.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from a3d import msgs
from a3d.clock import Clock
from onboard.io.flight.vehicle import Latest, Position, VehicleError

FM = msgs.FlightMode
HEARTBEAT_S = 0.5


@dataclass(frozen=True)
class Received:
    t_ns: int
    forward_m_s: float
    right_m_s: float
    down_m_s: float
    yaw_rate_rad_s: float


class FakeVehicle:
    def __init__(self, clock: Clock, altitude_m: float = 2.5) -> None:
        self.clock = clock
        self.on_flight_mode: Callable[[msgs.FlightMode], None] | None = None
        self.setpoints: list[Received] = []
        self.actions: list[tuple[int, str]] = []
        self.alive = True
        self.altitude_m = altitude_m
        self.landing_s = 0.0  # how long a landing takes until touchdown
        self._heartbeat: asyncio.Task[None] | None = None
        self._last_heard_ns: int | None = None

    # -- the Vehicle contract -----------------------------------------------------------
    async def connect(self, url: str, timeout_s: float = 30.0) -> None:
        loop = asyncio.get_running_loop()
        now = self.clock.now_ns
        self.flight_mode: Latest[msgs.FlightMode] = Latest(loop, now)
        self.armed: Latest[bool] = Latest(loop, now)
        self.in_air: Latest[bool] = Latest(loop, now)
        self.position: Latest[Position] = Latest(loop, now)
        self.health: Latest[Any] = Latest(loop, now)
        self._mode = FM.FLIGHT_MODE_HOLD
        self.armed.set(True, now())
        self.in_air.set(True, now())
        self._heartbeat = asyncio.create_task(self._beat())

    @property
    def last_heard_ns(self) -> int | None:
        return self._last_heard_ns

    async def _beat(self) -> None:
        while True:
            if self.alive:
                t = self.clock.now_ns()
                self._last_heard_ns = t
                self.flight_mode.set(self._mode, t)
                self.position.set(Position(0.0, 0.0, self.altitude_m, self.altitude_m), t)
                if self.on_flight_mode is not None:
                    self.on_flight_mode(self._mode)
            await asyncio.sleep(HEARTBEAT_S)

    def _switch(self, mode: msgs.FlightMode) -> None:
        self._mode = mode
        if self.on_flight_mode is not None:
            self.on_flight_mode(mode)
        self.flight_mode.set(mode, self.clock.now_ns())

    async def action(self, name: str, timeout_s: float = 10.0) -> None:
        if not self.alive:  # as MAVSDK: the command goes out, no answer comes back
            await asyncio.sleep(timeout_s)
            raise VehicleError(f"{name}: no answer within {timeout_s:g} s")
        self.actions.append((self.clock.now_ns(), name))
        modes = {"hold": FM.FLIGHT_MODE_HOLD, "land": FM.FLIGHT_MODE_LAND}
        if name in modes:
            self._switch(modes[name])
        if name == "land":
            asyncio.get_running_loop().call_later(self.landing_s, self._touch_down)

    def _touch_down(self) -> None:
        if self.alive:  # a dead link reports nothing, touchdown included
            self.in_air.set(False, self.clock.now_ns())
            self.armed.set(False, self.clock.now_ns())

    def action_blocking(self, name: str) -> None:
        self.actions.append((self.clock.now_ns(), name))

    async def set_takeoff_altitude(self, altitude_m: float, timeout_s: float = 10.0) -> None:
        self.altitude_m = altitude_m

    async def start_offboard(self, timeout_s: float = 10.0) -> None:
        if not self.setpoints:
            raise VehicleError("start offboard refused: NO_SETPOINT_SET")
        self._switch(FM.FLIGHT_MODE_OFFBOARD)

    def send_velocity_body(
        self, forward_m_s: float, right_m_s: float, down_m_s: float, yaw_rate_rad_s: float
    ) -> bool:
        vals = (forward_m_s, right_m_s, down_m_s, yaw_rate_rad_s)
        assert all(math.isfinite(v) for v in vals)
        # Recorded whether or not a live link carries it: tests ask what was sent.
        self.setpoints.append(Received(self.clock.now_ns(), *vals))
        return self.alive

    def state_message(self, now_ns: int) -> msgs.VehicleState | None:
        return None

    def close(self) -> None:
        if self._heartbeat is not None:
            self._heartbeat.cancel()

    # -- faults -------------------------------------------------------------------------
    def pilot_takes_over(self) -> None:
        self._switch(FM.FLIGHT_MODE_POSCTL)

    def kill_link(self) -> None:
        self.alive = False
