"""When to try the edge, how long to wait for it, and when to stop trying. Pure.

The rules of the onboard executor, with time as an argument, so that the real-time app
(``onboard/io/executor.py``), the virtual-time flight and the numerical training environment
(``hil/offload_timing.py``) run the same ones:

* an offload waits at most its deadline: ``offload_deadline_s``, or else the onboard
  latency at the action's resolution (waiting longer than computing on board is never
  worth it), or 0.5 s without a device profile;
* a request whose deadline leaves less than 1 ms after the JPEG's estimated upload time
  (at the current bandwidth estimate) is not sent at all: it *expires* (see
  :func:`expires`);
* ``failures_before_backoff`` consecutive failures (timeouts, or an unreachable edge)
  stop offloading for ``edge_backoff_s``: decisions go on board at once instead of
  paying a deadline on every frame;
* any reply from the edge, an error reply included, proves the edge is there and resets
  the failure count; an expired request says nothing about the edge and changes nothing.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum

from a3d import msgs
from a3d.clock import NS_PER_S
from a3d.errors import ConfigError

MIN_DEADLINE_AFTER_NS = 1_000_000  # below 1 ms a round trip cannot make it
DEFAULT_DEADLINE_S = 0.5  # without a device profile


class OffloadStatus(StrEnum):
    """The outcome of one offload (``onboard/io/offload_client.py`` documents each)."""

    OK = "ok"
    EDGE_ERROR = "edge_error"
    TIMEOUT = "timeout"
    UNREACHABLE = "unreachable"
    EXPIRED = "expired"


@dataclass(frozen=True)
class FallbackConfig:
    # How long an offload may take before the frame runs on board instead. None: the
    # onboard latency at the action's resolution (the device profile's), else 0.5 s.
    offload_deadline_s: float | None = None
    edge_backoff_s: float = 2.0
    failures_before_backoff: int = 2

    def __post_init__(self) -> None:
        d = self.offload_deadline_s
        if d is not None and not (math.isfinite(d) and d > 0):
            raise ConfigError(f"offload deadline must be a finite time > 0 s, got {d}")
        if not (math.isfinite(self.edge_backoff_s) and self.edge_backoff_s >= 0):
            raise ConfigError(
                f"edge back-off must be a finite time >= 0 s, got {self.edge_backoff_s}"
            )
        if self.failures_before_backoff < 1:
            raise ConfigError(
                f"failures before back-off must be >= 1, got {self.failures_before_backoff}"
            )


def fallback_reason(status: OffloadStatus) -> msgs.NavDecision.Fallback:
    """Why a decision meant for the edge ran on board, as the log records it."""
    # the message class's int constants: the enum wrapper's lookup is slow in a hot loop
    if status is OffloadStatus.TIMEOUT:
        return msgs.NavDecision.FALLBACK_EDGE_LATE
    if status is OffloadStatus.EDGE_ERROR:
        return msgs.NavDecision.FALLBACK_EDGE_ERROR
    return msgs.NavDecision.FALLBACK_EDGE_ABSENT


def upload_ns(nbytes: int, bandwidth_mbit_s: float) -> int:
    """The estimated upload time of ``nbytes`` (0 when the bandwidth is unknown)."""
    if math.isfinite(bandwidth_mbit_s) and bandwidth_mbit_s > 0:
        return round(nbytes * 8 / (bandwidth_mbit_s * 1e6) * NS_PER_S)
    return 0


def edge_budget_ns(deadline_ns: int, now_ns: int, nbytes: int, bandwidth_mbit_s: float) -> int:
    """What the edge is given after the upload (the request header's relative deadline)."""
    return deadline_ns - now_ns - upload_ns(nbytes, bandwidth_mbit_s)


def expires(deadline_ns: int, now_ns: int, nbytes: int, bandwidth_mbit_s: float) -> bool:
    """A request the link cannot deliver in time by the current estimate: not sent."""
    return edge_budget_ns(deadline_ns, now_ns, nbytes, bandwidth_mbit_s) < MIN_DEADLINE_AFTER_NS


class EdgeFallback:
    """The executor's memory of the edge: consecutive failures and the back-off."""

    def __init__(
        self,
        config: FallbackConfig | None = None,
        onboard_latency_s: Callable[[int], float] | None = None,
    ) -> None:
        self.config = config or FallbackConfig()
        self._onboard_latency_s = onboard_latency_s
        self.failures = 0
        self.skip_until_ns = -(2**62)

    def deadline_s(self, resolution_px: int) -> float:
        if self.config.offload_deadline_s is not None:
            return self.config.offload_deadline_s
        if self._onboard_latency_s is not None:
            return self._onboard_latency_s(resolution_px)
        return DEFAULT_DEADLINE_S

    def edge_usable(self, now_ns: int, connected: bool = True) -> bool:
        """Whether to try the edge now (connected and not backing off)."""
        return connected and now_ns >= self.skip_until_ns

    def on_outcome(self, status: OffloadStatus, now_ns: int) -> None:
        """Account one offload's outcome, known at ``now_ns``."""
        if status in (OffloadStatus.TIMEOUT, OffloadStatus.UNREACHABLE):
            self.failures += 1
            if self.failures >= self.config.failures_before_backoff:
                self.skip_until_ns = now_ns + round(self.config.edge_backoff_s * NS_PER_S)
                self.failures = 0
        elif status in (OffloadStatus.OK, OffloadStatus.EDGE_ERROR):
            self.failures = 0
