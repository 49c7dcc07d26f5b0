"""Renderer geometry against the pinhole maths, occlusion, determinism, bad input."""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
import pytest

from a3d.errors import ConfigError, InputError
from sim.world.appearance import Appearance
from sim.world.camera import CameraConfig, DronePose
from sim.world.renderer import Renderer
from sim.world.route_io import load_route, parse_route

# A camera at the body's centre, so the expected values below need no mount offsets.
CAM = CameraConfig(mount_forward_m=0.0, mount_down_m=0.0)
ALT = 2.5
SKY_WHITE = Appearance(haze_m=math.inf, sky_horizon=1.0, sky_zenith=1.0)


def _flat(kind: str, brightness: float) -> dict[str, Any]:
    return {"kind": kind, "brightness": brightness, "variation": 0.0}


def straight_route(obstacles: list[dict[str, Any]] | None = None, **extra: Any) -> Any:
    return parse_route(
        {
            "schema": "a3d.route/1",
            "name": "straight",
            "road": {"width_m": 4.0, "surface": _flat("asphalt", 0.2)},
            "centreline": [{"type": "straight", "length_m": 300}],
            "roadside": {"background": _flat("sand", 0.8)},
            "obstacles": obstacles or [],
            **extra,
        },
        "test",
    )


def _crossings(row: np.ndarray, level: float) -> list[float]:
    """Sub-pixel columns where ``row`` crosses ``level``."""
    r = row.astype(float) - level
    idx = np.flatnonzero(np.sign(r[:-1]) != np.sign(r[1:]))
    return [float(i + r[i] / (r[i] - r[i + 1])) for i in idx]


def _edge_columns(v: float, lateral_m: float, cam: CameraConfig = CAM) -> tuple[float, float]:
    """Pinhole maths, independent of the renderer: where the 4 m road's edges cross row v
    for a level camera at ALT, yaw along the road, ``lateral_m`` right of the centre."""
    f, t = cam.focal_px, math.radians(cam.tilt_down_deg)
    y = (v - cam.cy) / f
    k = (math.sin(t) + y * math.cos(t)) / ALT  # 1 / ray length to the ground per unit x
    return cam.cx + f * (-2.0 - lateral_m) * k, cam.cx + f * (2.0 - lateral_m) * k


@pytest.mark.parametrize("lateral_m", [0.0, 1.0, -0.7])
def test_road_edges_at_the_bottom_row(lateral_m: float) -> None:
    r = Renderer(straight_route(), CAM)
    img = r.render(DronePose.level(50.0, lateral_m, 0.0, ALT), Appearance.plain())
    v = CAM.height_px - 1
    found = _crossings(img[v], (0.2 * 255 + 0.8 * 255) / 2)
    expected = [u for u in _edge_columns(v, lateral_m) if 0 <= u <= CAM.width_px - 1]
    assert expected, "an edge must be in view for this test to mean something"
    assert found == pytest.approx(expected, abs=1.0)
    if lateral_m == 0.0:
        assert (found[0] + found[1]) / 2 == pytest.approx(CAM.cx, abs=0.5)


@pytest.mark.parametrize("pitch_rad", [0.0, 0.1, -0.08])
def test_horizon_row_follows_pitch(pitch_rad: float) -> None:
    r = Renderer(straight_route(), CAM)
    img = r.render(DronePose(50.0, 0.0, -ALT, 0.0, pitch_rad, 0.0), SKY_WHITE)
    column = img[:, 30].astype(float)  # a column off the road: sand (204) below sky (255)
    expected = CAM.cy - CAM.focal_px * math.tan(math.radians(CAM.tilt_down_deg) - pitch_rad)
    assert CAM.horizon_row(pitch_rad) == pytest.approx(expected)
    assert column[: int(expected) - 3].min() >= 250
    assert column[int(expected) + 4 :].max() <= 210
    edge = _crossings(column, (255 + 204) / 2)[0]
    assert edge == pytest.approx(expected, abs=2.0)


def test_roll_tilts_the_horizon() -> None:
    r = Renderer(straight_route(), CAM)
    roll = 0.15
    img = r.render(DronePose(50.0, 0.0, -ALT, 0.0, 0.0, roll), SKY_WHITE)
    left = _crossings(img[:, 40].astype(float), 230)[0]
    right = _crossings(img[:, 407].astype(float), 230)[0]
    # Right wing down: the horizon rises on the right, by tan(roll) per column.
    assert (left - right) / (407 - 40) == pytest.approx(math.tan(roll), rel=0.08)


