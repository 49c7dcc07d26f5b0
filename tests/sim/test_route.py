"""Route files: schema validation, shipped routes, centreline geometry and flight ends."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from a3d.errors import ConfigError
from sim.world.geometry import Centreline, Pose2D
from sim.world.route import FlightEnd
from sim.world.route_io import load_route, parse_route, route_to_json, shipped_routes


def _minimal() -> dict[str, Any]:
    return {
        "schema": "a3d.route/1",
        "name": "t",
        "road": {"width_m": 4.0, "surface": {"kind": "asphalt"}},
        "centreline": [
            {"type": "straight", "length_m": 50},
            {"type": "arc", "radius_m": 10, "angle_deg": 90},
            {"type": "straight", "length_m": 20},
        ],
        "obstacles": [{"kind": "pole", "s_m": 20, "offset_m": 1.0}],
    }


def test_shipped_routes_load_and_round_trip() -> None:
    assert {"campus", "coastline"} <= set(shipped_routes())
    for name in shipped_routes():
        r = load_route(name)
        again = parse_route(json.loads(json.dumps(route_to_json(r))), "again")
        assert route_to_json(again) == route_to_json(r)


def test_campus_is_like_the_paper_prototype() -> None:
    r = load_route("campus")
    assert 280 <= r.length_m <= 320
    right_angles = [
        p for p in r.centreline.primitives if abs(abs(p.angle_rad) - math.pi / 2) < 1e-9
    ]
    assert len(right_angles) >= 4
    assert {b.texture.kind for b in r.left + r.right} >= {"grass"}


def test_coastline_is_like_the_airsim_scene() -> None:
    r = load_route("coastline")
    assert 1150 <= r.length_m <= 1250
    turns = [p for p in r.centreline.primitives if p.is_arc]
    assert len(turns) == 16
    assert len({round(p.radius_m) for p in turns}) >= 5, "turns of varied radius"
    assert r.tunnels or r.shadows


def test_straight_projection_is_exact() -> None:
    r = parse_route(_minimal())
    p = r.project(10.0, 1.5)
    assert p.s_m == pytest.approx(10.0)
    assert p.lateral_m == pytest.approx(1.5)  # east of a northbound road is its right
    assert p.heading_rad == pytest.approx(0.0)
    assert r.project(10.0, -0.5).lateral_m == pytest.approx(-0.5)


def test_arc_projection_and_pose() -> None:
    r = parse_route(_minimal())
    # Right turn of radius 10 from (50, 0) heading north: centre at (50, 10), ends at
    # (60, 10) heading east.
    end = r.pose_at(50 + 10 * math.pi / 2)
    assert (end.north_m, end.east_m) == pytest.approx((60.0, 10.0))
    assert end.heading_rad == pytest.approx(math.pi / 2)
    # A point 1 m towards the centre from the middle of the arc is 1 m to the right.
    mid_s = 50 + 10 * math.pi / 4
    c = (50 + 10 * math.sin(math.pi / 4), 10 - 10 * math.cos(math.pi / 4))
    inward = (50 + 9 * math.sin(math.pi / 4), 10 - 9 * math.cos(math.pi / 4))
    assert r.pose_at(mid_s).north_m == pytest.approx(c[0])
    p = r.project(*inward)
    assert p.s_m == pytest.approx(mid_s)
    assert p.lateral_m == pytest.approx(1.0)
    assert p.heading_rad == pytest.approx(math.pi / 4)


def test_projection_hint_picks_the_tracked_stretch() -> None:
    # A U-turn: both straights pass near (25, 10) ... (25, 0); the hint decides.
    cl = Centreline(Pose2D(0, 0, 0), [(50.0, 0.0), (math.pi * 6, math.pi), (50.0, 0.0)])
    near_out = cl.project(25.0, 4.0, s_hint_m=25.0)
    near_back = cl.project(25.0, 4.0, s_hint_m=50 + 6 * math.pi + 25)
    assert near_out.s_m == pytest.approx(25.0)
    assert near_back.s_m == pytest.approx(50 + 6 * math.pi + 25)
    assert near_out.lateral_m == pytest.approx(4.0)
    assert near_back.lateral_m == pytest.approx(8.0)  # southbound: west is right


_segments = st.lists(
    st.one_of(
        st.tuples(st.floats(2.0, 40.0), st.just(0.0)),
        st.tuples(
            st.floats(8.0, 60.0),
            st.floats(-math.pi / 2, math.pi / 2).filter(lambda a: abs(a) > 0.05),
        ),
    ),
    min_size=1,
    max_size=6,
).map(lambda segs: [(r * abs(a), a) if a else (r, 0.0) for r, a in segs])


@settings(max_examples=60, deadline=None)
@given(_segments, st.floats(0.0, 1.0), st.floats(-3.0, 3.0))
def test_project_inverts_pose_at(segs: list[tuple[float, float]], frac: float, lat: float) -> None:
    cl = Centreline(Pose2D(3.0, -2.0, 0.4), segs)
    s = frac * cl.length_m
    p = cl.pose_at(s)
    rn, re = p.right
    q = cl.project(p.north_m + lat * rn, p.east_m + lat * re, s_hint_m=s, search_m=4.0)
    # Radii are >= 8 m and |lat| <= 3 m, so the point's own foot is its closest one.
    assert q.lateral_m == pytest.approx(lat, abs=1e-6)
    assert q.s_m == pytest.approx(s, abs=1e-6)


@settings(max_examples=40, deadline=None)
@given(_segments)
def test_centreline_is_continuous_at_joints(segs: list[tuple[float, float]]) -> None:
    cl = Centreline(Pose2D(0.0, 0.0, 0.0), segs)
    for prim in cl.primitives[1:]:
        a, b = cl.pose_at(prim.s0_m - 1e-7), cl.pose_at(prim.s0_m + 1e-7)
        assert math.hypot(a.north_m - b.north_m, a.east_m - b.east_m) < 1e-5
        assert abs(a.heading_rad - b.heading_rad) < 1e-5
    n, e, h = cl.sample(__import__("numpy").array([0.0, cl.length_m / 2, cl.length_m]))
    mid = cl.pose_at(cl.length_m / 2)
    assert (n[1], e[1], h[1]) == pytest.approx((mid.north_m, mid.east_m, mid.heading_rad))


def test_check_reports_off_road_collision_and_finish() -> None:
    r = parse_route(_minimal())
    assert r.check(10.0, 0.0, 2.5).end is FlightEnd.NONE
    assert r.check(10.0, 2.01, 2.5).end is FlightEnd.OFF_ROAD
    assert r.check(10.0, -2.01, 2.5).end is FlightEnd.OFF_ROAD
    hit = r.check(20.0, 0.8, 2.5)  # the pole at s=20, 1 m right, radius 0.12
    assert hit.end is FlightEnd.COLLISION and hit.obstacle is not None
    assert hit.obstacle.kind == "pole"
    assert r.check(20.0, 0.8, 4.5).end is FlightEnd.NONE  # above the 4 m pole
    end = r.pose_at(r.length_m - 0.5)
    assert r.check(end.north_m, end.east_m, 2.5).end is FlightEnd.FINISHED


def test_rectangular_obstacle_distance() -> None:
    d = _minimal()
    d["obstacles"] = [{"kind": "car", "s_m": 20, "offset_m": 0.0}]  # 4.3 x 1.8 along the road
    r = parse_route(d)
    car = r.obstacles[0]
    assert car.distance_to(20.0, 0.0, 1.0) == pytest.approx(-0.9)
    assert car.distance_to(20.0, 1.9, 1.0) == pytest.approx(1.0)
    assert car.distance_to(23.15, 0.0, 1.0) == pytest.approx(1.0)
    assert car.distance_to(20.0, 0.0, 2.5) == math.inf  # above the car
    assert r.collision(20.0, 1.1, 1.0) is car
    assert r.collision(20.0, 1.3, 1.0) is None


def _err(mutate: Any) -> str:
    d = _minimal()
    mutate(d)
    with pytest.raises(ConfigError) as info:
        parse_route(d, "bad.json")
    return str(info.value)


@pytest.mark.parametrize(
    ("mutate", "expected"),
    [
        (lambda d: d.pop("road"), r"bad\.json: road: missing"),
        (lambda d: d.update(schema="a3d.route/9"), r"bad\.json: schema: expected 'a3d\.route/1'"),
        (lambda d: d["road"].update(width_m="wide"), r"road\.width_m: expected a number"),
        (lambda d: d["road"].update(width_m=-3), r"road\.width_m: expected a number >= 1"),
        (
            lambda d: d["centreline"][1].update(radius_m=-5),
            r"centreline\[1\]\.radius_m: expected a number > 0, got -5",
        ),
        (lambda d: d["centreline"][1].update(angle_deg=0), r"centreline\[1\]\.angle_deg"),
        (lambda d: d["centreline"][0].update(type="spline"), r"centreline\[0\]\.type"),
        (lambda d: d["centreline"].clear(), r"centreline: needs at least one segment"),
        (lambda d: d["road"]["surface"].update(kind="lava"), r"road\.surface\.kind: expected one"),
        (lambda d: d["road"].update(widht_m=3), r"road: unknown field 'widht_m'"),
        (lambda d: d["obstacles"][0].update(kind="ufo"), r"obstacles\[0\]\.kind"),
        (lambda d: d["obstacles"][0].update(s_m=1e4), r"obstacles\[0\]\.s_m: expected a number <="),
        (lambda d: d["obstacles"][0].update(north_m=3), r"obstacles\[0\]: give either s_m"),
        (
            lambda d: d["obstacles"][0].update(length_m=3),
            r"obstacles\[0\]\.length_m: a pole has no",
        ),
        (
            lambda d: d.update(tunnels=[{"s_start_m": 30, "s_end_m": 10}]),
            r"tunnels\[0\]\.s_end_m: must be greater than s_start_m",
        ),
        (lambda d: d["centreline"][1].update(radius_m=2), r"too tight for a road 4 m wide"),
        (
            lambda d: d["centreline"].extend(
                [
                    {"type": "arc", "radius_m": 6, "angle_deg": 180},
                    {"type": "straight", "length_m": 40},
                ]
            ),
            r"passes within .* of itself",
        ),
        (lambda d: d.update(markings={"centre": {"style": "dotted"}}), r"markings\.centre\.style"),
    ],
)
def test_schema_errors_name_the_field(mutate: Any, expected: str) -> None:
    import re

    assert re.search(expected, _err(mutate)), _err(mutate)


def test_bad_files(tmp_path: Path) -> None:
    p = tmp_path / "broken.json"
    p.write_text('{"schema": "a3d.route/1",\n "name": }')
    with pytest.raises(ConfigError, match=r"broken\.json:2:10: invalid JSON"):
        load_route(p)
    with pytest.raises(ConfigError, match=r"cannot read route file"):
        load_route(tmp_path / "missing.json")
    with pytest.raises(ConfigError, match=r"unknown route 'nowhere'; shipped routes: .*campus"):
        load_route("nowhere")
    good = tmp_path / "good.json"
    good.write_text(json.dumps(_minimal()))
    assert load_route(good).length_m == pytest.approx(70 + 10 * math.pi / 2)


def test_along_road_obstacle_yaw_follows_the_road() -> None:
    d = copy.deepcopy(_minimal())
    d["obstacles"] = [{"kind": "box", "s_m": 80, "offset_m": 0.0, "yaw_deg": 0}]
    box = parse_route(d).obstacles[0]
    assert box.yaw_rad == pytest.approx(math.pi / 2)  # on the eastbound straight
