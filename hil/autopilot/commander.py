"""The vehicle state machine: arming, modes, offboard rules, failsafes, as PX4's commander.

One :class:`Commander` is one boot of the autopilot. It owns the rules (when arming is
allowed, which mode switches are, what happens when the offboard stream, the RC, the
GNSS, the battery or the geofence fails) and drives the airframe model through the
:class:`~hil.autopilot.navigator.Navigator`. Pure: it never reads a clock, every input
carries the simulation time, and outputs (status texts, mode changes) queue up for the
MAVLink shell to send.

What follows PX4 and what is simplified is listed in ``docs/autopilot.md``.
"""

from __future__ import annotations

import math

from hil.autopilot.battery import Battery, BatteryWarning
from hil.autopilot.events import LandedState, MavResult, ModeChange, Outcome, Severity, StatusText
from hil.autopilot.failsafe import Action, FailsafeMonitor
from hil.autopilot.navigator import CENTERED, Limits, Navigator, RtlPhase, Sticks
from hil.autopilot.params import ParamTable
from hil.autopilot.px4_modes import Mode, mode_from_main_sub
from hil.autopilot.setpoints import OffboardSetpoint
from sim.dynamics import Command, Multirotor, State

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
FORCE_MAGIC = 21196.0  # COMPONENT_ARM_DISARM param2: arm without checks / disarm in air
# PX4 accepts OFFBOARD only while the stream is alive; a >2 Hz stream always has a setpoint
# this fresh, so one setpoint in the last 0.5 s (and within COM_OF_LOSS_T) counts.
OFFBOARD_ENTRY_MAX_AGE_S = 0.5
CRASH_SPEED_M_S = 2.5


