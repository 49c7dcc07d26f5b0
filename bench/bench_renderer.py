"""Benchmark: camera renderer frames per second on ONE core.

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_renderer.py [--route coastline]
        [--frames 600] [--resolution 448] [--json out.json]

Three workloads, run in turn in rounds so machine noise hits them alike:

* ``flight``: frames along the route as a drone flies it (5 m/s, 30 Hz, small lateral
  wander), the default daylight appearance with blur and noise, after each frame one
  tile of map prefetch (what the HIL camera does in its idle time) - reported as
  render-only and render + prefetch;
* ``flight-plain``: the same poses, no haze/blur/noise (the geometry alone);
* ``random``: random poses along the route with random appearance (dataset
  generation), after a warm-up that fills the tile cache.

Medians (and p90/p99/max) are per frame. OpenCV and BLAS are held to one thread. The
target is >= 200 frames/s at 448 x 448 for ``flight``. The load average before and after
is printed: on a shared machine the numbers are only as quiet as the machine.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np

from sim.world.appearance import Appearance
from sim.world.camera import CameraConfig, DronePose
from sim.world.renderer import Renderer
from sim.world.route_io import load_route


def flight_poses(
    route_name: str, n: int, speed_m_s: float = 5.0, rate_hz: float = 30.0
) -> list[DronePose]:
    route = load_route(route_name)
    poses = []
    for i in range(n):
        s = (i * speed_m_s / rate_hz) % max(route.length_m - 1.0, 1.0)
        p = route.pose_at(s)
        lat = 0.6 * math.sin(s / 17.0)
        rn, re = p.right
        yaw = p.heading_rad + 0.08 * math.sin(s / 11.0)
        poses.append(DronePose(p.north_m + lat * rn, p.east_m + lat * re, -2.5, yaw, 0.02, 0.01))
    return poses


def _stats(ms: list[float]) -> dict[str, float]:
    q = np.percentile(ms, [50, 90, 99])
    return {
        "median_ms": float(q[0]),
        "p90_ms": float(q[1]),
        "p99_ms": float(q[2]),
        "max_ms": float(max(ms)),
        "fps": 1000.0 / float(q[0]),
    }


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--route", default="coastline")
    ap.add_argument("--frames", type=int, default=600, help="frames per workload")
    ap.add_argument("--resolution", type=int, default=448)
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--json", help="also write the results here")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    load0 = os.getloadavg()
    cam = CameraConfig(width_px=args.resolution, height_px=args.resolution)
    route = load_route(args.route)
    poses = flight_poses(args.route, args.frames)

    t0 = time.perf_counter()
    flight = Renderer(route, cam)
    flight.render(poses[0])
    first_ms = 1e3 * (time.perf_counter() - t0)
    plain = Renderer(route, cam)
    plain.render(poses[0], Appearance.plain())
    rand = Renderer(route, cam, cache_tiles_per_level=4096)
    rng = np.random.default_rng(1)
    rand_poses = []
    rand_looks = []
    for _ in range(args.frames):
        s = float(rng.uniform(0.0, route.length_m))
        p = route.pose_at(s)
        lat = float(rng.uniform(-1.5, 1.5))
        rn, re = p.right
        rand_poses.append(
            DronePose.level(
                p.north_m + lat * rn,
                p.east_m + lat * re,
                p.heading_rad + float(rng.uniform(-0.4, 0.4)),
            )
        )
        rand_looks.append(Appearance.sample(rng))
    t0 = time.perf_counter()
    for q in rand_poses:  # warm-up: fill the tile cache for random access
        rand.render(q)
    warm_s = time.perf_counter() - t0

    look = Appearance(blur_px=0.8, noise=3.0)
    times: dict[str, list[float]] = {
        "flight": [],
        "flight+prefetch": [],
        "flight-plain": [],
        "random": [],
    }
    per_round = max(1, args.frames // args.rounds)
    out = np.empty((args.resolution, args.resolution), np.uint8)
    for r in range(args.rounds):
        sl = slice(r * per_round, (r + 1) * per_round)
        for i, q in enumerate(poses[sl]):
            t = time.perf_counter()
            flight.render(q, look, i, out=out)
            t1 = time.perf_counter()
            flight.prefetch(q, 1)
            t2 = time.perf_counter()
            times["flight"].append(1e3 * (t1 - t))
            times["flight+prefetch"].append(1e3 * (t2 - t))
        for q in poses[sl]:
            t = time.perf_counter()
            plain.render(q, Appearance.plain(), out=out)
            times["flight-plain"].append(1e3 * (time.perf_counter() - t))
        for i, (q, lk) in enumerate(zip(rand_poses[sl], rand_looks[sl], strict=True)):
            t = time.perf_counter()
            rand.render(q, lk, i, out=out)
            times["random"].append(1e3 * (time.perf_counter() - t))
    load1 = os.getloadavg()

    results: dict[str, Any] = {
        "route": args.route,
        "resolution_px": args.resolution,
        "frames": args.frames,
        "opencv": cv2.__version__,
        "opencv_threads": cv2.getNumThreads(),
        "first_frame_ms": first_ms,
        "random_warmup_s": warm_s,
        "loadavg_before": load0,
        "loadavg_after": load1,
        "workloads": {k: _stats(v) for k, v in times.items()},
    }
    print(
        f"renderer benchmark: {args.route}, {args.resolution}x{args.resolution}, "
        f"1 thread (OpenCV {cv2.__version__}), {args.frames} frames a workload"
    )
    print(f"load average before {load0[0]:.2f}, after {load1[0]:.2f} (2-core machine; >1 = shared)")
    print(f"first frame (map set-up) {first_ms:.0f} ms; random-access cache warm-up {warm_s:.1f} s")
    head = ("workload", "median ms", "fps", "p90 ms", "p99 ms", "max ms")
    print(f"{head[0]:18s} {head[1]:>10s}" + "".join(f" {h:>8s}" for h in head[2:]))
    for k, st in results["workloads"].items():
        print(
            f"{k:18s} {st['median_ms']:10.2f} {st['fps']:8.0f} {st['p90_ms']:8.2f} "
            f"{st['p99_ms']:8.2f} {st['max_ms']:8.1f}"
        )
    target = results["workloads"]["flight"]["fps"]
    print(
        f"target >= 200 frames/s (flight, {args.resolution} px): "
        f"{'met' if target >= 200 else 'NOT met'} ({target:.0f} frames/s)"
    )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(results, fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
