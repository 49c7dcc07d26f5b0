"""Time sources. Durations use the monotonic clock, in integer nanoseconds.

Pure logic never calls these: it takes the time as an argument. Only the IO shells read
a clock, so the same logic runs in training, virtual time and real time.
"""

from __future__ import annotations

import time
from typing import Protocol

NS_PER_S = 1_000_000_000


class Clock(Protocol):
    """Something that tells the time in monotonic nanoseconds."""

    def now_ns(self) -> int: ...


class MonotonicClock:
    """The host's CLOCK_MONOTONIC."""

    def now_ns(self) -> int:
        return time.monotonic_ns()


class VirtualClock:
    """A clock that only moves when told: for virtual-time runs and tests."""

    def __init__(self, start_ns: int = 0) -> None:
        self._now_ns = start_ns

    def now_ns(self) -> int:
        return self._now_ns

    def advance_to(self, t_ns: int) -> None:
        if t_ns < self._now_ns:
            raise ValueError(f"virtual time cannot go back: {t_ns} < {self._now_ns}")
        self._now_ns = t_ns

    def advance(self, dt_ns: int) -> None:
        self.advance_to(self._now_ns + dt_ns)


def s_to_ns(seconds: float) -> int:
    return round(seconds * NS_PER_S)


def ns_to_s(ns: int) -> float:
    return ns / NS_PER_S
