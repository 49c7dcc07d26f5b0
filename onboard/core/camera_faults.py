"""When a silent camera ends the flight: one rule for the onboard app and the virtual
flight.

No new frame for ``CAMERA_TIMEOUT_S`` (the app's ``--camera-timeout-s``) is a camera
fault: that iteration makes no decision, and the flight controller's watchdog hovers,
then lands, the drone on stale decisions. ``CAMERA_FAULTS_TO_END`` faults in a row mean
the camera is dead: the app stops (a landing) rather than hovering on.
"""

from __future__ import annotations

CAMERA_TIMEOUT_S = 2.0
CAMERA_FAULTS_TO_END = 3


class CameraFaults:
    """Counts camera timeouts in a row; a frame clears the count."""

    def __init__(self) -> None:
        self.in_row = 0

    def on_frame(self) -> None:
        self.in_row = 0

    def on_timeout(self) -> bool:
        """One more timeout; True when the camera is to be taken as dead."""
        self.in_row += 1
        return self.in_row >= CAMERA_FAULTS_TO_END
