"""How the navigation model answers a lateral offset on a route's straights.

    .venv/bin/python experiments/scripts/lateral_response.py --route campus
        --route DIR/look-1000104.json

On each route it renders frames on straights (|label| <= 0.05 rad at the centre line),
the drone displaced sideways by up to 60% of the half width, heading along the road, and
fits the model's steering (448 px) against the geometric label there. The slope is the
model's centring gain relative to the label's: for the shipped model about +0.7 to +1.0
on campus and +0.3 to +0.4 on coastline (seeds 0 and 1), where it flies; at 0 or below,
an offset is not corrected (or is made worse) and the drone drifts off a straight, which
is how it fails on routes of other looks (experiments/2026-12-22-model-v3-in-flight.md).
The intercept is a bias
the look gives the model (it steers off a straight even on the centre line), and the
mean error on each side shows a model that corrects offsets towards one edge only.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from a3d.nav.engines import NavEngine, load_engine
from a3d.options.types import COUNT, SEED, input_dir
from sim.flight.world_view import FLIGHT_ENGINE
from sim.world.appearance import named_appearance
from sim.world.camera import CameraConfig, DronePose
from sim.world.labels import labels_for
from sim.world.renderer import Renderer
from sim.world.route import Route
from sim.world.route_io import load_route

RESOLUTION_PX = 448
STRAIGHT_RAD = 0.05  # |label| at the centre line below which a place counts as straight
MAX_OFFSET_FRAC = 0.6  # of the half width


@dataclass(frozen=True)
class LateralResponse:
    route: str
    frames: int
    slope: float  # least-squares slope of the prediction on the label
    intercept_rad: float  # the fit's prediction at label 0: a bias of the look
    correlation: float
    # mean prediction - label over the places displaced to each side: a model that
    # corrects an offset towards one edge but not the other drifts off on that side
    error_left_rad: float
    error_right_rad: float


def lateral_response(
    route: Route, name: str, engine: NavEngine, places: int, seed: int
) -> LateralResponse:
    rng = np.random.default_rng(seed)
    renderer = Renderer(route, CameraConfig(), texture_seed=seed, noise_seed=seed)
    appearance = named_appearance("default", seed)
    labels: list[float] = []
    predictions: list[float] = []
    laterals: list[float] = []
    for s in np.linspace(5.0, max(5.0, route.length_m - 20.0), places):
        c = route.pose_at(float(s))
        centre = DronePose.level(c.north_m, c.east_m, c.heading_rad)
        if abs(labels_for(route, centre).steering_rad) > STRAIGHT_RAD:
            continue
        lateral = float(rng.uniform(-MAX_OFFSET_FRAC, MAX_OFFSET_FRAC)) * route.half_width_m
        rn, re = c.right
        pose = DronePose.level(c.north_m + lateral * rn, c.east_m + lateral * re, c.heading_rad)
        labels.append(labels_for(route, pose).steering_rad)
        laterals.append(lateral)
        image = renderer.render(pose, appearance, frame_seed=len(labels))
        predictions.append(engine.infer(image, RESOLUTION_PX).steering_rad)
    if len(labels) < 3:
        raise SystemExit(f"{name}: only {len(labels)} straight places; give more --places")
    x, y, lat = np.array(labels), np.array(predictions), np.array(laterals)
    slope, intercept = (float(v) for v in np.polyfit(x, y, 1))
    err = y - x

    def side(mask: np.ndarray) -> float:
        return round(float(err[mask].mean()), 3) if mask.any() else float("nan")

    return LateralResponse(
        name,
        len(labels),
        round(slope, 3),
        round(intercept, 3),
        round(float(np.corrcoef(x, y)[0, 1]), 3),
        side(lat < 0),
        side(lat > 0),
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--route", action="append", default=None, help="route name or file; repeat")
    ap.add_argument("--places", type=COUNT, default=120, help="places tried along each route")
    ap.add_argument("--seed", type=SEED, default=0, help="offsets, textures and noise")
    ap.add_argument(
        "--weights", type=input_dir("weight set"), default=None, help="weight set folder"
    )
    ap.add_argument("--json", action="store_true", help="one JSON object per route")
    ns = ap.parse_args(argv)
    engine = load_engine(FLIGHT_ENGINE, 1, weights_dir=ns.weights)  # as the flights run it
    try:
        for name in ns.route or ["campus"]:
            r = lateral_response(load_route(name), Path(name).stem, engine, ns.places, ns.seed)
            if ns.json:
                print(json.dumps(asdict(r)))
            else:
                fit = (
                    f"slope {r.slope:+.2f}, intercept {r.intercept_rad:+.3f} rad, "
                    f"correlation {r.correlation:+.2f}; prediction - label displaced left "
                    f"{r.error_left_rad:+.3f} rad, right {r.error_right_rad:+.3f} rad"
                )
                print(f"{r.route}: {r.frames} frames, {fit}")
    finally:
        engine.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
