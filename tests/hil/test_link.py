"""Link emulation: the pure model on hand-worked numbers, then the shaping proxy and the
netem namespace link over real sockets."""

from __future__ import annotations

import asyncio
import socket
import subprocess
import sys
import time

import pytest

from hil.link.link_model import LinkConfig, LinkModel
from hil.link.netns_link import NetnsLink, kernel_link_features
from hil.link.shaping_proxy import ShapingProxy
from sim.traces.trace import BandwidthTrace


def _const(mbit_s: float) -> BandwidthTrace:
    return BandwidthTrace("const", [0.0, 1.0], [mbit_s, mbit_s])


def test_model_serialises_at_the_trace_rate_plus_delay() -> None:
    m = LinkModel(_const(8.0), LinkConfig(delay_s=0.02))
    # 1 MB at 8 Mbit/s = 1 s, then 20 ms of propagation
    assert m.send(0.0, 1_000_000) == pytest.approx(1.02)
    # offered while the first is still serialising: queues behind it (FIFO)
    assert m.send(0.5, 500_000) == pytest.approx(1.52)
    assert m.backlog_s(1.0) == pytest.approx(0.5)
    # offered after the link went idle: starts at once
    assert m.send(10.0, 100_000) == pytest.approx(10.12)


def test_model_rate_changes_mid_transfer_and_zero_stalls() -> None:
    # 8 Mbit/s for 1 s, nothing for 2 s, then 8 Mbit/s again
    tr = BandwidthTrace("gap", [0.0, 1.0, 3.0], [8.0, 0.0, 8.0], period_s=10.0)
    m = LinkModel(tr, LinkConfig(delay_s=0.0))
    # 1.5 MB = 12 Mbit: 8 in the first second, stall 2 s, 4 more in 0.5 s
    assert m.send(0.0, 1_500_000) == pytest.approx(3.5)


def test_model_loss_shows_as_retransmission_delay_deterministically() -> None:
    cfg = LinkConfig(delay_s=0.0, loss_frac=0.5, rto_s=0.2)
    a = [LinkModel(None, cfg, seed=3).send(0.0, 100) for _ in range(1)]
    m1, m2 = LinkModel(None, cfg, seed=3), LinkModel(None, cfg, seed=3)
    r1 = [m1.send(float(i), 100) for i in range(200)]
    r2 = [m2.send(float(i), 100) for i in range(200)]
    assert r1 == r2 and a[0] in (0.0, 0.2)
    late = sum(1 for i, t in enumerate(r1) if t > i)
    assert 60 < late < 140 and m1.bursts_lost == late


def test_config_rejects_nonsense() -> None:
    with pytest.raises(Exception, match="loss must be in"):
        LinkConfig(loss_frac=1.5)


