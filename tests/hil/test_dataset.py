"""Dataset sampling, shards on disk, recorded flights, and the route generator."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from a3d.errors import ConfigError, InputError
from hil.world.camera import CameraConfig
from hil.world.dataset import SampleConfig, fly_route, read_shard, sample_frames, write_dataset
from hil.world.generator import (
    centreline_blockers,
    evaluation_routes,
    generate_route,
    generate_route_json,
    training_routes,
)
from hil.world.route_io import load_route, parse_route, route_to_json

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
    # Recovery: the label steers back against the offset and the heading error.
    assert np.corrcoef(steer, -(head + lat / 5.0))[0, 1] > 0.8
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
