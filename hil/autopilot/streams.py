"""Per-link message streams: which message is due when, and SET_MESSAGE_INTERVAL.

Each MAVLink link of PX4 has its own set of streams and rates (its "mode"); a
``MAV_CMD_SET_MESSAGE_INTERVAL`` received on a link changes that link only. Deadlines are
absolute (``next += interval``), so a late tick catches up instead of drifting, and a
stream never fires twice for one missed slot.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from hil.autopilot.mavlink import MAVLinkMessage


class StreamSchedule:
    def __init__(self, defaults_hz: dict[int, float], supported: Iterable[int]) -> None:
        self._defaults = {k: 1.0 / v for k, v in defaults_hz.items() if v > 0}
        self._supported = set(supported)
        self._interval_s: dict[int, float] = dict(self._defaults)
        self._next_s: dict[int, float] = {}

    def supported(self, msg_id: int) -> bool:
        return msg_id in self._supported

    def set_interval_us(self, msg_id: int, interval_us: float) -> bool:
        """PX4's rule: -1 stops the stream, 0 restores the default, > 0 sets the interval."""
        if msg_id not in self._supported or not math.isfinite(interval_us):
            return False
        if interval_us < 0:
            self._interval_s.pop(msg_id, None)
        elif interval_us == 0:
            if msg_id in self._defaults:
                self._interval_s[msg_id] = self._defaults[msg_id]
            else:
                self._interval_s.pop(msg_id, None)
        else:
            self._interval_s[msg_id] = max(interval_us * 1e-6, 0.001)  # at most 1 kHz
        self._next_s.pop(msg_id, None)
        return True

    def interval_us(self, msg_id: int) -> int:
        """For MESSAGE_INTERVAL: -1 when not streamed."""
        i = self._interval_s.get(msg_id)
        return -1 if i is None else round(i * 1e6)

    def due(self, t_s: float) -> list[int]:
        out = []
        for msg_id, interval in self._interval_s.items():
            nxt = self._next_s.get(msg_id)
            if nxt is None:
                self._next_s[msg_id] = t_s + interval
                out.append(msg_id)
            elif t_s >= nxt:
                # Skip the slots a stall missed rather than bursting them out.
                missed = math.floor((t_s - nxt) / interval)
                self._next_s[msg_id] = nxt + (missed + 1) * interval
                out.append(msg_id)
        return out


@dataclass
class LinkStreams:
    """One MAVLink link of the autopilot, with its own streams (PX4's MAV_x_MODE)."""

    name: str
    schedule: StreamSchedule


@dataclass(frozen=True)
class Reply:
    link: str | None  # None: every link
    msg: MAVLinkMessage
