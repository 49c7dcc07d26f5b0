"""Write held-out routes that look unlike the training routes, as route files.

The studies fly them: ``a3d study latency --route DIR/look-SEED.json ...``.

    .venv/bin/python scripts/write_other_look_routes.py --count 10 --out routes/other_looks

Each route is a held-out generated road or curvy path (seeds the training never sees)
with a random look over the whole route schema
(:func:`sim.world.generator.other_look_routes`); the files are plain route JSON that
``a3d hil run --route FILE`` and every other command read.

``--flyable-at-s L`` keeps only routes that a perfect perceiver flies: the geometric
pilot (``--pilot label``, one virtual flight at forced latency L per route) must complete
it, and further held-out seeds are drawn until COUNT are kept. DroNet's command law stops
for an obstacle in its path and never goes round it, so on some generated routes (a box
on a narrow road, a pole at the edge of an S-bend) the pilot hovers there until the
flight ends as stalled; each one skipped is printed with the pilot's end reason. (A
model whose collision output stays below 1 may still creep past: model v3 completes one
of them, look-1000105, on 8 of 10 seeds.)
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from a3d.options.types import COUNT, output_path, seconds
from sim.world.generator import other_look_routes
from sim.world.route import Route
from sim.world.route_io import route_to_json

# Held-out seeds drawn at most per route kept, before giving up.
MAX_DRAWS_PER_ROUTE = 10


def pilot_end(route_file: Path, latency_s: float, log_dir: Path) -> str:
    """ "" if the geometric pilot completes the route at this forced latency, else why not."""
    from sim.flight.spec import FlightSpec
    from sim.flight.virtual_flight import run_virtual_flight
    from studies.worker import worker_engine

    spec = FlightSpec(
        route=str(route_file),
        clock="virtual",
        forced_latency_s=latency_s,
        pilot="label",
        log=log_dir / f"{route_file.stem}.mcap",
    )
    s = run_virtual_flight(spec, worker_engine(None))  # the model loaded once, not per route
    return "" if s.completed else f"{s.end_reason} (it flew {s.distance_m:.0f} m)"


def chosen_routes(count: int, flyable_at_s: float | None) -> list[Route]:
    if flyable_at_s is None:
        return other_look_routes(count)
    kept: list[Route] = []
    with tempfile.TemporaryDirectory() as tmp:
        for route in other_look_routes(count * MAX_DRAWS_PER_ROUTE):
            path = Path(tmp) / f"{route.name}.json"
            path.write_text(json.dumps(route_to_json(route)))
            why = pilot_end(path, flyable_at_s, Path(tmp))
            if why:
                print(
                    f"skipped {route.name}: the geometric pilot's flight ended: {why}",
                    file=sys.stderr,
                )
                continue
            kept.append(route)
            if len(kept) == count:
                return kept
    raise SystemExit(
        f"only {len(kept)} of {count * MAX_DRAWS_PER_ROUTE} routes are flyable at "
        f"{flyable_at_s:g} s; ask for fewer"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=COUNT, default=10, help="routes to write")
    ap.add_argument(
        "--out", type=output_path("route folder", folder=True), required=True, help="folder"
    )
    ap.add_argument(
        "--flyable-at-s",
        type=seconds(hi=10.0),
        default=None,
        metavar="L",
        help="keep only routes the geometric pilot completes at forced latency L [s]",
    )
    ns = ap.parse_args(argv)
    ns.out.mkdir(parents=True, exist_ok=True)
    for route in chosen_routes(ns.count, ns.flyable_at_s):
        path = ns.out / f"{route.name}.json"
        path.write_text(json.dumps(route_to_json(route), indent=1) + "\n")
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
