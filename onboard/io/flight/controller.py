"""The flight controller the onboard app drives: bring-up, offboard, the setpoint keeper,
the watchdogs, pilot takeover, landing.

Life cycle::

    fc = FlightController(FlightConfig(...))
    fc.on_setpoint.append(log_setpoint)        # every VelocitySetpoint sent
    fc.on_mode_change.append(log_mode)         # every FlightModeChange
    await fc.connect("udpin://0.0.0.0:14540")
    await fc.bring_up(altitude_m=5.0)          # health, arm, take off, climb
    await fc.start_offboard()                  # prime, OFFBOARD, keeper + guards running
    fc.submit(nav_decision)                    # as often as decisions come; never blocks
    ...
    await fc.land()
    await fc.shutdown()

Safety rules it keeps (ARCHITECTURE.md, "Safety rules on board"):

* the keeper sends at ``setpoint_rate_hz`` (>= 20 Hz) on absolute deadlines whatever the
  app does, and at once when a decision arrives;
* the newest decision older than ``decision_timeout_s``: zero velocity (hover); stale for
  ``stall_action_after_s``: Hold or Land (``stall_action``); the event loop itself
  blocked: the :class:`LoopStallGuard` thread hovers, then holds or lands;
* the flight mode leaves OFFBOARD (pilot, failsafe, ground station): commanding stops at
  once (checked on MAVSDK's thread, before the loop wakes), and the controller never
  switches back by itself.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import Awaitable, Callable

from a3d import msgs
from a3d.clock import NS_PER_S, Clock, MonotonicClock, ns_to_s
from a3d.errors import A3DError, ConfigError
from onboard.core.command_law import Decision, from_nav_decision
from onboard.core.exit_codes import LINK_LOST
from onboard.core.flight_config import FlightConfig, FlightControllerError, State
from onboard.core.supervisor import (
    OFFBOARD,
    OffboardSupervisor,
    Telemetry,
    Tick,
    is_alarm,
    mode_change_reason,
    setpoint_message,
)
from onboard.io.flight.stall_guard import LoopStallGuard
from onboard.io.flight.vehicle import Vehicle, VehicleError

log = logging.getLogger(__name__)
# Altitude telemetry older than this is not used for the altitude hold.
ALTITUDE_FRESH_NS = NS_PER_S
_LINK_POLL_S = 0.25  # how often a wait on the vehicle checks that its link lives


class FlightController:
    def __init__(
        self,
        config: FlightConfig | None = None,
        *,
        clock: Clock | None = None,
        vehicle: Vehicle | None = None,
    ) -> None:
        self.cfg = config or FlightConfig()
        self.clock = clock or MonotonicClock()
        if vehicle is None:
            from onboard.io.flight.mavsdk_vehicle import MavsdkVehicle

            vehicle = MavsdkVehicle(self.clock.now_ns)
        self.vehicle = vehicle
        self.supervisor = OffboardSupervisor(self.cfg)
        self.law = self.supervisor.law
        self.on_setpoint: list[Callable[[msgs.VelocitySetpoint], None]] = []
        self.on_mode_change: list[Callable[[msgs.FlightModeChange], None]] = []
        self.state = State.IDLE
        self.release_reason = ""
        # Read and written from MAVSDK's thread and the guard thread: plain attributes
        # whose single assignments are atomic under the GIL.
        self._commanding = False
        self._offboard_confirmed = False
        self._last_tick_ns = 0
        self._mode = msgs.FlightMode.FLIGHT_MODE_UNKNOWN
        self._expected_modes: set[msgs.FlightMode] = set()
        self._wake = asyncio.Event()
        self._keeper: asyncio.Task[None] | None = None
        self._stall_task: asyncio.Task[None] | None = None
        self._guard: LoopStallGuard | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._guard_reason = ""
        self.setpoints_sent = 0
        self.decisions_rejected = 0

    # --- queries ----------------------------------------------------------------------------

    @property
    def commanding(self) -> bool:
        return self._commanding

    @property
    def flight_mode(self) -> msgs.FlightMode:
        return self._mode

    @property
    def target_altitude_m(self) -> float | None:
        return self.supervisor.target_altitude_m

    @property
    def link_lost(self) -> bool:
        return self.release_reason.startswith(LINK_LOST)

    # --- connection -------------------------------------------------------------------------

    async def connect(self, url: str) -> None:
        self._loop = asyncio.get_running_loop()
        self.vehicle.on_flight_mode = self._on_flight_mode_thread
        await self.vehicle.connect(url, self.cfg.connect_timeout_s)
        self.state = State.CONNECTED

    def _on_flight_mode_thread(self, fm: msgs.FlightMode) -> None:
        """On MAVSDK's thread, at every heartbeat: stop commanding the moment OFFBOARD ends."""
        if fm == self._mode:
            return
        if fm == OFFBOARD and self._commanding:
            self._offboard_confirmed = True
        elif self._commanding and self._offboard_confirmed and fm != OFFBOARD:
            self._commanding = False
        t_ns = self.clock.now_ns()
        previous, self._mode = self._mode, fm
        if self._loop is not None:
            with contextlib.suppress(RuntimeError):  # the loop has ended: nobody to tell
                self._loop.call_soon_threadsafe(self._mode_changed, previous, fm, t_ns)

    def _mode_changed(self, previous: msgs.FlightMode, current: msgs.FlightMode, t_ns: int) -> None:
        reason = mode_change_reason(previous, current, self._expected_modes, self._guard_reason)
        if previous == OFFBOARD and self.state is State.OFFBOARD and not self._commanding:
            self._release(reason or "left offboard")
        change = msgs.FlightModeChange(
            timestamp_ns=t_ns, previous=previous, current=current, reason=reason
        )
        log.log(
            logging.WARNING if is_alarm(reason) else logging.INFO,
            "flight mode %s -> %s %s",
            msgs.FlightMode.Name(previous),
            msgs.FlightMode.Name(current),
            reason,
        )
        for cb in self.on_mode_change:
            cb(change)

    def _release(self, reason: str) -> None:
        """Commanding is over for this flight; the pilot or the autopilot has the drone."""
        self._commanding = False
        self.supervisor.release(reason)
        if self.state is State.OFFBOARD:
            self.state = State.RELEASED
            self.release_reason = reason
            log.warning("flight controller released the drone: %s", reason)
        self._wake.set()

    # --- bring-up ---------------------------------------------------------------------------

    async def bring_up(self, altitude_m: float) -> None:
        """Wait for health, arm, take off and climb to ``altitude_m`` above home."""
        if self.state is not State.CONNECTED:
            raise FlightControllerError(
                f"bring_up needs a connected vehicle, not {self.state.value}"
            )
        if not (math.isfinite(altitude_m) and 1.0 <= altitude_m <= 120.0):
            raise ConfigError(f"flight altitude {altitude_m} m must be within 1..120 m")
        v, cfg = self.vehicle, self.cfg
        await v.health.wait_for(
            lambda h: h.is_global_position_ok and h.is_home_position_ok and h.is_armable,
            cfg.health_timeout_s,
            "health: global position, home position and armable",
        )
        await v.set_takeoff_altitude(altitude_m, cfg.command_timeout_s)
        await v.action("arm", cfg.command_timeout_s)
        try:
            self._expected_modes = {
                msgs.FlightMode.FLIGHT_MODE_TAKEOFF,
                msgs.FlightMode.FLIGHT_MODE_HOLD,
            }
            await v.action("takeoff", cfg.command_timeout_s)
            await v.in_air.wait_for(bool, cfg.takeoff_timeout_s, "in air after take-off")
            await v.position.wait_for(
                lambda p: p.relative_altitude_m >= altitude_m - cfg.altitude_tolerance_m,
                cfg.takeoff_timeout_s,
                f"altitude {altitude_m:g} m",
            )
        except BaseException:
            await self._abort_bring_up()
            raise
        self.supervisor.target_altitude_m = altitude_m
        self.state = State.AIRBORNE

    async def _abort_bring_up(self) -> None:
        with contextlib.suppress(A3DError, asyncio.TimeoutError):
            if self.vehicle.in_air.value:
                await self.vehicle.action("land", self.cfg.command_timeout_s)
            else:
                await self.vehicle.action("disarm", self.cfg.command_timeout_s)

    # --- offboard ---------------------------------------------------------------------------

    async def start_offboard(self) -> None:
        """Prime a zero setpoint, switch to OFFBOARD, run the keeper and the guards.

        After :meth:`bring_up`, or on a drone a pilot has flown up by hand (armed and in
        the air): then the current altitude becomes the one held.
        """
        v = self.vehicle
        if self.state is State.CONNECTED and v.armed.value and v.in_air.value:
            pos = v.position.value
            self.supervisor.target_altitude_m = pos.relative_altitude_m if pos else None
            self.state = State.AIRBORNE
        if self.state is not State.AIRBORNE:
            raise FlightControllerError(
                f"start_offboard needs an airborne vehicle, not {self.state.value}"
            )
        self.supervisor.start(self.clock.now_ns(), self.supervisor.target_altitude_m)
        self._offboard_confirmed = False
        self._commanding = True
        self._last_tick_ns = self.clock.now_ns()
        # The keeper streams (a hover: no decision yet) before and while the switch happens.
        self._keeper = asyncio.create_task(self._keep(), name="setpoint-keeper")
        try:
            await asyncio.sleep(0)  # let the keeper send its first setpoint: the prime
            self._expected_modes = {OFFBOARD}
            try:
                await v.start_offboard(self.cfg.command_timeout_s)
            except VehicleError as exc:
                if "NO_SETPOINT_SET" not in str(exc):
                    raise
                # A heartbeat between prime and start made MAVSDK drop the prime: again.
                v.send_velocity_body(0.0, 0.0, 0.0, 0.0)
                await v.start_offboard(self.cfg.command_timeout_s)
            await v.flight_mode.wait_for(
                lambda m: m == OFFBOARD, 3.0, "heartbeat reporting OFFBOARD"
            )
            self._offboard_confirmed = True
        except BaseException as exc:
            self._commanding = False
            await self._stop_keeper()
            log.error("offboard start failed (%s): landing", exc)
            with contextlib.suppress(A3DError):
                await self.vehicle.action("land", self.cfg.command_timeout_s)
            self.state = State.AIRBORNE
            if isinstance(exc, VehicleError):
                raise FlightControllerError(
                    f"offboard refused: {exc}; the drone is landing"
                ) from None
            raise
        self.state = State.OFFBOARD
        self._guard = LoopStallGuard(
            last_tick_ns=lambda: self._last_tick_ns,
            commanding=lambda: self._commanding,
            hover=self._guard_hover,
            action=self._guard_action,
            hover_after_s=self.cfg.loop_stall_hover_s,
            action_after_s=self.cfg.loop_stall_action_s,
            now_ns=self.clock.now_ns,
        )
        self._guard.start()

    def _guard_hover(self) -> None:
        self.vehicle.send_velocity_body(0.0, 0.0, 0.0, 0.0)

    def _guard_action(self) -> None:
        """On the guard's thread: the event loop is blocked, so hold/land from here."""
        self._guard_reason = f"event loop stalled: {self.cfg.stall_action}"
        self.vehicle.action_blocking(self.cfg.stall_action)

    def submit_velocity(
        self, forward_m_s: float, right_m_s: float, down_m_s: float, yaw_rate_rad_s: float
    ) -> bool:
        """A scripted body velocity instead of the law's output (tests, calibration flights).

        It is held like a decision: applied at once, hover once older than the law's
        ``decision_timeout_s``, the stall action after ``stall_action_after_s``. Values
        are clipped to the law's limits; a NaN is refused.
        """
        vals = (forward_m_s, right_m_s, down_m_s, yaw_rate_rad_s)
        if not self.supervisor.submit_velocity(*vals, self.clock.now_ns()):
            self.decisions_rejected += 1
            log.warning("scripted velocity refused: not finite: %s", vals)
            return False
        self._wake.set()
        return True

    def submit(self, decision: msgs.NavDecision | Decision) -> bool:
        """Give the newest decision to the keeper; it is applied at once. Never blocks."""
        d = decision if isinstance(decision, Decision) else from_nav_decision(decision)
        why = self.supervisor.submit(d, self.clock.now_ns())
        if why:
            self.decisions_rejected += 1
            log.warning("decision refused: %s", why)
            return False
        self._wake.set()
        return True

    def telemetry(self, now_ns: int) -> Telemetry:
        """What the keeper knows of the vehicle now: a fresh altitude, the link's age."""
        alt = None
        pos = self.vehicle.position
        fresh = pos.value is not None and now_ns - pos.received_ns < ALTITUDE_FRESH_NS
        if self.cfg.hold_altitude and fresh and pos.value is not None:
            alt = pos.value.relative_altitude_m
        return Telemetry(alt, self.vehicle.last_heard_ns)

    async def _keep(self) -> None:
        while self._commanding:
            self._wake.clear()
            now_ns = self.clock.now_ns()
            tel = self.telemetry(now_ns)
            tick = self.supervisor.tick(now_ns, tel)
            if tick.release_reason:
                self._end_by_supervisor(tick)
                break
            if not self._still_commanding():
                break  # the mode changed while we computed: not one more setpoint
            sp = tick.setpoint
            self.vehicle.send_velocity_body(
                sp.forward_m_s, sp.right_m_s, sp.down_m_s, sp.yaw_rate_rad_s
            )
            self._last_tick_ns = self.clock.now_ns()
            self.setpoints_sent += 1
            msg = setpoint_message(now_ns, sp, tel.altitude_m)
            for cb in self.on_setpoint:
                cb(msg)
            timeout_s = max(0.0, ns_to_s(tick.next_wake_ns - self.clock.now_ns()))
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake.wait(), timeout_s)

    def _end_by_supervisor(self, tick: Tick) -> None:
        """The supervisor ended commanding: a stall (hold or land now) or a lost link."""
        self._commanding = False
        if tick.stall_action is None:
            log.error("%s: commanding stops", tick.release_reason)
            self._release(tick.release_reason)
            # a flight event the log must show: nobody knows the mode any more
            change = msgs.FlightModeChange(
                timestamp_ns=self.clock.now_ns(),
                previous=self._mode,
                current=msgs.FlightMode.FLIGHT_MODE_UNKNOWN,
                reason=tick.release_reason,
            )
            for cb in self.on_mode_change:
                cb(change)
            return
        log.error("app stalled: %s", tick.release_reason)
        self._expected_modes = {
            msgs.FlightMode.FLIGHT_MODE_HOLD
            if tick.stall_action == "hold"
            else msgs.FlightMode.FLIGHT_MODE_LAND
        }
        self._release(tick.release_reason)
        self._stall_task = asyncio.create_task(
            self.vehicle.action(tick.stall_action, self.cfg.command_timeout_s)
        )

    def _still_commanding(self) -> bool:
        """Re-read the flag another thread may have cleared since the loop last looked."""
        return self._commanding

    async def _stop_keeper(self) -> None:
        self._commanding = False
        self._wake.set()
        if self._keeper is not None:
            with contextlib.suppress(asyncio.CancelledError):
                await self._keeper
            self._keeper = None

    # --- the end ----------------------------------------------------------------------------

    async def land(self) -> None:
        """Stop commanding, land, wait until on the ground and disarmed."""
        if self.state is State.OFFBOARD:
            self.state = State.AIRBORNE  # we let go ourselves: not a release
        await self._stop_keeper()
        if self._guard is not None:
            self._guard.stop()
            self._guard = None
        v = self.vehicle
        if self.state in (State.OFFBOARD, State.RELEASED, State.AIRBORNE) or v.in_air.value:
            self._expected_modes = {msgs.FlightMode.FLIGHT_MODE_LAND}
            await self._unless_link_lost(v.action("land", self.cfg.command_timeout_s), "landing")
            await self.wait_landed()
        self.state = State.LANDED

    async def wait_landed(self) -> None:
        """Wait until the vehicle is down and disarmed; VehicleError at once when its link
        is lost on the way (nothing will report the touchdown), or after the timeout."""
        v, t = self.vehicle, self.cfg.land_timeout_s
        await self._unless_link_lost(
            v.in_air.wait_for(lambda x: not x, t, "landed"), "waiting to be landed"
        )
        await self._unless_link_lost(
            v.armed.wait_for(lambda x: not x, t, "disarmed after landing"), "waiting to be disarmed"
        )

    async def _unless_link_lost(self, aw: Awaitable[object], what: str) -> None:
        """Await ``aw`` (a command's answer, a wait for telemetry), but give up with a
        VehicleError as soon as the vehicle link is lost: no answer will come."""
        task = asyncio.ensure_future(aw)
        try:
            while not task.done():
                heard = self.vehicle.last_heard_ns
                now = self.clock.now_ns()
                if heard is not None and now - heard > self.cfg.link_timeout_s * NS_PER_S:
                    raise VehicleError(
                        f"{LINK_LOST} while {what}: no heartbeat for {ns_to_s(now - heard):.1f} s"
                    )
                await asyncio.wait({task}, timeout=_LINK_POLL_S)
            task.result()
        finally:
            if not task.done():
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await task

    async def shutdown(self) -> None:
        """Release everything (does not land: call ``land()`` first in flight)."""
        await self._stop_keeper()
        if self._guard is not None:
            self._guard.stop()
            self._guard = None
        if self._stall_task is not None:
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self._stall_task, self.cfg.command_timeout_s)
        self.vehicle.on_flight_mode = None
        self.vehicle.close()
        self.state = State.CLOSED


__all__ = ["FlightConfig", "FlightController", "FlightControllerError", "State"]
