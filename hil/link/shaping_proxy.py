"""A user-space TCP proxy on loopback that shapes the drone-edge link.

The drone connects to the proxy instead of the edge; every byte is forwarded after the
link model (``link_model.LinkModel``) says it would have arrived: uplink at the trace's
rate, both directions with delay and loss. ZeroMQ (CURVE included) runs over it
unchanged, since the proxy moves bytes and never looks at them.

Needs no privileges, unlike ``netem.py``; it shapes only what goes through it.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from typing import Any

from a3d import msgs
from hil.link.link_model import LinkModel

log = logging.getLogger(__name__)

# Bytes are released in pieces of this size so the receiver sees a transfer trickle in,
# as over a real link, rather than all at once when its last byte would arrive.
PIECE_BYTES = 8 * 1024


@dataclass
class _Direction:
    name: str
    model: LinkModel
    in_flight: int = 0


class ShapingProxy:
    """Forwards TCP connections from ``listen`` to ``upstream`` through two link models.

    ``t0_ns`` is the monotonic time that is trace time 0 (so several processes can agree
    on where in the trace they are); ``on_sample`` receives a ``LinkSample`` of the
    trace's rate every ``sample_period_s``.
    """

    def __init__(
        self,
        upstream: tuple[str, int],
        uplink: LinkModel,
        downlink: LinkModel,
        *,
        listen: tuple[str, int] = ("127.0.0.1", 0),
        t0_ns: int | None = None,
        on_sample: Callable[[msgs.LinkSample], None] | None = None,
        sample_period_s: float = 1.0,
    ) -> None:
        self.upstream = upstream
        self.listen = listen
        self.up = _Direction("uplink", uplink)
        self.down = _Direction("downlink", downlink)
        self.t0_ns = time.monotonic_ns() if t0_ns is None else t0_ns
        self.on_sample = on_sample
        self.sample_period_s = sample_period_s
        self.connections = 0
        self._server: asyncio.Server | None = None
        self._tasks: set[asyncio.Task[None]] = set()

    @property
    def port(self) -> int:
        assert self._server is not None, "start() the proxy first"
        port: int = self._server.sockets[0].getsockname()[1]
        return port

    def link_time_s(self, mono_ns: int | None = None) -> float:
        return ((time.monotonic_ns() if mono_ns is None else mono_ns) - self.t0_ns) / 1e9

    async def start(self) -> None:
        self._server = await asyncio.start_server(self._handle, *self.listen)
        if self.on_sample is not None:
            self._spawn(self._sampler())
        log.info("shaping proxy %s:%d -> %s:%d", *self.listen[:1], self.port, *self.upstream)

    async def close(self) -> None:
        if self._server is not None:
            self._server.close()
        for t in list(self._tasks):
            t.cancel()
        for t in list(self._tasks):
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t
        if self._server is not None:
            await self._server.wait_closed()

    def _spawn(self, coro: Coroutine[Any, Any, None]) -> None:
        task = asyncio.ensure_future(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _sampler(self) -> None:
        assert self.on_sample is not None
        next_t = time.monotonic()
        while True:
            now_ns = time.monotonic_ns()
            rate = self.up.model.rate_mbit_s(self.link_time_s(now_ns))
            self.on_sample(
                msgs.LinkSample(
                    timestamp_ns=now_ns,
                    bandwidth_mbit_s=rate,
                    rtt_s=2 * self.up.model.config.delay_s,
                    loss_frac=self.up.model.config.loss_frac,
                    source="trace",
                )
            )
            next_t += self.sample_period_s
            await asyncio.sleep(max(0.0, next_t - time.monotonic()))

    async def _handle(self, c_reader: asyncio.StreamReader, c_writer: asyncio.StreamWriter) -> None:
        try:
            u_reader, u_writer = await asyncio.open_connection(*self.upstream)
        except OSError as exc:
            log.warning("shaping proxy: upstream %s:%d unreachable: %s", *self.upstream, exc)
            c_writer.close()
            return
        self.connections += 1
        pumps = [
            asyncio.ensure_future(self._pump(c_reader, u_writer, self.up)),
            asyncio.ensure_future(self._pump(u_reader, c_writer, self.down)),
        ]
        try:
            # Either side closing ends the connection, as a real link's peer would see.
            await asyncio.wait(pumps, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for p in pumps:
                p.cancel()
            for w in (u_writer, c_writer):
                w.close()
            for p in pumps:
                with contextlib.suppress(asyncio.CancelledError, ConnectionError):
                    await p

    async def _pump(
        self, src: asyncio.StreamReader, dst: asyncio.StreamWriter, d: _Direction
    ) -> None:
        loop = asyncio.get_running_loop()
        queue: asyncio.Queue[tuple[float, bytes] | None] = asyncio.Queue()
        room = asyncio.Event()
        room.set()
        buffer = d.model.config.buffer_bytes

        async def deliver() -> None:
            while (item := await queue.get()) is not None:
                arrive_mono_s, data = item
                # A deadline, not a fixed sleep: the model said when these bytes arrive.
                delay = arrive_mono_s - loop.time()
                if delay > 0:
                    await asyncio.sleep(delay)
                dst.write(data)
                await dst.drain()
                d.in_flight -= len(data)
                if d.in_flight <= buffer:
                    room.set()

        deliverer = asyncio.ensure_future(deliver())
        try:
            while data := await src.read(64 * 1024):
                for i in range(0, len(data), PIECE_BYTES):
                    piece = data[i : i + PIECE_BYTES]
                    now_loop = loop.time()
                    t_link = self.link_time_s()
                    arrive_link = d.model.send(t_link, len(piece))
                    queue.put_nowait((now_loop + (arrive_link - t_link), piece))
                    d.in_flight += len(piece)
                if d.in_flight > buffer:
                    # A full bottleneck queue pushes back on the sender, as TCP would.
                    room.clear()
                    await room.wait()
            queue.put_nowait(None)
            await deliverer
            with contextlib.suppress(OSError):
                if dst.can_write_eof():
                    dst.write_eof()
        finally:
            deliverer.cancel()
