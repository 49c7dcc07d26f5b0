"""PX4 flight modes as MAVLink carries them: ``custom_mode = sub << 24 | main << 16``.

PX4 packs its mode into HEARTBEAT.custom_mode (and DO_SET_MODE param2/param3): the main
mode in bits 16-23, the sub mode (AUTO's TAKEOFF, LOITER, ...) in bits 24-31. MAVSDK,
QGroundControl and MAVProxy decode it only when ``MAV_MODE_FLAG_CUSTOM_MODE_ENABLED`` is
set in base_mode. Values from PX4's ``src/modules/commander/px4_custom_mode.h``.
"""

from __future__ import annotations

from enum import Enum, IntEnum

from a3d import msgs


class MainMode(IntEnum):
    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7
    RATTITUDE = 8


class AutoSubMode(IntEnum):
    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6
    FOLLOW_TARGET = 8
    PRECLAND = 9


class Mode(Enum):
    """The modes the mock flies, each with its (main, sub) pair."""

    MANUAL = (MainMode.MANUAL, 0)
    STABILIZED = (MainMode.STABILIZED, 0)
    ALTCTL = (MainMode.ALTCTL, 0)
    POSCTL = (MainMode.POSCTL, 0)
    OFFBOARD = (MainMode.OFFBOARD, 0)
    TAKEOFF = (MainMode.AUTO, AutoSubMode.TAKEOFF)
    HOLD = (MainMode.AUTO, AutoSubMode.LOITER)
    MISSION = (MainMode.AUTO, AutoSubMode.MISSION)
    RTL = (MainMode.AUTO, AutoSubMode.RTL)
    LAND = (MainMode.AUTO, AutoSubMode.LAND)

    @property
    def main(self) -> int:
        return int(self.value[0])

    @property
    def sub(self) -> int:
        return int(self.value[1])

    @property
    def custom_mode(self) -> int:
        return encode_custom_mode(self.main, self.sub)

    @property
    def is_auto(self) -> bool:
        return self.main == MainMode.AUTO

    @property
    def needs_position(self) -> bool:
        """Modes PX4 cannot run without a position estimate."""
        return self in (Mode.POSCTL, Mode.OFFBOARD, Mode.HOLD, Mode.MISSION, Mode.RTL, Mode.TAKEOFF)


def encode_custom_mode(main: int, sub: int = 0) -> int:
    return ((sub & 0xFF) << 24) | ((main & 0xFF) << 16)


def decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def mode_from_main_sub(main: int, sub: int) -> Mode | None:
    """The mode for a DO_SET_MODE request, or None if PX4 has no such mode here.

    As in PX4, AUTO without a sub mode means LOITER (Hold), and a main mode that has no
    sub modes ignores the sub mode field.
    """
    if main == MainMode.AUTO:
        if sub == 0:
            return Mode.HOLD
        for m in Mode:
            if m.main == main and m.sub == sub:
                return m
        return None
    for m in Mode:
        if m.main == main:
            return m
    return None


_TO_MSG = {
    Mode.MANUAL: msgs.FlightMode.FLIGHT_MODE_MANUAL,
    Mode.STABILIZED: msgs.FlightMode.FLIGHT_MODE_MANUAL,
    Mode.ALTCTL: msgs.FlightMode.FLIGHT_MODE_ALTCTL,
    Mode.POSCTL: msgs.FlightMode.FLIGHT_MODE_POSCTL,
    Mode.OFFBOARD: msgs.FlightMode.FLIGHT_MODE_OFFBOARD,
    Mode.TAKEOFF: msgs.FlightMode.FLIGHT_MODE_TAKEOFF,
    Mode.HOLD: msgs.FlightMode.FLIGHT_MODE_HOLD,
    Mode.MISSION: msgs.FlightMode.FLIGHT_MODE_MISSION,
    Mode.RTL: msgs.FlightMode.FLIGHT_MODE_RTL,
    Mode.LAND: msgs.FlightMode.FLIGHT_MODE_LAND,
}


def to_flight_mode(mode: Mode) -> msgs.FlightMode:
    """The mode as the a3d message contract names it."""
    return _TO_MSG[mode]