def test_obstacle_top_row_and_occlusion() -> None:
    obstacles = [
        # A black box 12 m ahead (its top above the horizon, against the white sky) ...
        {
            "kind": "box",
            "s_m": 62,
            "offset_m": 0.0,
            "length_m": 0.4,
            "width_m": 2.0,
            "height_m": 5.0,
            "brightness": 0.0,
        },
        # ... in front of a white pole 30 m ahead, taller than the box.
        {
            "kind": "pole",
            "s_m": 80,
            "offset_m": 0.0,
            "radius_m": 0.3,
            "height_m": 12.0,
            "brightness": 1.0,
        },
    ]
    r = Renderer(straight_route(obstacles), CAM)
    img = r.render(
        DronePose.level(50.0, 0.0, 0.0, ALT),
        Appearance(haze_m=math.inf, sky_horizon=0.5, sky_zenith=0.5, ambient=1.0),
    )
    col = img[:, round(CAM.cx)].astype(float)
    f, t = CAM.focal_px, math.radians(CAM.tilt_down_deg)

    def row_of(dist: float, height: float) -> float:
        rel_down = ALT - height  # below the camera
        zc = dist * math.cos(t) + rel_down * math.sin(t)
        yc = -dist * math.sin(t) + rel_down * math.cos(t)
        return CAM.cy + f * yc / zc

    box_top = row_of(62 - 50 - 0.2, 5.0)  # the near face is 0.2 m nearer than the centre
    pole_top = row_of(30.0, 12.0)
    edges = _crossings(col, 64)  # sky 128 -> box 0
    assert edges[0] == pytest.approx(box_top, abs=1.0)
    # The pole is visible above the box (white) and hidden below the box's top.
    assert col[round(pole_top) + 2 : round(box_top) - 2].min() >= 240
    assert col[round(box_top) + 2 : round(box_top) + 40].max() <= 5
    assert _crossings(col, 192)[0] == pytest.approx(pole_top, abs=1.5)


def test_same_seed_same_frame_and_seeds_matter() -> None:
    route = load_route("campus")
    look = Appearance(noise=4.0, blur_px=0.7)
    pose = DronePose.level(20.0, 0.3, 0.05)
    a = Renderer(route, texture_seed=3).render(pose, look, frame_seed=9)
    b = Renderer(route, texture_seed=3).render(pose, look, frame_seed=9)
    assert np.array_equal(a, b)
    c = Renderer(route, texture_seed=3).render(pose, look, frame_seed=10)
    d = Renderer(route, texture_seed=4).render(pose, look, frame_seed=9)
    assert not np.array_equal(a, c)
    assert not np.array_equal(a, d)
    assert a.dtype == np.uint8 and a.shape == (448, 448)


def test_appearance_sample_is_seeded_and_varies() -> None:
    a = Appearance.sample(np.random.default_rng(5))
    assert a == Appearance.sample(np.random.default_rng(5))
    assert a != Appearance.sample(np.random.default_rng(6))
    assert Appearance.sample(np.random.default_rng(5), strength=0.0) == Appearance()


def test_lane_markings_need_448_px() -> None:
    """The dashed centre line 10-25 m ahead stands out at 448 px and is mostly averaged
    away after the model's INTER_LINEAR resize to 112 px."""
    route = parse_route(
        {
            "schema": "a3d.route/1",
            "name": "marked",
            "road": {"width_m": 7.0, "surface": _flat("asphalt", 0.3)},
            "centreline": [{"type": "straight", "length_m": 300}],
            "markings": {"centre": {"style": "solid", "width_m": 0.12}},
        }
    )
    img = Renderer(route, CAM).render(DronePose.level(50.0, 0.0, 0.0, ALT), Appearance.plain())
    small = cv2.resize(img, (112, 112), interpolation=cv2.INTER_LINEAR)
    big_up = cv2.resize(small, (448, 448), interpolation=cv2.INTER_LINEAR)
    f, t = CAM.focal_px, math.radians(CAM.tilt_down_deg)

    def row_at(dist: float) -> int:
        return round(CAM.cy + f * math.tan(math.atan2(ALT, dist) - t))

    rows = range(row_at(25.0), row_at(10.0))
    road = 0.3 * 255

    def contrast(im: np.ndarray) -> float:
        c = round(CAM.cx)
        return float(np.mean([im[v, c - 3 : c + 4].max() - road for v in rows]))

    full, reduced = contrast(img), contrast(big_up)
    assert full > 60, full
    assert reduced < 0.5 * full, (full, reduced)


