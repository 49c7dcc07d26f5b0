"""Which flight-mode changes are alerts, read from the logged message, for ``a3d review``.

The flight controller gives every :class:`~a3d.msgs.FlightModeChange` a reason
(``onboard.core.supervisor.mode_change_reason``): :data:`COMMANDED` for the changes it
asked for itself (take-off, offboard, landing), a reason naming the cause for anything
that took the drone from it (a pilot takeover, a failsafe, a stalled loop, a ground
station), and none for the modes the autopilot passes through on its own. The alerts are
the ones with a cause: :func:`is_alarm`, the one rule for the controller's log level and
for review.
"""

from __future__ import annotations

from a3d import msgs

COMMANDED = "commanded by the flight controller"


def is_alarm(change_reason: str) -> bool:
    """Mode changes worth a warning: anything that took the drone from the app."""
    return bool(change_reason) and change_reason != COMMANDED


def is_alert(change: msgs.FlightModeChange) -> bool:
    """A takeover or failsafe (WARN), not a change the app asked for or a routine one."""
    return is_alarm(change.reason)
