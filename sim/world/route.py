"""A route: the road's centreline and what lies on and beside it.

This module is the data model and the geometric questions a flight asks of it (where am
I along the road, am I off it, did I hit something). Route files are read by
:mod:`sim.world.route_io`; their schema is documented in ``docs/routes.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from sim.world.geometry import Centreline, Pose2D, Projection

# Texture kinds the renderer can synthesise (see sim.world.textures for the recipes).
TEXTURE_KINDS: tuple[str, ...] = (
    "asphalt",
    "concrete",
    "grass",
    "gravel",
    "sand",
    "soil",
    "water",
)

OBSTACLE_KINDS: tuple[str, ...] = ("pole", "box", "tree", "car", "cone")
ROUND_KINDS: frozenset[str] = frozenset({"pole", "tree", "cone"})

# Default drone radius for collision checks: the PX4 Vision is ~0.5 m across the props.
DRONE_RADIUS_M = 0.3


@dataclass(frozen=True)
class TextureSpec:
    """A named texture recipe and its parameters (all optional in a route file)."""

    kind: str
    brightness: float = 0.5  # mean albedo, 0 (black) .. 1 (white)
    variation: float = 0.15  # amplitude of the texture's noise, 0 .. 1
    grain_m: float = 0.08  # size of the finest pattern (stones, grass blades, grain)
    patch_m: float = 6.0  # size of the large, low-contrast patches (wear, moisture)
    joint_spacing_m: float = 0.0  # concrete: slab length/width; 0 = no joints
    joint_darkness: float = 0.3  # concrete: how much darker a joint is, 0 .. 1


@dataclass(frozen=True)
class Band:
    """A strip of one texture beside the road (from the road edge outward)."""

    width_m: float
    texture: TextureSpec


@dataclass(frozen=True)
class LineMarking:
    """A painted line: ``style`` is ``none``, ``solid`` or ``dashed``."""

    style: str = "none"
    width_m: float = 0.12
    brightness: float = 0.9
    dash_m: float = 3.0
    gap_m: float = 6.0
    inset_m: float = 0.25  # edge lines: distance of the line's centre inside the road edge


@dataclass(frozen=True)
class Markings:
    centre: LineMarking = LineMarking()
    edges: LineMarking = LineMarking()


@dataclass(frozen=True)
class Obstacle:
    """An upright obstacle standing on the ground.

    Round kinds (pole, tree, cone) have a circular footprint of ``radius_m``; box and
    car are oriented rectangles ``length_m`` (along ``yaw_rad``) by ``width_m``. A tree
    is a trunk of ``radius_m`` with a spherical crown of ``crown_radius_m`` at its top.
    """

    kind: str
    north_m: float
    east_m: float
    height_m: float
    radius_m: float = 0.0
    length_m: float = 0.0
    width_m: float = 0.0
    yaw_rad: float = 0.0
    crown_radius_m: float = 0.0
    brightness: float = 0.5
    s_m: float = math.nan  # where it was placed along the road (NaN if absolute)
    offset_m: float = math.nan  # its lateral offset from the centreline then

    @property
    def is_round(self) -> bool:
        return self.kind in ROUND_KINDS

    def half_extent_at(self, altitude_m: float) -> float | None:
        """Horizontal radius of a round obstacle's cross-section at ``altitude_m``.

        For box and car: 0 inside the height band (use :meth:`distance_to`). None above
        the obstacle (or below ground): nothing there to hit.
        """
        if altitude_m < 0.0 or altitude_m > self.height_m:
            return None
        if self.kind == "tree" and self.crown_radius_m > 0.0:
            zc = self.height_m - self.crown_radius_m
            dz = altitude_m - zc
            if abs(dz) < self.crown_radius_m:
                return max(self.radius_m, math.sqrt(self.crown_radius_m**2 - dz**2))
            return self.radius_m
        if self.kind == "cone":
            return self.radius_m * (1.0 - altitude_m / self.height_m)
        if self.is_round:
            return self.radius_m
        return 0.0

    def distance_to(self, north_m: float, east_m: float, altitude_m: float) -> float:
        """Horizontal distance from a point to the obstacle's cross-section at that
        altitude (negative inside); inf when the obstacle does not reach that altitude."""
        ext = self.half_extent_at(altitude_m)
        if ext is None:
            return math.inf
        dn, de = north_m - self.north_m, east_m - self.east_m
        if self.is_round:
            return math.hypot(dn, de) - ext
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        along = abs(dn * c + de * s) - self.length_m / 2.0
        across = abs(-dn * s + de * c) - self.width_m / 2.0
        outside = math.hypot(max(along, 0.0), max(across, 0.0))
        return outside if outside > 0.0 else max(along, across)

    def footprint_polygon(self, n_sides: int = 12) -> np.ndarray:
        """[K, 2] (north, east) outline of the ground footprint (crown for a tree)."""
        if self.is_round:
            r = self.crown_radius_m if self.kind == "tree" else self.radius_m
            a = np.linspace(0.0, 2.0 * math.pi, n_sides, endpoint=False)
            return np.stack([self.north_m + r * np.cos(a), self.east_m + r * np.sin(a)], 1)
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        hl, hw = self.length_m / 2.0, self.width_m / 2.0
        corners = [(hl, -hw), (hl, hw), (-hl, hw), (-hl, -hw)]
        return np.array(
            [(self.north_m + a * c - b * s, self.east_m + a * s + b * c) for a, b in corners]
        )


@dataclass(frozen=True)
class Tunnel:
    """A covered stretch: walls beside the road and a ceiling, dark inside."""

    s_start_m: float
    s_end_m: float
    height_m: float = 5.0
    wall_offset_m: float = 1.0  # walls stand this far outside the road edge
    brightness: float = 0.3  # light level inside, relative to daylight


@dataclass(frozen=True)
class Shadow:
    """A shadowed stretch of ground (trees, a bridge, a cliff)."""

    s_start_m: float
    s_end_m: float
    darkness: float = 0.5  # 0 = no shadow, 1 = black
    left_m: float = 8.0  # extent to the left of the centreline
    right_m: float = 8.0  # extent to the right


class FlightEnd(Enum):
    """Why a flight along a route would stop at a point (NONE: it goes on)."""

    NONE = "none"
    OFF_ROAD = "off_road"
    COLLISION = "collision"
    FINISHED = "finished"


@dataclass(frozen=True)
class RouteCheck:
    projection: Projection
    end: FlightEnd
    obstacle: Obstacle | None  # the obstacle hit, for COLLISION


@dataclass(frozen=True)
class Route:
    """A road to fly along: geometry, appearance and obstacles."""

    name: str
    centreline: Centreline
    road_width_m: float
    surface: TextureSpec
    markings: Markings
    left: tuple[Band, ...]
    right: tuple[Band, ...]
    background: TextureSpec
    obstacles: tuple[Obstacle, ...] = ()
    tunnels: tuple[Tunnel, ...] = ()
    shadows: tuple[Shadow, ...] = ()
    description: str = ""
    source: str = ""  # the file it came from, or how it was generated
    _obstacle_ne: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        ne = np.array([(o.north_m, o.east_m) for o in self.obstacles]).reshape(-1, 2)
        object.__setattr__(self, "_obstacle_ne", ne)

    # -- geometry API used by the runner, the labels and the dataset ---------------------
    @property
    def length_m(self) -> float:
        return self.centreline.length_m

    @property
    def half_width_m(self) -> float:
        return self.road_width_m / 2.0

    @property
    def start_pose(self) -> Pose2D:
        return self.centreline.start

    def pose_at(self, s_m: float) -> Pose2D:
        return self.centreline.pose_at(s_m)

    def project(self, north_m: float, east_m: float, s_hint_m: float | None = None) -> Projection:
        """(s, lateral offset right positive, centreline heading) of the closest road
        point; see :meth:`Centreline.project` for ``s_hint_m``."""
        return self.centreline.project(north_m, east_m, s_hint_m)

    def is_off_road(self, north_m: float, east_m: float, s_hint_m: float | None = None) -> bool:
        return abs(self.project(north_m, east_m, s_hint_m).lateral_m) > self.half_width_m

    def obstacles_near(self, north_m: float, east_m: float, within_m: float) -> list[Obstacle]:
        """Obstacles whose reference point lies within ``within_m`` (plus their size)."""
        if not self.obstacles:
            return []
        d = np.hypot(self._obstacle_ne[:, 0] - north_m, self._obstacle_ne[:, 1] - east_m)
        out = []
        for i in np.flatnonzero(d <= within_m + 6.0):
            o = self.obstacles[int(i)]
            if d[i] - max(o.radius_m, o.crown_radius_m, o.length_m, o.width_m) <= within_m:
                out.append(o)
        return out

    def collision(
        self, north_m: float, east_m: float, altitude_m: float, radius_m: float = DRONE_RADIUS_M
    ) -> Obstacle | None:
        """The obstacle a drone of ``radius_m`` at this point would touch, if any."""
        for o in self.obstacles_near(north_m, east_m, radius_m):
            if o.distance_to(north_m, east_m, altitude_m) < radius_m:
                return o
        return None

    def check(
        self,
        north_m: float,
        east_m: float,
        altitude_m: float,
        s_hint_m: float | None = None,
        radius_m: float = DRONE_RADIUS_M,
        finish_margin_m: float = 1.0,
    ) -> RouteCheck:
        """Whether a flight ends at this point: a collision, off the road (|lateral| >
        half the road width), or within ``finish_margin_m`` of the route's end."""
        proj = self.project(north_m, east_m, s_hint_m)
        hit = self.collision(north_m, east_m, altitude_m, radius_m)
        if hit is not None:
            return RouteCheck(proj, FlightEnd.COLLISION, hit)
        if abs(proj.lateral_m) > self.half_width_m:
            return RouteCheck(proj, FlightEnd.OFF_ROAD, None)
        if proj.s_m >= self.length_m - finish_margin_m:
            return RouteCheck(proj, FlightEnd.FINISHED, None)
        return RouteCheck(proj, FlightEnd.NONE, None)

    def in_tunnel(self, s_m: float) -> Tunnel | None:
        for t in self.tunnels:
            if t.s_start_m <= s_m <= t.s_end_m:
                return t
        return None

    @property
    def roadside_extent_m(self) -> tuple[float, float]:
        """(left, right) distance from the centreline to the outer edge of the bands."""
        hw = self.half_width_m
        return (
            hw + sum(b.width_m for b in self.left),
            hw + sum(b.width_m for b in self.right),
        )
