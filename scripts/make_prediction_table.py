"""Generate the offline prediction table of the numerical scheduler environment.

    nice -n 10 .venv/bin/python scripts/make_prediction_table.py [--out PATH] [--fps 15]
        [--train-flights 10] [--flight-s 140] [--quick]
    .venv/bin/python scripts/make_prediction_table.py --summary TABLE   # what it says

Records flights with the simulated world (``train.scheduler.recorded_flight.fly_route``: the route's
centreline at a speed and frame rate, with a smooth lateral wander and a seeded look)
and runs the shipped navigation model on every frame for all 12 scheduler actions
(``train.scheduler.prediction_table_gen``). Flights:

* train: generated training-distribution routes (``sim.world.generator``, training
  seeds) at 1.5, 3, 4.5 and 6 m/s in turn, ``--flight-s`` each;
* eval (held out): ``campus`` at 2.5 m/s (its whole 300 m), ``coastline`` at 3 m/s (its
  whole 1200 m) and one generated evaluation-seed route at 3 m/s.

Writes the table (default: the shipped ``train/scheduler/data/prediction_table.npz``) and
the median JPEG sizes per resolution and quality that the ``dynamic`` policy assumes
(``a3d/scheduler/data/jpeg_sizes.json``). Regenerate whenever the shipped model changes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from a3d.nav import load_engine
from a3d.nav.artifacts import load_weight_set
from a3d.scheduler.jpeg_sizes import jpeg_sizes_to_json
from sim.world import load_route
from sim.world.appearance import Appearance
from sim.world.generator import EVAL_SEEDS, TRAIN_SEEDS, generate_route
from sim.world.route import Route
from train.scheduler.defaults import shipped_table_path
from train.scheduler.prediction_table import PredictionTable
from train.scheduler.prediction_table_gen import RecordedFlight, build_table
from train.scheduler.recorded_flight import fly_route
from train.scheduler.table_summary import summary_markdown

ROOT = Path(__file__).resolve().parents[1]
TRAIN_SPEEDS_M_S = (1.5, 3.0, 4.5, 6.0)
# Seeds of the generated routes: offsets into the generator's train/eval seed ranges,
# away from the first ones (the model's own training data starts at seed 0).
TRAIN_ROUTE_SEED0 = 500_000
EVAL_ROUTE_SEED0 = 500_000


def _flight(
    route: Route, split: str, speed: float, fps: float, seed: int, seconds: float | None
) -> RecordedFlight:
    look = Appearance.sample(np.random.default_rng([seed, 31]), strength=0.5)
    distance = None if seconds is None else speed * seconds
    frames = (
        f.image
        for f in fly_route(route, speed, fps, seed=seed, distance_m=distance, appearance=look)
    )
    return RecordedFlight(route.name, split, speed, frames)


def flights(fps: float, n_train: int, flight_s: float, quick: bool) -> list[RecordedFlight]:
    out = []
    for i in range(n_train):
        v = TRAIN_SPEEDS_M_S[i % len(TRAIN_SPEEDS_M_S)]
        route = generate_route(TRAIN_SEEDS[TRAIN_ROUTE_SEED0 + i], length_m=v * flight_s + 30.0)
        out.append(_flight(route, "train", v, fps, 1000 + i, flight_s))
    if quick:
        out.append(_flight(load_route("campus"), "eval", 2.5, fps, 2000, flight_s))
        return out
    out.append(_flight(load_route("campus"), "eval", 2.5, fps, 2000, None))
    out.append(_flight(load_route("coastline"), "eval", 3.0, fps, 2001, None))
    held = generate_route(EVAL_SEEDS[EVAL_ROUTE_SEED0], length_m=3.0 * flight_s + 30.0)
    out.append(_flight(held, "eval", 3.0, fps, 2002, flight_s))
    return out


def _ticker(every: int) -> Iterator[None]:
    t0 = time.monotonic()
    n = 0
    while True:
        n += 1
        if n % every == 0:
            rate = n / (time.monotonic() - t0)
            print(f"  {n} frames, {rate:.1f} frames/s", flush=True)
        yield None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=shipped_table_path())
    ap.add_argument(
        "--jpeg-sizes", type=Path, default=ROOT / "a3d" / "scheduler" / "data" / "jpeg_sizes.json"
    )
    ap.add_argument("--fps", type=float, default=15.0)
    ap.add_argument("--train-flights", type=int, default=10)
    ap.add_argument("--flight-s", type=float, default=140.0)
    ap.add_argument("--engine", default="fastest")
    ap.add_argument("--quick", action="store_true", help="a small table, for trying things")
    ap.add_argument(
        "--summary",
        type=Path,
        metavar="TABLE",
        help="only print what an existing table says about the model (no new table)",
    )
    ns = ap.parse_args()
    if ns.summary is not None:
        print(summary_markdown(PredictionTable.load(ns.summary)))
        return 0
    weights = load_weight_set()
    manifest = weights.manifest
    if not weights.trained:
        print(
            "warning: the shipped navigation weights are UNTRAINED: this table says nothing "
            "about the model; regenerate it once trained weights land",
            file=sys.stderr,
        )
    fl = flights(ns.fps, ns.train_flights, ns.flight_s, ns.quick)
    meta = {
        "source": (
            f"scripts/make_prediction_table.py: {len(fl)} flights of "
            "train.scheduler.recorded_flight.fly_route "
            f"at {ns.fps:g} fps, the shipped navigation model "
            f"({'trained' if weights.trained else 'UNTRAINED'} weights)"
        ),
        "weights_sha256": {k: v["sha256"] for k, v in manifest.get("files", {}).items()},
        "weights_trained": weights.trained,
        "fps": ns.fps,
    }
    t0 = time.monotonic()
    with load_engine(ns.engine, threads=1) as engine:
        table = build_table(engine, fl, ns.fps, meta, progress=_ticker(1000))
    ns.out.parent.mkdir(parents=True, exist_ok=True)
    table.save(ns.out)
    for f in range(table.n_flights):
        print(
            f"  flight {f}: {table.flight_route[f]} ({table.flight_split[f]}), "
            f"{table.flight_speed_m_s[f]:g} m/s, {table.duration_s(f):.0f} s"
        )
    sizes = table.median_jpeg_bytes()
    src = f"median over the {table.n_frames} frames of {ns.out.name} ({meta['source']})"
    ns.jpeg_sizes.parent.mkdir(parents=True, exist_ok=True)
    ns.jpeg_sizes.write_text(json.dumps(jpeg_sizes_to_json(sizes, src), indent=1) + "\n")
    print(
        f"{ns.out}: {table.n_frames} frames, {ns.out.stat().st_size / 1e6:.2f} MB, "
        f"{time.monotonic() - t0:.0f} s; JPEG 448/q95 median {sizes[(448, 95)]:.0f} bytes"
    )
    print(summary_markdown(table))
    return 0


if __name__ == "__main__":
    sys.exit(main())
