"""Dataset sampling, shards on disk, recorded flights, and the route generator."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from a3d.errors import ConfigError, InputError
from sim.world.camera import CameraConfig
from sim.world.generator import (
    centreline_blockers,
    curvy_evaluation_routes,
    curvy_training_routes,
    evaluation_routes,
    generate_route,
    generate_route_json,
    training_routes,
)
from sim.world.labels import LabelConfig, labels_for
from sim.world.route_io import load_route, parse_route, route_to_json
from train.nav.dataset import SampleConfig, lagging_flight, sample_frames, stream_frames
from train.nav.shards import read_shard, write_dataset
from train.scheduler.recorded_flight import fly_route

SMALL = CameraConfig(width_px=96, height_px=96)


def test_sampling_is_seeded_and_perturbed() -> None:
    routes = [load_route("campus")]
    cfg = SampleConfig(texture_variants=1)
    a = list(sample_frames(routes, 60, seed=4, config=cfg, camera=SMALL))
    b = list(sample_frames(routes, 60, seed=4, config=cfg, camera=SMALL))
    assert len(a) == 60
    assert all(np.array_equal(x.image, y.image) for x, y in zip(a, b, strict=True))
    assert [x.labels for x in a] == [y.labels for y in b]
    lat = np.array([f.labels.lateral_offset_m for f in a])
    head = np.array([f.labels.heading_error_rad for f in a])
    steer = np.array([f.labels.steering_rad for f in a])
    hw = routes[0].half_width_m
    assert np.all(np.abs(lat) <= hw)
    assert lat.std() > 0.3 * hw and head.std() > 0.1, "frames must be off the ideal path"
    # Recovery: on a straight the label steers back against the offset and the heading
    # error (small-angle: each look-ahead point L contributes lat / L).
    cfg_l = LabelConfig()
    gain = (1 - cfg_l.far_weight) / cfg_l.lookahead_m + cfg_l.far_weight / cfg_l.far_lookahead_m
    straight = np.array(
        [
            all(
                routes[0].centreline.curvature_at(f.labels.s_m + d) == 0.0
                for d in np.arange(0.0, cfg_l.far_lookahead_m + 1.0, 0.5)
            )
            for f in a
        ]
    )
    assert straight.sum() > 10
    expected = -(head + lat * gain)
    assert np.corrcoef(steer[straight], expected[straight])[0, 1] > 0.9
    assert any(f.labels.collision for f in a), "near-obstacle frames give collisions"
    assert not np.all([f.appearance == a[0].appearance for f in a])
    c = list(sample_frames(routes, 10, seed=5, config=cfg, camera=SMALL))
    assert not np.array_equal(c[0].image, a[0].image)


def test_frames_follow_route_lengths_and_variants() -> None:
    routes = [load_route("campus"), generate_route(3, length_m=600.0)]
    frames = list(sample_frames(routes, 30, seed=1, camera=SMALL))
    names = [f.route for f in frames]
    n_campus = names.count("campus")
    assert n_campus + names.count("generated-3") == 30
    assert n_campus == round(30 * routes[0].length_m / (routes[0].length_m + routes[1].length_m))
    assert {f.texture_variant for f in frames} == {0, 1}


def test_write_and_read_shards(tmp_path: Path) -> None:
    paths = write_dataset(
        tmp_path / "ds",
        ["campus"],
        7,
        seed=2,
        shard_size=4,
        config=SampleConfig(texture_variants=1),
    )
    assert [p.name for p in paths] == ["shard-00000.npz", "shard-00001.npz"]
    first = read_shard(paths[0])
    assert first["images"].shape == (4, 448, 448) and first["images"].dtype == np.uint8
    assert first["steering_rad"].dtype == np.float32 and first["steering_rad"].shape == (4,)
    assert first["collision"].dtype == np.uint8
    assert set(np.unique(first["collision"])) <= {0, 1}
    for key in ("lateral_offset_m", "heading_error_rad", "s_m", "route", "altitude_m"):
        assert len(first[key]) == 4
    assert len(read_shard(paths[1])["images"]) == 3
    manifest = json.loads((tmp_path / "ds" / "manifest.json").read_text())
    assert manifest["frames"] == 7 and manifest["shards"] == [p.name for p in paths]
    assert manifest["camera"]["width_px"] == 448


def test_bad_shards_and_arguments(tmp_path: Path) -> None:
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(InputError, match="not a readable dataset shard"):
        read_shard(bad)
    partial = tmp_path / "partial.npz"
    np.savez(
        partial,
        images=np.zeros((2, 8, 8), np.uint8),
        steering_rad=np.zeros(2, np.float64),
        collision=np.zeros(2, np.uint8),
    )
    with pytest.raises(InputError, match="steering_rad must be float32"):
        read_shard(partial)
    with pytest.raises(ConfigError, match="at least one route"):
        list(sample_frames([], 3, 0))
    with pytest.raises(ConfigError, match="unknown route"):
        list(sample_frames(["atlantis"], 3, 0))
    with pytest.raises(ConfigError, match="n_frames"):
        list(sample_frames(["campus"], -1, 0))


def test_recorded_flight_along_a_route() -> None:
    frames = list(
        fly_route(
            "campus",
            speed_m_s=4.0,
            rate_hz=20.0,
            wander_m=0.4,
            seed=3,
            distance_m=30.0,
            camera=SMALL,
        )
    )
    assert len(frames) == 151  # 30 m at 0.2 m a frame, both ends included
    t = np.array([f.t_s for f in frames])
    assert np.allclose(np.diff(t), 0.05)
    s = np.array([f.labels.s_m for f in frames])
    assert np.all(np.diff(s) > 0.1) and s[-1] == pytest.approx(30.0, abs=0.5)
    lat = np.array([f.labels.lateral_offset_m for f in frames])
    assert 0.05 < np.abs(lat).max() <= 0.4 + 1e-9
    steer = np.array([f.labels.steering_rad for f in frames])
    assert np.abs(steer).max() < 0.3  # a well-flown straight needs little steering
    assert all(f.labels.collision == 0 for f in frames)
    again = list(fly_route("campus", 4.0, 20.0, 0.4, seed=3, distance_m=2.0, camera=SMALL))
    assert np.array_equal(again[5].image, frames[5].image)


def test_generator_is_seeded_valid_and_varied() -> None:
    a, b = generate_route_json(11), generate_route_json(11)
    assert a == b
    r = generate_route(11)
    assert route_to_json(parse_route(route_to_json(r))) == route_to_json(r)
    assert r.name == "generated-11" and 300 <= r.length_m <= 700
    routes = training_routes(8)
    assert len({round(x.length_m) for x in routes}) == 8
    assert any(
        p.is_arc and abs(p.angle_rad) > math.radians(60)
        for x in routes
        for p in x.centreline.primitives
    )
    assert {x.surface.kind for x in routes} >= {"asphalt", "concrete"}
    held_out = evaluation_routes(2)
    assert not {x.name for x in held_out} & {x.name for x in routes}
    for x in routes[:4]:
        assert centreline_blockers(x) == {}
        assert x.obstacles
    with pytest.raises(ConfigError, match="seed"):
        generate_route(-1)
    with pytest.raises(ConfigError, match="length_m"):
        generate_route(1, length_m=1.0)


def test_curvy_routes_have_tight_sharp_bends_and_stay_valid() -> None:
    curvy = curvy_training_routes(6)
    assert [x.name for x in curvy] == [f"curvy-{i}" for i in range(6)]
    arcs = [p for x in curvy for p in x.centreline.primitives if p.is_arc]
    roads = [p for x in training_routes(6) for p in x.centreline.primitives if p.is_arc]
    share = sum(p.length_m for p in arcs) / sum(x.length_m for x in curvy)
    assert share > 0.25, "curvy routes spend a good part of their length in bends"
    assert min(p.radius_m for p in arcs) < 6.0 <= min(p.radius_m for p in roads)
    assert np.mean([abs(p.angle_rad) > math.radians(60) for p in arcs]) > 0.5
    for x in curvy[:3]:
        assert centreline_blockers(x) == {}
        assert route_to_json(parse_route(route_to_json(x))) == route_to_json(x)
    held_out = curvy_evaluation_routes(2)
    assert not {x.name for x in held_out} & {x.name for x in curvy_training_routes(40)}
    # The road family is unchanged by the curvy one (the held-out evaluation relies on it).
    assert generate_route_json(3) == generate_route_json(3, curvy=False)
    assert generate_route_json(3) != generate_route_json(3, curvy=True)


def test_lagging_flights_drift_out_of_bends_and_are_seeded() -> None:
    route = curvy_training_routes(1)[0]
    a = lagging_flight(route, np.random.default_rng(1), 300)
    b = lagging_flight(route, np.random.default_rng(1), 300)
    assert a == b and len(a) == 300
    labels = [labels_for(route, pose, s_hint_m=s) for s, pose in a]
    hw = route.half_width_m
    assert all(abs(x.lateral_offset_m) <= hw for x in labels)
    steer = np.array([x.steering_rad for x in labels])
    assert np.mean(np.abs(steer) > 0.4) > 0.1, "late drones need large corrections"
    # In a bend a late drone is off the centreline and must steer into the bend.
    turn = np.array([np.sign(route.centreline.curvature_at(x.s_m)) for x in labels])
    in_bend = turn != 0
    assert in_bend.sum() > 30
    lat = np.array([x.lateral_offset_m for x in labels])
    assert np.std(lat[in_bend]) > 0.15 * hw
    assert np.mean((turn * steer)[in_bend]) > 0.1
    # The nose is down at cruise and the drone banks into its turns.
    assert all(-0.2 < pose.pitch_rad < -0.04 for _, pose in a)
    roll = np.array([pose.roll_rad for _, pose in a])
    assert np.mean((turn * roll)[in_bend]) > 0.02
    assert lagging_flight(route, np.random.default_rng(1), 0) == []


def test_sampling_places_frames_in_bends_and_on_flights() -> None:
    route = load_route("campus")
    only_bends = SampleConfig(near_obstacle_frac=0.0, flown_frac=0.0, bend_frac=1.0)
    frames = list(sample_frames([route], 40, 2, only_bends, camera=SMALL))
    near = [
        any(
            route.centreline.curvature_at(f.labels.s_m + d) != 0.0
            for d in np.arange(0.0, LabelConfig().far_lookahead_m + 0.5, 0.5)
        )
        for f in frames
    ]
    assert all(near), "bend frames are on an arc or just before one"
    pitch = [f.pose.pitch_rad for f in frames]
    assert min(pitch) < -0.1, "cruise trim tilts the nose down"
    with pytest.raises(ConfigError, match="sum"):
        SampleConfig(near_obstacle_frac=0.5, flown_frac=0.4, bend_frac=0.2)


def test_the_frame_stream_is_endless_seeded_and_fresh() -> None:
    routes = [load_route("campus"), generate_route(3, length_m=200.0)]
    cfg = SampleConfig(texture_variants=1)
    a = list(itertools.islice(stream_frames(routes, 5, 6, cfg, SMALL), 30))
    b = list(itertools.islice(stream_frames(routes, 5, 6, cfg, SMALL), 30))
    assert all(np.array_equal(x.image, y.image) for x, y in zip(a, b, strict=True))
    assert {f.route for f in a} == {"campus", "generated-3"}
    # Three rounds of 6 frames per route: no pose comes twice.
    assert len({(f.pose.north_m, f.pose.east_m) for f in a}) == 30


def test_the_stream_resumes_after_skipped_frames_without_them() -> None:
    routes = [generate_route(3, length_m=120.0), generate_route(4, length_m=120.0)]
    cfg = SampleConfig(texture_variants=1)
    whole = list(itertools.islice(stream_frames(routes, 5, 4, cfg, SMALL), 12))
    for skip in (3, 9):  # inside the first round's group, in the next round
        rest = list(itertools.islice(stream_frames(routes, 5, 4, cfg, SMALL, skip=skip), 12 - skip))
        assert all(
            np.array_equal(x.image, y.image) for x, y in zip(whole[skip:], rest, strict=True)
        )
        assert [f.labels for f in whole[skip:]] == [f.labels for f in rest]


def test_frames_at_visited_poses_and_with_random_looks() -> None:
    from sim.world.camera import DronePose

    route = generate_route(3, length_m=200.0)
    p = route.pose_at(50.0)
    rn, re = p.right
    # A flight that drifted 1.5 m right of the road at s = 50 m.
    drift = DronePose(p.north_m + 1.5 * rn, p.east_m + 1.5 * re, -2.5, p.heading_rad + 0.3)
    cfg = SampleConfig(visited_frac=0.5, random_look_frac=1.0, texture_variants=1)
    frames = list(sample_frames([route], 40, 1, cfg, SMALL, visited={route.name: [drift]}))
    at = [f for f in frames if f.placement == "visited"]
    assert 10 <= len(at) <= 30
    for f in at:
        assert abs(f.labels.s_m - 50.0) < 1.0
        assert abs(f.labels.lateral_offset_m - 1.5) < 0.8  # jittered by sigma 0.15 m
        assert f.labels == labels_for(route, f.pose)  # labelled by geometry, own route
    plain = list(sample_frames([route], 40, 1, SampleConfig(texture_variants=1), SMALL))
    assert {f.placement for f in plain} <= {"obstacle", "flown", "bend", "anywhere"}
    # The random look changes the pixels, not the poses of the other placements.
    assert not np.array_equal(frames[0].image, plain[0].image)
    with pytest.raises(ConfigError, match="random_look_frac"):
        SampleConfig(random_look_frac=1.5)


def test_random_looks_span_the_schema_and_keep_the_road_visible() -> None:
    from sim.world.looks import MIN_EDGE_CONTRAST, random_look
    from sim.world.route import TEXTURE_KINDS
    from sim.world.route_io import TEXTURE_RANGES

    route = load_route("coastline")
    looks = [random_look(route, np.random.default_rng(i)) for i in range(60)]
    kinds = {lk.surface.kind for lk in looks} | {lk.background.kind for lk in looks}
    assert kinds == set(TEXTURE_KINDS)
    for key, (lo, hi) in TEXTURE_RANGES.items():
        values = [getattr(t, key) for lk in looks for t in (lk.surface, lk.background)]
        assert lo <= min(values) and max(values) <= hi
        if key != "joint_spacing_m":
            assert max(values) - min(values) > 0.5 * (hi - lo) or key in ("grain_m", "patch_m")
    grains = [lk.surface.grain_m for lk in looks]
    assert min(grains) < 0.05 and max(grains) > 1.0  # log-uniform over 0.01-5 m
    for lk in looks:
        parse_route(route_to_json(lk))  # every look is a valid route file
        assert lk.centreline == route.centreline and len(lk.obstacles) == len(route.obstacles)
        border = lk.left[0].texture if lk.left else lk.background
        edge_line = lk.markings.edges.style != "none"
        assert abs(lk.surface.brightness - border.brightness) >= MIN_EDGE_CONTRAST or edge_line
