"""The vehicle through MAVSDK 4.x, with its traps designed out (each one was measured,
see ``docs/flight_controller.md``):

* The ``*Async`` plugin wrappers run every call in the loop's default thread-pool executor
  (6 workers on 2 cores), so pending commands make ``set_velocity_body`` wait ~1 s. Here
  the setpoint goes through the synchronous plugin, called directly: a few microseconds,
  it only queues a MAVLink message, and it never waits behind anything. Commands use the
  plugins' callback (``*_async``) forms, resolved into asyncio futures, so they occupy no
  thread at all; the parameter calls (blocking only) get their own small executor.
* ``Action.arm_force()`` sends ``COMPONENT_ARM_DISARM(0, 21196)``, the kill command: it
  is never called (nor ``kill``).
* The cached getters (``telemetry.health()``, ``in_air()``, ...) answer defaults (False,
  0) before any data has arrived. Telemetry here is subscriptions only, into latest-value
  mailboxes that say whether a real value has arrived; waits are on those.
* MAVSDK stops re-sending offboard setpoints ~3 s after ``start()`` when the heartbeat
  does not report OFFBOARD, so ``start_offboard`` waits for the heartbeat to say so.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import threading
import time
from collections.abc import Awaitable, Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

from a3d import msgs
from onboard.io.flight.vehicle import Latest, Position, VehicleError

log = logging.getLogger(__name__)

T = TypeVar("T")

# MAVSDK's Telemetry.FlightMode, by value, to the a3d message contract.
_MODES = {
    0: msgs.FlightMode.FLIGHT_MODE_UNKNOWN,
    1: msgs.FlightMode.FLIGHT_MODE_UNKNOWN,  # READY
    2: msgs.FlightMode.FLIGHT_MODE_TAKEOFF,
    3: msgs.FlightMode.FLIGHT_MODE_HOLD,
    4: msgs.FlightMode.FLIGHT_MODE_MISSION,
    5: msgs.FlightMode.FLIGHT_MODE_RTL,
    6: msgs.FlightMode.FLIGHT_MODE_LAND,
    7: msgs.FlightMode.FLIGHT_MODE_OFFBOARD,
    9: msgs.FlightMode.FLIGHT_MODE_MANUAL,
    10: msgs.FlightMode.FLIGHT_MODE_ALTCTL,
    11: msgs.FlightMode.FLIGHT_MODE_POSCTL,
    13: msgs.FlightMode.FLIGHT_MODE_MANUAL,  # STABILIZED
}


def to_flight_mode(mavsdk_mode: int) -> msgs.FlightMode:
    return _MODES.get(int(mavsdk_mode), msgs.FlightMode.FLIGHT_MODE_UNKNOWN)


class MavsdkVehicle:
    """One autopilot through MAVSDK: connect, telemetry mailboxes, commands, setpoints."""

    def __init__(self, now_ns: Callable[[], int] = time.monotonic_ns) -> None:
        self._now_ns = now_ns
        self._mavsdk: Any = None
        self._system: Any = None  # the synchronous mavsdk.System
        self._plugins: dict[str, Any] = {}
        self._subs: list[tuple[Any, str, Any]] = []
        self._param_executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mavsdk-param")
        self._send_lock = threading.Lock()  # the loop thread and the stall guard both send
        self.loop: asyncio.AbstractEventLoop | None = None
        self.flight_mode: Latest[msgs.FlightMode]
        self.armed: Latest[bool]
        self.in_air: Latest[bool]
        self.position: Latest[Position]
        self.health: Latest[Any]
        # For the flight log: local NED pose and velocity, attitude, battery.
        self.ned: Latest[tuple[tuple[float, float, float], tuple[float, float, float]]]
        self.attitude_rad: Latest[tuple[float, float, float]]  # roll, pitch, yaw
        self.battery_frac: Latest[float]
        self.on_flight_mode: Callable[[msgs.FlightMode], None] | None = None
        self._boxes: list[Latest[Any]] = []
        self.setpoints_sent = 0
        self.setpoint_errors = 0

    # --- connection ------------------------------------------------------------------------

    async def connect(self, url: str, timeout_s: float = 30.0) -> None:
        """Connect to ``url`` (``udpin://0.0.0.0:14540``, ``serial:///dev/ttyACM0:921600``)
        and wait for an autopilot's heartbeat."""
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, MavsdkConnectionError
        from mavsdk.plugins.action import Action
        from mavsdk.plugins.offboard import Offboard
        from mavsdk.plugins.param import Param
        from mavsdk.plugins.telemetry import Telemetry

        self.loop = loop = asyncio.get_running_loop()
        self.flight_mode, self.armed, self.in_air = self._mailboxes(loop, 3)
        self.position, self.health = self._mailboxes(loop, 2)
        self.ned, self.attitude_rad, self.battery_frac = self._mailboxes(loop, 3)
        cfg = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
        self._mavsdk = Mavsdk(cfg)
        try:
            await self._mavsdk.add_any_connection(url)
        except MavsdkConnectionError as exc:
            raise VehicleError(f"cannot open {url}: {exc}") from None
        system = await self._mavsdk.first_autopilot(timeout_s=timeout_s)
        if system is None:
            raise VehicleError(f"no autopilot heartbeat on {url} within {timeout_s:g} s")
        self._system = system._system
        self._plugins = {
            "action": Action(self._system),
            "offboard": Offboard(self._system),
            "param": Param(self._system),
            "telemetry": Telemetry(self._system),
        }
        tel = self._plugins["telemetry"]
        self._subscribe(tel, "flight_mode", self._on_mode)
        self._subscribe(tel, "armed", lambda v, _: self.armed.put(bool(v)))
        self._subscribe(tel, "in_air", lambda v, _: self.in_air.put(bool(v)))
        self._subscribe(tel, "health", lambda v, _: self.health.put(v))
        self._subscribe_log_telemetry(tel)
        self._subscribe(
            tel,
            "position",
            lambda p, _: self.position.put(
                Position(
                    p.latitude_deg, p.longitude_deg, p.absolute_altitude_m, p.relative_altitude_m
                )
            ),
        )

    def _mailboxes(self, loop: asyncio.AbstractEventLoop, n: int) -> list[Latest[Any]]:
        boxes: list[Latest[Any]] = [Latest(loop, self._now_ns) for _ in range(n)]
        self._boxes.extend(boxes)
        return boxes

    @property
    def last_heard_ns(self) -> int | None:
        """When anything last arrived from the autopilot (None before the first)."""
        heard = [b.received_ns for b in self._boxes if b.count]
        return max(heard) if heard else None

    def _subscribe_log_telemetry(self, tel: Any) -> None:
        def ned(pv: Any, _: Any) -> None:
            p, v = pv.position, pv.velocity
            self.ned.put(((p.north_m, p.east_m, p.down_m), (v.north_m_s, v.east_m_s, v.down_m_s)))

        def att(e: Any, _: Any) -> None:
            self.attitude_rad.put(
                (math.radians(e.roll_deg), math.radians(e.pitch_deg), math.radians(e.yaw_deg))
            )

        self._subscribe(tel, "position_velocity_ned", ned)
        self._subscribe(tel, "attitude_euler", att)
        self._subscribe(
            tel, "battery", lambda b, _: self.battery_frac.put(b.remaining_percent / 100)
        )

    def state_message(self, now_ns: int) -> msgs.VehicleState | None:
        """The latest telemetry as a VehicleState for the log (None before any arrived)."""
        if self.ned.value is None:
            return None
        (n, e, d), (vn, ve, vd) = self.ned.value
        roll, pitch, yaw = self.attitude_rad.value or (math.nan, math.nan, math.nan)
        return msgs.VehicleState(
            timestamp_ns=now_ns,
            position_ned_m=msgs.Vector3(x=n, y=e, z=d),
            velocity_ned_m_s=msgs.Vector3(x=vn, y=ve, z=vd),
            roll_rad=roll,
            pitch_rad=pitch,
            yaw_rad=yaw,
            yaw_rate_rad_s=math.nan,
            flight_mode=self.flight_mode.value or msgs.FlightMode.FLIGHT_MODE_UNKNOWN,
            armed=bool(self.armed.value),
            in_air=bool(self.in_air.value),
            battery_remaining_frac=(
                self.battery_frac.value if self.battery_frac.value is not None else math.nan
            ),
            sim_time_s=math.nan,
        )

    def subscribe_mavlink(
        self, message_name: str, cb: Callable[[dict[str, Any], int], None]
    ) -> None:
        """``cb(fields, received_ns)`` in the loop for every ``message_name`` the autopilot
        sends (MAVSDK's MavlinkDirect: what Telemetry does not decode, such as the
        POSITION_TARGET_LOCAL_NED setpoint PX4 reports in any mode). Call after connect."""
        import json

        from mavsdk.plugins.mavlink_direct import MavlinkDirect

        loop = self.loop
        if loop is None or self._system is None:
            raise VehicleError(f"subscribe to {message_name}: not connected")
        if "mavlink_direct" not in self._plugins:
            self._plugins["mavlink_direct"] = MavlinkDirect(self._system)

        def on_message(m: Any, _ud: Any) -> None:  # a MAVSDK thread
            try:
                fields = json.loads(m.fields_json)
            except ValueError:
                return
            with contextlib.suppress(RuntimeError):  # the loop may be closing
                loop.call_soon_threadsafe(cb, fields, self._now_ns())

        handle = self._plugins["mavlink_direct"].subscribe_message(message_name, on_message)
        self._subs.append((self._plugins["mavlink_direct"], "message", handle))

    def _subscribe(self, plugin: Any, name: str, cb: Callable[[Any, Any], None]) -> None:
        handle = getattr(plugin, f"subscribe_{name}")(cb)
        self._subs.append((plugin, name, handle))

    def _on_mode(self, mode: Any, _ud: Any) -> None:
        """On a MAVSDK thread: the takeover check runs here, before the loop even wakes."""
        fm = to_flight_mode(int(mode))
        if self.on_flight_mode is not None:
            self.on_flight_mode(fm)
        self.flight_mode.put(fm)

    def close(self) -> None:
        for plugin, name, handle in self._subs:
            with contextlib.suppress(Exception):
                getattr(plugin, f"unsubscribe_{name}")(handle)
        self._subs.clear()
        self._plugins.clear()
        self._param_executor.shutdown(wait=False, cancel_futures=True)
        if self._mavsdk is not None:
            self._mavsdk.destroy()
            self._mavsdk = None

    # --- commands (no thread is held while the vehicle answers) ------------------------------

    def _plugin(self, name: str) -> Any:
        p = self._plugins.get(name)
        if p is None:
            raise VehicleError("not connected to a vehicle")
        return p

    async def _callback_call(
        self, what: str, start: Callable[[Callable[[Any, Any], None]], None], timeout_s: float
    ) -> None:
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[Any] = loop.create_future()

        def resolve(result: Any) -> None:
            if not fut.done():
                fut.set_result(result)

        def done(result: Any, _ud: Any) -> None:
            loop.call_soon_threadsafe(resolve, result)

        start(done)
        try:
            result = await asyncio.wait_for(fut, timeout_s)
        except TimeoutError:
            raise VehicleError(f"{what}: no answer within {timeout_s:g} s") from None
        if getattr(result, "name", "") != "SUCCESS":
            raise VehicleError(f"{what} refused: {getattr(result, 'name', result)}")

    async def action(self, name: str, timeout_s: float = 10.0) -> None:
        """arm, disarm, takeoff, land, hold, return_to_launch (never arm_force or kill)."""
        if name not in ("arm", "disarm", "takeoff", "land", "hold", "return_to_launch"):
            raise ValueError(f"action {name!r} is not one the flight controller may send")
        fn = getattr(self._plugin("action"), f"{name}_async")
        await self._callback_call(name, fn, timeout_s)

    def action_blocking(self, name: str) -> None:
        """The same from another thread (the stall guard), blocking it until answered."""
        if name not in ("hold", "land"):
            raise ValueError(f"action {name!r} is not one the stall guard may send")
        getattr(self._plugin("action"), name)()

    async def set_takeoff_altitude(self, altitude_m: float, timeout_s: float = 10.0) -> None:
        act = self._plugin("action")
        await self._callback_call(
            f"set take-off altitude {altitude_m:g} m",
            lambda cb: act.set_takeoff_altitude_async(altitude_m, cb),
            timeout_s,
        )

    async def start_offboard(self, timeout_s: float = 10.0) -> None:
        await self._callback_call("start offboard", self._plugin("offboard").start_async, timeout_s)

    # --- setpoints: the fast path ------------------------------------------------------------

    def send_velocity_body(
        self, forward_m_s: float, right_m_s: float, down_m_s: float, yaw_rate_rad_s: float
    ) -> bool:
        """Queue one VelocityBodyYawspeed (deg/s at this boundary only); never blocks on IO.

        Non-finite values become 0 (and are counted): a NaN must never reach the autopilot.
        """
        from mavsdk.plugins.offboard import OffboardError, VelocityBodyYawspeed

        vals = [forward_m_s, right_m_s, down_m_s, yaw_rate_rad_s]
        if not all(math.isfinite(v) for v in vals):
            self.setpoint_errors += 1
            log.error("non-finite setpoint %s replaced by a hover", vals)
            vals = [0.0, 0.0, 0.0, 0.0]
        sp = VelocityBodyYawspeed(vals[0], vals[1], vals[2], math.degrees(vals[3]))
        off = self._plugins.get("offboard")
        if off is None:
            return False
        try:
            with self._send_lock:
                off.set_velocity_body(sp)
        except OffboardError as exc:
            self.setpoint_errors += 1
            log.warning("setpoint not sent: %s", exc)
            return False
        self.setpoints_sent += 1
        return True

    # --- parameters (blocking calls: on their own executor) ----------------------------------

    async def _param_call(self, fn: Callable[..., T], *args: Any) -> T:
        loop = asyncio.get_running_loop()
        return await loop.run_in_executor(self._param_executor, fn, *args)

    async def get_all_params(self) -> tuple[dict[str, int], dict[str, float]]:
        allp = await self._param_call(self._plugin("param").get_all_params)
        ints = {p.name: int(p.value) for p in allp.int_params}
        floats = {p.name: float(p.value) for p in allp.float_params}
        return ints, floats

    async def set_param(self, name: str, value: int | float, is_int: bool) -> None:
        from mavsdk.plugins.param import ParamError

        param = self._plugin("param")
        fn = param.set_param_int if is_int else param.set_param_float
        try:
            await self._param_call(fn, name, int(value) if is_int else float(value))
        except ParamError as exc:
            raise VehicleError(f"setting {name} = {value} failed: {exc}") from None


async def with_timeout(aw: Awaitable[T], timeout_s: float, what: str) -> T:
    try:
        return await asyncio.wait_for(aw, timeout_s)
    except TimeoutError:
        raise VehicleError(f"{what}: timed out after {timeout_s:g} s") from None
