"""Write held-out routes that look unlike the training routes, as route files.

The studies fly them: ``a3d study latency --route DIR/look-SEED.json ...``.

    .venv/bin/python scripts/write_other_look_routes.py --count 10 --out routes/other_looks

Each route is a held-out generated road or curvy path (seeds the training never sees)
with a random look over the whole route schema
(:func:`hil.world.generator.other_look_routes`); the files are plain route JSON that
``a3d hil run --route FILE`` and every other command read.
"""

from __future__ import annotations

import argparse
import json

from a3d.cli_types import COUNT, output_path
from hil.world.generator import other_look_routes
from hil.world.route_io import route_to_json


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=COUNT, default=10, help="routes to write")
    ap.add_argument(
        "--out", type=output_path("route folder", folder=True), required=True, help="folder"
    )
    ns = ap.parse_args(argv)
    ns.out.mkdir(parents=True, exist_ok=True)
    for route in other_look_routes(ns.count):
        path = ns.out / f"{route.name}.json"
        path.write_text(json.dumps(route_to_json(route), indent=1) + "\n")
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
