"""The executor: one frame + the window's action -> one navigation decision.

``local``: the frame resized and run by the shipped model on board. ``offload``: resized,
JPEG-encoded at the action's quality (``a3d.nav.edge_view``) and sent to the edge with a
deadline. Both at the resolution the weight set serves for the action's
(``NavEngine.served_px``: the action's own, or a single-resolution set's only one). When
the edge is late, answers an error, or is not there, the same frame runs on board at
once, so a decision always comes (the setpoint keeper streams on meanwhile whatever
happens here).

This is the async shell; the rules (deadline, expiry, back-off after failures, what
resets it) are the pure :class:`onboard.core.edge_fallback.EdgeFallback`, and what a transfer
tells the bandwidth estimate is :meth:`onboard.core.observations.BandwidthEstimator.on_offload`:
the virtual-time flight and the training environment drive the same two objects.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from a3d import msgs
from a3d.clock import NS_PER_S, Clock, ns_to_s
from a3d.nav.edge_view import encode_for_edge
from a3d.scheduler.actions import Action
from onboard.core.decision_ledger import BANDWIDTH_PROBE_ACTION, BANDWIDTH_PROBE_DEADLINE_S
from onboard.core.edge_fallback import EdgeFallback, FallbackConfig, OffloadStatus, fallback_reason
from onboard.core.observations import BandwidthEstimator, link_sample
from onboard.io.camera.base import CameraFrame
from onboard.io.local_inference import LocalInference
from onboard.io.offload_client import OffloadClient, OffloadResult

_FB = msgs.NavDecision.Fallback


class Executor:
    def __init__(
        self,
        local: LocalInference,
        client: OffloadClient | None,
        clock: Clock,
        config: FallbackConfig | None = None,
        bandwidth: BandwidthEstimator | None = None,
        on_link_sample: Callable[[msgs.LinkSample], None] | None = None,
    ) -> None:
        self.local = local
        self.client = client
        self.clock = clock
        profile = local.profile
        self.fallback = EdgeFallback(config, profile.latency if profile is not None else None)
        self.bandwidth = bandwidth if bandwidth is not None else BandwidthEstimator()
        self.on_link_sample = on_link_sample
        self.last_offload_ns = 0
        # Seconds the last decide() spent in the model and on the link (JPEG encoding
        # included): what the framework's own overhead is measured without.
        self.last_work_s = 0.0

    def deadline_s(self, resolution_px: int) -> float:
        return self.fallback.deadline_s(resolution_px)

    def edge_usable(self, now_ns: int) -> bool:
        return self.client is not None and self.fallback.edge_usable(now_ns, self.client.connected)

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
                fallback = fallback_reason(result.status)
            else:
                fallback = _FB.FALLBACK_EDGE_ABSENT
        t = time.perf_counter()
        res = await self.local.infer(frame.image, self.local.served_px(action.resolution_px))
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
        r = self.local.served_px(action.resolution_px)
        jpeg = encode_for_edge(image, r, action.jpeg_quality, self.local.engine.crop)
        start = self.clock.now_ns()
        budget = self.deadline_s(r) if deadline_s is None else deadline_s
        result = await self.client.offload(
            jpeg,
            resolution_px=r,
            jpeg_quality=action.jpeg_quality,
            capture_time_ns=capture_time_ns,
            deadline_ns=start + round(budget * NS_PER_S),
            bandwidth_mbit_s=self.bandwidth.value(start),
        )
        self._account(result, start)
        return result

    def _account(self, result: OffloadResult, start_ns: int) -> None:
        now = self.clock.now_ns()
        self.fallback.on_outcome(result.status, now)
        if not result.sent_ns:
            return
        self.last_offload_ns = now
        edge_s = math.nan
        waited_s = ns_to_s(now - start_ns)
        if result.reply is not None and result.received_ns:
            r = result.reply
            edge_s = ns_to_s(r.queue_time_ns + r.decode_time_ns + r.inference_time_ns)
            waited_s = ns_to_s(result.round_trip_ns)
        sample = self.bandwidth.on_offload(
            result.status, result.request_bytes, waited_s, edge_s, now
        )
        if self.on_link_sample is not None and result.status is not OffloadStatus.UNREACHABLE:
            self.on_link_sample(
                link_sample(now, sample, waited_s, result.request_bytes, result.status, edge_s)
            )

    async def probe(
        self,
        image: npt.NDArray[np.uint8],
        capture_time_ns: int,
        deadline_s: float = BANDWIDTH_PROBE_DEADLINE_S,
    ) -> OffloadResult | None:
        """A background offload of a frame at 448 px / JPEG 95, only to measure the link
        (and refresh the allocation) while decisions run on board."""
        if self.client is None or not self.client.connected:
            return None
        return await self._offload(
            image, capture_time_ns, BANDWIDTH_PROBE_ACTION, deadline_s=deadline_s
        )
