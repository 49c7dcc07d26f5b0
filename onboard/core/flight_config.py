"""The flight controller's settings, states and error."""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Literal

from a3d.errors import A3DError, ConfigError
from onboard.core.command_law import CommandLawConfig


@dataclass(frozen=True)
class FlightConfig:
    law: CommandLawConfig = field(default_factory=CommandLawConfig)
    setpoint_rate_hz: float = 30.0
    stall_action: Literal["hold", "land"] = "hold"
    stall_action_after_s: float = 5.0  # no fresh decision this long: hold/land
    loop_stall_hover_s: float = 0.3  # event loop blocked this long: the guard hovers
    loop_stall_action_s: float = 2.0  # blocked this long: the guard holds/lands
    # No autopilot heartbeat this long: the vehicle link is lost (PX4 and MAVSDK count a
    # link as lost after 1-3 s of silence); commanding ends, the flight ends.
    link_timeout_s: float = 2.0
    hold_altitude: bool = True
    connect_timeout_s: float = 30.0
    health_timeout_s: float = 60.0
    command_timeout_s: float = 10.0
    takeoff_timeout_s: float = 60.0
    land_timeout_s: float = 120.0
    altitude_tolerance_m: float = 0.3

    def __post_init__(self) -> None:
        if not 20.0 <= self.setpoint_rate_hz <= 200.0:
            raise ConfigError(
                f"setpoint_rate_hz {self.setpoint_rate_hz} must be within 20..200: "
                "PX4 needs > 2 Hz, the stack promises >= 20 Hz"
            )
        if self.stall_action not in ("hold", "land"):
            raise ConfigError(f"stall_action {self.stall_action!r} must be 'hold' or 'land'")
        if not 0 < self.loop_stall_hover_s < self.loop_stall_action_s:
            raise ConfigError("need 0 < loop_stall_hover_s < loop_stall_action_s")
        if not (math.isfinite(self.link_timeout_s) and 0.5 <= self.link_timeout_s <= 60.0):
            raise ConfigError(f"link_timeout_s {self.link_timeout_s} must be within 0.5..60 s")
        if not self.stall_action_after_s > self.law.decision_timeout_s:
            raise ConfigError("stall_action_after_s must exceed the law's decision_timeout_s")


class State(enum.Enum):
    IDLE = "idle"
    CONNECTED = "connected"
    AIRBORNE = "airborne"  # taken off, not commanding
    OFFBOARD = "offboard"  # the keeper is commanding
    RELEASED = "released"  # left OFFBOARD (pilot, failsafe, stall action): not commanding
    LANDED = "landed"
    CLOSED = "closed"


class FlightControllerError(A3DError):
    pass
