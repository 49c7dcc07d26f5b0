"""The dynamic profiler (paper Fig. 6, item 5): what the scheduler observes. Pure logic;
the app feeds it times and measurements.

* bandwidth ``b``: from the offload transfers themselves. A reply tells how long the
  edge spent (queue + decode + inference); the rest of the round trip is the link, so a
  transfer of ``n`` bytes gives the sample ``8 n / (rtt - edge time)``. Samples are
  smoothed with an exponentially weighted harmonic mean, which (as in bitrate adaptation)
  follows drops faster than rises, the safe side for a scheduler. Estimates go stale:
  after ``max_age_s`` without a transfer the estimate is unknown (NaN) again.
* interface throughput: bytes/s through a network interface from psutil's counters, for
  the log (it is what the link carried, not what it could carry).
* dynamics ``d`` (Eq. 4): the spread of the decisions of the latest window.
* complexity ``c`` (Eq. 3): from one frame run at 448 and at 112 px at an idle moment.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from a3d import msgs
from a3d.clock import NS_PER_S, ns_to_s
from a3d.eie import complexity, dynamics
from onboard.core.edge_fallback import OffloadStatus


@dataclass
class BandwidthEstimator:
    weight: float = 0.3  # weight of the newest sample
    max_age_s: float = 15.0
    min_link_time_s: float = 1e-4  # below this a round trip says nothing about the link
    estimate_mbit_s: float = math.nan
    last_sample_ns: int = 0
    samples: int = 0

    def on_transfer(self, nbytes: int, rtt_s: float, edge_time_s: float, t_ns: int) -> float:
        """Add one offload transfer; returns its bandwidth sample (NaN when unusable)."""
        link_s = rtt_s - max(0.0, edge_time_s)
        if nbytes <= 0 or not math.isfinite(link_s) or link_s < self.min_link_time_s:
            return math.nan
        sample = nbytes * 8 / link_s / 1e6
        if math.isnan(self.estimate_mbit_s) or self.stale(t_ns):
            self.estimate_mbit_s = sample
        else:
            inv = (1 - self.weight) / self.estimate_mbit_s + self.weight / sample
            self.estimate_mbit_s = 1.0 / inv
        self.last_sample_ns = t_ns
        self.samples += 1
        return sample

    def on_failure(self, nbytes: int, waited_s: float, t_ns: int) -> None:
        """A transfer that did not come back within ``waited_s``: the link carried less
        than ``nbytes`` in that time, so the estimate cannot be above that."""
        if nbytes <= 0 or waited_s <= 0:
            return
        bound = nbytes * 8 / waited_s / 1e6
        if math.isnan(self.estimate_mbit_s) or self.estimate_mbit_s > bound:
            self.estimate_mbit_s = bound
        self.last_sample_ns = t_ns

    def on_offload(
        self, status: OffloadStatus, nbytes: int, waited_s: float, edge_time_s: float, t_ns: int
    ) -> float:
        """Account one offload by its outcome; returns its sample (NaN when none).

        Any reply (an error reply too: the edge answers only once the whole request is in)
        is a sample of the link; a timeout bounds the estimate from above; a request that
        was never sent says nothing about the link.
        """
        if status in (OffloadStatus.OK, OffloadStatus.EDGE_ERROR):
            return self.on_transfer(nbytes, waited_s, edge_time_s, t_ns)
        if status is OffloadStatus.TIMEOUT:
            self.on_failure(nbytes, waited_s, t_ns)
        return math.nan

    def stale(self, t_ns: int) -> bool:
        return self.samples == 0 or (t_ns - self.last_sample_ns) > self.max_age_s * NS_PER_S

    def value(self, t_ns: int) -> float:
        return math.nan if self.stale(t_ns) else self.estimate_mbit_s


def link_sample(
    t_ns: int,
    sample_mbit_s: float,
    waited_s: float,
    nbytes: int,
    outcome: OffloadStatus,
    edge_time_s: float,
) -> msgs.LinkSample:
    """The log record of one offload transfer (``/link/sample``, source ``transfer``):
    everything :meth:`BandwidthEstimator.on_offload` was given, so replay can redo it."""
    return msgs.LinkSample(
        timestamp_ns=t_ns,
        bandwidth_mbit_s=sample_mbit_s,
        rtt_s=waited_s,
        loss_frac=math.nan,
        source="transfer",
        bytes=nbytes,
        outcome=outcome.value,
        edge_time_s=edge_time_s,
    )


@dataclass
class InterfaceThroughput:
    """Bytes/s sent and received through one interface, from successive counter reads."""

    last_sent: int = -1
    last_recv: int = -1
    last_ns: int = 0

    def update(self, bytes_sent: int, bytes_recv: int, t_ns: int) -> tuple[float, float]:
        """(tx, rx) in Mbit/s since the previous call (NaN on the first)."""
        out = (math.nan, math.nan)
        if self.last_sent >= 0 and t_ns > self.last_ns:
            dt = ns_to_s(t_ns - self.last_ns)
            out = (
                (bytes_sent - self.last_sent) * 8 / dt / 1e6,
                (bytes_recv - self.last_recv) * 8 / dt / 1e6,
            )
        self.last_sent, self.last_recv, self.last_ns = bytes_sent, bytes_recv, t_ns
        return out


@dataclass
class DecisionWindow:
    """The decisions of the current scheduler window, for dynamics (Eq. 4)."""

    steering_rad: list[float] = field(default_factory=list)
    collision_prob: list[float] = field(default_factory=list)

    def add(self, steering_rad: float, collision_prob: float) -> None:
        if math.isfinite(steering_rad) and math.isfinite(collision_prob):
            self.steering_rad.append(steering_rad)
            self.collision_prob.append(collision_prob)

    def close(self) -> float:
        """Dynamics of the window just ended (NaN when it had no decision); starts anew."""
        d = dynamics(self.steering_rad, self.collision_prob)
        self.steering_rad, self.collision_prob = [], []
        return d


def complexity_from_probe(high: tuple[float, float], low: tuple[float, float]) -> float:
    """c from one frame's (steering, collision) at the highest and lowest resolution."""
    return complexity(high[0], low[0], high[1], low[1])