async def _sink_server() -> tuple[asyncio.Server, asyncio.Queue[tuple[float, int]]]:
    got: asyncio.Queue[tuple[float, int]] = asyncio.Queue()

    async def handle(r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
        total = 0
        while data := await r.read(65536):
            total += len(data)
            await got.put((time.monotonic(), total))
            w.write(b"k")  # a tiny ack per read, so the downlink is exercised too
            await w.drain()
        w.close()

    server = await asyncio.start_server(handle, "127.0.0.1", 0)
    return server, got


async def _until_total(got: asyncio.Queue[tuple[float, int]], n: int, timeout: float) -> float:
    async def wait() -> float:
        while True:
            t, total = await got.get()
            if total >= n:
                return t

    return await asyncio.wait_for(wait(), timeout)


def test_proxy_shapes_a_transfer_to_the_trace_rate() -> None:
    async def run() -> None:
        server, got = await _sink_server()
        port = server.sockets[0].getsockname()[1]
        samples = []
        proxy = ShapingProxy(
            ("127.0.0.1", port),
            LinkModel(_const(4.0), LinkConfig(0.01)),
            LinkModel(None, LinkConfig(0.01)),
            on_sample=samples.append,
            sample_period_s=0.05,
        )
        await proxy.start()
        try:
            r, w = await asyncio.open_connection("127.0.0.1", proxy.port)
            t0 = time.monotonic()
            w.write(b"x" * 200_000)  # 1.6 Mbit at 4 Mbit/s: 0.4 s
            await w.drain()
            t_end = await _until_total(got, 200_000, timeout=10)
            # the link cannot be faster than its rate; the upper bound only catches a hang
            assert 0.38 <= t_end - t0 < 5.0
            assert await asyncio.wait_for(r.read(1), 5) == b"k"
            assert samples and samples[0].bandwidth_mbit_s == 4.0
            assert samples[0].source == "trace"
            w.close()
        finally:
            await proxy.close()
            server.close()

    asyncio.run(run())


def test_proxy_holds_bytes_through_a_zero_bandwidth_stretch() -> None:
    async def run() -> None:
        server, got = await _sink_server()
        port = server.sockets[0].getsockname()[1]
        tr = BandwidthTrace("outage", [0.0, 1.5], [0.0, 100.0], period_s=100.0)
        proxy = ShapingProxy(
            ("127.0.0.1", port), LinkModel(tr, LinkConfig(0.0)), LinkModel(None, LinkConfig(0.0))
        )
        await proxy.start()
        try:
            _, w = await asyncio.open_connection("127.0.0.1", proxy.port)
            t0 = time.monotonic()
            w.write(b"y" * 10_000)
            await w.drain()
            t_end = await _until_total(got, 10_000, timeout=10)
            assert t_end - t0 >= 1.4  # nothing crosses before the link comes back
            w.close()
        finally:
            await proxy.close()
            server.close()

    asyncio.run(run())


_REASON = kernel_link_features().unavailable


@pytest.mark.hil
@pytest.mark.skipif(_REASON is not None, reason=f"namespace link unavailable: {_REASON}")
def test_namespace_link_shapes_the_drone_side() -> None:
    link = NetnsLink(index=201, delay_s=0.005)
    link.create(initial_rate_mbit_s=2.0)
    try:
        srv = socket.create_server((link.host_ip, 0))
        port = srv.getsockname()[1]
        client = (
            f"import socket,time;s=socket.create_connection(('{link.host_ip}',{port}));"
            "t=time.monotonic();s.sendall(b'z'*250000);s.shutdown(1);s.recv(1);"
            "print(time.monotonic()-t)"
        )
        proc = subprocess.Popen(
            [*link.exec_prefix(), sys.executable, "-c", client], stdout=subprocess.PIPE, text=True
        )
        srv.settimeout(10)
        conn, _ = srv.accept()
        t0 = time.monotonic()
        total = 0
        while chunk := conn.recv(65536):
            total += len(chunk)
        elapsed = time.monotonic() - t0
        conn.sendall(b"k")
        conn.close()
        proc.communicate(timeout=10)
        assert total == 250_000
        assert elapsed >= 0.8  # 2 Mbit at 2 Mbit/s, minus what sat in buffers at accept
        link.set_rate(50.0)
    finally:
        link.destroy()
    out = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert link.namespace not in out


def test_trace_specs() -> None:
    from a3d.errors import ConfigError
    from sim.traces.spec import resolve_trace

    assert resolve_trace("const:0").mean_mbit_s() == 0.0
    b1, b4 = resolve_trace("synthetic:synth_b1_0"), resolve_trace("synthetic:synth_b4_0")
    assert b1.mean_mbit_s() > b4.mean_mbit_s() > 0
    seeded = resolve_trace("synthetic:5x2")
    assert seeded.mean_mbit_s() > 1.5 * resolve_trace("synthetic:5").mean_mbit_s()
    with pytest.raises(ConfigError, match="no trace file"):
        resolve_trace("/nope/trace.txt")
    with pytest.raises(ConfigError, match="const needs"):
        resolve_trace("const:fast")


@pytest.mark.hil
def test_link_process_forwards_through_the_trace() -> None:
    from hil.scenario.processes import ProcessGroup, a3d_command, free_port, wait_until

    srv = socket.create_server(("127.0.0.1", 0))
    port = srv.getsockname()[1]
    listen = free_port()
    with ProcessGroup() as g:
        child = g.start(
            "link",
            a3d_command(
                "hil",
                "link",
                "--upstream",
                f"127.0.0.1:{port}",
                "--listen",
                f"127.0.0.1:{listen}",
                "--trace",
                "const:8",
            ),
        )
        sock = None

        def connected() -> bool:
            nonlocal sock
            try:
                sock = socket.create_connection(("127.0.0.1", listen), timeout=1)
            except OSError:
                return False
            return True

        wait_until(connected, 30, "the link process to listen", g)
        assert sock is not None
        sock.sendall(b"q" * 100_000)
        sock.shutdown(socket.SHUT_WR)
        srv.settimeout(10)
        conn, _ = srv.accept()
        got = b""
        while chunk := conn.recv(65536):
            got += chunk
        assert len(got) == 100_000
        conn.close()
        sock.close()
        assert child.returncode is None  # still serving
