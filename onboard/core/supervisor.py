"""The offboard supervisor: what the setpoint keeper sends, when, and when it must stop.
Pure: time and telemetry are arguments, so the real-time flight controller, the
virtual-time flight and replay drive the same object.

Per :meth:`OffboardSupervisor.tick` (``now``, the vehicle's telemetry):

* the setpoint: DroNet's command law on the newest decision (a hover once it is older
  than the law's ``decision_timeout_s``), or a scripted velocity that is newer than it
  (tests, calibration flights), held the same way;
* a stall: no fresh decision (or scripted velocity) for ``stall_action_after_s`` since
  offboard began: commanding ends and the stall action (Hold or Land) is due, once;
* a lost vehicle link: no autopilot heartbeat for ``link_timeout_s``: commanding ends
  with that reason and no action is due (nothing reaches a dead link);
* the next wake: the next period of the ``setpoint_rate_hz`` stream on absolute
  deadlines, or earlier when the output would change by itself (a decision going stale);
  a tick earlier than the schedule (a decision arrived) re-phases the stream from then.

Mode changes are classified here too (:func:`mode_change_reason`): who took the drone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from a3d import msgs
from a3d.clock import NS_PER_S, ns_to_s
from a3d.mode_changes import COMMANDED, is_alarm
from onboard.core.command_law import BodySetpoint, CommandLaw, Decision
from onboard.core.exit_codes import LINK_LOST
from onboard.core.flight_config import FlightConfig

OFFBOARD = msgs.FlightMode.FLIGHT_MODE_OFFBOARD
PILOT_MODES = (
    msgs.FlightMode.FLIGHT_MODE_POSCTL,
    msgs.FlightMode.FLIGHT_MODE_ALTCTL,
    msgs.FlightMode.FLIGHT_MODE_MANUAL,
)
# Wake a little after a decision goes stale, so the hover is the output at that tick.
_STALE_MARGIN_NS = 100_000
# A timer that fires this much before its deadline is on time, not a re-phase: the
# stream keeps its absolute deadlines, so one gap may be this much longer than a period.
ON_TIME_TOLERANCE_NS = 500_000


@dataclass(frozen=True)
class Telemetry:
    """What the keeper knows of the vehicle at a tick."""

    altitude_m: float | None = None  # above home; None when not fresh
    heartbeat_ns: int | None = None  # the autopilot's last heartbeat; None: not watched


@dataclass(frozen=True)
class Tick:
    setpoint: BodySetpoint
    commanding: bool  # False: send nothing (released, or released at this tick)
    stall_action: str | None  # "hold" or "land": command it now (once)
    release_reason: str  # why commanding ended at this tick ("" otherwise)
    next_wake_ns: int


def mode_change_reason(
    previous: msgs.FlightMode,
    current: msgs.FlightMode,
    expected: frozenset[msgs.FlightMode] | set[msgs.FlightMode],
    guard_reason: str = "",
) -> str:
    """Why the flight mode changed, as the log records it."""
    if guard_reason and previous == OFFBOARD:
        return guard_reason
    if current in expected:
        return COMMANDED
    if previous == OFFBOARD and current in PILOT_MODES:
        return "pilot takeover"
    if previous == OFFBOARD:
        return "left offboard: autopilot failsafe or ground station"
    return ""


__all__ = ["COMMANDED", "OffboardSupervisor", "Telemetry", "Tick", "is_alarm", "mode_change_reason"]


class OffboardSupervisor:
    def __init__(self, config: FlightConfig | None = None) -> None:
        self.cfg = config or FlightConfig()
        self.law = CommandLaw(self.cfg.law)
        self.period_ns = round(NS_PER_S / self.cfg.setpoint_rate_hz)
        self.commanding = False
        self.release_reason = ""
        self.target_altitude_m: float | None = None
        self._started_ns = 0
        self._deadline_ns = 0
        self._scripted: BodySetpoint | None = None
        self._scripted_ns = -(2**62)
        self.stalled = False

    # -- inputs ------------------------------------------------------------------------
    def start(self, now_ns: int, target_altitude_m: float | None) -> None:
        """Offboard begins: the stream starts now, from rest."""
        self.law.reset()
        self.commanding = True
        self.release_reason = ""
        self.stalled = False
        self.target_altitude_m = target_altitude_m
        self._started_ns = now_ns
        self._deadline_ns = now_ns

    def submit(self, decision: Decision, now_ns: int) -> str:
        """A new decision; returns "" or why the law refused it."""
        return self.law.update(decision, now_ns)

    def submit_velocity(
        self,
        forward_m_s: float,
        right_m_s: float,
        down_m_s: float,
        yaw_rate_rad_s: float,
        now_ns: int,
    ) -> bool:
        """A scripted body velocity (clipped to the law's limits; NaN refused)."""
        vals = (forward_m_s, right_m_s, down_m_s, yaw_rate_rad_s)
        if not all(math.isfinite(x) for x in vals):
            return False
        c = self.cfg.law
        vmax, zmax, rmax = c.v_max_m_s, c.vertical_speed_max_m_s, c.yaw_rate_max_rad_s
        n = math.hypot(forward_m_s, right_m_s)
        k = vmax / n if n > vmax else 1.0
        self._scripted = BodySetpoint(
            forward_m_s * k,
            right_m_s * k,
            max(-zmax, min(zmax, down_m_s)),
            max(-rmax, min(rmax, yaw_rate_rad_s)),
            False,
            0,
        )
        self._scripted_ns = now_ns
        return True

    def release(self, reason: str) -> None:
        """Commanding is over for this flight (pilot, failsafe, link loss, our stall)."""
        if self.commanding:
            self.commanding = False
            self.release_reason = reason

    # -- the keeper's clock ------------------------------------------------------------
    def setpoint(self, now_ns: int, altitude_m: float | None) -> BodySetpoint:
        law_sp = self.law.setpoint(now_ns, altitude_m, self.target_altitude_m)
        sc = self._scripted
        newest = self.law.newest
        if sc is None or (newest is not None and newest.ready_time_ns > self._scripted_ns):
            return law_sp
        if now_ns - self._scripted_ns > self.cfg.law.decision_timeout_s * NS_PER_S:
            return law_sp  # stale: the law's hover (with its altitude hold)
        return sc

    def tick(self, now_ns: int, telemetry: Telemetry | None = None) -> Tick:
        """What to send at ``now_ns`` and when to wake next (see the module docstring)."""
        tel = telemetry or Telemetry()
        sp = self.setpoint(now_ns, tel.altitude_m)
        reason = ""
        action: str | None = None
        if self.commanding:
            limit_ns = self.cfg.link_timeout_s * NS_PER_S
            if tel.heartbeat_ns is not None and now_ns - tel.heartbeat_ns > limit_ns:
                age = ns_to_s(now_ns - tel.heartbeat_ns)
                reason = f"{LINK_LOST}: no heartbeat for {age:.1f} s"
            elif now_ns - self._fresh_since_ns() > self.cfg.stall_action_after_s * NS_PER_S:
                action = self.cfg.stall_action
                self.stalled = True
                reason = f"no fresh decision for {self.cfg.stall_action_after_s:g} s: {action}"
            if reason:
                self.release(reason)
        return Tick(sp, self.commanding, action, reason, self._next_wake(now_ns))

    def _fresh_since_ns(self) -> int:
        newest = self.law.newest
        return max(newest.ready_time_ns if newest else 0, self._scripted_ns, self._started_ns)

    def _next_wake(self, now_ns: int) -> int:
        p = self.period_ns
        if now_ns < self._deadline_ns - ON_TIME_TOLERANCE_NS:
            self._deadline_ns = now_ns + p  # woken early (a decision): re-phase from now
        else:
            late = now_ns - self._deadline_ns
            self._deadline_ns = now_ns + p if late > p else self._deadline_ns + p
        wake = self._deadline_ns
        change = self.next_change_ns(now_ns)
        if change is not None and change + _STALE_MARGIN_NS < wake:
            wake = change + _STALE_MARGIN_NS
        return wake

    def next_change_ns(self, now_ns: int) -> int | None:
        """When the setpoint would change without new input (a decision timing out)."""
        timeout_ns = round(self.cfg.law.decision_timeout_s * NS_PER_S)
        times = []
        newest = self.law.newest
        if newest is not None:
            times.append(newest.ready_time_ns + timeout_ns)
        if self._scripted is not None:
            times.append(self._scripted_ns + timeout_ns)
        future = [t for t in times if t >= now_ns]
        return min(future) if future else None


def setpoint_message(
    t_ns: int, sp: BodySetpoint, altitude_m: float | None = None
) -> msgs.VelocitySetpoint:
    """The log record of one setpoint, with the altitude the law saw (for replay)."""
    return msgs.VelocitySetpoint(
        timestamp_ns=t_ns,
        forward_m_s=sp.forward_m_s,
        right_m_s=sp.right_m_s,
        down_m_s=sp.down_m_s,
        yaw_rate_rad_s=sp.yaw_rate_rad_s,
        decision_capture_time_ns=sp.decision_capture_time_ns,
        hover=sp.hover,
        altitude_m=math.nan if altitude_m is None else altitude_m,
    )
