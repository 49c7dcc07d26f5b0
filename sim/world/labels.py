"""Ground-truth labels from geometry: steering angle and collision, DroNet style.

Steering (rad, right positive, clipped to +-pi/2): the blend of the angles from the
drone's heading to two points on the centreline beyond the drone's own projection,
``(1 - w) * angle(near) + w * angle(far)`` with the near point ``lookahead_m`` (8 m) and
the far point ``far_lookahead_m`` (16 m) ahead, ``w = far_weight`` (0.5). At the 3 m/s
design speed (``v_max``) these are 2.7 s and 5.3 s of flight ahead:

* The near point is farther than the drone flies during a decision's latency and the
  command law's filter lag (~1 s with an offloaded decision): pursuing a point inside
  that lag overshoots. A drone flying the 5 m label perfectly but with the latencies of
  offloading wove off the campus route; 8 m is damped (a 1 m lateral error gives about
  0.09 rad of correction, a yaw error e gives -e).
* The far point turns the drone before a bend: 16 m ahead it is in the bend while the
  drone is still on the straight, so a decision that arrives late (or not at all for a
  second when the link drops) already carries the turn. It is also what makes the label
  depend on the far, thin part of the image (the road 10-20 m ahead, where lane markings
  are a pixel or two wide at 448 px and below a pixel at 112 px).
* On an arc each angle is half the angle its point subtends: ``(8 + 16) / 4R`` = 0.3
  rad on a 20 m radius, more than the 0.15 rad a 3 m/s drone needs at a yaw gain of
  1/s, so it keeps to the inside rather than drifting out of tight bends.

Collision: 1 when an obstacle that reaches the drone's altitude band intrudes into the
flight corridor straight ahead of the drone, ``corridor_length_m`` long (6 m: a little
over a second at the 5 m/s cruise, the time the v = v_max (1 - p) controller needs to
brake) and ``corridor_half_width_m`` to each side (0.6 m: the drone's 0.3 m radius plus as
much again of margin). The corridor follows the drone's heading, i.e. what the middle of
the image shows, so the label is a function of what the camera sees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from a3d.errors import ConfigError
from sim.world.camera import DronePose
from sim.world.geometry import wrap_angle
from sim.world.route import Obstacle, Route

STEERING_LIMIT_RAD = math.pi / 2


@dataclass(frozen=True)
class LabelConfig:
    lookahead_m: float = 8.0  # the near look-ahead point
    far_lookahead_m: float = 16.0  # the far look-ahead point
    far_weight: float = 0.5  # share of the far point's angle in the steering label
    corridor_length_m: float = 6.0
    corridor_half_width_m: float = 0.6
    # The drone's vertical extent counted as "at its altitude" (half its height + margin).
    altitude_band_m: float = 0.3

    def __post_init__(self) -> None:
        positive = ("lookahead_m", "far_lookahead_m", "corridor_length_m", "corridor_half_width_m")
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"labels: {name} must be > 0, got {value}")
        if not 0.0 <= self.far_weight <= 1.0:
            raise ConfigError(f"labels: far_weight must be within [0, 1], got {self.far_weight}")
        if not self.altitude_band_m >= 0.0:
            raise ConfigError(f"labels: altitude_band_m must be >= 0, got {self.altitude_band_m}")


@dataclass(frozen=True)
class Labels:
    steering_rad: float
    collision: int  # 0 or 1
    s_m: float  # progress along the route (the projection of the drone's position)
    lateral_offset_m: float  # right of the centreline positive
    heading_error_rad: float  # drone yaw minus centreline heading (right positive)
    obstacle_distance_m: float  # along the corridor to the first intruding obstacle; inf
    # lateral_offset_m in the road's half widths (0 on the centreline, +-1 at its edges):
    # where the drone is on the road whatever the road's width (a training target).
    lateral_offset_frac: float


def steering_label(
    route: Route,
    north_m: float,
    east_m: float,
    yaw_rad: float,
    s_hint_m: float | None = None,
    config: LabelConfig | None = None,
) -> float:
    cfg = config or LabelConfig()
    proj = route.project(north_m, east_m, s_hint_m)
    return _steer(route, north_m, east_m, yaw_rad, proj.s_m, cfg)


def _bearing(route: Route, n: float, e: float, yaw: float, s: float) -> float:
    """Angle from the heading ``yaw`` to the centreline point at arc length ``s``."""
    target = route.pose_at(s)
    return wrap_angle(math.atan2(target.east_m - e, target.north_m - n) - yaw)


def _steer(route: Route, n: float, e: float, yaw: float, s: float, cfg: LabelConfig) -> float:
    a = _bearing(route, n, e, yaw, s + cfg.lookahead_m)
    if cfg.far_weight > 0.0:
        far = _bearing(route, n, e, yaw, s + cfg.far_lookahead_m)
        # Blend on the near angle's side of the circle, so that a drone facing backwards
        # (near ~ +pi, far ~ -pi) does not average to "straight on".
        a += cfg.far_weight * wrap_angle(far - a)
    return min(max(a, -STEERING_LIMIT_RAD), STEERING_LIMIT_RAD)


def corridor_hit(
    o: Obstacle,
    north_m: float,
    east_m: float,
    yaw_rad: float,
    altitude_m: float,
    cfg: LabelConfig,
) -> float:
    """Distance along the corridor at which ``o`` intrudes into it (inf if it does not)."""
    ext = [
        o.half_extent_at(a)
        for a in (altitude_m - cfg.altitude_band_m, altitude_m, altitude_m + cfg.altitude_band_m)
    ]
    radii = [x for x in ext if x is not None]
    if not radii:
        return math.inf
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    dn, de = o.north_m - north_m, o.east_m - east_m
    x, y = dn * c + de * s, -dn * s + de * c  # obstacle centre: forward, right
    length, hw = cfg.corridor_length_m, cfg.corridor_half_width_m
    if o.is_round:
        r = max(radii)
        # Distance from the circle's centre to the corridor rectangle [0, L] x [-hw, hw].
        gx = max(0.0 - x, 0.0, x - length)
        gy = max(abs(y) - hw, 0.0)
        if math.hypot(gx, gy) >= r:
            return math.inf
        return max(x - math.sqrt(max(r * r - max(abs(y) - hw, 0.0) ** 2, 0.0)), 0.0)
    # Oriented rectangle vs the corridor rectangle: separating axis test.
    rel = o.yaw_rad - yaw_rad
    cr, sr = math.cos(rel), math.sin(rel)
    hl, hwo = o.length_m / 2.0, o.width_m / 2.0
    corners = [
        (x + a * cr - b * sr, y + a * sr + b * cr)
        for a, b in ((hl, hwo), (hl, -hwo), (-hl, hwo), (-hl, -hwo))
    ]
    xs = [p[0] for p in corners]
    ys = [p[1] for p in corners]
    if max(xs) <= 0.0 or min(xs) >= length or max(ys) <= -hw or min(ys) >= hw:
        return math.inf
    corridor = [(0.0, -hw), (0.0, hw), (length, -hw), (length, hw)]
    for ax, ay in ((cr, sr), (-sr, cr)):
        proj_o = [(px - x) * ax + (py - y) * ay for px, py in corners]
        proj_c = [(px - x) * ax + (py - y) * ay for px, py in corridor]
        if max(proj_o) <= min(proj_c) or max(proj_c) <= min(proj_o):
            return math.inf
    inside = [px for px, py in corners if 0.0 <= px <= length and -hw <= py <= hw]
    return max(min(inside), 0.0) if inside else max(min(xs), 0.0)


def labels_for(
    route: Route,
    pose: DronePose,
    s_hint_m: float | None = None,
    config: LabelConfig | None = None,
) -> Labels:
    """Steering and collision labels (and where the drone is) for a drone pose."""
    cfg = config or LabelConfig()
    proj = route.project(pose.north_m, pose.east_m, s_hint_m)
    steer = _steer(route, pose.north_m, pose.east_m, pose.yaw_rad, proj.s_m, cfg)
    reach = cfg.corridor_length_m + cfg.corridor_half_width_m
    first = math.inf
    for o in route.obstacles_near(pose.north_m, pose.east_m, reach):
        first = min(
            first, corridor_hit(o, pose.north_m, pose.east_m, pose.yaw_rad, pose.altitude_m, cfg)
        )
    return Labels(
        steering_rad=steer,
        collision=int(math.isfinite(first)),
        s_m=proj.s_m,
        lateral_offset_m=proj.lateral_m,
        heading_error_rad=wrap_angle(pose.yaw_rad - proj.heading_rad),
        obstacle_distance_m=first,
        lateral_offset_frac=proj.lateral_m / route.half_width_m,
    )
