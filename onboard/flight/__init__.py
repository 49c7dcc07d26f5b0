"""Flying the drone through PX4's offboard mode with MAVSDK.

* :mod:`~onboard.flight.command_law`: decision -> body velocity + yaw rate (pure);
* :mod:`~onboard.flight.controller`: :class:`FlightController`, the async API the app uses
  (bring-up, offboard, setpoint keeper, watchdogs, pilot takeover, landing);
* :mod:`~onboard.flight.mavsdk_vehicle`: MAVSDK 4.x with its traps designed out;
* :mod:`~onboard.flight.stall_guard`: the thread that stops the drone if the loop stops;
* :mod:`~onboard.flight.params`: ``a3d params check|apply``.
"""

from onboard.flight.command_law import BodySetpoint, CommandLaw, CommandLawConfig, Decision
from onboard.flight.controller import FlightConfig, FlightController, FlightControllerError, State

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
