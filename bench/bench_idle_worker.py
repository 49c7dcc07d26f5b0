"""Benchmark: what a serving worker paid when its drone's share dropped to 0.

    .venv/bin/python bench/bench_idle_worker.py [--engines onnx torchscript fastest]
        [--runs 3] [--threads 2]
    .venv/bin/python bench/bench_idle_worker.py --server [--engines torchscript]
        [--containers cgroup] [--idle-timeout-s 30]

A drone whose share is 0 (the allocator gave it nothing: R(b) = 0 on a poor link, or
Algorithm 1 dropped it) is sent no work until its share returns or its container is
released after ``--idle-timeout-s``. Its worker used to be reconfigured to the idle
share's one thread, which reloads the engine; a ``FastestEngine`` that picked different
engines per resolution times both engines again. This measures that reload in a fresh
process per run: the worker's RSS and USS (psutil) and CPU time before and after
``configure(threads=1)`` following a ``configure(threads=N)``, the median of ``--runs``.
Which engines a FastestEngine picks depends on its timing; the row "fastest (mixed)"
reloads it as it is reloaded after a per-resolution choice of both (its resolved kind
stays ``fastest``, so the reload times both engines again). "peak" is the highest RSS
sampled every 5 ms during the reload, RSS/USS the growth once it is done; under the idle
share's kernel quota (0.01 cores) the reload's CPU time stretches a hundredfold (last
column), longer than the 30 s idle timeout, so the worker sits near its peak until it is
released.
Since the fix (``ServingContainer.set_share``) a share of 0 keeps the thread count and
nothing is reloaded, which ``tests/groundstation/test_worker.py`` checks.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import subprocess
import sys
from pathlib import Path

_CHILD = r"""
import json, sys, threading, time, psutil
from a3d.msgs.edge_pb2 import EdgeWorkerConfig
from groundstation.worker import WorkerCore
kind, threads, mixed = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "mixed"
p = psutil.Process()
core = WorkerCore(kind, None)
core.configure(EdgeWorkerConfig(threads=threads, enforced_cores=float(threads)))
if mixed:
    core.engine_kind = "fastest"  # as after a per-resolution choice of both engines
m0, c0 = p.memory_full_info(), p.cpu_times()
peak = [m0.rss]
done = threading.Event()
def sample():
    while not done.wait(0.005):
        peak[0] = max(peak[0], p.memory_info().rss)
sampler = threading.Thread(target=sample)
sampler.start()
t0 = time.perf_counter()
core.configure(EdgeWorkerConfig(threads=1, enforced_cores=0.01))
wall = time.perf_counter() - t0
done.set()
sampler.join()
m1, c1 = p.memory_full_info(), p.cpu_times()
print(json.dumps({
    "resolved": core.engine_kind,
    "peak_mb": (peak[0] - m0.rss) / 1e6,
    "rss_mb": (m1.rss - m0.rss) / 1e6,
    "uss_mb": (m1.uss - m0.uss) / 1e6,
    "cpu_s": (c1.user + c1.system) - (c0.user + c0.system),
    "wall_s": wall,
}))
"""


async def _server_run(engine: str, containers: str, idle_s: float) -> None:
    """A real edge server in this process: drone d1 served at 20 Mbit/s; then, while its
    next request (reporting 0.05 Mbit/s: R(b) = 0) runs, drone d2 joins, whose join
    reallocates at once and gives d1 a share of 0. d1's worker is sampled until release."""
    import time

    import psutil

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from tests.groundstation.edge_harness import client, jpeg, offload, running_server

    async with (
        running_server(
            engine=engine, containers=containers, idle_timeout_s=idle_s, start_timeout_s=600.0
        ) as server,
        client(server, "d1") as c1,
        client(server, "d2") as c2,
    ):
        data = jpeg(448)
        for _ in range(10):
            await offload(c1, data, resolution_px=448, bandwidth_mbit_s=20.0)
        s = server.sessions["d1"]
        pid = s.container.pid
        assert pid is not None
        proc = psutil.Process(pid)
        before, cpu0 = proc.memory_info().rss, sum(proc.cpu_times()[:2])
        backend = server.controller.backend if server.controller else "?"
        print(
            f"{backend}, {engine}: d1 served at {s.allocation.enforced_cores:.1f} cores, "
            f"{s.container.share.threads} threads, worker RSS {before / 1e6:.1f} MB",
            flush=True,
        )
        last = asyncio.create_task(offload(c1, data, resolution_px=448, bandwidth_mbit_s=0.05))
        await asyncio.sleep(0.005)
        await offload(c2, data, resolution_px=448, bandwidth_mbit_s=20.0)  # joins
        result = await last
        t0, peak, grown, cpu = time.monotonic(), before, 0.0, 0.0
        first: dict[int, int] = {pid: before}  # worker pid -> its RSS when first seen
        while time.monotonic() - t0 < idle_s - 3 and "d1" in server.sessions:
            await asyncio.sleep(0.5)
            now_pid = s.container.pid
            if now_pid is None:
                continue
            try:
                p = psutil.Process(now_pid)
                rss = p.memory_info().rss
                if now_pid == pid:
                    cpu = sum(p.cpu_times()[:2]) - cpu0
            except psutil.NoSuchProcess:
                continue
            first.setdefault(now_pid, rss)
            peak = max(peak, rss) if now_pid == pid else peak
            if now_pid != pid:
                grown = max(grown, (rss - first[now_pid]) / 1e6)
        restarts = s.container.restarts
        print(
            f"  d1's request during the drop: {result.status.value}; then {idle_s - 3:.0f} s at "
            f"a share of {s.allocation.enforced_cores:.1f}: worker restarts {restarts}, peak "
            f"RSS {(peak - before) / 1e6:+.1f} MB, CPU {cpu:.2f} s, threads "
            f"{s.container.share.threads}"
            + (f"; a restarted worker grew {grown:+.1f} MB while loading" if restarts else ""),
            flush=True,
        )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--engines", nargs="+", default=["onnx", "torchscript", "fastest"])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2, help="threads before the share drop")
    ap.add_argument(
        "--server",
        action="store_true",
        help="instead: a real edge server, its worker's RSS at a share of 0 until release",
    )
    ap.add_argument("--containers", default="cgroup", help="with --server")
    ap.add_argument("--idle-timeout-s", type=float, default=30.0, help="with --server")
    args = ap.parse_args()
    if args.server:
        for engine in args.engines:
            asyncio.run(_server_run(engine, args.containers, args.idle_timeout_s))
        return 0
    print(f"reload {args.threads} -> 1 thread at a share of 0; median of {args.runs} runs")
    print(
        f"{'engine':<12} {'resolved':<16} {'peak MB':>7} {'RSS MB':>7} {'USS MB':>7} "
        f"{'CPU s':>6} {'wall s':>7} {'at 0.01 cores':>13}"
    )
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
            for k in ("peak_mb", "rss_mb", "uss_mb", "cpu_s", "wall_s")
        }
        resolved = "/".join(sorted({r["resolved"] for r in rows})) + (" (mixed)" if mode else "")
        print(
            f"{kind:<12} {resolved:<16} {med['peak_mb']:>7.1f} {med['rss_mb']:>7.1f} "
            f"{med['uss_mb']:>7.1f} {med['cpu_s']:>6.2f} {med['wall_s']:>7.2f} "
            f"{med['cpu_s'] / 0.01:>11.0f} s"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
