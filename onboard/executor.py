"""The executor: one frame + the window's action -> one navigation decision.

``local``: the frame resized and run by the shipped model on board. ``offload``: resized,
JPEG-encoded at the action's quality and sent to the edge with a deadline. When the edge
is late, answers an error, or is not there, the same frame runs on board at once, so a
decision always comes (the setpoint keeper streams on meanwhile whatever happens here).

After an edge failure the executor stops trying for ``edge_backoff_s`` (decisions go
local, marked ``FALLBACK_EDGE_ABSENT``) instead of paying a deadline on every frame; a
background probe per window keeps the bandwidth estimate alive while computing locally.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from a3d import msgs
from a3d.clock import Clock
from a3d.nav.edge_view import encode_for_edge
from a3d.scheduler.actions import Action
from onboard.camera.base import CameraFrame
from onboard.local_inference import LocalInference
from onboard.offload_client import OffloadClient, OffloadResult, OffloadStatus

NS = 1_000_000_000
_FB = msgs.NavDecision.Fallback


@dataclass(frozen=True)
class ExecutorConfig:
    # How long an offload may take before the frame runs on board instead. None: the
    # onboard latency at the action's resolution (the device profile's), else 0.5 s.
    offload_deadline_s: float | None = None
    edge_backoff_s: float = 2.0
    failures_before_backoff: int = 2


@dataclass(frozen=True)
class TransferSample:
    """What one offload round trip tells the profiler."""

    request_bytes: int
    rtt_s: float
    edge_time_s: float
    ok: bool
    t_ns: int


class Executor:
    def __init__(
        self,
        local: LocalInference,
        client: OffloadClient | None,
        clock: Clock,
        config: ExecutorConfig | None = None,
        on_transfer: Callable[[TransferSample], None] | None = None,
        bandwidth_mbit_s: Callable[[], float] | None = None,
    ) -> None:
        self.local = local
        self.client = client
        self.clock = clock
        self.config = config or ExecutorConfig()
        self.on_transfer = on_transfer
        self._bandwidth = bandwidth_mbit_s or (lambda: math.nan)
        self._failures = 0
        self._skip_until_ns = 0
        self.last_offload_ns = 0
        # Seconds the last decide() spent in the model and on the link (JPEG encoding
        # included): what the framework's own overhead is measured without.
        self.last_work_s = 0.0

    def deadline_s(self, resolution_px: int) -> float:
        if self.config.offload_deadline_s is not None:
            return self.config.offload_deadline_s
        if self.local.profile is not None:
            return self.local.profile.latency(resolution_px)
        return 0.5

    def edge_usable(self, now_ns: int) -> bool:
        return self.client is not None and self.client.connected and now_ns >= self._skip_until_ns

    async def decide(
        self, frame: CameraFrame, action: Action, policy: str = ""
    ) -> msgs.NavDecision:
        now = self.clock.now_ns()
        d = msgs.NavDecision(
            frame_sequence=frame.sequence,
            capture_time_ns=frame.capture_time_ns,
            action=action.to_proto(now, policy),
            steering_rad=math.nan,
            collision_prob=math.nan,
        )
        fallback = _FB.FALLBACK_NONE
        self.last_work_s = 0.0
        if action.offload:
            if self.edge_usable(now):
                t = time.perf_counter()
                result = await self._offload(frame.image, frame.capture_time_ns, action)
                self.last_work_s += time.perf_counter() - t
                d.sent_time_ns = result.sent_ns
                d.received_time_ns = result.received_ns
                d.request_bytes = result.request_bytes
                if result.ok and result.reply is not None:
                    d.steering_rad = result.reply.steering_rad
                    d.collision_prob = result.reply.collision_prob
                    d.location = msgs.Location.LOCATION_EDGE
                    return self._ready(d)
                fallback = (
                    _FB.FALLBACK_EDGE_LATE
                    if result.status is OffloadStatus.TIMEOUT
                    else _FB.FALLBACK_EDGE_ERROR
                    if result.status is OffloadStatus.EDGE_ERROR
                    else _FB.FALLBACK_EDGE_ABSENT
                )
            else:
                fallback = _FB.FALLBACK_EDGE_ABSENT
        t = time.perf_counter()
        res = await self.local.infer(frame.image, action.resolution_px)
        self.last_work_s += time.perf_counter() - t
        d.steering_rad = res.output.steering_rad
        d.collision_prob = res.output.collision_prob
        d.location = msgs.Location.LOCATION_ONBOARD
        d.fallback = fallback
        return self._ready(d)

    def _ready(self, d: msgs.NavDecision) -> msgs.NavDecision:
        d.ready_time_ns = self.clock.now_ns()
        d.timestamp_ns = d.ready_time_ns
        return d

    async def _offload(
        self,
        image: npt.NDArray[np.uint8],
        capture_time_ns: int,
        action: Action,
        deadline_s: float | None = None,
    ) -> OffloadResult:
        assert self.client is not None
        jpeg = encode_for_edge(image, action.resolution_px, action.jpeg_quality)
        start = self.clock.now_ns()
        budget = self.deadline_s(action.resolution_px) if deadline_s is None else deadline_s
        result = await self.client.offload(
            jpeg,
            resolution_px=action.resolution_px,
            jpeg_quality=action.jpeg_quality,
            capture_time_ns=capture_time_ns,
            deadline_ns=start + round(budget * NS),
            bandwidth_mbit_s=self._bandwidth(),
        )
        self._account(result, start)
        return result

    def _account(self, result: OffloadResult, start_ns: int) -> None:
        now = self.clock.now_ns()
        if result.status in (OffloadStatus.TIMEOUT, OffloadStatus.UNREACHABLE):
            self._failures += 1
            if self._failures >= self.config.failures_before_backoff:
                self._skip_until_ns = now + round(self.config.edge_backoff_s * NS)
                self._failures = 0
        elif result.reply is not None:
            self._failures = 0
        if result.sent_ns:
            self.last_offload_ns = now
        if self.on_transfer is None or not result.sent_ns:
            return
        if result.reply is not None and result.received_ns:
            r = result.reply
            edge_s = (r.queue_time_ns + r.decode_time_ns + r.inference_time_ns) / NS
            self.on_transfer(
                TransferSample(
                    result.request_bytes, result.round_trip_ns / NS, edge_s, result.ok, now
                )
            )
        elif result.status is OffloadStatus.TIMEOUT:
            self.on_transfer(
                TransferSample(result.request_bytes, (now - start_ns) / NS, math.nan, False, now)
            )

    async def probe(
        self, image: npt.NDArray[np.uint8], capture_time_ns: int, deadline_s: float = 5.0
    ) -> OffloadResult | None:
        """A background offload of a frame at 448 px / JPEG 95, only to measure the link
        (and refresh the allocation) while decisions run on board."""
        if self.client is None or not self.client.connected:
            return None
        return await self._offload(
            image, capture_time_ns, Action(448, True, 95), deadline_s=deadline_s
        )
