"""Closed-loop flights of a navigation weight set: many seeds per cell, 95 % intervals.

    .venv/bin/python scripts/closed_loop_model.py --out results.jsonl \\
        [--weights DIR] [--seeds 10] [--cells campus@0.1,coastline@0.1,campus@0.588]
        [--other-looks 10@0.1] [--summary]

Every flight is ``run_virtual_flight`` (virtual time, the onboard logic, the model, the
command law and the multirotor) with the forced end-to-end latency of its cell (448 px
on board at exactly that latency), v_max 3 m/s, the route's own look and the default
appearance. A cell is ``ROUTE@LATENCY_S``; ``--other-looks N@L`` adds N held-out
generated routes with random looks (:func:`hil.world.generator.other_look_routes`), one
flight per route (seed ``--first-seed`` + its index). Each flight is appended to ``--out`` as one JSON line as
soon as it ends, and a flight already there is not flown again, so an interrupted run
goes on where it stopped. ``--summary`` prints, per cell: completed flights with the
Wilson 95 % interval of the share, mean distance with the Student-t 95 % interval.

A stop-gap until ``a3d study`` (the studies runner) measures these cells.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from hil.scenario.spec import FlightSpec
from hil.scenario.virtual_flight import run_virtual_flight
from hil.world.generator import other_look_routes
from hil.world.route import Route
from hil.world.route_io import route_to_json

# Student t quantile t(0.975, df) for df = 1..30 (beyond: the normal's 1.96 + 2.4/df).
T975 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201,
        2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074,
        2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042)  # fmt: skip
Z975 = 1.959964


def t975(df: int) -> float:
    return T975[df - 1] if df <= len(T975) else Z975 + 2.4 / df


def mean_interval(xs: list[float]) -> tuple[float, float, float]:
    """(mean, low, high): the Student-t 95 % interval of the mean."""
    n = len(xs)
    m = sum(xs) / n
    if n < 2:
        return m, math.nan, math.nan
    sd = math.sqrt(sum((x - m) ** 2 for x in xs) / (n - 1))
    h = t975(n - 1) * sd / math.sqrt(n)
    return m, m - h, m + h


def wilson(k: int, n: int) -> tuple[float, float]:
    """Wilson score 95 % interval of a share k / n."""
    p = k / n
    d = 1 + Z975**2 / n
    c = (p + Z975**2 / (2 * n)) / d
    h = Z975 * math.sqrt(p * (1 - p) / n + Z975**2 / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def cpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
    except OSError:
        return "unknown"
    for line in out.splitlines():
        if line.startswith("Model name"):
            return line.split(":", 1)[1].strip()
    return "unknown"


def plan(
    cells: list[str], other_looks: str | None, seeds: int, first_seed: int
) -> tuple[list[dict[str, Any]], dict[str, Route]]:
    """The flights to fly, and the generated routes they need (by name)."""
    flights = []
    generated: dict[str, Route] = {}
    for cell in cells:
        route, lat = cell.split("@")
        for s in range(first_seed, first_seed + seeds):
            flights.append({"cell": cell, "route": route, "latency_s": float(lat), "seed": s})
    if other_looks:
        n, lat = other_looks.split("@")
        generated = {r.name: r for r in other_look_routes(int(n))}
        for i, r in enumerate(generated.values()):  # one flight per route
            flights.append(
                {"cell": f"other-looks@{lat}", "route": r.name, "latency_s": float(lat),
                 "seed": first_seed + i}
            )  # fmt: skip
    return flights, generated


def fly(
    f: dict[str, Any], weights: str | None, generated: dict[str, Route], tmp: Path
) -> dict[str, Any]:
    route = f["route"]
    if route in generated:  # flown from a route file, as a user's route would be
        path = tmp / f"{route}.json"
        path.write_text(json.dumps(route_to_json(generated[route])), encoding="utf-8")
        route = str(path)
    log = tmp / "flight.mcap"
    t0, c0 = time.monotonic(), time.process_time()
    s = run_virtual_flight(
        FlightSpec(
            route=route,
            clock="virtual",
            weights=weights,
            forced_latency_s=f["latency_s"],
            seed=f["seed"],
            log=log,
        )
    )
    log.unlink(missing_ok=True)
    return {
        **f,
        "weights": weights or "shipped",
        "completed": s.completed,
        "distance_m": round(s.distance_m, 2),
        "end_reason": s.end_reason,
        "decisions": s.decisions,
        "latency_ms_p50": s.latency_ms_p50,
        "wall_s": round(time.monotonic() - t0, 1),
        "cpu_s": round(time.process_time() - c0, 1),
        "cpu": cpu_model(),
        "load_average": round(os.getloadavg()[0], 2),
    }


def summary(rows: list[dict[str, Any]]) -> str:
    cells: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        cells.setdefault((r["weights"], r["cell"]), []).append(r)
    lines = [
        "| weights | cell | flights | completed (95 % CI) | mean distance m (95 % CI) |",
        "|---|---|---|---|---|",
    ]
    for (w, cell), rs in sorted(cells.items()):
        k, n = sum(r["completed"] for r in rs), len(rs)
        lo, hi = wilson(k, n)
        m, a, b = mean_interval([r["distance_m"] for r in rs])
        lines.append(
            f"| {w} | {cell} | {n} | {k}/{n} ({lo:.2f}-{hi:.2f}) | {m:.0f} ({a:.0f}-{b:.0f}) |"
        )
    cpus = sorted({r["cpu"] for r in rows})
    lines.append(f"\nCPU: {', '.join(cpus)}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", type=Path, required=True, help="JSON lines, one per flight")
    ap.add_argument("--weights", help="weight-set folder (default: the shipped one)")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--cells", default="", help="ROUTE@LATENCY_S,... (comma-separated)")
    ap.add_argument("--other-looks", help="N@LATENCY_S: N held-out generated routes")
    ap.add_argument("--summary", action="store_true", help="print the table of --out")
    args = ap.parse_args(argv)
    done: list[dict[str, Any]] = []
    if args.out.is_file():
        done = [json.loads(x) for x in args.out.read_text(encoding="utf-8").splitlines() if x]
    if args.summary:
        print(summary(done))
        return 0
    weights = str(Path(args.weights).resolve()) if args.weights else None
    key = lambda f: (f["cell"], f["route"], f["seed"], f.get("weights"))  # noqa: E731
    have = {key(r) for r in done}
    cells = [c for c in args.cells.split(",") if c]
    flights, generated = plan(cells, args.other_looks, args.seeds, args.first_seed)
    todo = [f for f in flights if key({**f, "weights": weights or "shipped"}) not in have]
    with tempfile.TemporaryDirectory() as tmp:
        for i, f in enumerate(todo):
            row = fly(f, weights, generated, Path(tmp))
            with args.out.open("a", encoding="utf-8") as fh:
                fh.write(json.dumps(row) + "\n")
            print(
                f"[{i + 1}/{len(todo)}] {row['cell']} {row['route']} seed {row['seed']}: "
                f"{'completed' if row['completed'] else row['end_reason']} "
                f"({row['distance_m']:.0f} m, {row['cpu_s']:.0f} CPU s)",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
