"""Seeded training routes: random roads, roadsides and obstacles that validate like files.

``generate_route(seed)`` builds a route description (the same JSON schema as the
shipped files) and parses it, so a generated route is exactly as valid as a hand-written
one and can be saved with :func:`sim.world.route_io.route_to_json`. The same seed always
gives the same route. Training uses seeds ``TRAIN_SEEDS``, evaluation held-out seeds
``EVAL_SEEDS`` (plus the shipped ``campus`` and ``coastline``).

Obstacles stand beside the road or intrude partly into it; the generator keeps a clear
lane of at least ``CLEAR_HALF_WIDTH_M`` either side of the centreline, so a drone that
follows the road well is never blocked (the flight controller slows for obstacles but
does not plan around them); a drifting drone meets them. Intruding obstacles are placed
on straights or on the inside of bends, where the straight-ahead collision corridor of a
well-centred drone does not sweep.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from a3d.errors import ConfigError
from sim.world.camera import DEFAULT_ALTITUDE_M
from sim.world.labels import LabelConfig, corridor_hit
from sim.world.route import Route
from sim.world.route_io import SCHEMA, parse_route
from sim.world.training_looks import road_style, roadside_style

TRAIN_SEEDS = range(0, 1_000_000)
EVAL_SEEDS = range(1_000_000, 2_000_000)
CLEAR_HALF_WIDTH_M = 1.1
_MAX_ATTEMPTS = 40


@dataclass(frozen=True)
class _Shape:
    """How a centreline is drawn: straights, bend radii, how often bends are sharp."""

    straight_m: tuple[float, float] = (12.0, 70.0)
    max_radius_m: float = 90.0
    straight_after_straight: float = 0.35  # else a bend follows a straight
    big_bend: float = 0.4  # share of 60-100 degree bends (the rest 15-60)


ROAD_SHAPE = _Shape()
# Curvy: short straights, radii down to the road's limit and mostly sharp bends, like
# campus paths (6 m radius, 90 degrees); the bends a drone must learn to fly early.
CURVY_SHAPE = _Shape(
    straight_m=(8.0, 35.0), max_radius_m=30.0, straight_after_straight=0.1, big_bend=0.7
)


def _centreline(
    rng: np.random.Generator,
    length_m: float,
    min_radius_m: float,
    clearance_m: float,
    shape: _Shape = ROAD_SHAPE,
) -> list[dict[str, Any]]:
    """Random straights and bends, grown segment by segment, each checked against the
    road so far (it must not come back within ``clearance_m`` of itself)."""
    segs: list[dict[str, Any]] = []
    pts = np.zeros((1, 2))
    s_pts = np.zeros(1)
    n, e, h, s = 0.0, 0.0, 0.0, 0.0
    max_radius = max(shape.max_radius_m, min_radius_m)
    while s < length_m:
        for _ in range(_MAX_ATTEMPTS):
            if (
                not segs
                or segs[-1]["type"] == "arc"
                or rng.random() < shape.straight_after_straight
            ):
                seg = {
                    "type": "straight",
                    "length_m": round(float(rng.uniform(*shape.straight_m)), 1),
                }
            else:
                radius = float(np.exp(rng.uniform(np.log(min_radius_m), np.log(max_radius))))
                big = rng.random() < shape.big_bend
                angle = rng.uniform(60.0, 100.0) if big else rng.uniform(15.0, 60.0)
                # Tight bends are the sharp ones: keep their arc long enough to see.
                angle *= float(rng.choice([-1.0, 1.0]))
                seg = {"type": "arc", "radius_m": round(radius, 1), "angle_deg": round(angle, 1)}
            new_pts, new_s, end = _trace(seg, n, e, h, s)
            if _clear(pts, s_pts, new_pts, new_s, clearance_m):
                break
        else:
            break  # boxed in: end the route here
        segs.append(seg)
        pts = np.vstack([pts, new_pts])
        s_pts = np.concatenate([s_pts, new_s])
        n, e, h, s = end
    return segs


def _trace(
    seg: dict[str, Any], n: float, e: float, h: float, s: float
) -> tuple[np.ndarray, np.ndarray, tuple[float, float, float, float]]:
    if seg["type"] == "straight":
        length = float(seg["length_m"])
        k = 0.0
    else:
        ang = math.radians(float(seg["angle_deg"]))
        length = float(seg["radius_m"]) * abs(ang)
        k = ang / length
    ds = np.linspace(1.0, length, max(2, int(length)))
    if k == 0.0:
        pn, pe, hh = n + ds * math.cos(h), e + ds * math.sin(h), h
    else:
        dh = k * ds
        chord = 2.0 * np.sin(dh / 2.0) / k
        pn, pe = n + chord * np.cos(h + dh / 2.0), e + chord * np.sin(h + dh / 2.0)
        hh = h + k * length
    pts = np.stack([pn, pe], axis=1)
    return pts, s + ds, (float(pn[-1]), float(pe[-1]), hh, s + length)


def _clear(
    pts: np.ndarray, s_pts: np.ndarray, new: np.ndarray, new_s: np.ndarray, c: float
) -> bool:
    d = np.hypot(new[:, None, 0] - pts[None, :, 0], new[:, None, 1] - pts[None, :, 1])
    far_along = np.abs(new_s[:, None] - s_pts[None, :]) > math.pi * c + 4.0
    return not bool(np.any((d < c + 2.0) & far_along))


def _obstacles(
    rng: np.random.Generator,
    segs: list[dict[str, Any]],
    half_width: float,
    length: float,
    bands_left: float,
    bands_right: float,
) -> list[dict[str, Any]]:
    """Roadside rows of trees and posts, and things that intrude into the road's margin."""
    obs: list[dict[str, Any]] = []
    # Straight stretches and the inner side of each bend, as (s0, s1, allowed sides).
    spans: list[tuple[float, float, tuple[int, ...]]] = []
    s = 0.0
    for seg in segs:
        if seg["type"] == "straight":
            span_len = float(seg["length_m"])
            spans.append((s, s + span_len, (-1, 1)))
        else:
            ang = math.radians(float(seg["angle_deg"]))
            span_len = float(seg["radius_m"]) * abs(ang)
            spans.append((s, s + span_len, (1,) if ang > 0 else (-1,)))
        s += span_len
    tree_gap = rng.uniform(8.0, 25.0)
    x = rng.uniform(2.0, tree_gap)
    while x < length - 2.0:
        side = int(rng.choice([-1, 1]))
        reach = bands_right if side > 0 else bands_left
        off = half_width + rng.uniform(1.5, max(1.6, min(reach, 10.0)))
        crown = rng.uniform(1.0, 2.5)
        obs.append(
            {
                "kind": "tree",
                "s_m": round(x, 1),
                "offset_m": round(side * off, 2),
                "crown_radius_m": round(crown, 2),
                "height_m": round(max(2 * crown + 0.5, rng.uniform(4.0, 9.0)), 2),
            }
        )
        x += tree_gap * rng.uniform(0.5, 1.5)
    post_gap = rng.uniform(20.0, 50.0)
    side = int(rng.choice([-1, 1]))
    x = rng.uniform(5.0, post_gap)
    while x < length - 2.0:
        obs.append(
            {
                "kind": "pole",
                "s_m": round(x, 1),
                "offset_m": round(side * (half_width + rng.uniform(0.3, 1.2)), 2),
                "radius_m": round(rng.uniform(0.06, 0.15), 3),
                "height_m": round(rng.uniform(3.0, 7.0), 2),
            }
        )
        x += post_gap
    # Intruders: roughly one every 40 m, on straights or the inside of bends.
    n_in = int(rng.poisson(length / 40.0))
    for _ in range(n_in):
        s0, s1, sides = spans[int(rng.integers(len(spans)))]
        if s1 - s0 < 4.0:
            continue
        x = float(rng.uniform(s0 + 1.0, s1 - 1.0))
        side = int(rng.choice(sides))
        kind = str(
            rng.choice(["pole", "box", "car", "cone", "tree"], p=[0.3, 0.3, 0.15, 0.15, 0.1])
        )
        o: dict[str, Any] = {"kind": kind, "s_m": round(x, 1)}
        if kind in ("pole", "cone", "tree"):
            r = {
                "pole": rng.uniform(0.06, 0.25),
                "cone": rng.uniform(0.12, 0.25),
                "tree": rng.uniform(0.15, 0.35),
            }[kind]
            inner = rng.uniform(CLEAR_HALF_WIDTH_M, half_width + 0.5)
            o["radius_m"] = round(r, 3)
            centre = inner + r
            if kind == "tree":
                crown = rng.uniform(1.0, 2.0)
                o["crown_radius_m"] = round(crown, 2)
                o["height_m"] = round(max(2 * crown + 2.6, rng.uniform(5.0, 8.0)), 2)
                # The crown must not reach the clear lane at flight altitude either.
                centre = max(centre, CLEAR_HALF_WIDTH_M + crown)
            elif kind == "pole":
                o["height_m"] = round(rng.uniform(2.0, 5.0), 2)
        else:
            if kind == "car":
                width, o["yaw_deg"] = 1.8, float(rng.choice([0.0, 180.0]))
            else:
                width = rng.uniform(0.4, 2.0)
                o["length_m"] = round(rng.uniform(0.4, 2.5), 2)
                o["width_m"] = round(width, 2)
                o["height_m"] = round(rng.uniform(0.5, 3.5), 2)
                o["yaw_deg"] = 0.0
            inner = rng.uniform(CLEAR_HALF_WIDTH_M, half_width + 0.3)
            centre = inner + width / 2.0
        o["offset_m"] = round(side * centre, 2)
        o["brightness"] = round(float(rng.uniform(0.15, 0.85)), 2)
        obs.append(o)
    obs.sort(key=lambda d: d["s_m"])
    return obs


