"""Benchmark: a virtual-time flight decided by the model against the geometric pilot.

    .venv/bin/python bench/bench_pilot.py [--route campus] [--latency-s 0.1] [--rounds 3]

Both fly the same route at the same forced latency, alternating in one run (so load
moves both alike); reports the median wall time per flight of each and their ratio. The
pilot's flights skip the renderer and the model (nothing reads their pixels), so what
remains is the app's loop and the multirotor model.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from sim.flight.spec import FlightSpec
from sim.flight.virtual_flight import run_virtual_flight
from studies.worker import worker_engine


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--route", default="campus")
    ap.add_argument("--latency-s", type=float, default=0.1)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    ns = ap.parse_args(argv)
    engine = worker_engine(None)  # loaded once, as a study's worker does
    walls: dict[str, list[float]] = {"model": [], "label": []}
    flown: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(ns.rounds):
            for pilot in walls:
                spec = FlightSpec(
                    route=ns.route,
                    clock="virtual",
                    forced_latency_s=ns.latency_s,
                    pilot=pilot,
                    log=Path(tmp) / f"{pilot}-{k}.mcap",
                )
                t0 = time.monotonic()
                s = run_virtual_flight(spec, engine)
                walls[pilot].append(time.monotonic() - t0)
                flown[pilot] = s.duration_s
    med = {p: statistics.median(w) for p, w in walls.items()}
    out = {
        "route": ns.route,
        "latency_s": ns.latency_s,
        "rounds": ns.rounds,
        "median_wall_s": {p: round(v, 2) for p, v in med.items()},
        "flight_duration_s": {p: round(v, 1) for p, v in flown.items()},
        "model_over_label": round(med["model"] / med["label"], 1),
        # the model's flight is slower (its collision output brakes): per simulated second
        "virtual_s_per_wall_s": {p: round(flown[p] / med[p], 1) for p in med},
    }
    print(json.dumps(out, indent=1))
    if ns.json is not None:
        ns.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