class Commander:
    """One boot of the autopilot, driving ``airframe`` from the parameters in ``params``."""

    def __init__(
        self, params: ParamTable, airframe: Multirotor, battery: Battery, t_s: float
    ) -> None:
        self.params = params
        self.airframe = airframe
        self.battery = battery
        self.t_s = t_s
        self.nav = Navigator()
        s = airframe.state
        self.home_ned_m = s.position_ned_m
        self.nav.home_ned_m = self.home_ned_m
        self.armed = False
        self.terminated = False
        self.mode = Mode.HOLD
        self.nav.enter(self.mode, s, takeoff_alt_m=0.0, rtl_return_alt_m=0.0)
        self.statustexts: list[StatusText] = []
        self.mode_changes: list[ModeChange] = []
        self.offboard_sp: OffboardSetpoint | None = None
        self.last_setpoint_s = -math.inf
        self.rejected_setpoints = 0
        self._last_reject_text_s = -math.inf
        self.armed_at_s = -math.inf
        self.took_off = False
        self.on_ground_since_s = t_s
        self.pending: tuple[Action, float, str] | None = None  # failsafe action, due, why
        self.gps_ok = True
        self.rc_ok = True
        self.rc_lost_since_s = math.inf
        self.rc_failsafe = False
        self.rc_sticks = CENTERED
        self.mavlink_sticks = CENTERED
        self.mavlink_sticks_s = -math.inf
        self.last_gcs_heartbeat_s = -math.inf
        self.dll_failsafe = False
        self.cruise_override_m_s: float | None = None
        self.battery_warning = BatteryWarning.OK
        self.geofence_breached = False
        self._last_command = Command(motors_on=False)
        self.failsafes = FailsafeMonitor(self)

    # --- queries ----------------------------------------------------------------------------

    @property
    def state(self) -> State:
        return self.airframe.state

    @property
    def position_valid(self) -> bool:
        return self.gps_ok

    @property
    def landed_state(self) -> LandedState:
        s = self.state
        if s.on_ground:
            return LandedState.ON_GROUND
        if self.mode is Mode.TAKEOFF:
            return LandedState.TAKEOFF
        if self.mode is Mode.LAND or (
            self.mode is Mode.RTL and self.nav.rtl_phase is RtlPhase.LAND
        ):
            return LandedState.LANDING
        return LandedState.IN_AIR

    @property
    def in_air(self) -> bool:
        return not self.state.on_ground

    @property
    def command(self) -> Command:
        """The velocity command of the last step (POSITION_TARGET_LOCAL_NED reports it)."""
        return self._last_command

    def offboard_signal_ok(self, t_s: float) -> bool:
        age = t_s - self.last_setpoint_s
        return self.offboard_sp is not None and age <= self.params.real("COM_OF_LOSS_T")

    def limits(self) -> Limits:
        return Limits.from_params(self.params, self.cruise_override_m_s)

    # --- outputs ----------------------------------------------------------------------------

    def say(self, severity: Severity, text: str) -> None:
        self.statustexts.append(StatusText(severity, text))

    def switch_mode(self, mode: Mode, reason: str) -> None:
        if mode is self.mode:
            return
        previous = self.mode
        self.mode = mode
        self.nav.enter(
            mode,
            self.state,
            takeoff_alt_m=self.params.real("MIS_TAKEOFF_ALT"),
            rtl_return_alt_m=self.params.real("RTL_RETURN_ALT"),
        )
        self.mode_changes.append(ModeChange(self.t_s, previous, mode, reason))

    # --- inputs -----------------------------------------------------------------------------

    def offboard_setpoint(self, sp: OffboardSetpoint) -> None:
        self.offboard_sp = sp
        self.last_setpoint_s = sp.received_s

    def reject_setpoint(self, why: str, t_s: float) -> None:
        self.rejected_setpoints += 1
        if t_s - self._last_reject_text_s >= 1.0:  # rate-limited, as PX4's mavlink_log
            self._last_reject_text_s = t_s
            self.say(Severity.WARNING, f"Offboard setpoint ignored: {why}")

    def gcs_heartbeat(self, t_s: float) -> None:
        self.last_gcs_heartbeat_s = t_s

    def manual_control(self, sticks: Sticks, t_s: float) -> None:
        """MANUAL_CONTROL from a MAVLink joystick (honoured as COM_RC_IN_MODE allows)."""
        if self.params.integer("COM_RC_IN_MODE") in (0, 4):
            return
        self.mavlink_sticks = sticks
        self.mavlink_sticks_s = t_s
        self._stick_override(sticks, "MAVLink joystick")

    def set_rc(self, ok: bool, t_s: float) -> None:
        if self.rc_ok and not ok:
            self.rc_lost_since_s = t_s
        if ok:
            self.rc_lost_since_s = math.inf
            if self.rc_failsafe:
                self.say(Severity.INFO, "Manual control regained")
            self.rc_failsafe = False
        self.rc_ok = ok

    def set_gps(self, ok: bool) -> None:
        if self.gps_ok and not ok:
            self.say(Severity.CRITICAL, "GNSS lost: no global position")
        elif ok and not self.gps_ok:
            self.say(Severity.INFO, "GNSS regained")
        self.gps_ok = ok

    def pilot_takeover(self) -> Outcome:
        """The safety pilot flips the mode switch to Position, as an RC pilot would."""
        if not self.rc_ok:
            return Outcome(MavResult.DENIED, "no RC: the pilot cannot switch modes")
        target = Mode.POSCTL if self.position_valid else Mode.ALTCTL
        self.pending = None
        self.switch_mode(target, "RC: pilot switched to " + target.name)
        self.say(Severity.INFO, f"Pilot took over: {target.name}")
        return Outcome(MavResult.ACCEPTED)

    def _stick_override(self, sticks: Sticks, source: str) -> None:
        bits = self.params.integer("COM_RC_OVERRIDE")
        overridable = (self.mode is Mode.OFFBOARD and bits & 2) or (self.mode.is_auto and bits & 1)
        threshold = self.params.real("COM_RC_STICK_OV") / 100.0
        if overridable and sticks.deflection() > threshold and self.pending is None:
            target = Mode.POSCTL if self.position_valid else Mode.ALTCTL
            self.switch_mode(target, f"stick override ({source})")
            self.say(Severity.INFO, "Pilot took over using sticks")

    # --- commands -----------------------------------------------------------------------------

    def arm_disarm(self, arm: bool, force: bool) -> Outcome:
        if arm:
            if self.armed:
                return Outcome(MavResult.ACCEPTED)
            if not force:
                why = self._arming_denied_reason()
                if why:
                    self.say(Severity.CRITICAL, f"Arming denied: {why}")
                    return Outcome(MavResult.DENIED, why)
            self.armed = True
            self.armed_at_s = self.t_s
            self.took_off = False
            self.on_ground_since_s = self.t_s
            self.home_ned_m = self.state.position_ned_m  # PX4 sets home where it arms
            self.nav.home_ned_m = self.home_ned_m
            self.battery_warning = BatteryWarning.OK
            self.geofence_breached = False
            self.say(Severity.INFO, "Armed by external command")
            return Outcome(MavResult.ACCEPTED)
        if not self.armed:
            return Outcome(MavResult.ACCEPTED)
        if self.in_air and not force:
            self.say(Severity.CRITICAL, "Disarming denied: not landed")
            return Outcome(MavResult.DENIED, "not landed")
        self._disarm("Disarmed by external command" if not force else "Kill: motors stopped")
        return Outcome(MavResult.ACCEPTED)

    def _arming_denied_reason(self) -> str:
        if self.terminated:
            return "flight termination active, reboot required"
        if self.in_air:
            return "vehicle is not landed"
        if self.mode in (Mode.RTL, Mode.MISSION):
            return f"arming not allowed in {self.mode.name}"
        if not self.gps_ok and (
            self.mode.needs_position or self.params.integer("COM_ARM_WO_GPS") == 0
        ):
            return "no global position (GNSS)"
        if self.mode is Mode.OFFBOARD and not self.offboard_signal_ok(self.t_s):
            return "offboard setpoints not streaming"
        if self.params.integer("COM_RC_IN_MODE") == 0 and not self.rc_ok:
            return "manual control (RC) lost"
        if self.battery.remaining_frac <= self.params.real("BAT_CRIT_THR"):
            return "battery critically low"
        return ""

    def _disarm(self, text: str) -> None:
        self.armed = False
        self.pending = None
        self.say(Severity.INFO, text)

    def set_mode(self, base_mode: float, main: float, sub: float) -> Outcome:
        if not int(base_mode) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return Outcome(MavResult.DENIED, "only PX4 custom modes are supported")
        if not (math.isfinite(main) and math.isfinite(sub)):
            return Outcome(MavResult.DENIED, "mode is not a number")
        mode = mode_from_main_sub(int(main), int(sub))
        if mode is None:
            return Outcome(MavResult.DENIED, f"no mode main={int(main)} sub={int(sub)}")
        return self.request_mode(mode, "command")

    def request_mode(self, mode: Mode, reason: str) -> Outcome:
        if mode is self.mode:
            self.pending = None
            return Outcome(MavResult.ACCEPTED)
        why = self._mode_denied_reason(mode)
        if why:
            self.say(
                Severity.CRITICAL, f"Switching to {mode.name} is currently not available: {why}"
            )
            return Outcome(MavResult.DENIED, why)
        self.pending = None  # a user's mode switch ends a pending failsafe action
        self.switch_mode(mode, reason)
        return Outcome(MavResult.ACCEPTED)

    def _mode_denied_reason(self, mode: Mode) -> str:
        if mode is Mode.MISSION:
            return "no valid mission"
        if mode.needs_position and not self.position_valid:
            return "no position estimate"
        if mode is Mode.OFFBOARD:
            age = self.t_s - self.last_setpoint_s
            if self.offboard_sp is None:
                return "no offboard setpoints received"
            if age > min(OFFBOARD_ENTRY_MAX_AGE_S, self.params.real("COM_OF_LOSS_T")):
                return f"offboard setpoints stopped {age:.1f} s ago"
        if mode is Mode.TAKEOFF and not self.armed:
            return "not armed"
        return ""

    def takeoff(self, altitude_amsl_m: float, origin_alt_m: float) -> Outcome:
        """NAV_TAKEOFF; an unset altitude (NaN) means MIS_TAKEOFF_ALT above home."""
        if not self.armed:
            return Outcome(MavResult.TEMPORARILY_REJECTED, "not armed")
        if not self.position_valid:
            return Outcome(MavResult.DENIED, "no position estimate")
        if math.isfinite(altitude_amsl_m):
            home_amsl = origin_alt_m - self.home_ned_m[2]
            rel = altitude_amsl_m - home_amsl
            if not 0.5 <= rel <= 1000.0:
                # param7 is AMSL in PX4 (ArduPilot-minded tools send a relative one).
                why = f"take-off altitude {altitude_amsl_m:g} m AMSL is {rel:.1f} m above home"
                self.say(Severity.CRITICAL, f"Takeoff denied: {why}")
                return Outcome(MavResult.DENIED, why)
        else:
            rel = self.params.real("MIS_TAKEOFF_ALT")
        self.pending = None
        self.switch_mode(Mode.TAKEOFF, "takeoff command")
        self.nav.takeoff_alt_m = max(rel, -self.state.position_ned_m[2] + self.home_ned_m[2])
        self.say(Severity.INFO, f"Takeoff to {self.nav.takeoff_alt_m:.1f} m above home")
        return Outcome(MavResult.ACCEPTED)

    def land(self) -> Outcome:
        self.pending = None
        self.switch_mode(Mode.LAND, "land command")
        return Outcome(MavResult.ACCEPTED)

    def return_to_launch(self) -> Outcome:
        return self.request_mode(Mode.RTL, "return command")

    def reposition(self, north_m: float, east_m: float, down_m: float, yaw_rad: float) -> Outcome:
        """DO_REPOSITION: go to a point and hold there (in Hold mode)."""
        out = self.request_mode(Mode.HOLD, "reposition")
        if out.result is MavResult.ACCEPTED:
            s = self.state
            self.nav.set_hold(
                (north_m, east_m, down_m), yaw_rad if math.isfinite(yaw_rad) else s.yaw_rad
            )
        return out

    def change_speed(self, speed_m_s: float) -> Outcome:
        if not math.isfinite(speed_m_s) or speed_m_s == -1.0:
            self.cruise_override_m_s = None  # -1: back to the default
            return Outcome(MavResult.ACCEPTED)
        if speed_m_s <= 0.0:
            return Outcome(MavResult.DENIED, f"speed {speed_m_s} m/s")
        self.cruise_override_m_s = speed_m_s
        return Outcome(MavResult.ACCEPTED)

    def terminate(self) -> Outcome:
        self.terminated = True
        self.armed = False
        self.pending = None
        self.say(Severity.EMERGENCY, "Flight termination: motors stopped")
        return Outcome(MavResult.ACCEPTED)

    # --- the clock ----------------------------------------------------------------------------

    def step(self, t_s: float) -> None:
        """Advance to ``t_s``: failsafe checks, then the airframe, then the land detector."""
        if t_s <= self.t_s:
            return
        dt = t_s - self.t_s
        self.t_s = t_s
        self.failsafes.check(t_s)
        s = self.state
        if self.armed:
            sticks = self.rc_sticks
            if t_s - self.mavlink_sticks_s < self.params.real("COM_RC_LOSS_T"):
                sticks = self.mavlink_sticks
            cmd = self.nav.command(
                self.mode,
                s,
                self.limits(),
                offboard=self.offboard_sp,
                sticks=sticks,
                rtl_descend_alt_m=self.params.real("RTL_DESCEND_ALT"),
                position_valid=self.position_valid,
            )
        else:
            cmd = Command(motors_on=False)
        self._last_command = cmd
        was_on_ground = s.on_ground
        s = self.airframe.advance(cmd, t_s)
        speed = math.hypot(*s.velocity_ned_m_s)
        self.battery.drain(dt, armed=self.armed, in_air=not s.on_ground, speed_m_s=speed)
        self._land_detector(was_on_ground, s, t_s)

    def _land_detector(self, was_on_ground: bool, s: State, t_s: float) -> None:
        if was_on_ground and not s.on_ground:
            self.took_off = True
            self.say(Severity.INFO, "Takeoff detected")
        if not was_on_ground and s.on_ground:
            self.on_ground_since_s = t_s
            if s.touchdown_speed_m_s > CRASH_SPEED_M_S:
                self.say(
                    Severity.EMERGENCY, f"Crash: hit the ground at {s.touchdown_speed_m_s:.1f} m/s"
                )
            else:
                self.say(Severity.INFO, "Landing detected")
        if self.mode is Mode.TAKEOFF and self.nav.takeoff_done(s):
            self.switch_mode(Mode.HOLD, "takeoff complete")
        if not self.armed:
            return
        if s.on_ground:
            disarm_land = self.params.real("COM_DISARM_LAND")
            disarm_prflt = self.params.real("COM_DISARM_PRFLT")
            if self.took_off and disarm_land > 0 and t_s - self.on_ground_since_s >= disarm_land:
                self._disarm("Disarmed by landing")
            elif (
                not self.took_off
                and disarm_prflt > 0
                and t_s - max(self.armed_at_s, self.on_ground_since_s) >= disarm_prflt
            ):
                self._disarm("Disarmed: no takeoff after arming")
