"""COMMAND_LONG / COMMAND_INT: what each command does to the mock, and its MAV_RESULT.

:class:`~hil.autopilot.protocol.Protocol` acknowledges and deduplicates; this executes.
A command the mock knows but cannot do now is DENIED (or TEMPORARILY_REJECTED), one it
does not know UNSUPPORTED, as PX4 answers.
"""

from __future__ import annotations

import math

from a3d.msgs.vehicle_pb2 import AutopilotFault
from hil.autopilot.commander import FORCE_MAGIC
from hil.autopilot.events import MavResult, Outcome
from hil.autopilot.mavlink import mav
from hil.autopilot.streams import LinkStreams, Reply
from hil.autopilot.telemetry import Telemetry
from hil.autopilot.vehicle import MockPx4


class CommandExecutor:
    def __init__(self, px4: MockPx4, telemetry: Telemetry, links: dict[str, LinkStreams]) -> None:
        self.px4 = px4
        self.telemetry = telemetry
        self.links = links

    def execute(
        self,
        command: int,
        p: list[float],
        extra: tuple[int, float, float, float],
        is_int: bool,
        link: str,
        extras: list[Reply],
    ) -> Outcome:
        c = self.px4.commander
        assert c is not None
        p7 = extra[3]
        if command == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            if not math.isfinite(p[0]) or p[0] not in (0.0, 1.0):
                return Outcome(MavResult.DENIED, "param1 must be 0 or 1")
            return c.arm_disarm(p[0] == 1.0, force=p[1] == FORCE_MAGIC)
        if command == mav.MAV_CMD_DO_SET_MODE:
            return c.set_mode(p[0], p[1], p[2])
        if command == mav.MAV_CMD_NAV_TAKEOFF:
            return c.takeoff(p7, self.px4.origin.alt_m)
        if command == mav.MAV_CMD_NAV_LAND:
            return c.land()
        if command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return c.return_to_launch()
        if command == mav.MAV_CMD_DO_CHANGE_SPEED:
            return c.change_speed(p[1])
        if command == mav.MAV_CMD_DO_REPOSITION:
            return self._reposition(p, extra, is_int)
        if command == mav.MAV_CMD_DO_FLIGHTTERMINATION:
            if p[0] > 0.5:
                return c.terminate()
            return Outcome(MavResult.ACCEPTED)
        if command == mav.MAV_CMD_DO_SET_HOME:
            return self._set_home(p, extra, is_int)
        if command == mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            if p[0] == 0.0:
                return Outcome(MavResult.ACCEPTED)  # nothing asked of the autopilot
            if p[0] != 1.0:
                return Outcome(MavResult.DENIED, "only reboot (param1 = 1) is supported")
            if c.armed:
                return Outcome(MavResult.DENIED, "disarm before rebooting")
            self.px4.reboot(self.px4.t_s, 3.0)
            return Outcome(MavResult.ACCEPTED)
        if command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            if not math.isfinite(p[0]):
                return Outcome(MavResult.DENIED)
            ok = self.links[link].schedule.set_interval_us(int(p[0]), p[1])
            return Outcome(MavResult.ACCEPTED if ok else MavResult.DENIED)
        if command == mav.MAV_CMD_GET_MESSAGE_INTERVAL:
            if not math.isfinite(p[0]):
                return Outcome(MavResult.DENIED)
            sched = self.links[link].schedule
            if not sched.supported(int(p[0])):
                return Outcome(MavResult.DENIED)
            m = mav.MAVLink_message_interval_message(int(p[0]), sched.interval_us(int(p[0])))
            extras.append(Reply(link, m))
            return Outcome(MavResult.ACCEPTED)
        if command in (mav.MAV_CMD_REQUEST_MESSAGE, mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            msg_id = (
                mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION
                if command == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
                else int(p[0])
                if math.isfinite(p[0])
                else -1
            )
            m = self.telemetry.build(msg_id, c, self.px4.boot_time_s())
            if m is None:
                return Outcome(MavResult.DENIED, f"message {msg_id} is not available")
            extras.append(Reply(link, m))
            return Outcome(MavResult.ACCEPTED)
        if command == mav.MAV_CMD_INJECT_FAILURE:
            return self._inject_failure(p)
        return Outcome(MavResult.UNSUPPORTED, f"command {command}")

    def _global_target(
        self, p: list[float], extra: tuple[int, float, float, float], is_int: bool
    ) -> tuple[float, float, float] | None:
        _, x, y, z = extra
        lat = x * 1e-7 if is_int else x
        lon = y * 1e-7 if is_int else y
        if not (math.isfinite(lat) and math.isfinite(lon)) or (is_int and x == 0 and y == 0):
            return None
        return lat, lon, z

    def _reposition(
        self, p: list[float], extra: tuple[int, float, float, float], is_int: bool
    ) -> Outcome:
        c = self.px4.commander
        assert c is not None
        target = self._global_target(p, extra, is_int)
        s = c.state
        if target is None:
            n, e, d = s.position_ned_m
        else:
            lat, lon, alt = target
            if not math.isfinite(alt):
                alt = self.px4.origin.alt_m - s.position_ned_m[2]
            n, e, d = self.px4.origin.to_local(lat, lon, alt)
        return c.reposition(n, e, d, p[3])

    def _set_home(
        self, p: list[float], extra: tuple[int, float, float, float], is_int: bool
    ) -> Outcome:
        c = self.px4.commander
        assert c is not None
        if p[0] == 1.0:
            c.home_ned_m = c.state.position_ned_m
        else:
            target = self._global_target(p, extra, is_int)
            if target is None or not math.isfinite(target[2]):
                return Outcome(MavResult.DENIED, "home needs latitude, longitude and altitude")
            c.home_ned_m = self.px4.origin.to_local(*target)
        c.nav.home_ned_m = c.home_ned_m
        return Outcome(MavResult.ACCEPTED)

    def _inject_failure(self, p: list[float]) -> Outcome:
        """MAV_CMD_INJECT_FAILURE, as PX4's failure injection (needs SYS_FAILURE_EN = 1)."""
        if self.px4.params.integer("SYS_FAILURE_EN") != 1:
            return Outcome(MavResult.DENIED, "failure injection disabled (SYS_FAILURE_EN)")
        if not all(math.isfinite(x) for x in p[:2]):
            return Outcome(MavResult.DENIED, "unit and type must be numbers")
        unit, ftype = int(p[0]), int(p[1])
        ok, off = ftype == mav.FAILURE_TYPE_OK, ftype == mav.FAILURE_TYPE_OFF
        if not (ok or off):
            return Outcome(MavResult.UNSUPPORTED, f"failure type {ftype}")
        f = AutopilotFault()
        if unit == mav.FAILURE_UNIT_SENSOR_GPS:
            f.kind = AutopilotFault.GPS_LOSS if off else AutopilotFault.CLEAR
        elif unit == mav.FAILURE_UNIT_SYSTEM_RC_SIGNAL:
            f.kind = AutopilotFault.RC_LOSS if off else AutopilotFault.CLEAR
        elif unit == mav.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL and off:
            f.kind = AutopilotFault.LINK_LOSS  # for the default time: no OK could arrive
        elif unit == mav.FAILURE_UNIT_SYSTEM_BATTERY and off:
            f.kind, f.battery_remaining_frac = AutopilotFault.LOW_BATTERY, 0.0
        else:
            return Outcome(MavResult.UNSUPPORTED, f"failure unit {unit} type {ftype}")
        return self.px4.inject(f, self.px4.t_s)
