"""Which flight-mode changes are alerts, read from the logged message, for ``a3d review``.

The flight controller gives every :class:`~a3d.msgs.FlightModeChange` a reason
(``onboard.flight.supervisor.mode_change_reason``): :data:`COMMANDED` for the changes it
asked for itself (take-off, offboard, landing), a reason naming the cause for anything
that took the drone from it (a pilot takeover, a failsafe, a stalled loop, a ground
station), and none for the modes the autopilot passes through on its own. The alerts are
the ones with a cause, the same rule as the controller's log level
(``onboard.flight.supervisor.is_alarm``), which the kernel cannot import.
"""

from __future__ import annotations

from a3d import msgs

COMMANDED = "commanded by the flight controller"


def is_alert(change: msgs.FlightModeChange) -> bool:
    """A takeover or failsafe (WARN), not a change the app asked for or a routine one."""
    return bool(change.reason) and change.reason != COMMANDED
