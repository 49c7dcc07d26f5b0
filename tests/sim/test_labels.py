"""Ground-truth labels: steering toward the look-ahead point, collision corridor."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from a3d.errors import ConfigError
from sim.world.camera import DronePose
from sim.world.generator import generate_route
from sim.world.labels import LabelConfig, labels_for, steering_label
from sim.world.route import FlightEnd, Route
from sim.world.route_io import load_route, parse_route


def _route(obstacles: list[dict[str, Any]] | None = None) -> Route:
    return parse_route(
        {
            "schema": "a3d.route/1",
            "name": "t",
            "road": {"width_m": 6.0, "surface": {"kind": "asphalt"}},
            "centreline": [
                {"type": "straight", "length_m": 100},
                {"type": "arc", "radius_m": 20, "angle_deg": 90},
                {"type": "straight", "length_m": 50},
            ],
            "obstacles": obstacles or [],
        }
    )


NEAR_ONLY = LabelConfig(lookahead_m=5.0, far_weight=0.0)


def test_steering_on_a_straight() -> None:
    r = _route()
    cfg = LabelConfig()
    assert steering_label(r, 20.0, 0.0, 0.0) == pytest.approx(0.0, abs=1e-12)
    # Yawed right by 0.3 rad: steer back left by 0.3 (right positive), whatever the points.
    assert steering_label(r, 20.0, 0.0, 0.3) == pytest.approx(-0.3)
    assert steering_label(r, 20.0, 0.0, -0.2) == pytest.approx(0.2)
    # 1 m right of the centreline, heading along it: steer left towards both points.
    w = cfg.far_weight
    blend = (1 - w) * math.atan2(1.0, cfg.lookahead_m) + w * math.atan2(1.0, cfg.far_lookahead_m)
    assert steering_label(r, 20.0, 1.0, 0.0) == pytest.approx(-blend)
    assert steering_label(r, 20.0, 1.0, 0.0, config=NEAR_ONLY) == pytest.approx(
        -math.atan2(1.0, 5.0)
    )
    # Facing backwards: clipped to the +-pi/2 limit, on the shorter side.
    assert steering_label(r, 20.0, 0.0, 2.5) == pytest.approx(-math.pi / 2)
    assert steering_label(r, 20.0, 0.0, -2.5) == pytest.approx(math.pi / 2)


def test_where_the_drone_is_on_the_road_in_half_widths() -> None:
    r = _route()  # 6 m wide: half width 3 m
    right = labels_for(r, DronePose.level(20.0, 1.5, 0.1))
    assert right.lateral_offset_m == pytest.approx(1.5)
    assert right.lateral_offset_frac == pytest.approx(0.5)
    assert right.heading_error_rad == pytest.approx(0.1)
    off = labels_for(r, DronePose.level(20.0, -4.5, 0.0))
    assert off.lateral_offset_frac == pytest.approx(-1.5)  # beyond the left edge


def test_facing_backwards_the_blend_does_not_cancel_out() -> None:
    """Near and far bearings of about +pi and -pi are one direction, not opposites."""
    r = _route()
    cfg = LabelConfig(lookahead_m=5.0, far_lookahead_m=15.0, far_weight=0.5)
    # 0.5 m right of the road, facing back along it (yawed pi - 0.06): the near point
    # is a little more than pi to the right (wrapped to the left), the far one a little
    # less; an average of the wrapped angles would say "straight on".
    yaw = math.pi - 0.06
    near = steering_label(r, 20.0, 0.5, yaw, config=NEAR_ONLY)
    far = steering_label(r, 20.0, 0.5, yaw, config=LabelConfig(lookahead_m=15.0, far_weight=0.0))
    assert near == pytest.approx(math.pi / 2) and far == pytest.approx(-math.pi / 2)
    assert steering_label(r, 20.0, 0.5, yaw, config=cfg) == pytest.approx(math.pi / 2)


def test_steering_on_an_arc_is_half_the_subtended_angle() -> None:
    r = _route()
    cfg = LabelConfig(lookahead_m=5.0, far_weight=0.0)
    p = r.pose_at(110.0)  # on the right-hand arc of radius 20
    got = steering_label(r, p.north_m, p.east_m, p.heading_rad, config=cfg)
    assert got == pytest.approx(5.0 / (2 * 20.0))
    cfg8 = LabelConfig(lookahead_m=8.0, far_weight=0.0)
    assert steering_label(r, p.north_m, p.east_m, p.heading_rad, config=cfg8) == pytest.approx(0.2)
    # Both points on the arc: the blend of the two half angles.
    both = LabelConfig(lookahead_m=6.0, far_lookahead_m=16.0, far_weight=0.25)
    got = steering_label(r, p.north_m, p.east_m, p.heading_rad, config=both)
    assert got == pytest.approx(0.75 * 6.0 / 40.0 + 0.25 * 16.0 / 40.0)


def test_the_far_point_turns_before_the_bend() -> None:
    """Before a bend only a look-ahead that reaches into it steers; on the straight 10 m
    before the arc the near-only label is 0 and the default one already turns right."""
    r = _route()
    cfg = LabelConfig()
    assert cfg.far_lookahead_m > 10.0 > cfg.lookahead_m
    p = r.pose_at(90.0)
    assert steering_label(r, p.north_m, p.east_m, p.heading_rad, config=NEAR_ONLY) == 0.0
    assert steering_label(r, p.north_m, p.east_m, p.heading_rad) > 0.02


def test_bad_label_configs_are_config_errors() -> None:
    for bad in (
        {"lookahead_m": 0.0},
        {"far_lookahead_m": -1.0},
        {"far_weight": 1.5},
        {"far_weight": -0.1},
        {"corridor_length_m": 0.0},
    ):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            LabelConfig(**bad)


def test_steering_past_the_end_follows_the_extended_road() -> None:
    r = _route()
    end = r.pose_at(r.length_m - 1.0)
    assert steering_label(r, end.north_m, end.east_m, end.heading_rad) == pytest.approx(0.0)


@pytest.mark.parametrize(
    ("obstacle", "expected"),
    [
        ({"kind": "pole", "s_m": 24, "offset_m": 0.0}, 1),  # 4 m straight ahead
        ({"kind": "pole", "s_m": 24, "offset_m": 0.65}, 1),  # its edge is inside 0.6 m
        ({"kind": "pole", "s_m": 24, "offset_m": -1.0}, 0),  # beside the corridor
        ({"kind": "pole", "s_m": 28, "offset_m": 0.0}, 0),  # 8 m ahead: beyond 6 m
        ({"kind": "pole", "s_m": 18, "offset_m": 0.0}, 0),  # behind
        ({"kind": "cone", "s_m": 23, "offset_m": 0.0}, 0),  # 0.7 m: below flight altitude
        ({"kind": "pole", "s_m": 23, "offset_m": 0.0, "height_m": 1.5}, 0),  # too low
        ({"kind": "car", "s_m": 25, "offset_m": 1.4}, 0),  # 1.5 m tall: below 2.2 m
        ({"kind": "box", "s_m": 25, "offset_m": 1.0, "height_m": 3.0}, 1),  # edge at 0.5 m
        ({"kind": "box", "s_m": 25, "offset_m": 1.2, "height_m": 3.0}, 0),  # edge at 0.7 m
        # Trunk 1.6 m away; its crown (centre 3 m up, radius 1.5) reaches the corridor.
        ({"kind": "tree", "s_m": 24, "offset_m": 1.6, "crown_radius_m": 1.5, "height_m": 4.5}, 1),
        ({"kind": "tree", "s_m": 24, "offset_m": 1.6, "crown_radius_m": 1.5, "height_m": 7.0}, 0),
    ],
)
def test_collision_corridor(obstacle: dict[str, Any], expected: int) -> None:
    r = _route([obstacle])
    lab = labels_for(r, DronePose.level(20.0, 0.0, 0.0, 2.5))
    assert lab.collision == expected
    assert math.isfinite(lab.obstacle_distance_m) == bool(expected)


def test_collision_distance_and_yaw() -> None:
    r = _route([{"kind": "pole", "s_m": 24, "offset_m": 2.0, "radius_m": 0.1}])
    straight = labels_for(r, DronePose.level(20.0, 0.0, 0.0))
    assert straight.collision == 0
    # Turn towards the pole (2 m right, 4 m ahead): it is now in the corridor.
    towards = labels_for(r, DronePose.level(20.0, 0.0, math.atan2(2.0, 4.0)))
    assert towards.collision == 1
    assert towards.obstacle_distance_m == pytest.approx(math.hypot(2.0, 4.0) - 0.1, abs=1e-6)
    assert towards.heading_error_rad == pytest.approx(math.atan2(2.0, 4.0))
    assert towards.lateral_offset_m == pytest.approx(0.0)


def _centreline_poses(route: Route, step_m: float = 0.5) -> list[tuple[float, DronePose]]:
    out = []
    for s in np.arange(0.0, route.length_m, step_m):
        p = route.pose_at(float(s))
        out.append((float(s), DronePose.level(p.north_m, p.east_m, p.heading_rad)))
    return out


@pytest.mark.parametrize("name", ["campus", "coastline", "gen-3", "gen-8", "gen-21"])
def test_a_drone_on_the_centreline_is_never_blocked(name: str) -> None:
    """Obstacles stand beside the road or intrude partly: following the road well means
    no collision label and no collision, while drifting 1.8 m meets obstacles."""
    route = generate_route(int(name[4:])) if name.startswith("gen-") else load_route(name)
    drift_hits = 0
    for s, pose in _centreline_poses(route):
        lab = labels_for(route, pose, s_hint_m=s)
        assert lab.collision == 0, f"{name}: blocked at s = {s:.1f} m"
        assert (
            route.check(pose.north_m, pose.east_m, 2.5, s_hint_m=s).end is not FlightEnd.COLLISION
        )
        for side in (-1.0, 1.0):
            p = route.pose_at(s)
            rn, re = p.right
            lat = side * min(1.8, route.half_width_m - 0.2)
            moved = DronePose.level(p.north_m + lat * rn, p.east_m + lat * re, p.heading_rad)
            drift_hits += labels_for(route, moved, s_hint_m=s).collision
    assert drift_hits > 0, f"{name}: no obstacle is ever in the way of a drifting drone"
