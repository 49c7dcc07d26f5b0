"""Centrelines from points (drawn roads, flown tracks) and the map imports."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from a3d.errors import ConfigError
from a3d.geo import GeoOrigin
from sim.world.polyline import (
    centreline_from_points,
    centreline_from_tracks,
    centreline_through,
    resample,
    smooth,
)
from sim.world.route_import import centreline_route, gpx_points, plan_points
from sim.world.route_io import load_route


def _arc(radius: float, angle: float, n: int) -> np.ndarray:
    """Points of a circle arc from (0, 0) heading north, turning right."""
    a = np.linspace(0.0, angle, n)
    return np.stack([radius * np.sin(a), radius * (1.0 - np.cos(a))], axis=1)


@settings(max_examples=30, deadline=None)
@given(
    radius=st.floats(6.0, 200.0),
    angle=st.floats(0.5, 3.0),
)
def test_a_sampled_arc_is_followed_closely(radius: float, angle: float) -> None:
    """Through points of an arc every 0.5 m the chain stays within a centimetre of the
    circle, and turns by the arc's angle (heading continuous: no kinks)."""
    length = radius * angle
    pts = _arc(radius, angle, max(3, int(length / 0.5) + 1))
    cl = centreline_through(resample(pts, 0.5))
    s = np.linspace(0.0, cl.length_m, 200)
    n, e, h = cl.sample(s)
    r = np.hypot(n, e - radius)  # distance from the circle's centre (0, radius)
    assert np.max(np.abs(r - radius)) < 0.01
    assert abs((h[-1] - h[0]) - angle) < 0.02
    assert abs(cl.length_m - length) < 0.01 * length + 0.05


def test_the_shipped_routes_rebuilt_from_points_every_2_m() -> None:
    for name, tol in (("campus", 0.15), ("coastline", 0.08)):
        r = load_route(name)
        s = np.append(np.arange(0.0, r.length_m, 2.0), r.length_m)
        cl = centreline_from_points(r.centreline.sample_ne(s))
        q = r.centreline.sample_ne(np.arange(0.0, r.length_m, 0.7))
        dev = max(cl.project(float(a), float(b)).distance_m for a, b in q)
        assert dev < tol, name
        assert abs(cl.length_m - r.length_m) < 1.0


def test_smoothing_keeps_a_straight_and_its_ends() -> None:
    pts = resample(np.array([[0.0, 0.0], [30.0, 0.0]]), 0.25)
    out = smooth(pts, 0.25, 3.0)
    assert np.allclose(out, pts, atol=1e-9)


def test_smoothing_removes_jitter_and_keeps_a_bend() -> None:
    rng = np.random.default_rng(0)
    pts = _arc(20.0, math.pi / 2, 200) + rng.normal(0.0, 0.2, (200, 2))
    cl = centreline_from_points(pts, sigma_m=2.0)
    n, e, _ = cl.sample(np.linspace(2.0, cl.length_m - 2.0, 100))
    r = np.hypot(n, e - 20.0)
    # sigma**2 / 2R = 0.1 m inwards, the noise averaged to a few cm
    assert np.mean(np.abs(r - 20.0)) < 0.15


def test_mean_of_tracks_either_side() -> None:
    """Two tracks 1 m left and right of a road (one flown backwards) average to it."""
    road = _arc(30.0, 1.2, 300)
    cl = centreline_from_points(road)
    s = np.linspace(0.0, cl.length_m, 300)
    n, e, h = cl.sample(s)
    left = np.stack([n + np.sin(h), e - np.cos(h)], axis=1)
    right = np.stack([n - np.sin(h), e + np.cos(h)], axis=1)[::-1]
    mean = centreline_from_tracks([left, right], sigma_m=1.0)
    q = mean.sample_ne(np.linspace(3.0, mean.length_m - 3.0, 50))
    dev = [cl.project(float(a), float(b)).distance_m for a, b in q]
    assert max(dev) < 0.1


