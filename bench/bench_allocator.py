"""Benchmark: run time of one allocation round for 1 to 1000 drones.

    .venv/bin/python bench/bench_allocator.py [--sizes 1 10 1000] [--repeat 200] [--json F]

For each drone count: the median time of ``allocate`` (R(b) + the allocator) for
Algorithm 1 and each baseline on random bandwidths (log-uniform 0.1-50 Mbit/s, lambda =
12 cores, h = 4, l = 0.8, the paper's setting), and of the whole edge round
``plan_round`` (allocation + 0.1-core quantisation + one EdgeAllocation per drone), all
measured side by side in one run. Medians over ``--repeat`` calls; the load average is
printed because the machine is shared.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.allocator import AllocatorKind, allocate
from groundstation.regression import load_regression
from groundstation.state_sync import AllocationPolicy, plan_round

LAMBDA = 12.0


def median_s(fn: Callable[[], object], repeat: int) -> float:
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter_ns()
        fn()
        times.append(time.perf_counter_ns() - t0)
    return statistics.median(times) / 1e9


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sizes", type=int, nargs="+", default=[1, 2, 4, 8, 15, 30, 100, 300, 1000])
    p.add_argument("--repeat", type=int, default=200)
    p.add_argument("--json", type=Path)
    ns = p.parse_args(argv)
    reg = load_regression()
    rng = np.random.default_rng(0)
    policy = AllocationPolicy(AllocatorKind.A3D, LAMBDA, reg, host_cores=LAMBDA)
    rows: list[dict[str, Any]] = []
    print(f"load average {os.getloadavg()[0]:.2f} (2-core machine shared with others)")
    print(f"{'drones':>7} " + " ".join(f"{k.value:>10}" for k in AllocatorKind) + "  plan_round")
    for n in ns.sizes:
        b = np.exp(rng.uniform(np.log(0.1), np.log(50.0), n))
        ids = [f"d{i}" for i in range(n)]
        row: dict[str, Any] = {"drones": n}
        for kind in AllocatorKind:
            row[f"{kind.value}_us"] = 1e6 * median_s(
                lambda kind=kind, b=b: allocate(kind, b, reg, LAMBDA), ns.repeat
            )
        row["plan_round_us"] = 1e6 * median_s(
            lambda ids=ids, b=b: plan_round(ids, list(b), policy, 1, 0), max(10, ns.repeat // 4)
        )
        rows.append(row)
        print(
            f"{n:>7} "
            + " ".join(f"{row[f'{k.value}_us']:>8.1f}us" for k in AllocatorKind)
            + f"  {row['plan_round_us']:>8.1f}us"
        )
    if ns.json:
        ns.json.write_text(json.dumps({"load_avg": os.getloadavg()[0], "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
