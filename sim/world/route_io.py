"""Route files: JSON, schema ``a3d.route/1`` (documented in ``docs/routes.md``).

``load_route("campus")`` loads a shipped route (package data in ``sim/world/routes``);
``load_route("path/to/file.json")`` loads a file. Every schema violation raises
:class:`a3d.errors.ConfigError` naming the file and the field, e.g.
``my.json: centreline[3].radius_m: expected a number > 0, got -5``.
"""

from __future__ import annotations

import json
import math
from dataclasses import fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from a3d.errors import ConfigError
from a3d.json_files import check_bounds, read_text_bounded
from sim.world.geometry import Centreline, Pose2D
from sim.world.json_fields import Fields
from sim.world.route import (
    OBSTACLE_KINDS,
    TEXTURE_KINDS,
    Band,
    LineMarking,
    Markings,
    Obstacle,
    Route,
    Shadow,
    TextureSpec,
    Tunnel,
)

SCHEMA = "a3d.route/1"
_ROUTES_PACKAGE = "sim.world.routes"

# Bounds of a route, checked before anything is built from it: far beyond a flight on
# one battery (a PX4 Vision flies ~20 min), far below what exhausts a desk's memory (the
# world is built along the whole road: ~5 MB per km, and time per km to check it).
MAX_ROUTE_LENGTH_M = 50_000.0
MAX_SEGMENTS = 10_000
MAX_OBSTACLES = 20_000
MAX_SPANS = 1_000  # tunnels, shadows, roadside bands: each list
MAX_ROUTE_FILE_BYTES = 16 << 20

# Sizes an obstacle kind gets when the file does not give them (metres).
OBSTACLE_DEFAULTS: dict[str, dict[str, float]] = {
    "pole": {"radius_m": 0.12, "height_m": 4.0, "brightness": 0.55},
    "box": {"length_m": 1.0, "width_m": 1.0, "height_m": 1.0, "brightness": 0.5},
    "tree": {"radius_m": 0.18, "crown_radius_m": 1.6, "height_m": 6.0, "brightness": 0.3},
    "car": {"length_m": 4.3, "width_m": 1.8, "height_m": 1.5, "brightness": 0.45},
    "cone": {"radius_m": 0.18, "height_m": 0.7, "brightness": 0.75},
}

# Default look of each texture kind (overridden by the file's parameters).
TEXTURE_DEFAULTS: dict[str, dict[str, float]] = {
    "asphalt": {"brightness": 0.33, "variation": 0.10, "grain_m": 0.04, "patch_m": 5.0},
    "concrete": {
        "brightness": 0.62,
        "variation": 0.08,
        "grain_m": 0.04,
        "patch_m": 4.0,
        "joint_spacing_m": 2.0,
        "joint_darkness": 0.35,
    },
    "grass": {"brightness": 0.42, "variation": 0.16, "grain_m": 0.08, "patch_m": 3.0},
    "gravel": {"brightness": 0.52, "variation": 0.25, "grain_m": 0.06, "patch_m": 4.0},
    "sand": {"brightness": 0.72, "variation": 0.08, "grain_m": 0.1, "patch_m": 8.0},
    "soil": {"brightness": 0.38, "variation": 0.18, "grain_m": 0.12, "patch_m": 5.0},
    "water": {"brightness": 0.22, "variation": 0.12, "grain_m": 0.5, "patch_m": 12.0},
}


# The range every texture parameter may take in a route file (inclusive bounds).
TEXTURE_RANGES: dict[str, tuple[float, float]] = {
    "brightness": (0.0, 1.0),
    "variation": (0.0, 1.0),
    "grain_m": (0.01, 5.0),
    "patch_m": (0.5, 100.0),
    "joint_spacing_m": (0.0, 20.0),
    "joint_darkness": (0.0, 1.0),
}
LINE_STYLES: tuple[str, ...] = ("none", "solid", "dashed")
# Line markings: the lower bounds, and the upper bound of the width (dash, gap and inset
# are open above; an edge line's inset must stay below half the road width).
LINE_WIDTH_RANGE_M = (0.02, 1.0)
LINE_DASH_MIN_M = 0.1
LINE_GAP_MIN_M = 0.1


def _texture(origin: str, path: str, obj: Any) -> TextureSpec:
    known = {f.name for f in fields(TextureSpec)}
    f = Fields(origin, path, obj, known)
    kind = f.text("kind", choices=TEXTURE_KINDS)
    d = TEXTURE_DEFAULTS[kind]
    defaults = {"joint_spacing_m": 0.0, "joint_darkness": 0.3, **d}
    values = {
        key: f.num(key, defaults[key], lo=lo, hi=hi) for key, (lo, hi) in TEXTURE_RANGES.items()
    }
    return TextureSpec(kind=kind, **values)


