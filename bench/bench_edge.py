"""Benchmark: edge server overhead per request over raw inference, and saturation throughput.

    .venv/bin/python bench/bench_edge.py [--drones 1 2 4 8 15] [--seconds 5] [--rate-hz 10]
        [--resolution 224] [--containers threads] [--json out.json]

For each drone count N a fresh ``a3d edge serve`` process (plain TCP on loopback, ONNX
Runtime workers, ``even`` allocation so every container gets lambda / N) is driven by N
simulated drones (``OffloadClient``s in this process):

* paced: every drone sends one frame every 1 / rate_hz s on an absolute schedule; per
  request, *overhead* = client round trip - the worker's own inference time (so it holds
  JPEG decode, front-end parsing and routing, the IPC hop to the container and back, the
  reply and the client's receive path). p50/p99 over all requests, with the decode part
  and the rest reported separately;
* saturation: every drone sends back to back; total replies/s.

The routing part is split once more with the reply's ``queue_time_ns``: the time the
request spent inside the edge server (arrival to reply, minus decode and inference) is
the "edge" column; the rest is the client and the two loopback hops.

The raw inference time itself (median of the workers' reports) is printed beside it. The
clients share the machine with the server: on 2 cores the client loop's own CPU is part
of what is measured, and so is whatever else the machine is doing (load average printed).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from onboard.io.offload_client import OffloadClient, OffloadClientConfig, OffloadResult

REPO = Path(__file__).resolve().parent.parent


def frame_jpeg(resolution_px: int, quality: int = 80) -> bytes:
    rng = np.random.default_rng(0)
    y, x = np.mgrid[0:resolution_px, 0:resolution_px] / resolution_px
    img = 120 + 50 * np.sin(6 * x + 2 * y) + rng.normal(0, 15, (resolution_px, resolution_px))
    ok, buf = cv2.imencode(
        ".jpg", np.clip(img, 0, 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, quality]
    )
    assert ok
    return bytes(buf)


def start_server(tmp: Path, containers: str, drones: int) -> tuple[subprocess.Popen[bytes], str]:
    ready = tmp / f"ready-{drones}.json"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "a3d.cli",
            "edge",
            "serve",
            "--insecure",
            "--bind",
            "tcp://127.0.0.1:*",
            "--pub-bind",
            "tcp://127.0.0.1:*",
            "--engine",
            "onnx",
            "--allocator",
            "even",
            "--containers",
            containers,
            "--max-rate-hz",
            "10000",
            "--burst",
            "1000",
            "--ready-file",
            str(ready),
        ],
        cwd=REPO,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 60
    while not ready.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            raise SystemExit("edge server did not start")
        time.sleep(0.05)
    return proc, json.loads(ready.read_text())["offload"]


async def send(c: OffloadClient, data: bytes, r: int, deadline_s: float = 30.0) -> OffloadResult:
    now = time.monotonic_ns()
    return await c.offload(
        data,
        resolution_px=r,
        jpeg_quality=80,
        capture_time_ns=now,
        deadline_ns=now + int(deadline_s * 1e9),
        bandwidth_mbit_s=20.0,
    )


async def run_round(
    endpoint: str, n: int, r: int, seconds: float, rate_hz: float
) -> dict[str, Any]:
    data = frame_jpeg(r)
    clients = [OffloadClient(OffloadClientConfig(endpoint, f"drone{i}")) for i in range(n)]
    for c in clients:
        await c.start()
    try:
        for c in clients:
            assert await c.wait_connected(10)
        warm = await asyncio.gather(*(send(c, data, r, 60.0) for c in clients))
        assert all(w.ok for w in warm), [w.detail for w in warm]
        # Let every container settle at its share after the last join.
        await asyncio.gather(*(send(c, data, r) for c in clients for _ in range(3)))

        overhead, decode, inference, rest, edge = [], [], [], [], []
        failures = 0

        async def paced(c: OffloadClient, phase: float) -> None:
            nonlocal failures
            loop = asyncio.get_running_loop()
            t = loop.time() + phase
            t_end = loop.time() + seconds
            while t < t_end:
                await asyncio.sleep(max(0.0, t - loop.time()))
                res = await send(c, data, r)
                t += 1.0 / rate_hz
                if not res.ok or res.reply is None:
                    failures += 1
                    continue
                rtt = res.round_trip_ns
                inf = res.reply.inference_time_ns
                overhead.append(rtt - inf)
                decode.append(res.reply.decode_time_ns)
                inference.append(inf)
                rest.append(rtt - inf - res.reply.decode_time_ns)
                edge.append(res.reply.queue_time_ns)

        await asyncio.gather(*(paced(c, i / (n * rate_hz)) for i, c in enumerate(clients)))

        served = 0

        async def flat_out(c: OffloadClient, t_end: float) -> None:
            nonlocal served
            while time.monotonic() < t_end:
                if (await send(c, data, r)).ok:
                    served += 1

        t0 = time.monotonic()
        await asyncio.gather(*(flat_out(c, t0 + seconds) for c in clients))
        sat = served / (time.monotonic() - t0)
    finally:
        for c in clients:
            await c.close()

    def pct(xs: list[int], q: float) -> float:
        return float(np.percentile(xs, q)) / 1e6 if xs else float("nan")

    return {
        "drones": n,
        "resolution_px": r,
        "requests": len(overhead),
        "failures": failures,
        "overhead_ms_p50": pct(overhead, 50),
        "overhead_ms_p99": pct(overhead, 99),
        "decode_ms_p50": pct(decode, 50),
        "routing_ipc_reply_ms_p50": pct(rest, 50),
        "routing_ipc_reply_ms_p99": pct(rest, 99),
        "edge_residence_ms_p50": pct(edge, 50),
        "inference_ms_p50": pct(inference, 50),
        "saturation_req_s": sat,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--drones", type=int, nargs="+", default=[1, 2, 4, 8, 15])
    p.add_argument("--seconds", type=float, default=5.0)
    p.add_argument("--rate-hz", type=float, default=10.0, help="per drone, paced phase")
    p.add_argument("--resolution", type=int, default=224, choices=[448, 224, 112])
    p.add_argument("--containers", default="threads", choices=["threads", "cgroup", "auto"])
    p.add_argument("--json", type=Path)
    ns = p.parse_args(argv)
    rows = []
    print(
        f"load average {os.getloadavg()[0]:.2f} (2-core machine shared with others); "
        f"{ns.resolution} px, {ns.rate_hz:g} Hz per drone, containers={ns.containers}"
    )
    print(
        f"{'drones':>6} {'ovh p50':>8} {'ovh p99':>8} {'decode':>7} {'route p50':>9} "
        f"{'route p99':>9} {'edge p50':>8} {'infer':>7} {'sat req/s':>9} {'fail':>5}"
    )
    with tempfile.TemporaryDirectory() as tmp:
        for n in ns.drones:
            proc, endpoint = start_server(Path(tmp), ns.containers, n)
            try:
                row = asyncio.run(run_round(endpoint, n, ns.resolution, ns.seconds, ns.rate_hz))
            finally:
                proc.terminate()
                proc.wait(timeout=30)
            row["load_avg"] = os.getloadavg()[0]
            rows.append(row)
            print(
                f"{n:>6} {row['overhead_ms_p50']:>6.2f}ms {row['overhead_ms_p99']:>6.2f}ms "
                f"{row['decode_ms_p50']:>5.2f}ms {row['routing_ipc_reply_ms_p50']:>7.2f}ms "
                f"{row['routing_ipc_reply_ms_p99']:>7.2f}ms {row['edge_residence_ms_p50']:>6.2f}ms "
                f"{row['inference_ms_p50']:>5.2f}ms "
                f"{row['saturation_req_s']:>9.0f} {row['failures']:>5}"
            )
    if ns.json:
        ns.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
