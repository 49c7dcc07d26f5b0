"""The mock's vocabulary: command results, landed states, status texts, mode changes.

Values are MAVLink's (MAV_RESULT, MAV_LANDED_STATE, MAV_SEVERITY), so they go onto the
wire as they are.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from hil.autopilot.px4_modes import Mode


class MavResult(IntEnum):
    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5


class LandedState(IntEnum):
    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class Severity(IntEnum):
    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6


@dataclass(frozen=True)
class StatusText:
    severity: Severity
    text: str


@dataclass(frozen=True)
class ModeChange:
    t_s: float
    previous: Mode
    current: Mode
    reason: str


@dataclass(frozen=True)
class Outcome:
    result: MavResult
    text: str = ""