def _line(origin: str, path: str, obj: Any, default_style: str) -> LineMarking:
    known = {fl.name for fl in fields(LineMarking)}
    f = Fields(origin, path, obj, known)
    d = LineMarking()
    return LineMarking(
        style=f.text("style", default_style, choices=LINE_STYLES),
        width_m=f.num("width_m", d.width_m, lo=LINE_WIDTH_RANGE_M[0], hi=LINE_WIDTH_RANGE_M[1]),
        brightness=f.num("brightness", d.brightness, lo=0.0, hi=1.0),
        dash_m=f.num("dash_m", d.dash_m, lo=LINE_DASH_MIN_M, lo_open=False),
        gap_m=f.num("gap_m", d.gap_m, lo=LINE_GAP_MIN_M),
        inset_m=f.num("inset_m", d.inset_m, lo=0.0),
    )


def _segments(origin: str, raw: list[Any]) -> list[tuple[float, float]]:
    if not raw:
        raise ConfigError(f"{origin}: centreline: needs at least one segment")
    out: list[tuple[float, float]] = []
    for i, seg in enumerate(raw):
        path = f"centreline[{i}]"
        if not isinstance(seg, dict):
            raise ConfigError(f"{origin}: {path}: expected a JSON object")
        kind = seg.get("type")
        if kind == "straight":
            f = Fields(origin, path, seg, {"type", "length_m"})
            length = f.num("length_m", lo=0.0, lo_open=True, hi=MAX_ROUTE_LENGTH_M)
            out.append((length, 0.0))
        elif kind == "arc":
            f = Fields(origin, path, seg, {"type", "radius_m", "angle_deg"})
            radius = f.num("radius_m", lo=0.0, lo_open=True, hi=MAX_ROUTE_LENGTH_M)
            angle = f.num("angle_deg", lo=-359.0, hi=359.0)
            if angle == 0.0:
                raise f.error("an arc needs a non-zero angle (use a straight)", "angle_deg")
            out.append((radius * math.radians(abs(angle)), math.radians(angle)))
        else:
            raise ConfigError(f"{origin}: {path}.type: expected 'straight' or 'arc', got {kind!r}")
    total = sum(length for length, _ in out)
    if total > MAX_ROUTE_LENGTH_M:
        raise ConfigError(
            f"{origin}: centreline: {total:,.0f} m long; a route is at most "
            f"{MAX_ROUTE_LENGTH_M:,.0f} m"
        )
    return out


def _obstacle(origin: str, path: str, obj: Any, cl: Centreline) -> Obstacle:
    known = {
        "kind",
        "s_m",
        "offset_m",
        "north_m",
        "east_m",
        "radius_m",
        "length_m",
        "width_m",
        "height_m",
        "yaw_deg",
        "crown_radius_m",
        "brightness",
    }
    f = Fields(origin, path, obj, known)
    kind = f.text("kind", choices=OBSTACLE_KINDS)
    d = OBSTACLE_DEFAULTS[kind]
    along = f.has("s_m") or f.has("offset_m")
    absolute = f.has("north_m") or f.has("east_m")
    if along == absolute:
        raise f.error("give either s_m and offset_m (along the road) or north_m and east_m", None)
    yaw = math.radians(f.num("yaw_deg", 0.0, lo=-360.0, hi=360.0))
    if along:
        s = f.num("s_m", lo=0.0, hi=cl.length_m)
        offset = f.num("offset_m", 0.0)
        p = cl.pose_at(s)
        rn, re = p.right
        north, east = p.north_m + offset * rn, p.east_m + offset * re
        yaw += p.heading_rad  # along the road, yaw_deg is relative to the road's heading
    else:
        s, offset = math.nan, math.nan
        north, east = f.num("north_m"), f.num("east_m")
    round_kind = kind in ("pole", "tree", "cone")
    for key in ("length_m", "width_m") if round_kind else ("radius_m", "crown_radius_m"):
        if f.has(key):
            raise f.error(f"a {kind} has no {key}", key)
    if kind != "tree" and f.has("crown_radius_m"):
        raise f.error(f"a {kind} has no crown_radius_m", "crown_radius_m")

    def size(key: str, lo: float, applies: bool) -> float:
        return f.num(key, d.get(key, 0.0), lo=lo, hi=50.0) if applies else 0.0

    obstacle = Obstacle(
        kind=kind,
        north_m=north,
        east_m=east,
        height_m=f.num("height_m", d["height_m"], lo=0.05, hi=50.0),
        radius_m=size("radius_m", 0.01, round_kind),
        length_m=size("length_m", 0.05, not round_kind),
        width_m=size("width_m", 0.05, not round_kind),
        yaw_rad=yaw,
        crown_radius_m=size("crown_radius_m", 0.0, kind == "tree"),
        brightness=f.num("brightness", d["brightness"], lo=0.0, hi=1.0),
        s_m=s,
        offset_m=offset,
    )
    if kind == "tree" and obstacle.crown_radius_m * 2.0 > obstacle.height_m:
        raise f.error("a tree's crown (2 x crown_radius_m) must fit below its height_m", None)
    return obstacle


