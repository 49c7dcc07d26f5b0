"""MAVLink transports of the mock: UDP (as PX4 SITL), a TCP server, a serial-like pty.

A link turns bytes into decoded messages (one parser per peer, so two clients' streams
never interleave inside a frame) and messages into bytes (one encoder per link, so each
link has its own sequence numbers, as PX4's MAVLink instances do).

UDP as PX4 SITL does it: bind a local port (14580 for the offboard API, 18570 for the
ground station) and send to a remote port (14540 / 14550) on localhost; any peer that
sends to us is answered too, so ``udpout://`` clients work as well as ``udpin://`` ones.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import tty
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from a3d.errors import ConfigError
from hil.autopilot.mavlink import MAVLink, MAVLinkMessage

log = logging.getLogger(__name__)

OnMessage = Callable[[str, MAVLinkMessage], None]


def _parser() -> Any:
    p = MAVLink(None)
    p.robust_parsing = True  # bad bytes become BAD_DATA messages, never exceptions
    return p


@dataclass(frozen=True)
class LinkSpec:
    """``udp:LOCAL_PORT:REMOTE_HOST:REMOTE_PORT``, ``tcp:PORT`` or ``pty:PATH``."""

    name: str
    kind: str  # "udp" | "tcp" | "pty"
    local_port: int = 0
    remote_host: str = "127.0.0.1"
    remote_port: int = 0
    path: str = ""
    stream_mode: str = "onboard"  # "onboard" | "normal": PX4's MAVLink mode for the rates

    def describe(self) -> str:
        if self.kind == "udp":
            return f"udp {self.local_port} -> {self.remote_host}:{self.remote_port}"
        if self.kind == "tcp":
            return f"tcp server on 127.0.0.1:{self.local_port}"
        return f"pty {self.path}"


class Link:
    """Base: counts, encodes, and hands decoded messages to ``on_message``."""

    def __init__(self, spec: LinkSpec, src_system: int, src_component: int) -> None:
        self.spec = spec
        self.name = spec.name
        self._encoder = MAVLink(None, srcSystem=src_system, srcComponent=src_component)
        self._parsers: dict[object, Any] = {}
        self.on_message: OnMessage | None = None
        self.bytes_in = 0
        self.bytes_out = 0
        self.send_errors = 0

    def set_source(self, src_system: int, src_component: int) -> None:
        self._encoder.srcSystem = src_system
        self._encoder.srcComponent = src_component

    def _feed(self, peer: object, data: bytes) -> None:
        self.bytes_in += len(data)
        parser = self._parsers.get(peer)
        if parser is None:
            parser = self._parsers[peer] = _parser()
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception as exc:  # pymavlink raises on some malformed frames even so
            log.debug("%s: dropped malformed bytes from %s: %s", self.name, peer, exc)
            self._parsers[peer] = _parser()
            msgs = [_BadData()]
        if self.on_message is not None:
            for m in msgs:
                self.on_message(self.name, m)

    def send(self, msg: MAVLinkMessage) -> None:
        data = msg.pack(self._encoder)
        self.bytes_out += len(data)
        self._write(data)

    def _write(self, data: bytes) -> None:
        raise NotImplementedError

    async def start(self) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError


class _BadData:
    """Stands for a frame pymavlink could not even turn into BAD_DATA."""

    def get_type(self) -> str:
        return "BAD_DATA"


class _UdpProtocol(asyncio.DatagramProtocol):
    def __init__(self, link: UdpLink) -> None:
        self.link = link

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.link.peers.add(addr)
        self.link._feed(addr, data)

    def error_received(self, exc: Exception) -> None:
        # ECONNREFUSED from a remote port nobody listens on yet: normal before a client starts.
        self.link.send_errors += 1


class UdpLink(Link):
    def __init__(self, spec: LinkSpec, src_system: int, src_component: int) -> None:
        super().__init__(spec, src_system, src_component)
        self.peers: set[tuple[str, int]] = set()
        self._transport: asyncio.DatagramTransport | None = None
        self._remote = (spec.remote_host, spec.remote_port)

    @property
    def local_port(self) -> int:
        if self._transport is None:
            return self.spec.local_port
        return int(self._transport.get_extra_info("sockname")[1])

    async def start(self) -> None:
        loop = asyncio.get_running_loop()
        try:
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _UdpProtocol(self), local_addr=("127.0.0.1", self.spec.local_port)
            )
        except OSError as exc:
            raise ConfigError(
                f"link {self.name}: cannot bind UDP port {self.spec.local_port}: {exc}"
            ) from None
        self._transport = transport

    def _write(self, data: bytes) -> None:
        if self._transport is None:
            return
        targets = set(self.peers)
        if self.spec.remote_port:
            targets.add(self._remote)
        for addr in targets:
            try:
                self._transport.sendto(data, addr)
            except OSError:
                self.send_errors += 1

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()
            self._transport = None


class TcpLink(Link):
    """A TCP server; every connected client gets every message."""

    def __init__(self, spec: LinkSpec, src_system: int, src_component: int) -> None:
        super().__init__(spec, src_system, src_component)
        self._server: asyncio.Server | None = None
        self._clients: dict[int, asyncio.StreamWriter] = {}
        self._tasks: set[asyncio.Task[None]] = set()

    @property
    def local_port(self) -> int:
        if self._server is None or not self._server.sockets:
            return self.spec.local_port
        return int(self._server.sockets[0].getsockname()[1])

    async def start(self) -> None:
        try:
            self._server = await asyncio.start_server(
                self._client, "127.0.0.1", self.spec.local_port
            )
        except OSError as exc:
            raise ConfigError(
                f"link {self.name}: cannot listen on TCP port {self.spec.local_port}: {exc}"
            ) from None

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        key = id(writer)
        self._clients[key] = writer
        try:
            while data := await reader.read(4096):
                self._feed(key, data)
        except (ConnectionError, OSError):
            pass
        finally:
            self._clients.pop(key, None)
            self._parsers.pop(key, None)
            writer.close()

    def _write(self, data: bytes) -> None:
        for key, w in list(self._clients.items()):
            if w.is_closing():
                self._clients.pop(key, None)
                continue
            # A client that stops reading must not make the autopilot wait: drop it.
            if w.transport.get_write_buffer_size() > 1 << 20:
                w.close()
                continue
            w.write(data)

    def close(self) -> None:
        for w in self._clients.values():
            w.close()
        self._clients.clear()
        if self._server is not None:
            self._server.close()
            self._server = None


class PtyLink(Link):
    """A pseudo-terminal, as a serial port would be; ``path`` links to its slave side."""

    def __init__(self, spec: LinkSpec, src_system: int, src_component: int) -> None:
        super().__init__(spec, src_system, src_component)
        self._master = -1
        self._slave = -1
        self.slave_name = ""

    async def start(self) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.slave_name = os.ttyname(self._slave)
        path = Path(self.spec.path)
        with contextlib.suppress(FileNotFoundError):
            if path.is_symlink():
                path.unlink()
        if path.exists():
            raise ConfigError(f"link {self.name}: {path} exists and is not a symlink")
        path.symlink_to(self.slave_name)
        asyncio.get_running_loop().add_reader(self._master, self._readable)

    def _readable(self) -> None:
        try:
            data = os.read(self._master, 4096)
        except BlockingIOError:
            return
        except OSError:
            return
        if data:
            self._feed("pty", data)

    def _write(self, data: bytes) -> None:
        try:
            os.write(self._master, data)
        except BlockingIOError:
            self.send_errors += 1  # nobody reads the port: drop, as a UART would overrun
        except OSError:
            self.send_errors += 1

    def close(self) -> None:
        if self._master >= 0:
            with contextlib.suppress(Exception):
                asyncio.get_running_loop().remove_reader(self._master)
            os.close(self._master)
            os.close(self._slave)
            self._master = self._slave = -1
            with contextlib.suppress(FileNotFoundError):
                Path(self.spec.path).unlink()


def make_link(spec: LinkSpec, src_system: int, src_component: int) -> Link:
    if spec.kind == "udp":
        return UdpLink(spec, src_system, src_component)
    if spec.kind == "tcp":
        return TcpLink(spec, src_system, src_component)
    if spec.kind == "pty":
        return PtyLink(spec, src_system, src_component)
    raise ConfigError(f"link {spec.name}: unknown kind {spec.kind!r}")