def centreline_blockers(route: Route, step_m: float = 0.5) -> dict[int, float]:
    """Obstacles a drone flying the centreline (heading along it) would see in its
    collision corridor: index -> first arc length where it does. Empty for a good route.

    The corridor is straight ahead, so in a tight bend it sweeps over the outer roadside:
    a post there is "ahead" although the road turns away from it.
    """
    cfg = LabelConfig()
    reach = cfg.corridor_length_m + cfg.corridor_half_width_m
    index = {id(o): i for i, o in enumerate(route.obstacles)}
    out: dict[int, float] = {}
    for s in np.arange(0.0, route.length_m, step_m):
        p = route.pose_at(float(s))
        for o in route.obstacles_near(p.north_m, p.east_m, reach):
            i = index[id(o)]
            if i in out:
                continue
            hit = corridor_hit(o, p.north_m, p.east_m, p.heading_rad, DEFAULT_ALTITUDE_M, cfg)
            if math.isfinite(hit):
                out[i] = float(s)
    return out


def clear_the_centreline(
    data: dict[str, Any], origin: str = "<route>", max_shift_m: float = 4.0
) -> dict[str, Any]:
    """A copy of the route description whose along-road obstacles are moved outward
    (0.5 m at a time, up to ``max_shift_m``) until a drone flying the centreline never has
    them in its collision corridor; those that still are (or are placed absolutely) go."""
    d = dict(data)
    obs = [dict(o) for o in d.get("obstacles", [])]
    moved = [0.0] * len(obs)
    while True:
        d["obstacles"] = obs
        blockers = centreline_blockers(parse_route(d, origin))
        if not blockers:
            return d
        keep, keep_moved = [], []
        for i, o in enumerate(obs):
            if i in blockers:
                if "offset_m" not in o or moved[i] + 0.5 > max_shift_m:
                    continue  # cannot be moved clear: leave it out
                side = 1.0 if o["offset_m"] >= 0 else -1.0
                o = {**o, "offset_m": round(o["offset_m"] + side * 0.5, 2)}
                moved[i] += 0.5
            keep.append(o)
            keep_moved.append(moved[i])
        obs, moved = keep, keep_moved


