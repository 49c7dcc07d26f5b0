"""What each flight mode asks of the airframe: PX4's flight tasks, as velocity commands.

PX4 runs a "flight task" per mode that turns the mode's goal (hold here, climb to the
take-off altitude, follow the offboard setpoint, go home) into a velocity and yaw
setpoint for its velocity controller. This module does the same for the modes the mock
flies, limited by the same parameters (MPC_XY_VEL_MAX, MPC_Z_VEL_MAX_UP/DN,
MC_YAWRATE_MAX, ...), and hands the result to :class:`sim.dynamics.Multirotor`.
Pure: every call takes the vehicle state and the time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from hil.autopilot.params import ParamTable
from hil.autopilot.px4_modes import Mode
from hil.autopilot.setpoints import OffboardSetpoint
from sim.dynamics import Command, State, wrap_pi

POS_P_PER_S = 0.95  # MPC_XY_P: horizontal position gain
ALT_P_PER_S = 1.0  # MPC_Z_P
YAW_P_PER_S = 2.8  # MC_YAW_P
MANUAL_DEADZONE = 0.1


@dataclass(frozen=True)
class Limits:
    """The speed limits PX4 applies, read from the parameters on every step."""

    xy_max_m_s: float
    xy_cruise_m_s: float
    up_max_m_s: float
    down_max_m_s: float
    yaw_rate_max_rad_s: float
    yaw_rate_auto_max_rad_s: float
    takeoff_speed_m_s: float
    land_speed_m_s: float
    land_alt1_m: float
    land_alt2_m: float
    manual_speed_m_s: float
    manual_yaw_rate_rad_s: float

    @classmethod
    def from_params(cls, p: ParamTable, cruise_override_m_s: float | None = None) -> Limits:
        xy_max = p.real("MPC_XY_VEL_MAX")
        cruise = p.real("MPC_XY_CRUISE") if cruise_override_m_s is None else cruise_override_m_s
        return cls(
            xy_max_m_s=xy_max,
            xy_cruise_m_s=min(cruise, xy_max),
            up_max_m_s=p.real("MPC_Z_VEL_MAX_UP"),
            down_max_m_s=p.real("MPC_Z_VEL_MAX_DN"),
            yaw_rate_max_rad_s=math.radians(p.real("MC_YAWRATE_MAX")),
            yaw_rate_auto_max_rad_s=math.radians(p.real("MPC_YAWRAUTO_MAX")),
            takeoff_speed_m_s=p.real("MPC_TKO_SPEED"),
            land_speed_m_s=p.real("MPC_LAND_SPEED"),
            land_alt1_m=p.real("MPC_LAND_ALT1"),
            land_alt2_m=p.real("MPC_LAND_ALT2"),
            manual_speed_m_s=p.real("MPC_VEL_MANUAL"),
            manual_yaw_rate_rad_s=math.radians(p.real("MPC_MAN_Y_MAX")),
        )


@dataclass(frozen=True)
class Sticks:
    """Pilot sticks, each -1..1 (pitch forward +, roll right +, throttle up +, yaw right +)."""

    forward: float = 0.0
    right: float = 0.0
    up: float = 0.0
    yaw: float = 0.0

    def deflection(self) -> float:
        return max(abs(self.forward), abs(self.right), abs(self.up), abs(self.yaw))


CENTERED = Sticks()


class RtlPhase(Enum):
    CLIMB = "climb"
    RETURN = "return"
    DESCEND = "descend"
    LAND = "land"


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def _limit_xy(vx: float, vy: float, vmax: float) -> tuple[float, float]:
    n = math.hypot(vx, vy)
    if n > vmax > 0.0:
        return vx * vmax / n, vy * vmax / n
    return vx, vy


def _yaw_rate_to(target: float, yaw: float, limit: float) -> float:
    return _clip(YAW_P_PER_S * wrap_pi(target - yaw), -limit, limit)


class Navigator:
    """Per-mode targets (the hold point, the take-off altitude, the RTL phase)."""

    def __init__(self) -> None:
        self.hold_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.hold_yaw_rad = 0.0
        self.takeoff_alt_m = 2.5  # above home
        self.rtl_phase = RtlPhase.CLIMB
        self.rtl_alt_m = 0.0  # altitude (above home, positive up) of the return leg
        self.home_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.braking = False

    def enter(self, mode: Mode, s: State, *, takeoff_alt_m: float, rtl_return_alt_m: float) -> None:
        """A mode starts: remember where it started from, as PX4's tasks do."""
        self.hold_ned_m = s.position_ned_m
        self.hold_yaw_rad = s.yaw_rad
        # Hold and Position mode stop first, then hold where they stopped (as PX4's
        # braking does), not at the point where the switch happened.
        self.braking = mode in (Mode.HOLD, Mode.POSCTL, Mode.ALTCTL, Mode.OFFBOARD)
        if mode is Mode.TAKEOFF:
            self.takeoff_alt_m = takeoff_alt_m
        if mode is Mode.RTL:
            self.rtl_phase = RtlPhase.CLIMB
            self.rtl_alt_m = max(rtl_return_alt_m, -s.position_ned_m[2] + self.home_ned_m[2])

    def set_hold(self, position_ned_m: tuple[float, float, float], yaw_rad: float) -> None:
        self.hold_ned_m = position_ned_m
        self.hold_yaw_rad = yaw_rad
        self.braking = False

    def _brake(self, s: State) -> bool:
        """While braking, the hold point follows the vehicle until it has stopped."""
        if self.braking:
            vx, vy, _ = s.velocity_ned_m_s
            px, py, _ = s.position_ned_m
            self.hold_ned_m = (px, py, self.hold_ned_m[2])
            self.hold_yaw_rad = s.yaw_rad
            if math.hypot(vx, vy) < 0.3 and abs(s.yaw_rate_rad_s) < 0.1:
                self.braking = False
        return self.braking

    # --- the tasks -------------------------------------------------------------------------

    def command(
        self,
        mode: Mode,
        s: State,
        lim: Limits,
        *,
        offboard: OffboardSetpoint | None,
        sticks: Sticks,
        rtl_descend_alt_m: float,
        position_valid: bool,
    ) -> Command:
        if mode is Mode.OFFBOARD:
            if offboard is None:
                return self._hold(s, lim)
            return self._offboard(offboard, s, lim)
        if mode is Mode.TAKEOFF:
            return self._takeoff(s, lim)
        if mode is Mode.LAND or (not position_valid and mode.needs_position):
            return self._land(s, lim, descend_only=not position_valid)
        if mode is Mode.RTL:
            return self._rtl(s, lim, rtl_descend_alt_m)
        if mode is Mode.POSCTL:
            return self._manual(s, lim, sticks, hold_position=True)
        if mode in (Mode.ALTCTL, Mode.STABILIZED, Mode.MANUAL):
            return self._manual(s, lim, sticks, hold_position=False)
        return self._hold(s, lim)

    def _hold(self, s: State, lim: Limits, speed_m_s: float | None = None) -> Command:
        if self._brake(s):
            vz = _clip(
                ALT_P_PER_S * (self.hold_ned_m[2] - s.position_ned_m[2]),
                -lim.up_max_m_s,
                lim.down_max_m_s,
            )
            return Command((0.0, 0.0, vz), 0.0)
        px, py, pz = s.position_ned_m
        hx, hy, hz = self.hold_ned_m
        vx, vy = _limit_xy(
            POS_P_PER_S * (hx - px), POS_P_PER_S * (hy - py), speed_m_s or lim.xy_cruise_m_s
        )
        vz = _clip(ALT_P_PER_S * (hz - pz), -lim.up_max_m_s, lim.down_max_m_s)
        yr = _yaw_rate_to(self.hold_yaw_rad, s.yaw_rad, lim.yaw_rate_auto_max_rad_s)
        return Command((vx, vy, vz), yr)

    def _offboard(self, sp: OffboardSetpoint, s: State, lim: Limits) -> Command:
        vx = vy = vz = 0.0
        if sp.position_ned_m is not None:
            px, py, pz = s.position_ned_m
            tx, ty, tz = sp.position_ned_m
            vx, vy = POS_P_PER_S * (tx - px), POS_P_PER_S * (ty - py)
            vz = ALT_P_PER_S * (tz - pz)
        if sp.velocity_ned_m_s is not None:
            fx, fy, fz = sp.velocity_ned_m_s
            vx, vy, vz = vx + fx, vy + fy, vz + fz
        vx, vy = _limit_xy(vx, vy, lim.xy_max_m_s)
        vz = _clip(vz, -lim.up_max_m_s, lim.down_max_m_s)
        if sp.yaw_rate_rad_s is not None:
            yr = _clip(sp.yaw_rate_rad_s, -lim.yaw_rate_max_rad_s, lim.yaw_rate_max_rad_s)
        elif sp.yaw_rad is not None:
            yr = _yaw_rate_to(sp.yaw_rad, s.yaw_rad, lim.yaw_rate_max_rad_s)
        else:
            yr = 0.0
        return Command((vx, vy, vz), yr)

    def _takeoff(self, s: State, lim: Limits) -> Command:
        px, py, _ = s.position_ned_m
        hx, hy, _ = self.hold_ned_m
        target_z = self.home_ned_m[2] - self.takeoff_alt_m
        vz = _clip(ALT_P_PER_S * (target_z - s.position_ned_m[2]), -lim.takeoff_speed_m_s, 0.5)
        vx, vy = _limit_xy(POS_P_PER_S * (hx - px), POS_P_PER_S * (hy - py), lim.xy_cruise_m_s)
        yr = _yaw_rate_to(self.hold_yaw_rad, s.yaw_rad, lim.yaw_rate_auto_max_rad_s)
        return Command((vx, vy, vz), yr)

    def takeoff_done(self, s: State) -> bool:
        return -s.position_ned_m[2] + self.home_ned_m[2] >= self.takeoff_alt_m - 0.1

    def _land_speed(self, alt_m: float, lim: Limits) -> float:
        # PX4 descends fast high up, slows between MPC_LAND_ALT1 and ALT2, then creeps.
        if alt_m > lim.land_alt1_m:
            return lim.down_max_m_s
        if alt_m > lim.land_alt2_m:
            f = (alt_m - lim.land_alt2_m) / max(lim.land_alt1_m - lim.land_alt2_m, 1e-6)
            return lim.land_speed_m_s + f * (lim.down_max_m_s - lim.land_speed_m_s)
        return lim.land_speed_m_s

    def _land(self, s: State, lim: Limits, *, descend_only: bool) -> Command:
        alt = -s.position_ned_m[2]
        vz = self._land_speed(alt, lim)
        if descend_only:
            # No position estimate ("Descend"): level, no horizontal control.
            return Command((s.velocity_ned_m_s[0], s.velocity_ned_m_s[1], vz), 0.0)
        px, py, _ = s.position_ned_m
        hx, hy, _ = self.hold_ned_m
        vx, vy = _limit_xy(POS_P_PER_S * (hx - px), POS_P_PER_S * (hy - py), lim.xy_cruise_m_s)
        return Command((vx, vy, vz), 0.0)

    def _rtl(self, s: State, lim: Limits, descend_alt_m: float) -> Command:
        px, py, pz = s.position_ned_m
        hx, hy, hz = self.home_ned_m
        alt = hz - pz
        if self.rtl_phase is RtlPhase.CLIMB:
            if alt >= self.rtl_alt_m - 0.2:
                self.rtl_phase = RtlPhase.RETURN
            else:
                self.hold_ned_m = (self.hold_ned_m[0], self.hold_ned_m[1], hz - self.rtl_alt_m)
                return self._hold(s, lim)
        if self.rtl_phase is RtlPhase.RETURN:
            dist = math.hypot(hx - px, hy - py)
            if dist < 0.5:
                self.rtl_phase = RtlPhase.DESCEND
            else:
                bearing = math.atan2(hy - py, hx - px)
                self.hold_ned_m = (hx, hy, hz - self.rtl_alt_m)
                self.hold_yaw_rad = bearing if dist > 2.0 else self.hold_yaw_rad
                return self._hold(s, lim)
        if self.rtl_phase is RtlPhase.DESCEND:
            if alt <= descend_alt_m + 0.2:
                self.rtl_phase = RtlPhase.LAND
            else:
                self.hold_ned_m = (hx, hy, hz - descend_alt_m)
                return self._hold(s, lim)
        self.hold_ned_m = (hx, hy, hz)
        return self._land(s, lim, descend_only=False)

    def _manual(self, s: State, lim: Limits, st: Sticks, *, hold_position: bool) -> Command:
        def dz(x: float) -> float:
            return 0.0 if abs(x) < MANUAL_DEADZONE else _clip(x, -1.0, 1.0)

        fwd, right, up, yaw = dz(st.forward), dz(st.right), dz(st.up), dz(st.yaw)
        c, sn = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
        vx = lim.manual_speed_m_s * (c * fwd - sn * right)
        vy = lim.manual_speed_m_s * (sn * fwd + c * right)
        px, py, pz = s.position_ned_m
        if fwd or right:
            self.braking = False
        if hold_position and fwd == 0.0 and right == 0.0 and self._brake(s):
            vx = vy = 0.0
        elif hold_position and fwd == 0.0 and right == 0.0:
            hx, hy, _ = self.hold_ned_m
            vx, vy = POS_P_PER_S * (hx - px), POS_P_PER_S * (hy - py)
        else:
            self.hold_ned_m = (px, py, self.hold_ned_m[2])
        if up == 0.0:
            vz = _clip(ALT_P_PER_S * (self.hold_ned_m[2] - pz), -lim.up_max_m_s, lim.down_max_m_s)
        else:
            vz = -up * (lim.up_max_m_s if up > 0 else lim.down_max_m_s)
            self.hold_ned_m = (self.hold_ned_m[0], self.hold_ned_m[1], pz)
        vx, vy = _limit_xy(vx, vy, lim.manual_speed_m_s)
        return Command((vx, vy, vz), yaw * lim.manual_yaw_rate_rad_s)