def _span(f: Fields, length: float) -> tuple[float, float]:
    s0 = f.num("s_start_m", lo=0.0, hi=length)
    s1 = f.num("s_end_m", lo=0.0, hi=length)
    if s1 <= s0:
        raise f.error(f"must be greater than s_start_m ({s0:g}), got {s1:g}", "s_end_m")
    return s0, s1


def _check_self_clearance(origin: str, cl: Centreline, clearance_m: float) -> None:
    """Fail when the road comes back within ``clearance_m`` of itself: the ground map
    would overlap two stretches and a position would belong to both."""
    step = 1.0
    s = np.arange(0.0, cl.length_m, step)
    ne = cl.sample_ne(s)
    # Two points count as "the same stretch" when they are closer along the road than
    # a half circle around the clearance; anything else must stay apart.
    gap_s = math.pi * clearance_m + 2.0 * step
    bad = first_close_pair(s, ne, clearance_m, gap_s)
    if bad is not None:
        a, b = bad
        d = math.hypot(*(ne[a] - ne[b]))
        raise ConfigError(
            f"{origin}: centreline: the road passes within {d:.1f} m of itself "
            f"(s = {s[a]:.0f} m and s = {s[b]:.0f} m); keep stretches at least "
            f"{clearance_m:.1f} m apart (road plus roadside bands)"
        )


def first_close_pair(
    s: np.ndarray, ne: np.ndarray, within_m: float, apart_s: float
) -> tuple[int, int] | None:
    """The first (i, j), by i then j, of points closer than ``within_m`` whose ``s``
    differ by more than ``apart_s``; None if there is none.

    Points are binned into square cells of side ``within_m``, so a close pair is in the
    same or a neighbouring cell: the work grows with the points and their neighbours,
    not with the square of the points (a 50 km route is 50,000 points).
    """
    n = len(s)
    if n == 0:
        return None
    cell = np.floor(ne / within_m).astype(np.int64)
    cell -= cell.min(axis=0) - 1  # >= 1, so a neighbour (-1) is >= 0
    width = int(cell[:, 1].max()) + 2
    key = cell[:, 0] * width + cell[:, 1]
    order = np.argsort(key, kind="stable")  # within a cell: ascending i
    sorted_key = key[order]
    offsets = [dn * width + de for dn in (-1, 0, 1) for de in (-1, 0, 1)]
    spans = []  # per neighbour cell: where its points start in ``order``, and how many
    for off in offsets:
        lo = np.searchsorted(sorted_key, key + off, "left")
        spans.append((lo, np.searchsorted(sorted_key, key + off, "right") - lo))
    # Chunks of i with at most MAX_PAIRS candidate pairs, so that even a road wound
    # into one spot (every point in a few cells: n^2 pairs) never holds them all.
    per_point = np.sum([c for _, c in spans], axis=0)
    done = np.cumsum(per_point)
    i0 = 0
    while i0 < n:
        base = done[i0 - 1] if i0 else 0
        i1 = max(i0 + 1, int(np.searchsorted(done, base + _MAX_PAIRS, "right")))
        ii, jj = [], []
        for lo, counts in spans:
            c = counts[i0:i1]
            total = int(c.sum())
            if total:
                ii.append(np.repeat(np.arange(i0, i1), c))
                start = np.repeat(lo[i0:i1] - (np.cumsum(c) - c), c)
                jj.append(order[start + np.arange(total)])
        i0 = i1
        if not ii:
            continue
        i, j = np.concatenate(ii), np.concatenate(jj)
        close = (np.abs(s[i] - s[j]) > apart_s) & (
            np.hypot(ne[i, 0] - ne[j, 0], ne[i, 1] - ne[j, 1]) < within_m
        )
        if close.any():
            i, j = i[close], j[close]
            k = int(np.lexsort((j, i))[0])
            return int(i[k]), int(j[k])
    return None


_MAX_PAIRS = 2_000_000


