"""The review map of a route: the centreline, both edges a half width either side of it,
one polygon per obstacle, in local NED metres."""

from __future__ import annotations

import json
import math
from typing import Any

import pytest

from sim.flight.route_map import route_map_json
from sim.world.route_io import load_route


def test_campus_map_has_the_road_and_its_obstacles() -> None:
    route = load_route("campus")
    m: dict[str, Any] = json.loads(json.dumps(route_map_json(route)))  # JSON as written
    assert m["frame"] == "local_ned" and m["route"] == route.name
    lines = {line["name"]: line["points_ne_m"] for line in m["lines"]}
    centre, left, right = lines["centreline"], lines["left_edge"], lines["right_edge"]
    assert len(centre) == len(left) == len(right) >= int(route.length_m) - 1
    for c, a, b in zip(centre, left, right, strict=True):
        assert math.dist(c, a) == pytest.approx(route.half_width_m, abs=1e-9)
        assert math.dist(c, b) == pytest.approx(route.half_width_m, abs=1e-9)
    assert len(m["polygons"]) == len(route.obstacles) > 0
    for poly, obstacle in zip(m["polygons"], route.obstacles, strict=True):
        assert poly["name"].startswith(obstacle.kind)
        cx = sum(p[0] for p in poly["points_ne_m"]) / len(poly["points_ne_m"])
        cy = sum(p[1] for p in poly["points_ne_m"]) / len(poly["points_ne_m"])
        assert math.dist((cx, cy), (obstacle.north_m, obstacle.east_m)) < 1e-6
