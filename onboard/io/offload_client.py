"""The drone side of the offload protocol: an asyncio client of the edge server.

Usage (inside the onboard executor)::

    cfg = OffloadClientConfig.from_key_files(
        "tcp://edge:5570", "drone1", server_key="keys/edge.key",
        client_secret="keys/drone1.key_secret", pub_endpoint="tcp://edge:5571")
    async with OffloadClient(cfg) as client:
        jpeg = encode_for_edge(frame, 224, quality=60)   # a3d.nav.edge_view
        result = await client.offload(
            jpeg, resolution_px=224, jpeg_quality=60, capture_time_ns=frame_t_ns,
            deadline_ns=now_ns + 250_000_000, bandwidth_mbit_s=b_estimate)
        if result.ok:
            use(result.reply.steering_rad, result.reply.collision_prob)
        else:
            fall_back_to_local(result.status, result.detail)
        s = client.allocated_cores          # the edge's share for this drone (state sync)

``offload`` never raises for a network or edge problem: it returns an ``OffloadResult``
whose ``status`` says what happened, by the ``deadline_ns`` given (this drone's
monotonic clock) at the latest, so the caller can fall back to local inference in time:

* ``ok``: a result arrived in time;
* ``edge_error``: the edge answered with an error code (``reply.error``; superseded by a
  newer frame, past its deadline, bad image, worker restarted, ...);
* ``timeout``: no answer by the deadline (a late one is counted and dropped);
* ``unreachable``: not connected (edge down, or CURVE handshake refused: see
  ``auth_error``) or the send queue is full: nothing was sent;
* ``expired``: the deadline was too close to be worth sending.

Protocol: one DEALER socket; a request is ``[OffloadRequest, JPEG]``, a reply is
``[OffloadReply]``, matched by ``sequence``. ``deadline_after_ns`` in the header is
*relative* (the two monotonic clocks are unrelated): the time left at sending minus the
estimated upload time of the JPEG at ``bandwidth_mbit_s``, since the edge counts from
arrival. Latest wins at the edge: a newer frame replaces an older one still waiting
there (the older is answered ``ERROR_SUPERSEDED``). Every reply carries the drone's
``EdgeAllocation``; the optional SUB socket on the edge's PUB receives it each round
too (frame ``b"/edge/allocation\\0" + drone_id + b"\\0" + EdgeAllocation``).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zmq
import zmq.asyncio
from google.protobuf.message import DecodeError
from zmq.utils.monitor import parse_monitor_message

from a3d.clock import Clock, MonotonicClock
from a3d.curve_keys import KeyPair, load_keypair, load_public_key
from a3d.errors import ConfigError
from a3d.msgs import EdgeAllocation, OffloadReply, OffloadRequest
from a3d.wire import PROTOCOL_VERSION, allocation_prefix
from onboard.core.edge_fallback import OffloadStatus, edge_budget_ns, expires, upload_ns

log = logging.getLogger(__name__)

_EDGE_RESTART_NS = 60 * 1_000_000_000


@dataclass(frozen=True)
class OffloadResult:
    status: OffloadStatus
    reply: OffloadReply | None  # the edge's reply (None for timeout/unreachable/expired)
    sequence: int
    sent_ns: int  # this drone's clock; 0 when nothing was sent
    received_ns: int  # 0 without a reply
    request_bytes: int  # header + JPEG on the wire
    detail: str = ""

    @property
    def ok(self) -> bool:
        return self.status is OffloadStatus.OK

    @property
    def round_trip_ns(self) -> int:
        return self.received_ns - self.sent_ns if self.received_ns else 0


@dataclass(frozen=True)
class OffloadClientConfig:
    endpoint: str
    drone_id: str
    pub_endpoint: str | None = None
    server_public_key: bytes | None = None  # Z85; None: plain TCP (edge runs --insecure)
    client_keys: KeyPair | None = None
    protocol_version: int = PROTOCOL_VERSION
    send_queue: int = 4  # frames queued to the edge before sends fail fast

    @classmethod
    def from_key_files(
        cls,
        endpoint: str,
        drone_id: str,
        server_key: str | Path | None,
        client_secret: str | Path | None,
        pub_endpoint: str | None = None,
    ) -> OffloadClientConfig:
        """CURVE from key files (both None: insecure)."""
        if (server_key is None) != (client_secret is None):
            raise ConfigError("CURVE needs both the edge's .key and this drone's .key_secret")
        if server_key is None or client_secret is None:
            return cls(endpoint, drone_id, pub_endpoint)
        return cls(
            endpoint,
            drone_id,
            pub_endpoint,
            load_public_key(server_key),
            load_keypair(client_secret),
        )


@dataclass
class ClientCounters:
    sent: int = 0
    ok: int = 0
    edge_errors: int = 0
    timeouts: int = 0
    unreachable: int = 0
    expired: int = 0
    late_replies: int = 0
    bad_replies: int = 0
    allocations: int = 0
    by_error: dict[str, int] = field(default_factory=dict)


class OffloadClient:
    def __init__(
        self,
        config: OffloadClientConfig,
        ctx: zmq.asyncio.Context | None = None,
        clock: Clock | None = None,
    ) -> None:
        self.config = config
        self.clock = clock or MonotonicClock()
        self._own_ctx = ctx is None
        self._ctx = ctx or zmq.asyncio.Context()
        self._seq = itertools.count(1)
        self._pending: dict[int, asyncio.Future[tuple[OffloadReply, int]]] = {}
        self._dealer: zmq.asyncio.Socket | None = None
        self._sub: zmq.asyncio.Socket | None = None
        self._monitor: zmq.asyncio.Socket | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._listeners: list[Callable[[EdgeAllocation], None]] = []
        self.allocation: EdgeAllocation | None = None
        self.counters = ClientCounters()
        self.connected = False
        self.auth_error: str | None = None
        self._connected = asyncio.Event()

    # ---- life cycle -------------------------------------------------------------------

    async def __aenter__(self) -> OffloadClient:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    def _secure(self, sock: zmq.asyncio.Socket) -> None:
        cfg = self.config
        if cfg.server_public_key is None:
            return
        if cfg.client_keys is None:
            raise ConfigError("CURVE needs this drone's key pair (client_keys)")
        sock.setsockopt(zmq.CURVE_SERVERKEY, cfg.server_public_key)
        sock.setsockopt(zmq.CURVE_PUBLICKEY, cfg.client_keys.public)
        sock.setsockopt(zmq.CURVE_SECRETKEY, cfg.client_keys.secret)

    async def start(self) -> None:
        cfg = self.config
        dealer = self._ctx.socket(zmq.DEALER)
        dealer.setsockopt(zmq.LINGER, 0)
        # Queue only to a live, authenticated connection: with the edge gone a send
        # fails at once and the drone falls back to local inference without waiting.
        dealer.setsockopt(zmq.IMMEDIATE, 1)
        dealer.setsockopt(zmq.SNDHWM, cfg.send_queue)
        dealer.setsockopt(zmq.RECONNECT_IVL, 100)
        dealer.setsockopt(zmq.RECONNECT_IVL_MAX, 2000)
        self._secure(dealer)
        self._monitor = dealer.get_monitor_socket(
            zmq.EVENT_HANDSHAKE_SUCCEEDED
            | zmq.EVENT_HANDSHAKE_FAILED_AUTH
            | zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL
            | zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL
            | zmq.EVENT_DISCONNECTED
            | zmq.EVENT_CONNECTED
        )
        dealer.connect(cfg.endpoint)
        self._dealer = dealer
        self._tasks = [
            asyncio.create_task(self._receive_loop(), name="offload-receive"),
            asyncio.create_task(self._monitor_loop(), name="offload-monitor"),
        ]
        if cfg.pub_endpoint:
            sub = self._ctx.socket(zmq.SUB)
            sub.setsockopt(zmq.LINGER, 0)
            sub.setsockopt(zmq.CONFLATE, 1)
            self._secure(sub)
            sub.setsockopt(zmq.SUBSCRIBE, allocation_prefix(cfg.drone_id))
            sub.connect(cfg.pub_endpoint)
            self._sub = sub
            self._tasks.append(asyncio.create_task(self._allocation_loop(), name="offload-sub"))

    async def close(self) -> None:
        for t in self._tasks:
            t.cancel()
        await asyncio.gather(*self._tasks, return_exceptions=True)
        self._tasks = []
        for fut in self._pending.values():
            fut.cancel()
        self._pending.clear()
        if self._dealer is not None:
            with contextlib.suppress(zmq.ZMQError):
                self._dealer.disable_monitor()
        for sock in (self._monitor, self._dealer, self._sub):
            if sock is not None:
                sock.close(0)
        self._monitor = self._dealer = self._sub = None
        if self._own_ctx:
            self._ctx.term()

    # ---- state sync -------------------------------------------------------------------

    def on_allocation(self, callback: Callable[[EdgeAllocation], None]) -> None:
        """Call ``callback`` with every newer allocation (from replies or the PUB)."""
        self._listeners.append(callback)

    @property
    def allocated_cores(self) -> float:
        """The edge's share for this drone (s in the scheduler's state); NaN unknown."""
        return self.allocation.allocated_cores if self.allocation is not None else math.nan

    def _note_allocation(self, alloc: EdgeAllocation) -> None:
        if alloc.drone_id != self.config.drone_id or alloc.epoch == 0:
            return
        cur = self.allocation
        # A round no newer than the one we have (a late reply, or the PUB repeating what a
        # reply told us) is old news - unless it is far older than any late reply can be:
        # then the edge restarted on a new clock (a reboot), and it is the news.
        if cur is not None and 0 <= cur.timestamp_ns - alloc.timestamp_ns < _EDGE_RESTART_NS:
            return
        self.allocation = alloc
        self.counters.allocations += 1
        for cb in self._listeners:
            cb(alloc)

    async def _allocation_loop(self) -> None:
        assert self._sub is not None
        prefix = allocation_prefix(self.config.drone_id)
        while True:
            frame: bytes = await self._sub.recv()
            if not frame.startswith(prefix):
                continue
            alloc = EdgeAllocation()
            try:
                alloc.ParseFromString(frame[len(prefix) :])
            except DecodeError:
                self.counters.bad_replies += 1
                continue
            self._note_allocation(alloc)

    # ---- requests ---------------------------------------------------------------------

    async def _monitor_loop(self) -> None:
        assert self._monitor is not None
        while True:
            frames = await self._monitor.recv_multipart()
            event = parse_monitor_message(frames)
            ev = event["event"]
            if ev == zmq.EVENT_HANDSHAKE_SUCCEEDED:
                self._set_connected(True)
                self.auth_error = None
            elif ev == zmq.EVENT_DISCONNECTED:
                self._set_connected(False)
            elif ev in (
                zmq.EVENT_HANDSHAKE_FAILED_AUTH,
                zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL,
                zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL,
            ):
                self._set_connected(False)
                self.auth_error = (
                    f"edge {self.config.endpoint} refused the handshake "
                    f"({_EVENT_NAMES.get(ev, ev)}, code {event['value']}): is this drone's "
                    "public key on the edge's allowlist, and the edge's key right?"
                )
                log.warning("%s", self.auth_error)

    def _set_connected(self, up: bool) -> None:
        self.connected = up
        if up:
            self._connected.set()
        else:
            self._connected.clear()

    async def wait_connected(self, timeout_s: float) -> bool:
        """True once the link (and its CURVE handshake) is up, False after ``timeout_s``.
        Sends before that fail fast as ``unreachable``."""
        try:
            await asyncio.wait_for(self._connected.wait(), timeout_s)
        except TimeoutError:
            return False
        return True

    async def _receive_loop(self) -> None:
        assert self._dealer is not None
        while True:
            frames = await self._dealer.recv_multipart()
            now = self.clock.now_ns()
            reply = OffloadReply()
            try:
                if len(frames) != 1:
                    raise DecodeError(f"{len(frames)} frames")
                reply.ParseFromString(frames[0])
            except DecodeError:
                self.counters.bad_replies += 1
                continue
            if reply.HasField("allocation"):
                self._note_allocation(reply.allocation)
            if reply.drone_id not in ("", self.config.drone_id):
                self.counters.bad_replies += 1  # not for us: never match it to a request
                continue
            fut = self._pending.pop(reply.sequence, None)
            if fut is None or fut.done():
                self.counters.late_replies += 1
                continue
            fut.set_result((reply, now))

    async def offload(
        self,
        jpeg: bytes,
        *,
        resolution_px: int,
        jpeg_quality: int,
        capture_time_ns: int,
        deadline_ns: int,
        bandwidth_mbit_s: float = math.nan,
    ) -> OffloadResult:
        """Send one frame; the outcome by ``deadline_ns`` (this drone's monotonic clock)."""
        if self._dealer is None:
            raise RuntimeError("OffloadClient.offload before start()")
        seq = next(self._seq)
        now = self.clock.now_ns()
        after_ns = edge_budget_ns(deadline_ns, now, len(jpeg), bandwidth_mbit_s)
        if expires(deadline_ns, now, len(jpeg), bandwidth_mbit_s):
            self.counters.expired += 1
            return OffloadResult(
                OffloadStatus.EXPIRED,
                None,
                seq,
                0,
                0,
                0,
                f"{(deadline_ns - now) / 1e6:.1f} ms left, upload alone takes "
                f"{upload_ns(len(jpeg), bandwidth_mbit_s) / 1e6:.1f} ms",
            )
        header = OffloadRequest(
            protocol_version=self.config.protocol_version,
            drone_id=self.config.drone_id,
            sequence=seq,
            capture_time_ns=capture_time_ns,
            resolution_px=resolution_px,
            jpeg_quality=jpeg_quality,
            deadline_after_ns=after_ns,
            bandwidth_mbit_s=bandwidth_mbit_s,
            timestamp_ns=now,
        ).SerializeToString()
        size = len(header) + len(jpeg)
        fut: asyncio.Future[tuple[OffloadReply, int]] = asyncio.get_running_loop().create_future()
        self._pending[seq] = fut
        try:
            await self._dealer.send_multipart([header, jpeg], flags=zmq.NOBLOCK)
        except zmq.Again:
            self._pending.pop(seq, None)
            self.counters.unreachable += 1
            why = self.auth_error or "no connection to the edge (or its send queue is full)"
            return OffloadResult(OffloadStatus.UNREACHABLE, None, seq, 0, 0, size, why)
        self.counters.sent += 1
        try:
            reply, received = await asyncio.wait_for(
                fut, max(0.0, (deadline_ns - self.clock.now_ns()) / 1e9)
            )
        except TimeoutError:
            self._pending.pop(seq, None)
            self.counters.timeouts += 1
            return OffloadResult(
                OffloadStatus.TIMEOUT, None, seq, now, 0, size, "no reply by the deadline"
            )
        if reply.error != OffloadReply.ERROR_NONE:
            self.counters.edge_errors += 1
            name = OffloadReply.Error.Name(reply.error)
            self.counters.by_error[name] = self.counters.by_error.get(name, 0) + 1
            return OffloadResult(
                OffloadStatus.EDGE_ERROR, reply, seq, now, received, size, reply.error_detail
            )
        self.counters.ok += 1
        return OffloadResult(OffloadStatus.OK, reply, seq, now, received, size)


_EVENT_NAMES: dict[Any, str] = {
    zmq.EVENT_HANDSHAKE_FAILED_AUTH: "authentication failed",
    zmq.EVENT_HANDSHAKE_FAILED_PROTOCOL: "protocol error",
    zmq.EVENT_HANDSHAKE_FAILED_NO_DETAIL: "handshake failed",
}
