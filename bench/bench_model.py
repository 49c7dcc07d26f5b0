"""Benchmark: batch-1 latency of the navigation model against the arithmetic floor.

    .venv/bin/python bench/bench_model.py [--rounds 60] [--burst 10] [--json out.json]

For 112/224/448 px on 1 and 2 threads it times ONNX Runtime (as shipped: worker
threads sleep between operators; plus ``onnx+spin`` at 2 threads, workers spinning),
TorchScript and eager PyTorch (reference, default NCHW layout) side by side: every
round runs a short burst of each configuration in turn, so machine noise hits them
alike; medians over all calls are reported. The floor is the model's multiply-adds
divided by the best fp32 matmul rate measured in the same run (large sgemm through
torch/MKL at that thread count); the ratio is latency / floor. The load average before
and after is printed: on a shared machine the numbers are only as quiet as the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch

from a3d.nav.artifacts import load_model, load_weight_set
from a3d.nav.engines import NavEngine, OnnxEngine, TorchScriptEngine
from a3d.nav.model import count_macs
from a3d.nav.preprocess import RESOLUTIONS_PX


@dataclass
class Row:
    engine: str
    threads: int
    resolution: int
    median_ms: float
    p10_ms: float
    p90_ms: float
    floor_ms: float
    ratio: float


def sgemm_gmac_s(threads: int, sizes: tuple[int, ...] = (1024, 2048, 3072), reps: int = 6) -> float:
    """Best multiply-accumulate rate of large fp32 matmuls (torch -> MKL) at ``threads``."""
    torch.set_num_threads(threads)
    best_rate = 0.0
    for n in sizes:
        a, b = torch.randn(n, n), torch.randn(n, n)
        torch.mm(a, b)
        for _ in range(reps):
            t0 = time.perf_counter()
            torch.mm(a, b)
            best_rate = max(best_rate, n**3 / (time.perf_counter() - t0) / 1e9)
    return best_rate


class Eager:
    """Eager PyTorch in its default NCHW layout: the reference the engines improve on."""

    kind = "eager"

    def __init__(self, threads: int) -> None:
        self.model = load_model()
        self.threads = threads

    def run(self, x: torch.Tensor) -> None:
        with torch.inference_mode():
            self.model(x)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--rounds", type=int, default=60, help="rounds of bursts (default 60)")
    ap.add_argument("--burst", type=int, default=10, help="calls per configuration per round")
    ap.add_argument("--eager-rounds", type=int, default=8, help="rounds for eager PyTorch")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--json", help="also write the rows as JSON to this file")
    args = ap.parse_args(argv)

    load_before = os.getloadavg()
    weights = load_weight_set()
    rates = {t: sgemm_gmac_s(t) for t in args.threads}
    frames = {
        r: np.random.default_rng(r).integers(0, 256, (r, r), np.uint8) for r in RESOLUTIONS_PX
    }
    engines: list[tuple[str, int, Any]] = []
    for t in args.threads:
        engines.append(("onnx", t, OnnxEngine(weights, t)))
        if t > 1:  # worker threads that spin between ops instead of sleeping
            engines.append(("onnx+spin", t, OnnxEngine(weights, t, spinning=True)))
    for t in args.threads:
        torch.set_num_threads(t)
        engines.append(("torchscript", t, TorchScriptEngine(weights, t)))
    times: dict[tuple[str, int, int], list[float]] = {}

    def timed(key: tuple[str, int, int], fn: Any, arg: Any, n: int) -> None:
        out = times.setdefault(key, [])
        for _ in range(n):
            t0 = time.perf_counter()
            fn(arg)
            out.append(time.perf_counter() - t0)

    # Warm-up: first calls of a shape allocate and pick kernels.
    for _, t, e in engines:
        torch.set_num_threads(t)
        for r in RESOLUTIONS_PX:
            for _ in range(5):
                e.infer_resized(frames[r])
    for i in range(args.rounds):
        if i % 10 == 9:
            # The best rate seen during the run: a busy neighbour can only lower it.
            for t in args.threads:
                rates[t] = max(rates[t], sgemm_gmac_s(t, sizes=(2048,), reps=2))
        for kind, t, e in engines:
            torch.set_num_threads(t)  # TorchScript's threads are process-wide
            eng: NavEngine = e
            for r in RESOLUTIONS_PX:
                timed((kind, t, r), eng.infer_resized, frames[r], args.burst)
    for t in args.threads:
        torch.set_num_threads(t)
        eager = Eager(t)
        for r in RESOLUTIONS_PX:
            x = torch.rand(1, 1, r, r)
            eager.run(x)
            for _ in range(args.eager_rounds):
                timed(("eager", t, r), eager.run, x, 3)
    load_after = os.getloadavg()

    rows: list[Row] = []
    for (kind, t, r), ts in times.items():
        ms = sorted(1e3 * v for v in ts)
        floor = 1e3 * count_macs(r) / (rates[t] * 1e9)
        med = statistics.median(ms)
        rows.append(
            Row(kind, t, r, med, ms[len(ms) // 10], ms[(9 * len(ms)) // 10], floor, med / floor)
        )
    rows.sort(key=lambda row: (row.resolution, row.threads, row.engine))

    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cpus")
    print(f"load average before {load_before[0]:.2f}, after {load_after[0]:.2f} (1 min)")
    if max(load_before[0], load_after[0]) > 1.5:
        print("WARNING: the machine was busy; 2-thread numbers and ratios are not reliable")
    for t, rate in rates.items():
        print(f"best fp32 matmul rate, {t} thread(s): {rate:.1f} GMAC/s")
    print()
    print("| res | threads | engine | median ms | p10-p90 ms | floor ms | ratio |")
    print("|---|---|---|---|---|---|---|")
    for row in rows:
        print(
            f"| {row.resolution} | {row.threads} | {row.engine} | {row.median_ms:.3f} | "
            f"{row.p10_ms:.3f}-{row.p90_ms:.3f} | {row.floor_ms:.3f} | {row.ratio:.2f} |"
        )
    print()
    for r in RESOLUTIONS_PX:
        for t in args.threads:
            best = min(
                (w for w in rows if w.resolution == r and w.threads == t and w.engine != "eager"),
                key=lambda w: w.median_ms,
            )
            print(
                f"fastest at {r} px, {t} thread(s): {best.engine} {best.median_ms:.3f} ms "
                f"= {best.ratio:.2f}x the floor"
            )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(
                {
                    "rates_gmac_s": rates,
                    "load_before": load_before,
                    "load_after": load_after,
                    "rows": [asdict(x) for x in rows],
                },
                f,
                indent=2,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
