"""One connected drone at the edge: its latest-wins queue, rate limit, share and serve loop.

Latest wins: a drone has at most one request running in its container and one waiting.
A newer request replaces the waiting one, which is answered ``ERROR_SUPERSEDED`` at once;
the running one is never interrupted. A request whose deadline (arrival +
``deadline_after_ns``, both on the edge's clock) has passed when its turn comes is
answered ``ERROR_DEADLINE`` without being computed.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

from a3d.msgs import EdgeAllocation, OffloadReply
from groundstation.admission import TokenBucket
from groundstation.container import ServingContainer, WorkerCrashed, WorkerUnavailable
from groundstation.protocol import Admitted, error_reply
from groundstation.stats import EdgeCounters

log = logging.getLogger(__name__)

Error = OffloadReply.Error


@dataclass(frozen=True)
class Job:
    request: Admitted
    routing_id: bytes
    arrival_ns: int

    @property
    def deadline_ns(self) -> int:
        return self.arrival_ns + self.request.header.deadline_after_ns


SendReply = Callable[[bytes, OffloadReply], None]


class DroneSession:
    def __init__(
        self,
        drone_id: str,
        container: ServingContainer,
        bucket: TokenBucket,
        refusal_bucket: TokenBucket,
        counters: EdgeCounters,
        send: SendReply,
        clock_ns: Callable[[], int],
        job_timeout_s: float,
    ) -> None:
        self.drone_id = drone_id
        self.container = container
        self.bucket = bucket
        self.refusal_bucket = refusal_bucket  # OVERLOADED replies, same rate
        self.counters = counters
        self._send = send
        self._clock_ns = clock_ns
        self._job_timeout_s = job_timeout_s
        self.allocation = EdgeAllocation(drone_id=drone_id, allocated_cores=math.nan)
        self.bandwidth_mbit_s = math.nan
        self.last_seen_ns = clock_ns()
        self._pending: Job | None = None
        self._running: Job | None = None
        self._wake = asyncio.Event()
        self._idle = asyncio.Event()
        self._idle.set()
        self._task: asyncio.Task[None] | None = None

    @property
    def busy(self) -> bool:
        return self._pending is not None or self._running is not None

    def start(self) -> None:
        self.container.start()
        self._task = asyncio.create_task(self._serve(), name=f"session-{self.drone_id}")

    def offer(self, job: Job) -> None:
        """Queue ``job``; the one it replaces (if any) is answered SUPERSEDED."""
        old, self._pending = self._pending, job
        self._idle.clear()
        self.counters.drone(self.drone_id).requests += 1
        if old is not None:
            self.reply_error(old, Error.ERROR_SUPERSEDED, "a newer frame of this drone arrived")
        self._wake.set()

    def reply_error(self, job: Job, error: int, detail: str) -> None:
        now = self._clock_ns()
        reply = error_reply(error, detail, job.request.header, now, self.allocation)
        reply.queue_time_ns = now - job.arrival_ns
        reply.worker_restarts = self.container.restarts
        self.counters.count_error(error, self.drone_id)
        self._send(job.routing_id, reply)

    async def _serve(self) -> None:
        while True:
            await self._wake.wait()
            self._wake.clear()
            job, self._pending = self._pending, None
            if job is None:
                continue
            self._running = job
            try:
                await self._run(job)
            except Exception as exc:  # a bug must not end this drone's service
                log.exception(
                    "drone %s: request %d failed", self.drone_id, job.request.header.sequence
                )
                self.reply_error(job, Error.ERROR_INTERNAL, f"edge server error: {exc!r}")
            finally:
                self._running = None
                if self._pending is None:
                    self._idle.set()

    async def _run(self, job: Job) -> None:
        now = self._clock_ns()
        remaining_s = (job.deadline_ns - now) / 1e9
        if remaining_s <= 0:
            late_ms = -remaining_s * 1e3
            self.reply_error(job, Error.ERROR_DEADLINE, f"deadline passed {late_ms:.1f} ms ago")
            return
        if not self.allocation.enforced_cores > 0:
            self.reply_error(
                job,
                Error.ERROR_OVERLOADED,
                "this drone has no edge share in the current allocation round",
            )
            return
        header = job.request.header
        try:
            result = await self.container.run(
                header, job.request.jpeg, remaining_s, max(self._job_timeout_s, remaining_s)
            )
        except WorkerUnavailable as exc:
            error = Error.ERROR_INTERNAL if self.container.failure else Error.ERROR_DEADLINE
            self.reply_error(job, error, f"serving container not ready: {exc}")
            return
        except WorkerCrashed as exc:
            self.reply_error(
                job, Error.ERROR_WORKER_RESTARTED, f"serving container crashed ({exc})"
            )
            return
        now = self._clock_ns()
        result.timestamp_ns = now
        result.queue_time_ns = max(
            0, now - job.arrival_ns - result.decode_time_ns - result.inference_time_ns
        )
        result.allocation.CopyFrom(self.allocation)
        result.allocated_cores = self.allocation.allocated_cores
        result.worker_restarts = self.container.restarts
        c = self.counters.drone(self.drone_id)
        c.cpu_time_ns += result.inference_cpu_time_ns
        if result.error == Error.ERROR_NONE:
            c.served += 1
        else:
            self.counters.count_error(result.error, self.drone_id)
        self._send(job.routing_id, result)

    async def stop(self, timeout_s: float) -> None:
        """Finish what is queued within ``timeout_s``, then cancel; always stop the worker."""
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._idle.wait(), timeout_s)
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        for job in (self._running, self._pending):
            if job is not None:
                self.reply_error(job, Error.ERROR_SHUTTING_DOWN, "the edge server is stopping")
        self._running = self._pending = None
        await self.container.stop()
