"""The edge server: ZeroMQ front end, per-drone containers, allocation rounds, life cycle.

Sockets: a ROUTER for the offload protocol (``bind``) and a PUB for state sync
(``pub_bind``: every drone's ``EdgeAllocation`` each round and ``EdgeStats`` each stats
interval). Both are CURVE servers unless ``insecure``.

Tasks: the receive loop (parse, admit, route to the drone's session), one serve loop per
drone session, the allocation loop (every tau on an absolute schedule, and at once when
a drone joins or leaves), and the stats loop. ``stop`` answers what arrives with
``ERROR_SHUTTING_DOWN``, lets running requests finish within ``shutdown_timeout_s``,
cancels the rest, stops every worker and removes every cgroup and socket file.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import os
import shutil
import tempfile
from collections.abc import Awaitable
from dataclasses import replace
from pathlib import Path
from typing import Any

import zmq
import zmq.asyncio

from a3d.clock import Clock, MonotonicClock
from a3d.curve_keys import load_allowlist, load_keypair
from a3d.device_profile import load_edge_profile
from a3d.errors import ConfigError
from a3d.msgs import EdgeAllocation, OffloadReply
from a3d.msgs.edge_pb2 import EdgeStats
from a3d.nav.artifacts import load_weight_set
from groundstation.admission import DroneAllowlist, TokenBucket
from groundstation.auth import DroneAuthenticator, make_curve_server
from groundstation.config import EdgeServerConfig, host_cores
from groundstation.container import ServingContainer, Share, WorkerOptions, threads_for
from groundstation.controller import ContainerController, make_controller
from groundstation.endpoints import is_loopback, new_ipc_dir, sweep_stale_ipc_dirs
from groundstation.protocol import Rejected, error_reply, parse_request
from groundstation.regression import load_regression
from groundstation.session import DroneSession, Job
from groundstation.state_sync import (
    AllocationPolicy,
    allocation_frame,
    plan_round,
    stats_frame,
)
from groundstation.stats import EdgeCounters, stats_line, stats_to_dict

log = logging.getLogger("groundstation.server")

Error = OffloadReply.Error
# A minimal kernel quota for a container whose share is 0 (it is sent no work).
_IDLE_HOST_CORES = 0.01


class EdgeServer:
    def __init__(self, config: EdgeServerConfig, clock: Clock | None = None) -> None:
        config.validate()
        self.config = config
        self.clock = clock or MonotonicClock()
        self.counters = EdgeCounters()
        self.sessions: dict[str, DroneSession] = {}
        self.endpoint = ""
        self.pub_endpoint = ""
        self.epoch = 0
        self.controller: ContainerController | None = None
        self._policy = AllocationPolicy(
            kind=config.allocator,
            total_cores=config.lambda_cores(),
            regression=load_regression(config.regression),
            host_cores=host_cores(),
            upper_bound=config.upper_bound,
            lower_bound=config.lower_bound,
            step_cores=config.step_cores,
            unknown_bandwidth_mbit_s=config.unknown_bandwidth_mbit_s,
        )
        if config.edge_profile:
            load_edge_profile(config.edge_profile)  # fail now, not in every worker
        weights = load_weight_set(config.weights)
        weights.verify()  # a bad weight set fails now, not in every worker
        # Requests are taken at the resolutions the served weight set has.
        self.limits = replace(config.limits, resolutions_px=weights.resolutions_px)
        self._allowlist_keys: dict[bytes, str] = {}
        if not config.insecure:
            assert config.server_key is not None and config.allow_keys is not None
            self._server_keys = load_keypair(config.server_key)
            self._allowlist_keys = load_allowlist(config.allow_keys)
        self._allowlist = DroneAllowlist(not config.insecure, config.allowed_drones)
        self._ctx: zmq.asyncio.Context | None = None
        self._router: zmq.asyncio.Socket | None = None
        self._pub: zmq.asyncio.Socket | None = None
        self._auth: DroneAuthenticator | None = None
        self._ipc_dir: Path | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._closing = False
        self._realloc = asyncio.Event()
        self._stopped = asyncio.Event()
        self._leaving: set[asyncio.Task[None]] = set()

    @property
    def policy(self) -> AllocationPolicy:
        return self._policy

    # ---- life cycle -------------------------------------------------------------------

    async def start(self) -> None:
        cfg = self.config
        try:
            self.controller = make_controller(cfg.containers)
            tmp = Path(tempfile.gettempdir())
            for stale in sweep_stale_ipc_dirs(tmp):
                log.info("removed the IPC directory %s of an edge server that is gone", stale)
            self._ipc_dir = new_ipc_dir(tmp)
            self._ctx = zmq.asyncio.Context()
            if not cfg.insecure:
                self._auth = DroneAuthenticator(
                    self._ctx, self._allowlist_keys, lambda: self.counters.count("auth_denied")
                )
                self._auth.start()
            self._router = self._socket(zmq.ROUTER, cfg.bind)
            self._pub = self._socket(zmq.PUB, cfg.pub_bind)
        except BaseException:
            await self._release()
            raise
        self.endpoint = self._router.getsockopt_string(zmq.LAST_ENDPOINT)
        self.pub_endpoint = self._pub.getsockopt_string(zmq.LAST_ENDPOINT)
        self._tasks = [
            asyncio.create_task(self._receive_loop(), name="edge-receive"),
            asyncio.create_task(self._allocation_loop(), name="edge-allocation"),
            asyncio.create_task(self._stats_loop(), name="edge-stats"),
        ]
        log.info(
            "edge server on %s (state sync on %s), %s, %s allocator over %.1f cores "
            "(h=%.1f, l=%.1f, tau=%.1f s), containers: %s",
            self.endpoint,
            self.pub_endpoint,
            "INSECURE plain TCP" if cfg.insecure else "CURVE",
            self._policy.kind.value,
            self._policy.total_cores,
            cfg.upper_bound,
            cfg.lower_bound,
            cfg.tau_s,
            self.controller.backend,
        )
        if cfg.insecure:
            for ep in (self.endpoint, self.pub_endpoint):
                if not is_loopback(ep):
                    log.warning(
                        "INSECURE: plain TCP on %s, which is not loopback: anyone on that "
                        "network can read the frames and pose as a drone (use CURVE keys)",
                        ep,
                    )
        if cfg.ready_file is not None:
            self._write_json(
                cfg.ready_file,
                {
                    "offload": self.endpoint,
                    "pub": self.pub_endpoint,
                    "pid": os.getpid(),
                    "controller": self.controller.backend,
                    "total_cores": self._policy.total_cores,
                },
            )

    def _socket(self, kind: int, endpoint: str) -> zmq.asyncio.Socket:
        assert self._ctx is not None
        sock = self._ctx.socket(kind)
        sock.setsockopt(zmq.LINGER, 0)
        if kind == zmq.ROUTER:
            # A frame this far over the JPEG limit drops the connection instead of
            # costing memory; moderately oversized ones still get ERROR_TOO_LARGE.
            sock.setsockopt(zmq.MAXMSGSIZE, max(4 * self.config.limits.max_jpeg_bytes, 1 << 20))
            sock.setsockopt(zmq.RCVHWM, 256)
        else:
            sock.setsockopt(zmq.SNDHWM, 256)
        if not self.config.insecure:
            make_curve_server(sock, self._server_keys.secret, self._server_keys.public)
        try:
            sock.bind(endpoint)
        except zmq.ZMQError as exc:
            sock.close(0)
            raise ConfigError(f"cannot bind {endpoint}: {exc.strerror}") from None
        return sock

    async def serve_until(self, stop: asyncio.Event) -> None:
        """Run until ``stop`` is set (or a task fails), then shut down in order."""
        waiter = asyncio.create_task(stop.wait())
        try:
            done, _ = await asyncio.wait(
                [waiter, *self._tasks], return_when=asyncio.FIRST_COMPLETED
            )
            for t in done:
                if t is not waiter and not t.cancelled() and t.exception() is not None:
                    log.error("edge task %s failed: %r", t.get_name(), t.exception())
        finally:
            waiter.cancel()
            await self.stop()

    async def stop(self) -> None:
        if self._stopped.is_set():
            return
        self._closing = True
        timeout = self.config.shutdown_timeout_s
        log.info("stopping: finishing in-flight requests (at most %.1f s)", timeout)
        sessions = list(self.sessions.values())
        await asyncio.gather(*(s.stop(timeout) for s in sessions), return_exceptions=True)
        if self._leaving:
            await asyncio.gather(*self._leaving, return_exceptions=True)
        for t in self._tasks:
            t.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        final = self._snapshot()
        log.info("final %s", stats_line(final, self.sessions))
        if self.config.stats_json is not None:
            self._write_stats_json(final)
        self.sessions.clear()
        await self._release()
        self._stopped.set()

    async def _release(self) -> None:
        """Free every resource that exists; safe to call on a half-started server."""
        if self.controller is not None:
            try:
                self.controller.close()
            except Exception as exc:  # report, keep releasing the rest
                log.error("container cleanup: %s", exc)
        if self._auth is not None:
            self._auth.stop()
        for sock in (self._router, self._pub):
            if sock is not None:
                sock.close(0)
        if self._ctx is not None:
            self._ctx.term()
        if self._ipc_dir is not None:
            shutil.rmtree(self._ipc_dir, ignore_errors=True)
        if self.config.ready_file is not None:
            with contextlib.suppress(OSError):
                self.config.ready_file.unlink()

    # ---- requests ---------------------------------------------------------------------

    def _send(self, routing_id: bytes, reply: OffloadReply) -> None:
        assert self._router is not None
        if reply.timestamp_ns == 0:
            reply.timestamp_ns = self.clock.now_ns()
        _fire(self._router.send_multipart([routing_id, reply.SerializeToString()]))
        self.counters.count("replies")

    async def _receive_loop(self) -> None:
        assert self._router is not None
        router = self._router
        n = 0
        while True:
            msg = await router.recv_multipart(copy=False)
            self._handle(msg)
            n += 1
            if n % 16 == 0:
                # A burst must not starve the serve loops of the other drones.
                await asyncio.sleep(0)

    def _handle(self, msg: list[Any]) -> None:
        now = self.clock.now_ns()
        self.counters.count("received")
        routing_id: bytes = msg[0].bytes
        parsed = parse_request([f.bytes for f in msg[1:]], self.limits)
        if isinstance(parsed, Rejected):
            self._reject(routing_id, parsed, now)
            return
        header = parsed.header
        drone_id = header.drone_id
        user_id = None
        if not self.config.insecure and len(msg) > 1:
            try:
                user_id = msg[1].get("User-Id")
            except zmq.ZMQError:
                user_id = None
        why = self._allowlist.check(drone_id, user_id)
        if why is not None:
            self._reject(routing_id, Rejected(Error.ERROR_UNKNOWN_DRONE, why, header), now)
            return
        if self._closing:
            self._reject(
                routing_id,
                Rejected(Error.ERROR_SHUTTING_DOWN, "the edge server is stopping", header),
                now,
            )
            return
        session = self.sessions.get(drone_id)
        if session is None:
            if len(self.sessions) >= self.config.max_drones:
                detail = f"the edge serves at most {self.config.max_drones} drones"
                self._reject(routing_id, Rejected(Error.ERROR_OVERLOADED, detail, header), now)
                return
            session = self._join(drone_id, header.bandwidth_mbit_s, now)
        session.last_seen_ns = now
        if math.isfinite(header.bandwidth_mbit_s) and header.bandwidth_mbit_s >= 0:
            session.bandwidth_mbit_s = header.bandwidth_mbit_s
        if not session.bucket.take(now):
            # Over its rate: answered OVERLOADED (so the drone falls back at once) while
            # the refusals themselves stay within the rate; beyond that - a flood - the
            # requests are dropped without a reply, and counted.
            if session.refusal_bucket.take(now):
                detail = (
                    f"over {self.config.max_rate_hz:g} requests/s; beyond twice that, "
                    "requests are dropped without reply"
                )
                reply = error_reply(Error.ERROR_OVERLOADED, detail, header, now, session.allocation)
                self.counters.count_error(Error.ERROR_OVERLOADED, drone_id)
                self._send(routing_id, reply)
            else:
                self.counters.count("flood_dropped")
            return
        session.offer(Job(parsed, routing_id, now))

    def _reject(self, routing_id: bytes, rej: Rejected, now: int) -> None:
        drone_id = rej.header.drone_id if rej.header is not None else None
        if rej.error in (Error.ERROR_BAD_REQUEST, Error.ERROR_VERSION):
            self.counters.count("malformed")
        self.counters.count_error(rej.error, drone_id)
        session = self.sessions.get(drone_id) if drone_id else None
        alloc = session.allocation if session is not None else None
        self._send(routing_id, error_reply(rej.error, rej.detail, rej.header, now, alloc))

    # ---- drones joining and leaving ---------------------------------------------------

    def _join(self, drone_id: str, bandwidth_mbit_s: float, now: int) -> DroneSession:
        assert self.controller is not None and self._ctx is not None and self._ipc_dir
        cfg = self.config
        container = ServingContainer(
            drone_id,
            self.controller,
            self._ctx,
            self._ipc_dir,
            WorkerOptions(cfg.engine, cfg.edge_profile, cfg.start_timeout_s, weights=cfg.weights),
            self._share(0.0),
            os.getpid(),
            self.clock.now_ns,
        )
        session = DroneSession(
            drone_id,
            container,
            TokenBucket(cfg.max_rate_hz, cfg.burst),
            TokenBucket(cfg.max_rate_hz, cfg.burst),
            self.counters,
            self._send,
            self.clock.now_ns,
            cfg.job_timeout_s,
        )
        if math.isfinite(bandwidth_mbit_s) and bandwidth_mbit_s >= 0:
            session.bandwidth_mbit_s = bandwidth_mbit_s
        self.sessions[drone_id] = session
        self.counters.count("drones_joined")
        log.info("drone %s joined (%d connected)", drone_id, len(self.sessions))
        # Its share before its container starts, so the worker starts confined.
        self._reallocate(now)
        session.start()
        return session

    def _reap_idle(self, now: int) -> bool:
        idle_ns = self.config.idle_timeout_s * 1e9
        gone = [
            d for d, s in self.sessions.items() if not s.busy and now - s.last_seen_ns > idle_ns
        ]
        for d in gone:
            session = self.sessions.pop(d)
            log.info(
                "drone %s silent for %.0f s: container released", d, self.config.idle_timeout_s
            )
            self.counters.count("drones_left")
            task = asyncio.create_task(session.stop(0.0))
            self._leaving.add(task)
            task.add_done_callback(self._leaving.discard)
        if gone:
            # Keep the counters of drones that left for the stats, within a bound (ids
            # that come and go must not grow the table without end).
            self.counters.forget(set(self.sessions), keep=4 * self.config.max_drones)
        return bool(gone)

    # ---- allocation (state sync) ------------------------------------------------------

    def _share(self, enforced_cores: float) -> Share:
        host = self._policy.host_share(enforced_cores)
        return Share(
            enforced_cores=enforced_cores,
            host_cores=max(host, _IDLE_HOST_CORES),
            threads=threads_for(host, max(1, int(self._policy.host_cores))),
            profile_cores=enforced_cores if self.config.edge_profile else math.nan,
        )

    def _reallocate(self, now: int) -> None:
        ids = list(self.sessions)
        if not ids:
            return
        self.epoch += 1
        plans = plan_round(
            ids, [self.sessions[d].bandwidth_mbit_s for d in ids], self._policy, self.epoch, now
        )
        for alloc in plans:
            session = self.sessions[alloc.drone_id]
            session.allocation = alloc
            task = asyncio.create_task(
                session.container.set_share(self._share(alloc.enforced_cores))
            )
            task.add_done_callback(_log_task_error)
            self._publish_allocation(alloc)
        log.debug(
            "allocation epoch %d: %s",
            self.epoch,
            ", ".join(f"{a.drone_id}={a.enforced_cores:.1f}" for a in plans),
        )

    def _publish_allocation(self, alloc: EdgeAllocation) -> None:
        assert self._pub is not None
        _fire(self._pub.send(allocation_frame(alloc)))

    async def _allocation_loop(self) -> None:
        loop = asyncio.get_running_loop()
        tau = self.config.tau_s
        next_t = loop.time() + tau
        while True:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._realloc.wait(), max(0.0, next_t - loop.time()))
            self._realloc.clear()
            now = self.clock.now_ns()
            if loop.time() >= next_t:
                lag = loop.time() - next_t
                if lag > tau:
                    log.warning("allocation round %.1f s late", lag)
                    next_t = loop.time()
                next_t += tau
                self._reap_idle(now)
                self._reallocate(now)
            elif self._reap_idle(now):
                self._reallocate(now)

    # ---- stats ------------------------------------------------------------------------

    def _snapshot(self) -> EdgeStats:
        return self.counters.snapshot(
            self.clock.now_ns(),
            {d: s.allocation for d, s in self.sessions.items()},
            {d: s.container.restarts for d, s in self.sessions.items()},
            {d: s.bandwidth_mbit_s for d, s in self.sessions.items()},
            self.epoch,
            self.controller.backend if self.controller else "",
        )

    def stats(self) -> EdgeStats:
        return self._snapshot()

    async def _stats_loop(self) -> None:
        loop = asyncio.get_running_loop()
        interval = self.config.stats_interval_s
        next_t = loop.time() + interval
        while True:
            await asyncio.sleep(max(0.0, next_t - loop.time()))
            next_t = max(next_t + interval, loop.time())
            snap = self._snapshot()
            log.info("%s", stats_line(snap, self.sessions))
            if self.config.stats_json is not None:
                self._write_stats_json(snap)
            assert self._pub is not None
            _fire(self._pub.send(stats_frame(snap.SerializeToString())))

    @staticmethod
    def _write_json(path: Path, data: dict[str, Any]) -> None:
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(data, indent=1) + "\n")
        tmp.replace(path)

    def _write_stats_json(self, snap: EdgeStats) -> None:
        assert self.config.stats_json is not None
        try:
            self._write_json(self.config.stats_json, stats_to_dict(snap))
        except OSError as exc:
            log.error("cannot write %s: %s", self.config.stats_json, exc.strerror)


def _fire(send: Awaitable[Any]) -> None:
    """Let a non-blocking send complete on its own; its outcome needs no waiting for."""
    asyncio.ensure_future(send).add_done_callback(_swallow_send_error)


def _swallow_send_error(fut: asyncio.Future[Any]) -> None:
    # A reply to a drone that has gone away is dropped by ROUTER; nothing else to do.
    if not fut.cancelled():
        fut.exception()


def _log_task_error(task: asyncio.Future[Any]) -> None:
    if not task.cancelled() and task.exception() is not None:
        log.error("applying a share failed: %r", task.exception())
