"""The drone-edge link as a pure model: a FIFO bottleneck whose rate follows a bandwidth
trace, plus propagation delay and loss. Time is an argument; nothing here sleeps.

A burst of ``n`` bytes offered at ``t`` starts serialising when the link is free
(``max(t, busy_until)``), finishes when the trace has carried its bits (the rate may
change mid-transfer; a zero-rate stretch stalls it), and arrives ``delay_s`` later. Loss
on a TCP stream shows as delay, not as missing bytes: a lost segment is retransmitted
after a retransmission timeout, so a lost burst arrives ``rto_s`` late.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

from a3d.errors import ConfigError
from sim.traces.trace import BandwidthTrace


@dataclass(frozen=True)
class LinkConfig:
    delay_s: float = 0.010  # one way
    loss_frac: float = 0.0
    rto_s: float = 0.2  # Linux's minimum TCP retransmission timeout
    buffer_bytes: int = 256 * 1024  # bottleneck queue; senders wait when it is full

    def __post_init__(self) -> None:
        if not (self.delay_s >= 0 and math.isfinite(self.delay_s)):
            raise ConfigError(f"link delay must be >= 0 s, got {self.delay_s}")
        if not 0 <= self.loss_frac < 1:
            raise ConfigError(f"link loss must be in [0, 1), got {self.loss_frac}")
        if self.buffer_bytes <= 0:
            raise ConfigError(f"link buffer must be > 0 bytes, got {self.buffer_bytes}")


class LinkModel:
    """One direction of the link."""

    def __init__(self, trace: BandwidthTrace | None, config: LinkConfig, seed: int = 0) -> None:
        self.trace = trace  # None: unlimited rate (delay and loss only)
        self.config = config
        self._rng = random.Random(seed)
        self._busy_until_s = 0.0
        self.bytes_sent = 0
        self.bursts_lost = 0

    def send(self, t_s: float, nbytes: int) -> float:
        """Offer ``nbytes`` at ``t_s``; returns when they arrive at the far end."""
        start = max(t_s, self._busy_until_s)
        if self.trace is None:
            done = start
        else:
            done = self.trace.transfer_end(start, nbytes * 8 / 1e6)
        self._busy_until_s = done
        self.bytes_sent += nbytes
        arrive = done + self.config.delay_s
        if self.config.loss_frac > 0 and self._rng.random() < self.config.loss_frac:
            self.bursts_lost += 1
            arrive += self.config.rto_s
        return arrive

    def backlog_s(self, t_s: float) -> float:
        """How long the queue ahead of a new burst offered at ``t_s`` is."""
        return max(0.0, self._busy_until_s - t_s)

    def rate_mbit_s(self, t_s: float) -> float:
        return math.inf if self.trace is None else self.trace.rate_at(t_s)
