"""What the flight controller needs of a vehicle: the :class:`Vehicle` protocol, and the
latest-value telemetry mailboxes it reads.

:class:`onboard.io.flight.mavsdk_vehicle.MavsdkVehicle` is the real one (MAVSDK 4 to PX4);
tests fly the controller against a fake (``tests/mocks/fake_vehicle.py``) in virtual
time, so the controller depends on this contract only.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, Protocol, TypeVar

from a3d import msgs
from a3d.errors import A3DError

T = TypeVar("T")


class VehicleError(A3DError):
    """A command the vehicle refused or did not answer; the message says which and why."""


@dataclass(frozen=True)
class Position:
    latitude_deg: float
    longitude_deg: float
    absolute_altitude_m: float
    relative_altitude_m: float


class Latest(Generic[T]):
    """A latest-value mailbox written from another thread (MAVSDK's), read in the loop.

    ``value`` is None until real data has arrived (unlike MAVSDK's cached getters);
    waiters wake on every new value. ``received_ns`` is on ``now_ns``'s clock.
    """

    def __init__(
        self, loop: asyncio.AbstractEventLoop, now_ns: Callable[[], int] = time.monotonic_ns
    ) -> None:
        self._loop = loop
        self._now_ns = now_ns
        self.value: T | None = None
        self.received_ns = 0
        self.count = 0
        self._waiters: set[asyncio.Future[None]] = set()

    def put(self, value: T) -> None:
        """Called on another thread."""
        # A callback racing the loop's end (close() not yet called) has nowhere to go.
        with contextlib.suppress(RuntimeError):
            self._loop.call_soon_threadsafe(self.set, value, self._now_ns())

    def set(self, value: T, t_ns: int) -> None:
        """Called in the loop."""
        self.value = value
        self.received_ns = t_ns
        self.count += 1
        for w in list(self._waiters):
            if not w.done():
                w.set_result(None)

    async def wait_for(self, pred: Callable[[T], bool], timeout_s: float, what: str) -> T:
        """The first value (current or future) for which ``pred`` holds; VehicleError on timeout."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while True:
            v = self.value
            if v is not None and pred(v):
                return v
            remaining = deadline - loop.time()
            if remaining <= 0:
                raise VehicleError(
                    f"timed out after {timeout_s:g} s waiting for {what} (last: {v})"
                )
            fut: asyncio.Future[None] = loop.create_future()
            self._waiters.add(fut)
            try:
                with contextlib.suppress(asyncio.TimeoutError):
                    await asyncio.wait_for(fut, remaining)
            finally:
                self._waiters.discard(fut)


class Vehicle(Protocol):
    """The autopilot as the flight controller commands it."""

    on_flight_mode: Callable[[msgs.FlightMode], None] | None  # called at every mode report
    flight_mode: Latest[msgs.FlightMode]
    armed: Latest[bool]
    in_air: Latest[bool]
    position: Latest[Position]
    health: Latest[Any]

    @property
    def last_heard_ns(self) -> int | None:
        """When anything last arrived from the autopilot (its heartbeat, telemetry)."""
        ...

    async def connect(self, url: str, timeout_s: float = 30.0) -> None: ...

    async def action(self, name: str, timeout_s: float = 10.0) -> None: ...

    def action_blocking(self, name: str) -> None: ...

    async def set_takeoff_altitude(self, altitude_m: float, timeout_s: float = 10.0) -> None: ...

    async def start_offboard(self, timeout_s: float = 10.0) -> None: ...

    def send_velocity_body(
        self, forward_m_s: float, right_m_s: float, down_m_s: float, yaw_rate_rad_s: float
    ) -> bool: ...

    def state_message(self, now_ns: int) -> msgs.VehicleState | None:
        """The latest telemetry as a VehicleState for the log (None before any arrived)."""
        ...

    def close(self) -> None: ...
