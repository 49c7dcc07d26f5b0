"""How the onboard app's flight ended, as its exit code: the same rule for the real app
and the virtual-time flight, so `a3d hil run` can tell a fault from a normal end.

* 0: the flight ended normally (its end, a signal, a pilot taking over);
* 2: a configuration or start-up error (the CLI's convention);
* 3: a fault ended the flight: the vehicle link was lost, the camera died, or no fresh
  decision came for too long (the stall action was taken).
"""

from __future__ import annotations

EXIT_OK = 0
EXIT_ERROR = 2
EXIT_FAULT = 3

LINK_LOST = "vehicle link lost"
_FAULTS = (LINK_LOST, "camera:", "no fresh decision")


def is_fault(end_reason: str) -> bool:
    return any(f in end_reason for f in _FAULTS)


def exit_code_for(end_reason: str) -> int:
    return EXIT_FAULT if is_fault(end_reason) else EXIT_OK
