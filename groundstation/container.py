"""One drone's serving container as the front end sees it: start, share, run a job, restart.

The worker process (``groundstation.worker``) is started through the container
controller, confined to the drone's share, and fed over a private PAIR socket. A worker
that exits unexpectedly (crash, SIGKILL, out of memory) is restarted at once, with an
exponential back-off when it keeps failing; the job it was running fails with
``WorkerCrashed`` so that the front end can tell the drone (``ERROR_WORKER_RESTARTED``).
A worker that stops answering within the job timeout is killed and treated the same way.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import logging
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import zmq
import zmq.asyncio

from a3d.errors import A3DError
from a3d.msgs import OffloadReply, OffloadRequest
from a3d.msgs.edge_pb2 import EdgeWorkerConfig, EdgeWorkerStatus
from a3d.options.settings import default_of
from groundstation.config import EdgeServerConfig
from groundstation.controller import Container, ContainerController
from groundstation.worker import KIND_CONFIG, KIND_JOB, KIND_RESULT, KIND_STATUS, WorkerArgs

log = logging.getLogger(__name__)

MAX_BACKOFF_S = 5.0


class WorkerCrashed(Exception):
    """The worker died (or hung and was killed) while serving; it is being restarted."""


class WorkerUnavailable(Exception):
    """The worker is not ready (starting, or failing to start): the message says why."""


@dataclass(frozen=True)
class Share:
    """A container's CPU share as the front end applies it."""

    enforced_cores: float  # the allocator's share (in the allocator's cores)
    host_cores: float  # what the kernel enforces on this machine
    threads: int  # engine threads: ceil(host_cores), at least 1
    profile_cores: float  # cores for device-profile padding (NaN: no padding)

    def worker_config(self, now_ns: int) -> EdgeWorkerConfig:
        return EdgeWorkerConfig(
            timestamp_ns=now_ns,
            threads=self.threads,
            enforced_cores=self.host_cores,
            profile_cores=self.profile_cores,
        )


def threads_for(host_cores: float, max_threads: int) -> int:
    return max(1, min(max_threads, math.ceil(host_cores - 1e-9)))


@dataclass(frozen=True)
class WorkerOptions:
    # The edge server's settings (their defaults declared there, once).
    engine: str = default_of(EdgeServerConfig, "engine")
    edge_profile: str | None = default_of(EdgeServerConfig, "edge_profile")
    start_timeout_s: float = default_of(EdgeServerConfig, "start_timeout_s")
    stop_timeout_s: float = 2.0
    weights: str | None = None  # the weight set's folder; None: the shipped one


