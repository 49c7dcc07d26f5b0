"""Which flight-mode changes are alerts: the one rule the flight controller's log and
``a3d review`` share.

The flight controller (``onboard/flight/controller.py``) gives every
:class:`~a3d.msgs.FlightModeChange` a reason; :data:`COMMANDED` marks the changes it
asked for itself (take-off, offboard, landing). Everything else that leaves OFFBOARD
(a pilot takeover, a failsafe, a ground station), or that puts the vehicle into Return
or Land without being asked, is an alert; the rest (modes the autopilot passes through
on the ground) are routine.
"""

from __future__ import annotations

from a3d import msgs

COMMANDED = "commanded by the flight controller"

_FAILSAFE_MODES = (msgs.FlightMode.FLIGHT_MODE_RTL, msgs.FlightMode.FLIGHT_MODE_LAND)


def is_alert(change: msgs.FlightModeChange) -> bool:
    """A takeover or failsafe (WARN), not a mode change the app asked for (INFO)."""
    if change.reason == COMMANDED:
        return False
    return (
        change.previous == msgs.FlightMode.FLIGHT_MODE_OFFBOARD or change.current in _FAILSAFE_MODES
    )
