"""Roads drawn on a map: a GPX track or a QGroundControl plan as a centreline.

A field user draws the road they want flown (a GPX track from any mapping tool, or the
waypoints of a QGroundControl ``.plan``) instead of writing a route file. The points are
geodetic; they are projected into a local north/east frame around the first point (or a
given origin) with PX4's own projection (:class:`a3d.geo.GeoOrigin`), and the polyline
becomes a smooth :class:`~sim.world.geometry.Centreline`
(:func:`sim.world.polyline.centreline_from_points`, ``sigma_m``: a drawn road's corners
rounded over about that many metres). A drawing carries no road width and no look: the
width is given, the look is a plain default (the labels need only the geometry).

GPX: the points of every ``trk/trkseg/trkpt`` in order, else of ``rte/rtept``, else the
``wpt`` list. Plan: the mission's simple items that have a position (waypoint, spline
waypoint, take-off, land), in order; a survey or other complex item is refused (it is a
pattern, not a road).
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from a3d.errors import ConfigError
from a3d.geo import GeoOrigin
from sim.world.geometry import Centreline
from sim.world.polyline import centreline_from_points
from sim.world.route import LineMarking, Markings, Route, TextureSpec
from sim.world.route_io import TEXTURE_DEFAULTS, load_route

DRAWN_SUFFIXES = (".gpx", ".plan")
DEFAULT_DRAWN_SIGMA_M = 1.0
# MAVLink commands of plan items whose position is a point of the path.
_PATH_COMMANDS = {16: "waypoint", 82: "spline waypoint", 22: "take-off", 21: "land"}


@dataclass(frozen=True)
class CentrelineRoute:
    """A route for labelling, how it came (``file``: a route file; ``drawn``: on a map;
    ``flown``: the track of flights), and the geodetic origin of its frame when it has one
    (None: it is in the flights' local frame)."""

    route: Route
    origin: GeoOrigin | None = None
    kind: str = "file"

    @property
    def geodetic(self) -> bool:
        return self.origin is not None


def gpx_points(text: str, origin_name: str) -> list[tuple[float, float]]:
    """(lat, lon) of a GPX document's track, else route, else waypoints."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise ConfigError(f"{origin_name}: not a GPX (XML) file: {exc}") from None
    if not root.tag.endswith("gpx"):
        raise ConfigError(f"{origin_name}: not a GPX file (root element {root.tag!r})")

    def local(tag: str) -> str:
        return tag.rsplit("}", 1)[-1]

    groups: dict[str, list[ET.Element]] = {"trkpt": [], "rtept": [], "wpt": []}
    for el in root.iter():
        name = local(el.tag)
        if name in groups:
            groups[name].append(el)
    for kind in ("trkpt", "rtept", "wpt"):
        if groups[kind]:
            out = []
            for i, el in enumerate(groups[kind]):
                try:
                    out.append((float(el.attrib["lat"]), float(el.attrib["lon"])))
                except (KeyError, ValueError):
                    raise ConfigError(
                        f"{origin_name}: {kind} {i} has no numeric lat and lon attributes"
                    ) from None
            return out
    raise ConfigError(f"{origin_name}: the GPX file holds no track, route or waypoint points")


def plan_points(data: Any, origin_name: str) -> list[tuple[float, float]]:
    """(lat, lon) of a QGroundControl plan's positioned simple mission items."""
    if not isinstance(data, dict) or data.get("fileType") != "Plan":
        raise ConfigError(f'{origin_name}: not a QGroundControl plan (no "fileType": "Plan")')
    mission = data.get("mission")
    items = mission.get("items") if isinstance(mission, dict) else None
    if not isinstance(items, list):
        raise ConfigError(f"{origin_name}: mission.items: missing (a list of mission items)")
    out = []
    for i, item in enumerate(items):
        if not isinstance(item, dict):
            raise ConfigError(f"{origin_name}: mission.items[{i}]: expected a JSON object")
        if item.get("type") != "SimpleItem":
            raise ConfigError(
                f"{origin_name}: mission.items[{i}]: a {item.get('complexItemType', 'complex')} "
                "item is a pattern, not a road; draw the road as waypoints"
            )
        if item.get("command") not in _PATH_COMMANDS:
            continue  # speed changes, camera triggers ...: no position
        params = item.get("params")
        if not isinstance(params, list) or len(params) < 6:
            raise ConfigError(f"{origin_name}: mission.items[{i}].params: expected 7 numbers")
        lat, lon = params[4], params[5]
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in (lat, lon)):
            raise ConfigError(f"{origin_name}: mission.items[{i}]: latitude/longitude missing")
        if lat == 0 and lon == 0:
            continue  # a take-off or land item "here": no point of its own
        out.append((float(lat), float(lon)))
    if len(out) < 2:
        raise ConfigError(
            f"{origin_name}: the plan has {len(out)} positioned waypoint(s); a road needs 2 or more"
        )
    return out


def drawn_route(
    path: Path,
    road_width_m: float,
    sigma_m: float = DEFAULT_DRAWN_SIGMA_M,
    origin: GeoOrigin | None = None,
) -> CentrelineRoute:
    """The road of a ``.gpx`` or ``.plan`` file, in a local frame around ``origin``
    (default: its first point)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None
    if path.suffix.lower() == ".gpx":
        latlon = gpx_points(text, str(path))
    else:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{path}:{exc.lineno}:{exc.colno}: invalid JSON: {exc.msg}") from None
        latlon = plan_points(data, str(path))
    for lat, lon in latlon:
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise ConfigError(f"{path}: latitude {lat} / longitude {lon} out of range")
    geo = origin or GeoOrigin(latlon[0][0], latlon[0][1], 0.0)
    ne = np.array([geo.to_local(lat, lon, 0.0)[:2] for lat, lon in latlon])
    cl = centreline_from_points(ne, sigma_m)
    return CentrelineRoute(plain_route(path.stem, cl, road_width_m, str(path)), geo, "drawn")


def plain_route(name: str, centreline: Centreline, road_width_m: float, source: str) -> Route:
    """A route of only a centreline and a width (a default look: nothing renders it)."""
    if not (math.isfinite(road_width_m) and 1.0 <= road_width_m <= 30.0):
        raise ConfigError(f"road width must be 1-30 m, got {road_width_m:g}")
    asphalt = TextureSpec("asphalt", **TEXTURE_DEFAULTS["asphalt"])
    return Route(
        name=name,
        centreline=centreline,
        road_width_m=road_width_m,
        surface=asphalt,
        markings=Markings(LineMarking(), LineMarking()),
        left=(),
        right=(),
        background=TextureSpec("grass", **TEXTURE_DEFAULTS["grass"]),
        source=source,
    )


def centreline_route(
    name_or_path: str | Path,
    road_width_m: float | None = None,
    sigma_m: float = DEFAULT_DRAWN_SIGMA_M,
) -> CentrelineRoute:
    """A route file (``a3d.route/1`` JSON, or a shipped route's name) as it is, or a
    drawn road (``.gpx``, ``.plan``) of ``road_width_m`` (required for those)."""
    path = Path(name_or_path)
    if path.suffix.lower() in DRAWN_SUFFIXES:
        if road_width_m is None:
            raise ConfigError(f"{path}: a drawn road has no width; give --road-width-m")
        return drawn_route(path, road_width_m, sigma_m)
    return CentrelineRoute(load_route(name_or_path))
