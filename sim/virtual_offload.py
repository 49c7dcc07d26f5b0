"""An offload in virtual time: the onboard executor's own rules, with the link and the
edge simulated. Pure.

The virtual-time flight (``sim/flight/virtual_flight.py``) and the numerical training
environment (``train/scheduler/drone_sim.py``) both decide an offload here, with the drone's own
:class:`~onboard.core.edge_fallback.EdgeFallback` (deadline, expiry, back-off) and
:class:`~onboard.core.observations.BandwidthEstimator` (the sample each outcome gives). What the
real executor learns by waiting on a socket, this module computes from the edge model:

* not tried (backing off, no link): on board at once, ``FALLBACK_EDGE_ABSENT``;
* expired (the deadline leaves less than 1 ms after the JPEG's estimated upload): not
  sent, on board at once, ``FALLBACK_EDGE_ABSENT``;
* the round trip (upload through the trace + round-trip time + edge inference at the
  allocated cores) is over the deadline: a timeout at the deadline, then on board,
  ``FALLBACK_EDGE_LATE``;
* the edge gives this drone no cores: its error reply once the JPEG is in, then on
  board, ``FALLBACK_EDGE_ERROR``;
* otherwise the edge's answer, ready at the end of the round trip.

``tests/sim/test_pipeline_equivalence.py`` checks that the real executor, fed the same
edge timings, makes the same decisions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from a3d import msgs
from a3d.clock import NS_PER_S
from a3d.scheduler.latency import LatencyModel
from onboard.core.edge_fallback import EdgeFallback, OffloadStatus, expires, fallback_reason
from onboard.core.observations import BandwidthEstimator
from sim.traces.trace import BandwidthTrace

# The enum values as plain ints: the protobuf enum wrapper's attribute lookup is slow,
# and the training environment decides thousands of offloads a second.
_NONE = msgs.NavDecision.FALLBACK_NONE
_ABSENT = msgs.NavDecision.FALLBACK_EDGE_ABSENT
_OK, _ERROR, _TIMEOUT = OffloadStatus.OK, OffloadStatus.EDGE_ERROR, OffloadStatus.TIMEOUT


class EdgeModel(Protocol):
    """The link and the edge as one drone meets them."""

    def connected(self, t_s: float) -> bool: ...

    def round_trip(self, t_s: float, nbytes: int, resolution_px: int) -> tuple[float, float, bool]:
        """(round trip s, edge compute s, served) of a request sent at ``t_s``."""
        ...


class TraceEdge:
    """The edge behind a trace-shaped link: upload integrated over the trace, a fixed
    round-trip time, and the edge profile at this drone's allocated cores."""

    def __init__(self, trace: BandwidthTrace, latency: LatencyModel, trace_offset_s: float = 0.0):
        self.trace = trace
        self.latency = latency
        self.trace_offset_s = trace_offset_s
        self._cores = 0.0
        self._edge_s: dict[int, float] = {}  # edge compute per resolution at these cores
        self.alive_until_s = math.inf  # a killed edge or link: no connection from then on

    @property
    def cores(self) -> float:
        """What this drone's container gets (the allocator's enforced share)."""
        return self._cores

    @cores.setter
    def cores(self, value: float) -> None:
        if value != self._cores:
            self._cores = value
            self._edge_s.clear()

    def connected(self, t_s: float) -> bool:
        return t_s < self.alive_until_s

    def round_trip(self, t_s: float, nbytes: int, resolution_px: int) -> tuple[float, float, bool]:
        off = self.trace_offset_s
        upload = self.trace.transfer_end(off + t_s, nbytes * 8e-6) - off - t_s
        served = self._cores > 0
        edge = 0.0
        if served:
            edge = self._edge_s.get(resolution_px, -1.0)
            if edge < 0:
                edge = self._edge_s[resolution_px] = self.latency.edge_compute_s(
                    resolution_px, self._cores
                )
        return upload + self.latency.rtt_s + edge, edge, served


@dataclass(frozen=True, slots=True)
class VirtualOffload:
    """What became of one decision meant for the edge."""

    status: OffloadStatus | None  # None: not sent (backing off, no link, expired)
    ready_s: float  # the decision is ready (on the edge, or on board after a fallback)
    fallback: msgs.NavDecision.Fallback
    sent_s: float  # NaN when nothing was sent
    received_s: float  # NaN without a reply
    sample_mbit_s: float  # the bandwidth sample it gave (NaN: none)
    waited_s: float  # how long the drone waited for the edge
    edge_time_s: float = math.nan  # the edge's own time, as its reply reports it

    @property
    def on_edge(self) -> bool:
        return self.status is OffloadStatus.OK


def offload(
    t_s: float,
    nbytes: int,
    resolution_px: int,
    local_s: float,
    fallback: EdgeFallback,
    bandwidth: BandwidthEstimator,
    edge: EdgeModel,
    *,
    probe_deadline_s: float | None = None,
) -> VirtualOffload:
    """Decide one offload sent at ``t_s`` (see the module docstring).

    With ``probe_deadline_s``: the executor's bandwidth probe, which goes whenever the
    link is up (it blocks no decision, so the back-off does not hold it) and waits that
    long; its ``ready_s`` means nothing.
    """
    nan = math.nan
    now = round(t_s * NS_PER_S)
    usable = (
        edge.connected(t_s)
        if probe_deadline_s is not None
        else fallback.edge_usable(now, edge.connected(t_s))
    )
    if not usable:
        return VirtualOffload(None, t_s + local_s, _ABSENT, nan, nan, nan, 0.0)
    deadline_s = (
        fallback.deadline_s(resolution_px) if probe_deadline_s is None else probe_deadline_s
    )
    if expires(now + round(deadline_s * NS_PER_S), now, nbytes, bandwidth.value(now)):
        return VirtualOffload(None, t_s + local_s, _ABSENT, nan, nan, nan, 0.0)
    back_s, edge_s, served = edge.round_trip(t_s, nbytes, resolution_px)
    if back_s > deadline_s:
        status, waited, received = _TIMEOUT, deadline_s, nan
    elif not served:
        status, waited, received = _ERROR, back_s, t_s + back_s
    else:
        status, waited, received = _OK, back_s, t_s + back_s
    known_ns = round((t_s + waited) * NS_PER_S)
    fallback.on_outcome(status, known_ns)
    sample = bandwidth.on_offload(status, nbytes, waited, edge_s, known_ns)
    if status is _OK:
        return VirtualOffload(status, t_s + back_s, _NONE, t_s, received, sample, waited, edge_s)
    replied_edge_s = nan if status is _TIMEOUT else edge_s
    return VirtualOffload(
        status,
        t_s + waited + local_s,
        fallback_reason(status),
        t_s,
        received,
        sample,
        waited,
        replied_edge_s,
    )