def parse_route(data: Any, origin: str = "<route>") -> Route:
    """Validate a route's JSON object and build the :class:`Route`."""
    top = Fields(
        origin,
        "",
        data,
        {
            "schema",
            "name",
            "description",
            "start",
            "road",
            "centreline",
            "markings",
            "roadside",
            "obstacles",
            "tunnels",
            "shadows",
        },
    )
    schema = top.text("schema")
    if schema != SCHEMA:
        raise top.error(f"expected {SCHEMA!r}, got {schema!r}", "schema")
    name = top.text("name")
    if not name:
        raise top.error("must not be empty", "name")

    start_f = Fields(
        origin, "start", top.obj.get("start", {}), {"north_m", "east_m", "heading_deg"}
    )
    start = Pose2D(
        start_f.num("north_m", 0.0),
        start_f.num("east_m", 0.0),
        math.radians(start_f.num("heading_deg", 0.0, lo=-360.0, hi=360.0)),
    )
    cl = Centreline(
        start, _segments(origin, top.items("centreline", required=True, most=MAX_SEGMENTS))
    )

    if not top.has("road"):
        raise top.error("missing (an object with width_m and surface)", "road")
    road = Fields(origin, "road", top.obj["road"], {"width_m", "surface"})
    width = road.num("width_m", lo=1.0, hi=30.0)
    if not road.has("surface"):
        raise road.error("missing (a texture object)", "surface")
    surface = _texture(origin, "road.surface", road.obj["surface"])
    min_radius = min((p.radius_m for p in cl.primitives if p.is_arc), default=math.inf)
    if min_radius < width / 2.0 + 0.5:
        raise ConfigError(
            f"{origin}: centreline: an arc of radius {min_radius:g} m is too tight for a "
            f"road {width:g} m wide (radius must exceed half the width plus 0.5 m)"
        )

    mk = Fields(origin, "markings", top.obj.get("markings", {}), {"centre", "edges"})
    markings = Markings(
        centre=_line(origin, "markings.centre", mk.obj.get("centre", {}), "none"),
        edges=_line(origin, "markings.edges", mk.obj.get("edges", {}), "none"),
    )
    if markings.edges.style != "none" and markings.edges.inset_m >= width / 2.0:
        raise ConfigError(f"{origin}: markings.edges.inset_m: must be below half the road width")

    side = Fields(origin, "roadside", top.obj.get("roadside", {}), {"left", "right", "background"})
    bands: dict[str, tuple[Band, ...]] = {}
    for key in ("left", "right"):
        out = []
        for i, b in enumerate(side.items(key, most=MAX_SPANS)):
            bf = Fields(origin, f"roadside.{key}[{i}]", b, {"width_m", "texture"})
            if not bf.has("texture"):
                raise bf.error("missing (a texture object)", "texture")
            out.append(
                Band(
                    bf.num("width_m", lo=0.0, lo_open=True, hi=200.0),
                    _texture(origin, f"roadside.{key}[{i}].texture", bf.obj["texture"]),
                )
            )
        bands[key] = tuple(out)
    background = _texture(
        origin, "roadside.background", side.obj.get("background", {"kind": "grass"})
    )

    obstacles = tuple(
        _obstacle(origin, f"obstacles[{i}]", o, cl)
        for i, o in enumerate(top.items("obstacles", most=MAX_OBSTACLES))
    )
    tunnels = []
    for i, t in enumerate(top.items("tunnels", most=MAX_SPANS)):
        tf = Fields(
            origin,
            f"tunnels[{i}]",
            t,
            {"s_start_m", "s_end_m", "height_m", "wall_offset_m", "brightness"},
        )
        s0, s1 = _span(tf, cl.length_m)
        tunnels.append(
            Tunnel(
                s0,
                s1,
                tf.num("height_m", 5.0, lo=3.0, hi=30.0),
                tf.num("wall_offset_m", 1.0, lo=0.2, hi=20.0),
                tf.num("brightness", 0.3, lo=0.0, hi=1.0),
            )
        )
    shadows = []
    for i, sh in enumerate(top.items("shadows", most=MAX_SPANS)):
        sf = Fields(
            origin, f"shadows[{i}]", sh, {"s_start_m", "s_end_m", "darkness", "left_m", "right_m"}
        )
        s0, s1 = _span(sf, cl.length_m)
        shadows.append(
            Shadow(
                s0,
                s1,
                sf.num("darkness", 0.5, lo=0.0, hi=1.0),
                sf.num("left_m", 8.0, lo=0.0),
                sf.num("right_m", 8.0, lo=0.0),
            )
        )

    route = Route(
        name=name,
        centreline=cl,
        road_width_m=width,
        surface=surface,
        markings=markings,
        left=bands["left"],
        right=bands["right"],
        background=background,
        obstacles=obstacles,
        tunnels=tuple(tunnels),
        shadows=tuple(shadows),
        description=top.text("description", ""),
        source=origin,
    )
    left, right = route.roadside_extent_m
    _check_self_clearance(origin, cl, max(left, right) + width / 2.0)
    return route


