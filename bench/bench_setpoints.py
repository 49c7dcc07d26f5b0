"""Benchmark: the setpoint stream while the app works, and decision -> autopilot latency.

    .venv/bin/python bench/bench_setpoints.py [--seconds 10] [--rate-hz 30] [--json out.json]

A mock autopilot (``a3d hil autopilot --setpoint-trace``) is flown by the real
:class:`FlightController` through MAVSDK over UDP. Decisions arrive at 10 Hz (the paper's
pipeline does 3-17 a second), each with a different collision probability so that the
setpoint applying it can be recognised on the autopilot's side. Two phases, same length:

* ``idle``: the event loop does nothing but the keeper and the decision stream;
* ``loaded``: as the onboard app would be busy: an inference thread (numpy matmuls that
  release the GIL, plus pure-Python pre/post-processing that holds it, ~60 % of a core),
  and, in the event loop itself, offload-like work per decision (JPEG encode of a
  448x448 frame, a ZeroMQ request/reply to a local echo server, protobuf serialisation)
  and a 20 ms pure-Python burst every 10th decision.

Reported per phase: the keeper's send rate and inter-send gaps (p50/p99/max) from the
``on_setpoint`` hook; the gaps the autopilot saw (MAVSDK re-sends too, so these are
shorter); and the latency from ``submit()`` to the mock receiving the setpoint that
applies the decision (p50/p99/max), matched by value. Both processes share the same
CLOCK_MONOTONIC. On a shared 2-core machine every number here moves with the load.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import struct
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import zmq
import zmq.asyncio

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from a3d import msgs  # noqa: E402
from hil.autopilot.process import MockAutopilotProcess  # noqa: E402
from hil.autopilot.server import read_setpoint_trace  # noqa: E402
from onboard.io.flight import CommandLawConfig, Decision, FlightConfig, FlightController  # noqa: E402

FAST = (
    "--param",
    "MPC_TKO_SPEED=3",
    "--param",
    "MPC_LAND_SPEED=1.5",
    "--param",
    "COM_DISARM_PRFLT=-1",
)


def pct(xs: list[float]) -> dict[str, float]:
    a = np.asarray(xs, dtype=float)
    if a.size == 0:
        return {"n": 0}
    return {
        "n": int(a.size),
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
    }


def f32(x: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", x))[0])


class InferenceThread:
    """Stands for the model on its own thread: GIL-free matmuls and GIL-held Python."""

    def __init__(self) -> None:
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self.iterations = 0

    def _run(self) -> None:
        rng = np.random.default_rng(0)
        a = rng.standard_normal((256, 256)).astype(np.float32)
        while not self._stop.is_set():
            for _ in range(8):
                a = np.tanh(a @ a.T * 1e-3)  # releases the GIL
            acc = 0.0
            for i in range(20_000):  # preprocessing in Python: holds the GIL ~2 ms
                acc += (i % 7) * 0.5
            self.iterations += 1
            self._stop.wait(0.004)

    def start(self) -> None:
        self._t.start()

    def stop(self) -> None:
        self._stop.set()
        self._t.join()


def echo_server(ctx: zmq.Context, endpoint: str, stop: threading.Event) -> threading.Thread:
    def run() -> None:
        s = ctx.socket(zmq.REP)
        s.bind(endpoint)
        while not stop.is_set():
            if s.poll(50):
                s.send(s.recv())
        s.close(0)

    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


async def run_phase(
    fc: FlightController, seconds: float, loaded: bool, rng: np.random.Generator, edge: str
) -> dict[str, Any]:
    loop = asyncio.get_running_loop()
    submits: list[tuple[int, int]] = []  # (submit ns, capture ns)
    inference = InferenceThread() if loaded else None
    zctx = zmq.asyncio.Context()
    req = zctx.socket(zmq.REQ)
    req.setsockopt(zmq.LINGER, 0)
    req.connect(edge)
    frame = rng.integers(0, 255, (448, 448, 3), dtype=np.uint8)
    if inference:
        inference.start()
    await asyncio.sleep(0.5)  # the set-up above is not part of what is measured
    start_ns = time.monotonic_ns()
    n_before = len(fc_setpoints(fc))
    t, end, k = loop.time(), loop.time() + seconds, 0
    try:
        while t < end:
            if loaded:
                _, jpeg = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, 80])
                await req.send(bytes(jpeg))
                await req.recv()
                msgs.NavDecision(steering_rad=0.1, collision_prob=0.2).SerializeToString()
                if k % 10 == 9:
                    x = 0
                    t_burst = time.perf_counter() + 0.020
                    while time.perf_counter() < t_burst:  # the app hogs its loop for 20 ms
                        x += 1
            now = time.monotonic_ns()
            p = float(rng.uniform(0.0, 0.6))
            d = Decision(
                float(rng.uniform(-0.3, 0.3)), p, capture_time_ns=now - 5_000_000, ready_time_ns=now
            )
            fc.submit(d)
            submits.append((now, d.capture_time_ns))
            k += 1
            t += 0.1
            await asyncio.sleep(max(0.0, t - loop.time()))
    finally:
        if inference:
            inference.stop()
        req.close(0)
        zctx.term()
    sent = fc_setpoints(fc)[n_before:]
    ts = [s.timestamp_ns for s in sent]
    gaps_ms = list(np.diff(ts) / 1e6)
    rate = (len(ts) - 1) / ((ts[-1] - ts[0]) / 1e9) if len(ts) > 1 else 0.0
    return {
        "start_ns": start_ns,
        "end_ns": time.monotonic_ns(),
        "submits": submits,
        "sent": sent,
        "rate_hz": rate,
        "gap_ms": pct(gaps_ms),
        "inference_iterations": inference.iterations if inference else 0,
    }


_SETPOINTS: dict[int, list[msgs.VelocitySetpoint]] = {}


def fc_setpoints(fc: FlightController) -> list[msgs.VelocitySetpoint]:
    return _SETPOINTS.setdefault(id(fc), [])


def latencies(phase: dict[str, Any], received: list[msgs.VelocitySetpoint]) -> list[float]:
    """Submit -> mock receipt of the first setpoint applying each decision [ms]."""
    first_for: dict[int, msgs.VelocitySetpoint] = {}
    for s in phase["sent"]:
        if s.decision_capture_time_ns and s.decision_capture_time_ns not in first_for:
            first_for[s.decision_capture_time_ns] = s
    out = []
    j = 0
    for submit_ns, capture_ns in phase["submits"]:
        s = first_for.get(capture_ns)
        if s is None:
            continue
        # Forward speed crosses as a float32; the yaw rate goes through degrees and back.
        fwd, yaw = f32(s.forward_m_s), s.yaw_rate_rad_s
        while j < len(received) and received[j].timestamp_ns < submit_ns:
            j += 1
        for r in received[j : j + 50]:
            if f32(r.forward_m_s) == fwd and abs(r.yaw_rate_rad_s - yaw) < 1e-5:
                out.append((r.timestamp_ns - submit_ns) / 1e6)
                break
    return out


async def main_async(ns: argparse.Namespace) -> dict[str, Any]:
    tmp = Path(tempfile.mkdtemp(prefix="bench-setpoints-"))
    trace = tmp / "trace.bin"
    mock = MockAutopilotProcess(*FAST, "--setpoint-trace", str(trace)).start()
    ctx = zmq.Context()
    stop = threading.Event()
    edge = f"ipc://{tmp}/edge.sock"
    server = echo_server(ctx, edge, stop)
    rng = np.random.default_rng(ns.seed)
    fc = FlightController(
        FlightConfig(
            law=CommandLawConfig(decision_timeout_s=1.0),
            setpoint_rate_hz=ns.rate_hz,
            stall_action_after_s=30.0,
        )
    )
    fc.on_setpoint.append(fc_setpoints(fc).append)
    try:
        await fc.connect(mock.url)
        await fc.bring_up(2.5)
        await fc.start_offboard()
        phases = {}
        for name, loaded in (("idle", False), ("loaded", True)):
            phases[name] = await run_phase(fc, ns.seconds, loaded, rng, edge)
        await fc.land()
        await fc.shutdown()
    finally:
        stop.set()
        server.join()
        ctx.term()
        mock.stop()
    received = read_setpoint_trace(trace)
    out: dict[str, Any] = {"rate_hz_configured": ns.rate_hz, "load_avg": os.getloadavg()}
    for name, ph in phases.items():
        rx = [r for r in received if ph["start_ns"] <= r.timestamp_ns <= ph["end_ns"]]
        rx_gaps = list(np.diff([r.timestamp_ns for r in rx]) / 1e6)
        out[name] = {
            "keeper_rate_hz": ph["rate_hz"],
            "keeper_gap_ms": ph["gap_ms"],
            "autopilot_rx_rate_hz": len(rx) / ((ph["end_ns"] - ph["start_ns"]) / 1e9),
            "autopilot_rx_gap_ms": pct(rx_gaps),
            "decision_to_autopilot_ms": pct(latencies(ph, received)),
            "inference_iterations": ph["inference_iterations"],
        }
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="length of each phase")
    ap.add_argument("--rate-hz", type=float, default=30.0, help="keeper rate")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, help="also write the results here")
    ns = ap.parse_args()
    res = asyncio.run(main_async(ns))
    load = ", ".join(f"{x:.2f}" for x in res["load_avg"])
    print(f"setpoint keeper at {ns.rate_hz:g} Hz, {ns.seconds:g} s per phase; load average {load}")
    for name in ("idle", "loaded"):
        r = res[name]
        g, a, lat = r["keeper_gap_ms"], r["autopilot_rx_gap_ms"], r["decision_to_autopilot_ms"]
        print(
            f"{name:7s} keeper {r['keeper_rate_hz']:.1f} Hz, gap p50/p99/max "
            f"{g['p50']:.1f}/{g['p99']:.1f}/{g['max']:.1f} ms | autopilot receives "
            f"{r['autopilot_rx_rate_hz']:.1f} Hz, gap p50/p99/max "
            f"{a['p50']:.1f}/{a['p99']:.1f}/{a['max']:.1f} ms"
        )
        print(
            f"{'':7s} decision -> autopilot p50/p99/max "
            f"{lat['p50']:.2f}/{lat['p99']:.2f}/{lat['max']:.2f} ms ({lat['n']} decisions)"
        )
    if ns.json:
        ns.json.write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