def generate_route_json(
    seed: int, length_m: float | None = None, min_radius_m: float = 8.0, curvy: bool = False
) -> dict[str, Any]:
    """The JSON description of the training route for ``seed`` (see module doc).

    ``curvy`` draws another family (named ``curvy-SEED``, its own random stream):
    :data:`CURVY_SHAPE` bends, ``min_radius_m`` down to the road's half width + 1 m.
    """
    if not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"generate_route: seed must be a non-negative integer, got {seed!r}")
    rng = np.random.default_rng([seed, 20_240_601, 1] if curvy else [seed, 20_240_601])
    length = float(length_m if length_m is not None else rng.uniform(300.0, 700.0))
    if not 30.0 <= length <= 5000.0:
        raise ConfigError(f"generate_route: length_m must be 30..5000 m, got {length}")
    road = road_style(rng)
    roadside = roadside_style(rng, road["surface"]["kind"])
    half = road["width_m"] / 2.0
    left = sum(b["width_m"] for b in roadside["left"])
    right = sum(b["width_m"] for b in roadside["right"])
    clearance = half + max(left, right) + half
    min_radius = max(min_radius_m, half + 1.0)
    name = "curvy" if curvy else "generated"
    family = "curvy, " if curvy else ""
    segs = _centreline(rng, length, min_radius, clearance, CURVY_SHAPE if curvy else ROAD_SHAPE)
    total = 0.0
    for sg in segs:
        total += (
            sg["length_m"]
            if sg["type"] == "straight"
            else (sg["radius_m"] * math.radians(abs(sg["angle_deg"])))
        )
    d: dict[str, Any] = {
        "schema": SCHEMA,
        "name": f"{name}-{seed}",
        "description": f"generated by sim.world.generator ({family}seed {seed})",
        "start": {
            "north_m": 0.0,
            "east_m": 0.0,
            "heading_deg": round(float(rng.uniform(0, 360)), 1),
        },
        "road": {"width_m": road["width_m"], "surface": road["surface"]},
        "centreline": segs,
        "markings": road["markings"],
        "roadside": roadside,
        "obstacles": _obstacles(rng, segs, half, total, left, right),
    }
    if rng.random() < 0.3 and total > 120:
        s0 = float(rng.uniform(20.0, total - 80.0))
        d["shadows"] = [
            {
                "s_start_m": round(s0, 1),
                "s_end_m": round(s0 + rng.uniform(10, 50), 1),
                "darkness": round(float(rng.uniform(0.3, 0.6)), 2),
                "left_m": round(float(rng.uniform(3, 15)), 1),
                "right_m": round(float(rng.uniform(3, 15)), 1),
            }
        ]
    if rng.random() < 0.2:
        straights = [
            (i, sg) for i, sg in enumerate(segs) if sg["type"] == "straight" and sg["length_m"] > 40
        ]
        if straights:
            i, sg = straights[int(rng.integers(len(straights)))]
            s_start = sum(
                x["length_m"]
                if x["type"] == "straight"
                else x["radius_m"] * math.radians(abs(x["angle_deg"]))
                for x in segs[:i]
            )
            a = s_start + 5.0
            b = s_start + sg["length_m"] - 5.0
            d["tunnels"] = [
                {
                    "s_start_m": round(a, 1),
                    "s_end_m": round(b, 1),
                    "height_m": round(float(rng.uniform(4.5, 7.0)), 1),
                    "brightness": round(float(rng.uniform(0.2, 0.45)), 2),
                }
            ]
            d["obstacles"] = [o for o in d["obstacles"] if not a - 3 <= o["s_m"] <= b + 3]
    return clear_the_centreline(d, f"{name}-{seed}")


