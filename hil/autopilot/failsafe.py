"""Failsafes: what PX4's failsafe framework does when a link, the GNSS, the battery or
the geofence fails, for one :class:`~hil.autopilot.commander.Commander`.

Checked every step, before the airframe moves. Mode fallbacks (offboard loss to Position,
Altitude, Stabilized or Hold) are immediate; RTL and Land first hold for
``COM_FAIL_ACT_T`` in the air, so the safety pilot can react, as PX4 does. A user's mode
switch ends a pending action (``Commander.pending``).
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import TYPE_CHECKING

from hil.autopilot.battery import BatteryWarning
from hil.autopilot.events import Severity
from hil.autopilot.px4_modes import Mode

if TYPE_CHECKING:
    from hil.autopilot.commander import Commander


class Action(IntEnum):
    """Failsafe reactions (PX4's Failsafe::Action, the ones a multirotor uses)."""

    WARN = 0
    POSCTL = 1
    ALTCTL = 2
    STABILIZED = 3
    HOLD = 4
    RTL = 5
    LAND = 6
    TERMINATE = 7
    DISARM = 8


_ACTION_MODE = {
    Action.POSCTL: Mode.POSCTL,
    Action.ALTCTL: Mode.ALTCTL,
    Action.STABILIZED: Mode.STABILIZED,
    Action.HOLD: Mode.HOLD,
    Action.RTL: Mode.RTL,
    Action.LAND: Mode.LAND,
}
# COM_OBL_RC_ACT: 0 Position, 1 Altitude, 2 Stabilized, 3 Return, 4 Land, 5 Hold, 6 Term, 7 Disarm
_OBL_ACTIONS = (
    Action.POSCTL,
    Action.ALTCTL,
    Action.STABILIZED,
    Action.RTL,
    Action.LAND,
    Action.HOLD,
    Action.TERMINATE,
    Action.DISARM,
)
# NAV_RCL_ACT / NAV_DLL_ACT: 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm
_LINK_LOSS_ACTIONS = {
    1: Action.HOLD,
    2: Action.RTL,
    3: Action.LAND,
    5: Action.TERMINATE,
    6: Action.DISARM,
}
# GF_ACTION: 1 Warning, 2 Hold, 3 Return, 4 Terminate, 5 Land
_GF_ACTIONS = {1: Action.WARN, 2: Action.HOLD, 3: Action.RTL, 4: Action.TERMINATE, 5: Action.LAND}
# COM_RCL_EXCEPT / COM_DLL_EXCEPT bits: 0 Mission, 1 Auto modes, 2 Offboard
_AUTO_EXCEPT_MODES = (Mode.HOLD, Mode.TAKEOFF, Mode.LAND, Mode.RTL)


class FailsafeMonitor:
    def __init__(self, commander: Commander) -> None:
        self.c = commander

    def check(self, t_s: float) -> None:
        if self.c.pending is not None and t_s >= self.c.pending[1]:
            action, _, why = self.c.pending
            self.c.pending = None
            self.execute(action, why, delay=False)
        self.check_position()
        self.check_offboard(t_s)
        self.check_rc(t_s)
        self.check_datalink(t_s)
        if self.c.armed and self.c.in_air:
            self.check_battery()
            self.check_geofence()

    def check_position(self) -> None:
        if self.c.position_valid or not self.c.mode.needs_position:
            return
        # COM_POSCTL_NAVL = 0: Position -> Altitude mode; others descend ("Descend" = LAND).
        target = Mode.ALTCTL if self.c.mode is Mode.POSCTL else Mode.LAND
        self.c.pending = None
        self.c.switch_mode(target, "failsafe: position estimate lost")
        self.c.say(Severity.CRITICAL, f"Failsafe: no position estimate, {target.name}")

    def check_offboard(self, t_s: float) -> None:
        if self.c.mode is not Mode.OFFBOARD or self.c.offboard_signal_ok(t_s):
            return
        if self.c.rc_ok:
            code = self.c.params.integer("COM_OBL_RC_ACT")
            action = _OBL_ACTIONS[code] if 0 <= code < len(_OBL_ACTIONS) else Action.POSCTL
        else:
            action = _LINK_LOSS_ACTIONS.get(self.c.params.integer("NAV_RCL_ACT"), Action.RTL)
        self.execute(action, "failsafe: offboard signal lost", delay=True)

    def excepted(self, param: str) -> bool:
        bits = self.c.params.integer(param)
        return bool(
            (bits & 1 and self.c.mode is Mode.MISSION)
            or (bits & 2 and self.c.mode in _AUTO_EXCEPT_MODES)
            or (bits & 4 and self.c.mode is Mode.OFFBOARD)
        )

    def check_rc(self, t_s: float) -> None:
        if self.c.rc_ok or self.c.rc_failsafe or not self.c.armed:
            return
        if self.c.params.integer("COM_RC_IN_MODE") in (1, 4):
            return  # RC is not a manual control source: losing it changes nothing
        if t_s - self.c.rc_lost_since_s < self.c.params.real("COM_RC_LOSS_T"):
            return
        self.c.rc_failsafe = True
        self.c.say(Severity.CRITICAL, "Manual control lost")
        if self.excepted("COM_RCL_EXCEPT"):
            return
        action = _LINK_LOSS_ACTIONS.get(self.c.params.integer("NAV_RCL_ACT"), Action.RTL)
        self.execute(action, "failsafe: manual control lost", delay=True)

    def check_datalink(self, t_s: float) -> None:
        act = self.c.params.integer("NAV_DLL_ACT")
        if act == 0 or not self.c.armed or self.c.last_gcs_heartbeat_s == -math.inf:
            self.c.dll_failsafe = False
            return
        lost = t_s - self.c.last_gcs_heartbeat_s > self.c.params.integer("COM_DL_LOSS_T")
        if not lost:
            self.c.dll_failsafe = False
            return
        if self.c.dll_failsafe:
            return
        self.c.dll_failsafe = True
        self.c.say(Severity.CRITICAL, "Connection to ground station lost")
        if not self.excepted("COM_DLL_EXCEPT"):
            action = _LINK_LOSS_ACTIONS.get(act, Action.RTL)
            self.execute(action, "failsafe: ground station link lost", delay=True)

    def check_battery(self) -> None:
        p = self.c.params
        level = self.c.battery.warning(
            p.real("BAT_LOW_THR"), p.real("BAT_CRIT_THR"), p.real("BAT_EMERGEN_THR")
        )
        if level <= self.c.battery_warning:
            return
        self.c.battery_warning = level
        pct = round(self.c.battery.remaining_frac * 100)
        act = p.integer("COM_LOW_BAT_ACT")
        if level is BatteryWarning.LOW:
            self.c.say(Severity.WARNING, f"Low battery level: {pct}% remaining")
        elif level is BatteryWarning.CRITICAL:
            self.c.say(Severity.CRITICAL, f"Critical battery level: {pct}% remaining")
            if act in (2, 3):
                action = Action.LAND if act == 2 else Action.RTL
                self.execute(action, "failsafe: battery critical", delay=True)
        else:
            self.c.say(Severity.EMERGENCY, f"Emergency battery level: {pct}% remaining")
            if act in (2, 3):
                self.execute(Action.LAND, "failsafe: battery emergency", delay=False)

    def check_geofence(self) -> None:
        p = self.c.params
        action = _GF_ACTIONS.get(p.integer("GF_ACTION"))
        if action is None:
            return
        px, py, pz = self.c.state.position_ned_m
        hx, hy, hz = self.c.home_ned_m
        hor, ver = p.real("GF_MAX_HOR_DIST"), p.real("GF_MAX_VER_DIST")
        outside = (hor > 0 and math.hypot(px - hx, py - hy) > hor) or (ver > 0 and hz - pz > ver)
        if not outside:
            self.c.geofence_breached = False
            return
        if self.c.geofence_breached:
            return
        self.c.geofence_breached = True
        self.c.say(Severity.CRITICAL, "Geofence breached")
        if action is not Action.WARN and self.c.mode is not Mode.RTL:
            self.execute(action, "failsafe: geofence breached", delay=True)

    def execute(self, action: Action, why: str, *, delay: bool) -> None:
        if action is Action.WARN:
            return
        if action is Action.TERMINATE:
            self.c.terminate()
            return
        if action is Action.DISARM:
            self.c.armed = False
            self.c.say(Severity.CRITICAL, f"{why}: disarming")
            return
        mode = _ACTION_MODE[action]
        if mode is self.c.mode or (self.c.pending is not None and self.c.pending[0] is action):
            return
        fail_delay = self.c.params.real("COM_FAIL_ACT_T")
        if delay and action in (Action.RTL, Action.LAND) and fail_delay > 0 and self.c.in_air:
            # PX4 holds for COM_FAIL_ACT_T first, so the pilot can react before RTL/Land.
            self.c.switch_mode(Mode.HOLD, why)
            self.c.pending = (action, self.c.t_s + fail_delay, why)
            self.c.say(Severity.CRITICAL, f"{why}: {mode.name} in {fail_delay:g} s")
            return
        if mode.needs_position and not self.c.position_valid:
            mode = Mode.LAND
        self.c.switch_mode(mode, why)
        self.c.say(Severity.CRITICAL, f"{why}: {mode.name}")