def shipped_routes() -> list[str]:
    """Names of the routes that ship with the package."""
    root = resources.files(_ROUTES_PACKAGE)
    return sorted(p.name.removesuffix(".json") for p in root.iterdir() if p.name.endswith(".json"))


def load_route(name_or_path: str | Path) -> Route:
    """A shipped route by name (``campus``, ``coastline``) or a route file by path."""
    text_name = str(name_or_path)
    if isinstance(name_or_path, str) and "/" not in text_name and not text_name.endswith(".json"):
        res = resources.files(_ROUTES_PACKAGE) / f"{text_name}.json"
        if not res.is_file():
            raise ConfigError(
                f"unknown route {text_name!r}; shipped routes: {', '.join(shipped_routes())} "
                "(or give a path to a route file)"
            )
        return _parse_text(res.read_text(encoding="utf-8"), f"{text_name}.json")
    path = Path(name_or_path)
    return _parse_text(read_text_bounded(path, "route file", MAX_ROUTE_FILE_BYTES), str(path))


def _parse_text(text: str, origin: str) -> Route:
    check_bounds(text, origin)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{origin}:{exc.lineno}:{exc.colno}: invalid JSON: {exc.msg}") from None
    return parse_route(data, origin)


def _texture_json(t: TextureSpec) -> dict[str, Any]:
    return {f.name: getattr(t, f.name) for f in fields(TextureSpec)}


def _line_json(m: LineMarking) -> dict[str, Any]:
    return {f.name: getattr(m, f.name) for f in fields(LineMarking)}


def route_to_json(route: Route) -> dict[str, Any]:
    """The route as a schema-valid JSON object (``parse_route`` reads it back)."""
    segs: list[dict[str, Any]] = []
    for p in route.centreline.primitives:
        if p.is_arc:
            segs.append(
                {"type": "arc", "radius_m": p.radius_m, "angle_deg": math.degrees(p.angle_rad)}
            )
        else:
            segs.append({"type": "straight", "length_m": p.length_m})
    obstacles: list[dict[str, Any]] = []
    for o in route.obstacles:
        d: dict[str, Any] = {"kind": o.kind}
        if math.isnan(o.s_m):
            d.update(north_m=o.north_m, east_m=o.east_m, yaw_deg=math.degrees(o.yaw_rad))
        else:
            road_yaw = route.pose_at(o.s_m).heading_rad
            d.update(s_m=o.s_m, offset_m=o.offset_m, yaw_deg=math.degrees(o.yaw_rad - road_yaw))
        d["height_m"] = o.height_m
        if o.is_round:
            d["radius_m"] = o.radius_m
        else:
            d.update(length_m=o.length_m, width_m=o.width_m)
        if o.kind == "tree":
            d["crown_radius_m"] = o.crown_radius_m
        d["brightness"] = o.brightness
        obstacles.append(d)
    start = route.start_pose
    return {
        "schema": SCHEMA,
        "name": route.name,
        "description": route.description,
        "start": {
            "north_m": start.north_m,
            "east_m": start.east_m,
            "heading_deg": math.degrees(start.heading_rad),
        },
        "road": {"width_m": route.road_width_m, "surface": _texture_json(route.surface)},
        "centreline": segs,
        "markings": {
            "centre": _line_json(route.markings.centre),
            "edges": _line_json(route.markings.edges),
        },
        "roadside": {
            "left": [
                {"width_m": b.width_m, "texture": _texture_json(b.texture)} for b in route.left
            ],
            "right": [
                {"width_m": b.width_m, "texture": _texture_json(b.texture)} for b in route.right
            ],
            "background": _texture_json(route.background),
        },
        "obstacles": obstacles,
        "tunnels": [
            {
                "s_start_m": t.s_start_m,
                "s_end_m": t.s_end_m,
                "height_m": t.height_m,
                "wall_offset_m": t.wall_offset_m,
                "brightness": t.brightness,
            }
            for t in route.tunnels
        ],
        "shadows": [
            {
                "s_start_m": s.s_start_m,
                "s_end_m": s.s_end_m,
                "darkness": s.darkness,
                "left_m": s.left_m,
                "right_m": s.right_m,
            }
            for s in route.shadows
        ],
    }
