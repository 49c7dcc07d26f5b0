"""Benchmark: what a serving worker paid when its drone's share dropped to 0.

    .venv/bin/python bench/bench_idle_worker.py [--engines onnx torchscript fastest]
        [--runs 3] [--threads 2]

A drone whose share is 0 (the allocator gave it nothing: R(b) = 0 on a poor link, or
Algorithm 1 dropped it) is sent no work until its share returns or its container is
released after ``--idle-timeout-s``. Its worker used to be reconfigured to the idle
share's one thread, which reloads the engine; a ``FastestEngine`` that picked different
engines per resolution times both engines again. This measures that reload in a fresh
process per run: the worker's RSS and USS (psutil) and CPU time before and after
``configure(threads=1)`` following a ``configure(threads=N)``, the median of ``--runs``.
Which engines a FastestEngine picks depends on its timing; the row "fastest (mixed)"
reloads it as it is reloaded after a per-resolution choice of both (its resolved kind
stays ``fastest``, so the reload times both engines again).
Since the fix (``ServingContainer.set_share``) a share of 0 keeps the thread count and
nothing is reloaded, which ``tests/groundstation/test_worker.py`` checks.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

_CHILD = r"""
import json, sys, time, psutil
from a3d.msgs.edge_pb2 import EdgeWorkerConfig
from groundstation.worker import WorkerCore
kind, threads, mixed = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "mixed"
p = psutil.Process()
core = WorkerCore(kind, None)
core.configure(EdgeWorkerConfig(threads=threads, enforced_cores=float(threads)))
if mixed:
    core.engine_kind = "fastest"  # as after a per-resolution choice of both engines
m0, c0 = p.memory_full_info(), p.cpu_times()
t0 = time.perf_counter()
core.configure(EdgeWorkerConfig(threads=1, enforced_cores=0.01))
wall = time.perf_counter() - t0
m1, c1 = p.memory_full_info(), p.cpu_times()
print(json.dumps({
    "resolved": core.engine_kind,
    "rss_mb": (m1.rss - m0.rss) / 1e6,
    "uss_mb": (m1.uss - m0.uss) / 1e6,
    "cpu_s": (c1.user + c1.system) - (c0.user + c0.system),
    "wall_s": wall,
}))
"""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--engines", nargs="+", default=["onnx", "torchscript", "fastest"])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2, help="threads before the share drop")
    args = ap.parse_args()
    print(f"reload {args.threads} -> 1 thread at a share of 0; median of {args.runs} runs")
    print(f"{'engine':<12} {'resolved':<16} {'RSS MB':>7} {'USS MB':>7} {'CPU s':>6} {'wall s':>7}")
    cases = [(k, "") for k in args.engines]
    if "fastest" in args.engines:
        cases.append(("fastest", "mixed"))
    for kind, mode in cases:
        rows = []
        for _ in range(args.runs):
            out = subprocess.run(
                [sys.executable, "-c", _CHILD, kind, str(args.threads), mode or "-"],
                check=True,
                capture_output=True,
                text=True,
            ).stdout
            rows.append(json.loads(out.strip().splitlines()[-1]))
        med = {
            k: statistics.median(r[k] for r in rows)
            for k in ("rss_mb", "uss_mb", "cpu_s", "wall_s")
        }
        resolved = "/".join(sorted({r["resolved"] for r in rows})) + (" (mixed)" if mode else "")
        print(
            f"{kind:<12} {resolved:<16} {med['rss_mb']:>7.1f} {med['uss_mb']:>7.1f} "
            f"{med['cpu_s']:>6.2f} {med['wall_s']:>7.2f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
