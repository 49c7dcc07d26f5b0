"""Benchmark: whole HIL flights - the onboard framework's overhead per decision, the
setpoint stream during a real flight, and the virtual-time flight's speed-up.

    .venv/bin/python bench/bench_flight.py [--route campus] [--time-limit 40] [--json out.json]

For each policy (``a3d``, ``local``, ``offload``) it flies the route once in real time
(every part its own process, MAVSDK, ZeroMQ, cgroups, the shaped link) and once in
virtual time, over the same stretch (the real flight's time limit), and reports:

* framework overhead per decision: the decision loop's own time, i.e. its wall time minus
  the camera wait and the model's and the link's time (what the onboard app measures and
  writes to the log's ``a3d.onboard`` metadata): p50 / p95 / max, target p95 < 1 ms;
* setpoint stream: inter-send gaps of ``/control/setpoint`` during offboard (p50 / p99 /
  max) and the rate;
* virtual time: simulated seconds per wall second.

Every number moves with the machine's load (2 shared cores run the edge, the autopilot,
the renderer and the app at once): run on a quiet machine and compare in one run.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from a3d.flight_log import FlightLogReader
from hil.scenario.runner import run_flight
from sim.flight.spec import FlightSpec


def setpoint_stats(log: FlightLogReader) -> dict[str, float]:
    t = np.array([r.time_ns for r in log.messages("/control/setpoint")], dtype=np.int64)
    if t.size < 3:
        return {}
    gaps = np.diff(t) / 1e6
    return {
        "setpoints": int(t.size),
        "rate_hz": float((t.size - 1) / ((t[-1] - t[0]) / 1e9)),
        "gap_ms_p50": float(np.percentile(gaps, 50)),
        "gap_ms_p99": float(np.percentile(gaps, 99)),
        "gap_ms_max": float(gaps.max()),
    }


def fly(route: str, policy: str, clock: str, limit: float, out: Path) -> dict[str, Any]:
    spec = FlightSpec(
        route=route,
        policy=policy,
        clock=clock,
        time_limit_s=limit,
        log=out / f"{policy}-{clock}.mcap",
    )
    t = time.monotonic()
    s = run_flight(spec)
    wall = time.monotonic() - t
    log = FlightLogReader(s.log_path)
    row: dict[str, Any] = {
        "policy": policy,
        "clock": clock,
        "completed": s.completed,
        "distance_m": round(s.distance_m, 1),
        "decisions": s.decisions,
        "qon": round(s.qon, 3),
        "latency_ms_p50": round(s.latency_ms_p50, 1),
        "offload_ratio": round(s.offload_ratio, 2),
        "wall_s": round(wall, 1),
    }
    onboard = log.metadata.get("a3d.onboard", {})
    for k in (
        "framework_overhead_ms_p50",
        "framework_overhead_ms_p95",
        "framework_overhead_ms_max",
    ):
        if k in onboard:
            row[k.removeprefix("framework_")] = float(onboard[k])
    row.update({k: round(v, 2) for k, v in setpoint_stats(log).items()})
    if clock == "virtual":
        row["speed_up"] = s.spec.get("speed_up")
        row["virtual_s"] = s.spec.get("virtual_time_s")
    return row


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--route", default="campus")
    p.add_argument(
        "--time-limit", type=float, default=40.0, help="seconds after take-off each flight may last"
    )
    p.add_argument("--policies", default="a3d,local,offload")
    p.add_argument("--json", type=Path, default=None)
    ns = p.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for policy in ns.policies.split(","):
            for clock in ("real", "virtual"):
                rows.append(fly(ns.route, policy, clock, ns.time_limit, Path(tmp)))
                print(json.dumps(rows[-1]), flush=True)
    if ns.json:
        ns.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