def test_too_short_is_refused() -> None:
    with pytest.raises(ConfigError, match="need at least"):
        resample(np.array([[0.0, 0.0], [0.5, 0.0]]), 0.5)
    with pytest.raises(ConfigError, match="too short"):
        centreline_from_tracks([np.zeros((10, 2))], 1.0)


GPX = """<?xml version="1.0"?>
<gpx version="1.1" creator="test" xmlns="http://www.topografix.com/GPX/1/1">
  <trk><name>road</name><trkseg>
{points}
  </trkseg></trk>
</gpx>
"""


def _geo_points(origin: GeoOrigin, ne: np.ndarray) -> list[tuple[float, float]]:
    return [origin.to_global(float(n), float(e), 0.0)[:2] for n, e in ne]


def test_a_gpx_track_is_the_road_it_was_drawn_from(tmp_path: Path) -> None:
    origin = GeoOrigin(47.3977, 8.5456, 0.0)
    road = load_route("campus")
    ne = road.centreline.sample_ne(np.append(np.arange(0.0, road.length_m, 3.0), road.length_m))
    pts = "\n".join(f'<trkpt lat="{a:.8f}" lon="{b:.8f}"/>' for a, b in _geo_points(origin, ne))
    path = tmp_path / "road.gpx"
    path.write_text(GPX.format(points=pts))
    drawn = centreline_route(path, road_width_m=5.0, sigma_m=0.5)
    assert drawn.kind == "drawn" and drawn.origin is not None
    assert drawn.route.road_width_m == 5.0
    assert drawn.origin.lat_deg == pytest.approx(origin.lat_deg)
    q = drawn.route.centreline.sample_ne(np.linspace(0.0, drawn.route.length_m, 200))
    dev = [road.project(float(a), float(b)).distance_m for a, b in q]
    assert np.mean(dev) < 0.1 and max(dev) < 0.5  # the 6 m bends cut by 3 m vertices


def test_a_qgc_plan_and_its_refusals(tmp_path: Path) -> None:
    origin = GeoOrigin(47.3977, 8.5456, 0.0)
    ne = np.array([[0.0, 0.0], [20.0, 0.0], [40.0, 5.0], [60.0, 15.0]])
    items = [
        {"type": "SimpleItem", "command": 22, "params": [0, 0, 0, 0, 0, 0, 10]},  # take-off here
        {"type": "SimpleItem", "command": 178, "params": [1, 3, -1, 0, 0, 0, 0]},  # speed
    ]
    items += [
        {"type": "SimpleItem", "command": 16, "params": [0, 0, 0, 0, lat, lon, 10]}
        for lat, lon in _geo_points(origin, ne)
    ]
    plan = {"fileType": "Plan", "version": 1, "mission": {"items": items}}
    assert len(plan_points(plan, "p")) == 4
    path = tmp_path / "road.plan"
    path.write_text(json.dumps(plan))
    drawn = centreline_route(path, 4.0, sigma_m=0.0)
    assert drawn.route.length_m == pytest.approx(
        float(np.hypot(*np.diff(ne, axis=0).T).sum()), rel=0.02
    )
    survey = {"type": "ComplexItem", "complexItemType": "survey"}
    with pytest.raises(ConfigError, match="survey item is a pattern"):
        plan_points({"fileType": "Plan", "mission": {"items": [survey]}}, "p")
    with pytest.raises(ConfigError, match="not a QGroundControl plan"):
        plan_points({"mission": {}}, "p")
    with pytest.raises(ConfigError, match="no width"):
        centreline_route(path)
    with pytest.raises(ConfigError, match="no track, route or waypoint"):
        gpx_points('<gpx xmlns="http://www.topografix.com/GPX/1/1"></gpx>', "g")
    with pytest.raises(ConfigError, match="not a GPX"):
        gpx_points("<kml/>", "g")