class ServingContainer:
    def __init__(
        self,
        drone_id: str,
        controller: ContainerController,
        ctx: zmq.asyncio.Context,
        ipc_dir: Path,
        options: WorkerOptions,
        share: Share,
        parent_pid: int,
        clock_ns: Callable[[], int],
    ) -> None:
        self.drone_id = drone_id
        self.name = f"drone-{drone_id}"
        self._controller = controller
        self._ctx = ctx
        self._ipc_dir = ipc_dir
        self._options = options
        self._parent_pid = parent_pid
        self._clock_ns = clock_ns
        self.share = share
        self.engine = options.engine
        self.restarts = 0
        self.failure: str | None = None  # why the last start failed
        self.status: EdgeWorkerStatus | None = None
        self._container: Container | None = None
        self._sock: zmq.asyncio.Socket | None = None
        self._exit: asyncio.Future[int] | None = None
        self._ready = asyncio.Event()
        self._lock = asyncio.Lock()
        self._stopping = False
        self._generation = 0
        self._failures_in_row = 0
        self._supervisor: asyncio.Task[None] | None = None

    @property
    def pid(self) -> int | None:
        return None if self._container is None else self._container.pid

    def stopping(self) -> bool:
        # A method, not an attribute test: mypy would narrow the flag across awaits.
        return self._stopping

    @property
    def ready(self) -> bool:
        return self._ready.is_set()

    def start(self) -> None:
        """Start the worker in the background; ``run`` waits until it is ready."""
        if self._supervisor is None:
            self._supervisor = asyncio.create_task(self._supervise(), name=f"{self.name}-sup")

    async def _supervise(self) -> None:
        while not self.stopping():
            try:
                await self._launch()
            except (WorkerUnavailable, A3DError, OSError) as exc:
                self.failure = str(exc)
                log.error("%s: %s", self.name, exc)
            else:
                self.failure = None
                self._failures_in_row = 0
                assert self._exit is not None
                rc = await asyncio.shield(self._exit)
                self._ready.clear()
                if self.stopping():
                    return
                self.restarts += 1
                log.warning("%s: worker exited with %s; restarting", self.name, rc)
            await self._discard()
            if self.stopping():
                return
            delay = min(MAX_BACKOFF_S, 0.05 * 2**self._failures_in_row)
            self._failures_in_row += 1
            await asyncio.sleep(delay)

    async def _launch(self) -> None:
        self._generation += 1
        endpoint = f"ipc://{self._ipc_dir}/{self.name}-{self._generation}.ipc"
        sock = self._ctx.socket(zmq.PAIR)
        sock.setsockopt(zmq.LINGER, 0)
        sock.bind(endpoint)
        self._sock = sock
        args = WorkerArgs(
            endpoint=endpoint,
            drone_id=self.drone_id,
            engine=self.engine,
            edge_profile=self._options.edge_profile,
            parent_pid=self._parent_pid,
            weights=self._options.weights,
        )
        argv = [sys.executable, "-m", "groundstation.worker", *args.argv()]
        self._container = await self._controller.launch(self.name, argv, self.share.host_cores)
        if self._container.cores != self.share.host_cores:
            # The share changed while the process was being spawned.
            self._controller.set_cpu(self._container, self.share.host_cores)
        self._exit = asyncio.ensure_future(self._container.process.wait())
        try:
            status = await self._configure(self._options.start_timeout_s)
        except WorkerCrashed as exc:
            raise WorkerUnavailable(f"worker failed to start: {exc}") from None
        if status.error:
            raise WorkerUnavailable(f"worker cannot serve: {status.error}")
        self.engine = status.engine or self.engine
        self._ready.set()

    async def _discard(self) -> None:
        container, self._container = self._container, None
        if container is not None:
            await self._controller.destroy(container, self._options.stop_timeout_s)
        if self._sock is not None:
            self._sock.close(0)
            self._sock = None

    async def _exchange(self, frames: list[bytes], timeout_s: float) -> list[bytes]:
        """Send to the worker and wait for its answer, its death, or the timeout."""
        sock, exit_ = self._sock, self._exit
        if sock is None or exit_ is None or exit_.done():
            raise WorkerCrashed("worker is not running")
        await sock.send_multipart(frames)
        recv = asyncio.ensure_future(sock.recv_multipart())
        waiting: set[asyncio.Future[Any]] = {recv, exit_}
        done, _ = await asyncio.wait(waiting, timeout=timeout_s, return_when="FIRST_COMPLETED")
        if recv in done and not recv.cancelled() and recv.exception() is None:
            return recv.result()
        recv.cancel()
        if exit_.done():
            raise WorkerCrashed(f"worker exited with code {exit_.result()}")
        if recv in done:
            # The socket was closed under us (the worker is being replaced).
            raise WorkerCrashed(f"worker connection lost ({recv.exception() or 'closed'})")
        # Hung (or starved far beyond its deadline): kill it, the supervisor restarts it;
        # until then nothing more is sent to it.
        self._ready.clear()
        if self._container is not None:
            with contextlib.suppress(ProcessLookupError):
                self._container.process.kill()
        raise WorkerCrashed(f"worker gave no answer within {timeout_s:.1f} s and was killed")

    async def _configure(self, timeout_s: float) -> EdgeWorkerStatus:
        cfg = self.share.worker_config(self._clock_ns())
        frames = await self._exchange([KIND_CONFIG, cfg.SerializeToString()], timeout_s)
        if len(frames) != 2 or frames[0] != KIND_STATUS:
            raise WorkerCrashed("worker answered a config with something else")
        status = EdgeWorkerStatus()
        status.ParseFromString(frames[1])
        self.status = status
        return status

    async def set_share(self, share: Share) -> None:
        """Apply a new share: the kernel quota at once, threads/padding at the next gap.

        A share of 0 (the allocator gave the drone nothing: it is sent no work from now
        on) is applied differently, because under its idle quota (a hundredth of a core)
        everything the worker does takes a hundred times longer:

        * the worker keeps its thread count: a reload to one thread costs memory and
          CPU (a FastestEngine times both engines again) for a worker that serves
          nothing until its share comes back;
        * a request still running finishes under the share it started with: the idle
          quota would stretch it past the job timeout, and the worker, killed as hung,
          would be restarted and load its model under that quota until its release.
        """
        idle = not share.enforced_cores > 0
        if idle:
            share = dataclasses.replace(share, threads=self.share.threads)
        old, self.share = self.share, share
        if idle:
            async with self._lock:  # after the running request, if any
                if self.share is share:  # no newer share came meanwhile
                    self._apply_cpu(share)
            return
        self._apply_cpu(share)
        if not self.ready or (old.threads, old.profile_cores) == (
            share.threads,
            share.profile_cores,
        ):
            return
        async with self._lock:
            with contextlib.suppress(WorkerCrashed):
                await self._configure(self._options.start_timeout_s)

    def _apply_cpu(self, share: Share) -> None:
        if self._container is not None and self._container.process.returncode is None:
            self._controller.set_cpu(self._container, share.host_cores)

    async def run(
        self, header: OffloadRequest, jpeg: bytes, ready_timeout_s: float, job_timeout_s: float
    ) -> OffloadReply:
        """Serve one request. Raises WorkerUnavailable (not ready within
        ``ready_timeout_s``) or WorkerCrashed (died, or silent for ``job_timeout_s``)."""
        async with self._lock:
            if not self.ready:
                try:
                    await asyncio.wait_for(self._ready.wait(), max(ready_timeout_s, 0.0))
                except TimeoutError:
                    why = self.failure or "its container is still starting"
                    raise WorkerUnavailable(why) from None
            frames = await self._exchange(
                [KIND_JOB, header.SerializeToString(), jpeg], job_timeout_s
            )
        if len(frames) != 2 or frames[0] != KIND_RESULT:
            raise WorkerCrashed("worker answered a job with something else")
        reply = OffloadReply()
        reply.ParseFromString(frames[1])
        return reply

    async def stop(self) -> None:
        self._stopping = True
        self._ready.clear()
        if self._supervisor is not None:
            self._supervisor.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._supervisor
        await self._discard()
