"""Benchmark: the study executors side by side, flights per minute and per-flight overhead.

    .venv/bin/python bench/bench_study.py [--flights 6] [--time-limit 15] [--rounds 1]
                                          [--route campus] [--json out.json]

The same grid (the latency study at L = 0.3 s on the route, one flight per seed, each
cut at ``--time-limit`` s of flight) is flown by each executor into its own results
directory, through the study's own driver (``studies.run.fly_missing``: rows written,
progress counted):

* ``local x1``: one local worker process;
* ``local x2``: two local worker processes;
* ``ray x2``: Ray tasks on a local 2-CPU head node (``ray start --head``, started before
  and not timed: Ray runs on an existing cluster).

Per executor: flights per minute (flights / wall time from the first hand-over to the last
result, worker start-up included); the overhead per flight (a flight's round trip in the
driver minus its time inside the worker: IPC, JSON, scheduling), over the flights after
each worker's first; and the worker start-up (the round trip of a worker's first flight
minus that flight: spawning, imports, loading and timing the model). With ``--rounds R`` the
executors take turns R times and the medians are reported. The machine's load moves every
number: compare within one run, on a quiet machine.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sim.flight.spec import FlightSpec
from studies.executors import Executor, LocalExecutor, RayExecutor
from studies.grid import STUDIES, StudyOptions, expand
from studies.run import fly_missing
from studies.store import ResultStore
from studies.worker import cpu_model

LATENCY_S = 0.3


def run_executor(executor: Executor, trials: list[Any], out: Path) -> dict[str, float]:
    store = ResultStore(out)
    store.prepare()
    t0 = time.monotonic()
    flown = fly_missing(trials, store, executor, desc=executor.name, quiet=True)
    wall = time.monotonic() - t0
    rows = list(flown.rows.values())  # in the order the flights ended
    bad = [r for r in rows if r["status"] != "ok"]
    if bad:
        raise SystemExit(f"{executor.name}: {len(bad)} flights failed: {bad[0]['error']}")
    # A worker's first flight also pays its start-up (spawn, imports, the model); the
    # flights after it show what the executor costs per flight.
    seen: set[tuple[str, int]] = set()
    steady, startup = [], []
    for r in rows:
        who = (r["host"], r["pid"])
        in_worker = r["import_s"] + r["engine_load_s"] + r["flight_wall_s"]
        if who in seen:
            steady.append(r["round_trip_s"] - in_worker)
        else:
            seen.add(who)
            startup.append(r["round_trip_s"] - r["flight_wall_s"])
    return {
        "wall_s": wall,
        "flights_per_min": 60.0 * len(rows) / wall,
        "flight_wall_s_median": statistics.median(r["flight_wall_s"] for r in rows),
        "overhead_ms_median": 1e3 * statistics.median(steady) if steady else float("nan"),
        "overhead_ms_max": 1e3 * max(steady) if steady else float("nan"),
        "worker_start_s_median": statistics.median(startup),
        "workers_seen": len({(r["host"], r["pid"]) for r in rows}),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--route", default="campus")
    ap.add_argument("--flights", type=int, default=6, help="flights per executor (seeds)")
    ap.add_argument("--time-limit", type=float, default=15.0, help="seconds of flight each")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--no-ray", action="store_true", help="leave the Ray executor out")
    ap.add_argument("--json", type=Path, default=None)
    ns = ap.parse_args()

    base = FlightSpec(clock="virtual", time_limit_s=ns.time_limit)
    opts = StudyOptions(routes=(ns.route,), values=(LATENCY_S,), seeds=ns.flights, base=base)
    trials = expand(STUDIES["latency"], opts)
    results: dict[str, list[dict[str, float]]] = {}
    load_before = os.getloadavg()
    ray_start_s = float("nan")
    with contextlib.ExitStack() as stack:
        tmp = stack.enter_context(tempfile.TemporaryDirectory(prefix="a3d-bench-study-"))
        executors: list[tuple[str, Callable[[], Executor]]] = [
            ("local x1", lambda: LocalExecutor(1)),
            ("local x2", lambda: LocalExecutor(2)),
        ]
        if not ns.no_ray:
            from studies.local_ray import local_ray_head

            t = time.monotonic()
            address = stack.enter_context(local_ray_head(cpus=2))
            ray_start_s = time.monotonic() - t
            executors.append(("ray x2", lambda: RayExecutor(address)))
        for r in range(ns.rounds):
            for name, make in executors:
                out = Path(tmp) / f"{name.replace(' ', '_')}_{r}"
                res = run_executor(make(), trials, out)
                results.setdefault(name, []).append(res)
                rounded = {k: round(v, 3) for k, v in res.items()}
                print(f"round {r} {name}: {json.dumps(rounded)}", flush=True)
    summary = {
        name: {k: statistics.median(x[k] for x in rs) for k in rs[0]}
        for name, rs in results.items()
    }
    report = {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "load_average_before": load_before,
        "load_average_after": os.getloadavg(),
        "route": ns.route,
        "flights": ns.flights,
        "time_limit_s": ns.time_limit,
        "rounds": ns.rounds,
        "ray_head_start_s": ray_start_s,
        "executors": summary,
    }
    print(json.dumps(report, indent=1))
    print()
    print(
        "| executor | flights/min | vs local x1 | flight wall (median, s) | "
        "overhead per flight (median / max, ms) | worker start-up (median, s) |"
    )
    print("|---|---|---|---|---|---|")
    ref = summary["local x1"]["flights_per_min"]
    for name, s in summary.items():
        print(
            f"| {name} | {s['flights_per_min']:.2f} | {s['flights_per_min'] / ref:.2f}x | "
            f"{s['flight_wall_s_median']:.1f} | {s['overhead_ms_median']:.0f} / "
            f"{s['overhead_ms_max']:.0f} | {s['worker_start_s_median']:.1f} |"
        )
    if ns.json:
        ns.json.write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