def test_tunnel_is_dark_inside() -> None:
    r = Renderer(load_route("coastline"))
    route = r.route
    t = route.tunnels[0]

    def frame(s: float) -> np.ndarray:
        p = route.pose_at(s)
        return r.render(DronePose.level(p.north_m, p.east_m, p.heading_rad), Appearance.plain())

    inside = frame((t.s_start_m + t.s_end_m) / 2)
    outside = frame(t.s_start_m - 40)
    assert inside.mean() < 0.6 * outside.mean()


def test_bad_inputs() -> None:
    r = Renderer(straight_route(), CameraConfig(width_px=64, height_px=64))
    with pytest.raises(InputError, match="non-finite"):
        r.render(DronePose(math.nan, 0.0, -2.5, 0.0))
    with pytest.raises(InputError, match="below the ground"):
        r.render(DronePose(10.0, 0.0, 1.0, 0.0))
    with pytest.raises(InputError, match=r"uint8 \[64, 64\]"):
        r.render(DronePose.level(10.0, 0.0, 0.0), out=np.zeros((64, 64), np.float32))
    with pytest.raises(ConfigError, match="width_px"):
        CameraConfig(width_px=1000)
    with pytest.raises(ConfigError, match="hfov_deg"):
        CameraConfig(hfov_deg=0.0)


def test_smaller_resolutions_render() -> None:
    for px in (112, 224):
        cam = CameraConfig(width_px=px, height_px=px)
        img = Renderer(load_route("campus"), cam).render(DronePose.level(10.0, 0.0, 0.0))
        assert img.shape == (px, px)
        assert 30 < img.mean() < 230


def test_a_thin_pole_needs_448_px() -> None:
    """A 12 cm pole 20 m ahead is ~1.3 px wide at 448 px and a fraction of a pixel at
    112 px: the model's INTER_LINEAR resize leaves little of its contrast."""
    pole = {
        "kind": "pole",
        "s_m": 70,
        "offset_m": 0.0,
        "radius_m": 0.06,
        "height_m": 8.0,
        "brightness": 0.0,
    }
    r = Renderer(straight_route([pole]), CAM)
    look = Appearance(haze_m=math.inf, sky_horizon=0.9, sky_zenith=0.9, ambient=1.0)
    img = r.render(DronePose.level(50.0, 0.0, 0.0, ALT), look)
    small = cv2.resize(img, (112, 112), interpolation=cv2.INTER_LINEAR)
    sky = 0.9 * 255
    rows = range(124, 180)  # the pole against the sky: from its top (row 117) to the horizon
    full = float(np.mean([sky - img[v, 215:233].min() for v in rows]))
    reduced = float(np.mean([sky - small[v // 4, 53:59].min() for v in rows]))
    assert full > 100, full
    assert reduced < 0.5 * full, (full, reduced)


def test_texture_variants_change_the_look_not_the_road() -> None:
    from sim.world.appearance import vary_textures

    base = load_route("campus")
    v = vary_textures(base, np.random.default_rng(1))
    assert v.surface != base.surface and v.background != base.background
    assert v.centreline is base.centreline and v.obstacles == base.obstacles
    assert v.road_width_m == base.road_width_m
    pose = DronePose.level(20.0, 0.0, 0.0)
    a = Renderer(base, SMALL_CAM).render(pose, Appearance.plain())
    b = Renderer(v, SMALL_CAM).render(pose, Appearance.plain())
    assert not np.array_equal(a, b)


SMALL_CAM = CameraConfig(width_px=64, height_px=64)


def test_named_appearances() -> None:
    from sim.world.appearance import named_appearance

    assert named_appearance("plain") == Appearance.plain()
    assert named_appearance("default") == Appearance()
    assert named_appearance("random", 3) == named_appearance("random", 3)
    assert named_appearance("random", 3) != named_appearance("random", 4)
    with pytest.raises(ConfigError, match="unknown appearance 'foggy'"):
        named_appearance("foggy")
