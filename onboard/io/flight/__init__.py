"""Flying the drone through PX4's offboard mode with MAVSDK.

* :mod:`~onboard.core.command_law`: decision -> body velocity + yaw rate (pure);
* :mod:`~onboard.io.flight.controller`: :class:`FlightController`, the async API the app uses
  (bring-up, offboard, setpoint keeper, watchdogs, pilot takeover, landing);
* :mod:`~onboard.io.flight.mavsdk_vehicle`: MAVSDK 4.x with its traps designed out;
* :mod:`~onboard.io.flight.stall_guard`: the thread that stops the drone if the loop stops;
* :mod:`~onboard.io.flight.params`: ``a3d params check|apply``.
"""

from onboard.core.command_law import BodySetpoint, CommandLaw, CommandLawConfig, Decision
from onboard.io.flight.controller import (
    FlightConfig,
    FlightController,
    FlightControllerError,
    State,
)

__all__ = [
    "BodySetpoint",
    "CommandLaw",
    "CommandLawConfig",
    "Decision",
    "FlightConfig",
    "FlightController",
    "FlightControllerError",
    "State",
]
