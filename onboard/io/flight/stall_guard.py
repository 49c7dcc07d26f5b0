"""A thread that watches the event loop and stops the drone if the loop stops.

MAVSDK re-sends the last setpoint by itself at 20 Hz, so PX4's offboard-loss failsafe
never fires when the app hangs: a blocked event loop would leave the drone flying on at
its last velocity. The setpoint keeper stamps every send; this thread, which does not
need the loop, checks the stamp. Stale for ``hover_after_s``: it sends a zero setpoint
itself (MAVSDK then repeats the hover). Stale for ``action_after_s``: it commands Hold
or Land through MAVSDK's blocking API, the flight mode leaves OFFBOARD, and the app, when
it wakes, finds it has lost command as after a pilot takeover.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

log = logging.getLogger(__name__)


class LoopStallGuard:
    def __init__(
        self,
        *,
        last_tick_ns: Callable[[], int],
        commanding: Callable[[], bool],
        hover: Callable[[], None],
        action: Callable[[], None],
        hover_after_s: float,
        action_after_s: float,
        check_every_s: float = 0.05,
        now_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        if not 0 < hover_after_s < action_after_s:
            raise ValueError("the guard needs 0 < hover_after_s < action_after_s")
        self._last_tick_ns = last_tick_ns
        self._commanding = commanding
        self._hover = hover
        self._action = action
        self.hover_after_s = hover_after_s
        self.action_after_s = action_after_s
        self._check_every_s = check_every_s
        self._now_ns = now_ns  # the clock the keeper stamps its ticks with
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="flight-stall-guard", daemon=True)
        self.hovers = 0
        self.actions = 0
        self.stalled_s = 0.0  # the longest stall seen

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=5.0)

    def _run(self) -> None:
        hovered = acted = False
        while not self._stop.wait(self._check_every_s):
            if not self._commanding():
                hovered = acted = False
                continue
            age_s = (self._now_ns() - self._last_tick_ns()) / 1e9
            self.stalled_s = max(self.stalled_s, age_s)
            if age_s < self.hover_after_s:
                hovered = acted = False
                continue
            try:
                if not hovered:
                    hovered = True
                    self.hovers += 1
                    log.error("event loop stalled %.2f s: hovering", age_s)
                    self._hover()
                if age_s >= self.action_after_s and not acted:
                    acted = True
                    self.actions += 1
                    log.error("event loop stalled %.2f s: taking the stall action", age_s)
                    self._action()
            except Exception:
                # The guard must outlive a refused command; it tries again next stall.
                log.exception("stall guard could not act")
