"""Benchmark: CPU use of the mock autopilot, idle and while flown in offboard.

    .venv/bin/python bench/bench_autopilot.py [--seconds 10] [--json out.json]

One ``a3d hil autopilot`` process (100 Hz loop, 250 Hz airframe, ~300 MAVLink messages a
second on the onboard link, 50 Hz pose topic) is measured with psutil, CPU time over wall
time, in three phases of ``--seconds`` each:

* ``idle``: nobody connected (the mock still simulates, streams and publishes);
* ``offboard``: a FlightController holds it in OFFBOARD with a 30 Hz setpoint stream
  (plus MAVSDK's own 20 Hz re-sends) and 10 Hz decisions;
* ``offboard+gcs``: the same with the ground-station link streaming too.

Also reported: how many of the mock's ticks were late (more than one period), from its
summary line. A percentage is of one core.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
import sys
import time
from pathlib import Path
from typing import Any

import psutil

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from hil.autopilot.gcs import PymavlinkGcs  # noqa: E402
from hil.autopilot.process import MockAutopilotProcess  # noqa: E402
from onboard.io.flight import CommandLawConfig, Decision, FlightConfig, FlightController  # noqa: E402

FAST = ("--param", "MPC_TKO_SPEED=3", "--param", "COM_DISARM_PRFLT=-1")


def cpu_percent(proc: psutil.Process, seconds: float) -> float:
    t0, c0 = time.monotonic(), proc.cpu_times()
    time.sleep(seconds)
    t1, c1 = time.monotonic(), proc.cpu_times()
    return 100.0 * ((c1.user - c0.user) + (c1.system - c0.system)) / (t1 - t0)


async def fly_and_measure(mock: MockAutopilotProcess, seconds: float, with_gcs: bool) -> float:
    assert mock.proc is not None
    proc = psutil.Process(mock.proc.pid)
    fc = FlightController(
        FlightConfig(law=CommandLawConfig(decision_timeout_s=1.0), stall_action_after_s=60)
    )
    gcs = None
    try:
        await fc.connect(mock.url)
        await fc.bring_up(2.5)
        await fc.start_offboard()
        if with_gcs:
            gcs = PymavlinkGcs(mock.gcs_url)
            await asyncio.to_thread(gcs.wait_heartbeat, 10.0)
        loop = asyncio.get_running_loop()
        measuring = asyncio.ensure_future(asyncio.to_thread(cpu_percent, proc, seconds))
        t = loop.time()
        while not measuring.done():
            now = time.monotonic_ns()
            fc.submit(Decision(0.0, 0.3, now - 5_000_000, now))
            if gcs is not None:
                while gcs.conn.recv_msg() is not None:  # keep the GCS socket drained
                    pass
            t += 0.1
            await asyncio.sleep(max(0.0, t - loop.time()))
        result = measuring.result()
        await fc.land()
        return result
    finally:
        await fc.shutdown()
        if gcs is not None:
            gcs.close()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--json", type=Path)
    ns = ap.parse_args()
    res: dict[str, Any] = {"load_avg": os.getloadavg()}
    with MockAutopilotProcess(*FAST) as mock:
        assert mock.proc is not None
        time.sleep(2.0)  # past the start-up (imports, first streams)
        res["idle_cpu_percent"] = cpu_percent(psutil.Process(mock.proc.pid), ns.seconds)
        res["offboard_cpu_percent"] = asyncio.run(fly_and_measure(mock, ns.seconds, False))
    with MockAutopilotProcess(*FAST, gcs=True) as mock:
        res["offboard_gcs_cpu_percent"] = asyncio.run(fly_and_measure(mock, ns.seconds, True))
    summary = "".join(mock.output[-3:])
    m = re.search(r"(\d+) ticks \((\d+) late, max lag ([\d.]+) ms\)", summary)
    if m:
        res["ticks"], res["late_ticks"], res["max_lag_ms"] = int(m[1]), int(m[2]), float(m[3])
    print(
        f"mock autopilot CPU (one core = 100 %): idle {res['idle_cpu_percent']:.1f} %, "
        f"offboard {res['offboard_cpu_percent']:.1f} %, "
        f"offboard + GCS link {res['offboard_gcs_cpu_percent']:.1f} %"
    )
    if m:
        load = ", ".join(f"{x:.2f}" for x in res["load_avg"])
        print(f"last run: {m[1]} ticks, {m[2]} late, max lag {m[3]} ms; load average {load}")
    if ns.json:
        ns.json.write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