def generate_route(
    seed: int, length_m: float | None = None, min_radius_m: float = 8.0, curvy: bool = False
) -> Route:
    """The training route for ``seed``: 300-700 m (or ``length_m``) of random road."""
    d = generate_route_json(seed, length_m, min_radius_m, curvy)
    return parse_route(d, str(d["name"]))


def training_routes(count: int, first_seed: int = 0) -> list[Route]:
    return [generate_route(TRAIN_SEEDS[first_seed + i]) for i in range(count)]


def curvy_training_routes(
    count: int, first_seed: int = 0, min_radius_m: float = 4.0
) -> list[Route]:
    """Curvy routes (``curvy-SEED``, training seeds): tight, mostly sharp bends."""
    return [
        generate_route(TRAIN_SEEDS[first_seed + i], min_radius_m=min_radius_m, curvy=True)
        for i in range(count)
    ]


def evaluation_routes(count: int, first_seed: int = 0) -> list[Route]:
    """Held-out generated routes (seeds disjoint from training)."""
    return [generate_route(EVAL_SEEDS[first_seed + i]) for i in range(count)]


def curvy_evaluation_routes(
    count: int, first_seed: int = 0, min_radius_m: float = 4.0
) -> list[Route]:
    """Held-out curvy routes (``curvy-SEED`` with seeds disjoint from training)."""
    return [
        generate_route(EVAL_SEEDS[first_seed + i], min_radius_m=min_radius_m, curvy=True)
        for i in range(count)
    ]


def other_look_routes(count: int, first_seed: int = 100) -> list[Route]:
    """Held-out routes that look unlike the generator's: held-out seeds from
    ``EVAL_SEEDS[first_seed]`` on (100 by default: other roads than
    :func:`evaluation_routes`'), alternately road and curvy families, each with a random
    look over the whole route schema (:func:`sim.world.looks.random_look`, its own
    seed), named ``look-SEED``."""
    import dataclasses

    from sim.world.looks import random_look

    out = []
    for i in range(count):
        seed = EVAL_SEEDS[first_seed + i]
        curvy = i % 2 == 1
        base = generate_route(seed, min_radius_m=4.0 if curvy else 8.0, curvy=curvy)
        look = random_look(base, np.random.default_rng([seed, 20_240_602]))
        out.append(dataclasses.replace(look, name=f"look-{seed}"))
    return out
