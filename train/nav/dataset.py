"""Training and evaluation frames for the navigation model.

* :func:`sample_frames` - frames at random places along routes, with lateral and heading
  perturbations (so the model learns to recover, not only to follow), near-obstacle,
  lagging-flight and bend placements (so collisions and bends are not rare), randomised
  appearance and texture variants; each with its geometric labels. In memory, an
  iterator; :func:`stream_frames` an endless one over many routes.

Shards on disk are :mod:`train.nav.shards`; recorded flights along a route's centreline
are :mod:`train.scheduler.recorded_flight`.

Everything is seeded: the same arguments give the same frames, byte for byte.
Training uses :func:`sim.world.generator.training_routes`; evaluation uses held-out
seeds (:func:`~sim.world.generator.evaluation_routes`) plus ``campus`` and ``coastline``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from a3d.errors import ConfigError
from sim.dynamics import GRAVITY_M_S2, MultirotorConfig
from sim.world.appearance import Appearance, vary_textures
from sim.world.camera import DEFAULT_ALTITUDE_M, CameraConfig, DronePose
from sim.world.geometry import wrap_angle
from sim.world.labels import LabelConfig, Labels, labels_for, steering_label
from sim.world.looks import random_look
from sim.world.renderer import Renderer
from sim.world.route import Route
from sim.world.route_io import load_route

# How many routes are rendered at once (each holds its own map cache, ~40 MB).
_ACTIVE_ROUTES = 4
# The air drag of the simulated airframe: what the velocity loop tilts the nose down for.
_DRAG_PER_S = MultirotorConfig().drag_per_s


@dataclass(frozen=True)
class SampleConfig:
    """How frames are placed along routes and how they look.

    Each frame is placed one of four ways: before an obstacle (``near_obstacle_frac``),
    on a simulated lagging flight (``flown_frac``, see :func:`lagging_flight`), in or
    just before a bend (``bend_frac``), or anywhere along the route (the rest); the last
    two get the lateral and heading perturbations below.
    """

    lateral_sigma_frac: float = 0.35  # normal lateral offsets, sigma as a fraction of half width
    uniform_frac: float = 0.35  # share of frames with offsets uniform over the whole road
    max_lateral_frac: float = 0.95  # offsets stay within this fraction of the half width
    heading_sigma_rad: float = 0.22
    max_heading_rad: float = 0.9
    altitude_m: float = DEFAULT_ALTITUDE_M
    altitude_jitter_m: float = 0.4
    attitude_sigma_rad: float = 0.04  # pitch and roll
    # The nose-down trim of a drone cruising at a speed uniform in [0, this] (the velocity
    # loop tilts against the air drag: 0.11 rad at 3 m/s), added to the pitch.
    cruise_speed_max_m_s: float = 4.5
    near_obstacle_frac: float = 0.35  # frames placed 1-10 m before an obstacle in reach
    flown_frac: float = 0.25  # frames on simulated lagging flights
    bend_frac: float = 0.2  # frames on an arc or up to the far look-ahead before it
    appearance_strength: float = 1.0  # 0: the default look for every frame (max 1.5)
    texture_variants: int = 2  # looks of the ground per route (each re-rasterises the map)
    texture_strength: float = 1.0
    # Share of the route variants whose look is drawn over the whole route schema
    # (sim.world.looks.random_look) instead of the route's own look or a perturbation.
    random_look_frac: float = 0.0
    # Frames at poses a model's own flights visited (DAgger; ``visited`` of
    # sample_frames), on the routes that have such poses; the other placements share
    # the rest in their proportions. Jittered by these sigmas.
    visited_frac: float = 0.0
    visited_lateral_sigma_m: float = 0.15
    visited_heading_sigma_rad: float = 0.05

    def __post_init__(self) -> None:
        shares = (self.near_obstacle_frac, self.flown_frac, self.bend_frac)
        if min(shares) < 0.0 or sum(shares) > 1.0 + 1e-9:
            raise ConfigError(
                "dataset: near_obstacle_frac, flown_frac and bend_frac must be >= 0 and sum "
                f"to at most 1, got {shares}"
            )
        for name in ("random_look_frac", "visited_frac"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(
                    f"dataset: {name} must be within [0, 1], got {getattr(self, name)}"
                )


# How a frame was placed (Frame.placement), in SampleConfig's order.
PLACEMENTS: tuple[str, ...] = ("obstacle", "flown", "bend", "anywhere", "visited")


@dataclass(frozen=True)
class Frame:
    image: NDArray[np.uint8]
    labels: Labels
    pose: DronePose
    route: str
    texture_variant: int
    appearance: Appearance
    placement: str = "anywhere"  # one of PLACEMENTS


@dataclass
class _Job:
    route: Route
    variant: int
    seed: int
    n: int
    visited: Sequence[DronePose] = ()
    renderer: Renderer | None = field(default=None, repr=False)


def as_routes(routes: Sequence[Route | str]) -> list[Route]:
    out = [load_route(r) if isinstance(r, str) else r for r in routes]
    if not out:
        raise ConfigError("dataset: give at least one route")
    names = [r.name for r in out]
    if len(set(names)) != len(names):
        raise ConfigError(f"dataset: route names must be unique, got {names}")
    return out


def _allocate(total: int, weights: list[float]) -> list[int]:
    w = np.asarray(weights, float)
    raw = total * w / w.sum()
    n = np.floor(raw).astype(int)
    for i in np.argsort(-(raw - n))[: total - int(n.sum())]:
        n[i] += 1
    return [int(x) for x in n]


def _reachable_obstacles(route: Route, altitude_m: float, max_lateral_m: float) -> list[int]:
    """Obstacles at flight altitude that a drone still over the road can run into."""
    out = []
    reach = max_lateral_m + LabelConfig().corridor_half_width_m
    for i, o in enumerate(route.obstacles):
        ext = o.half_extent_at(altitude_m)
        if ext is None:
            continue
        size = ext if o.is_round else math.hypot(o.length_m, o.width_m) / 2.0
        if abs(route.project(o.north_m, o.east_m).lateral_m) - size < reach:
            out.append(i)
    return out


@dataclass(frozen=True)
class LagConfig:
    """The drones of :func:`lagging_flight`: DroNet's command law on a late, weak model.

    Each flight draws a speed, a decision latency (decisions back to back, applied one
    latency after their frame), a gain of the "model" on the true label (below 1: the
    under-steering of a model that has not learnt its bends), a slowly drifting bias and
    a yaw gain. The law filters each decision (theta = (1 - b) theta + b theta_k, b = 0.5)
    and yaws at ``yaw_gain * theta``, clipped, as ``onboard.core.command_law`` does.
    """

    speed_m_s: tuple[float, float] = (1.5, 4.5)
    latency_s: tuple[float, float] = (0.1, 0.9)
    model_gain: tuple[float, float] = (0.4, 1.15)
    bias_sigma_rad: float = 0.06
    yaw_gain_per_s: tuple[float, float] = (0.7, 1.5)
    beta_yaw: float = 0.5
    yaw_rate_max_rad_s: float = math.radians(60.0)
    duration_s: float = 25.0  # a flight restarts after this or on leaving the road
    step_s: float = 0.05


def lagging_flight(
    route: Route,
    rng: np.random.Generator,
    n_poses: int,
    labels: LabelConfig | None = None,
    lag: LagConfig | None = None,
    altitude_m: float = DEFAULT_ALTITUDE_M,
) -> list[tuple[float, DronePose]]:
    """``n_poses`` (s, pose) pairs visited by drones flying ``route`` on late, weak
    decisions (see :class:`LagConfig`): the outward drift and lagging heading of a drone
    in a bend, the overshoot after it, the weave of a late loop on a straight. Flights
    start anywhere along the route and end on leaving the road (its last poses, the
    ones a model most needs to recover from, are kept) or after ``duration_s``."""
    lab = labels or LabelConfig()
    c = lag or LagConfig()
    hw = route.half_width_m
    visited: list[tuple[float, DronePose]] = []
    # Poses are recorded every step; keep about one in four so one flight does not
    # dominate (neighbouring poses are near duplicates).
    keep_every = 4
    if n_poses <= 0:
        return []
    flights = 0
    while len(visited) < n_poses * keep_every:
        flights += 1
        if flights > 100 + 10 * n_poses:
            raise ConfigError(f"dataset: {route.name} is too short for lagging flights")
        v = float(rng.uniform(*c.speed_m_s))
        latency = float(rng.uniform(*c.latency_s))
        gain = float(rng.uniform(*c.model_gain))
        k_yaw = float(rng.uniform(*c.yaw_gain_per_s))
        s = float(rng.uniform(0.0, max(route.length_m - 10.0, 0.0)))
        p = route.pose_at(s)
        rn, re = p.right
        lat0 = float(rng.normal(0.0, 0.2 * hw))
        n, e = p.north_m + lat0 * rn, p.east_m + lat0 * re
        yaw = p.heading_rad + float(rng.normal(0.0, 0.1))
        theta = bias = rate = 0.0
        pending: list[tuple[float, float]] = []  # (apply time, decision)
        next_capture = 0.0
        t = 0.0
        while t < c.duration_s and s < route.length_m:
            if t >= next_capture:
                bias = 0.8 * bias + 0.6 * c.bias_sigma_rad * float(rng.normal())
                true = steering_label(route, n, e, yaw, s_hint_m=s, config=lab)
                pending.append((t + latency, gain * true + bias))
                next_capture = t + latency
            while pending and pending[0][0] <= t:
                theta = (1.0 - c.beta_yaw) * theta + c.beta_yaw * pending.pop(0)[1]
            rate = min(max(k_yaw * theta, -c.yaw_rate_max_rad_s), c.yaw_rate_max_rad_s)
            yaw += rate * c.step_s
            n += v * math.cos(yaw) * c.step_s
            e += v * math.sin(yaw) * c.step_s
            t += c.step_s
            proj = route.project(n, e, s)
            s = proj.s_m
            if abs(proj.lateral_m) > hw:
                break
            pose = DronePose(
                n,
                e,
                -altitude_m,
                wrap_angle(yaw),
                -math.atan(_DRAG_PER_S * v / GRAVITY_M_S2),  # nose down against the drag
                math.atan(v * rate / GRAVITY_M_S2),  # banked into the turn
            )
            visited.append((s, pose))
    pick = rng.choice(len(visited), size=n_poses, replace=False)
    return [visited[int(i)] for i in np.sort(pick)]


def _bend_s(route: Route, rng: np.random.Generator, before_m: float) -> float | None:
    """An arc length on an arc or up to ``before_m`` before it (arcs weighted by that span)."""
    arcs = [p for p in route.centreline.primitives if p.is_arc]
    if not arcs:
        return None
    spans = np.array([a.length_m + before_m for a in arcs])
    a = arcs[int(rng.choice(len(arcs), p=spans / spans.sum()))]
    return a.s0_m - before_m + float(rng.uniform(0.0, a.length_m + before_m))


def _visited_pose(
    route: Route, poses: Sequence[DronePose], rng: np.random.Generator, cfg: SampleConfig
) -> tuple[float, DronePose]:
    """One of a flight's visited poses, moved sideways and turned a little."""
    v = poses[int(rng.integers(len(poses)))]
    s = route.project(v.north_m, v.east_m).s_m
    rn, re = route.pose_at(s).right
    lat = float(rng.normal(0.0, cfg.visited_lateral_sigma_m))
    yaw = v.yaw_rad + float(rng.normal(0.0, cfg.visited_heading_sigma_rad))
    pose = DronePose(
        v.north_m + lat * rn,
        v.east_m + lat * re,
        v.down_m,
        wrap_angle(yaw),
        v.pitch_rad,
        v.roll_rad,
    )
    return s, pose


def _plan(job: _Job, cfg: SampleConfig, labels: LabelConfig) -> list[tuple[DronePose, int, int]]:
    """(pose, frame seed, placement) for one (route, variant), sorted along the route (the
    map cache follows)."""
    rng = np.random.default_rng([job.seed, 1])
    route = job.route
    hw = route.half_width_m
    tall = _reachable_obstacles(route, cfg.altitude_m, cfg.max_lateral_frac * hw)
    shares = [
        cfg.near_obstacle_frac if tall else 0.0,
        cfg.flown_frac,
        cfg.bend_frac,
    ]
    shares.append(1.0 - sum(shares))
    visited = cfg.visited_frac if job.visited else 0.0
    if visited > 0.0:  # only then a fifth kind: the default streams stay as they were
        shares = [(1.0 - visited) * x for x in shares] + [visited]
    kinds = rng.choice(len(shares), size=job.n, p=shares)
    flown = lagging_flight(
        route, np.random.default_rng([job.seed, 7]), int(np.sum(kinds == 1)), labels
    )
    visit_rng = np.random.default_rng([job.seed, 11])
    poses: list[tuple[float, DronePose, int]] = []
    for kind in kinds:
        if kind == 4:
            poses.append((*_visited_pose(route, job.visited, visit_rng, cfg), 4))
            continue
        alt = cfg.altitude_m + float(rng.uniform(-1.0, 1.0)) * cfg.altitude_jitter_m
        if kind == 1:
            s, fp = flown.pop()
            poses.append(
                (
                    s,
                    DronePose(
                        fp.north_m,
                        fp.east_m,
                        -alt,
                        fp.yaw_rad,
                        fp.pitch_rad + float(rng.normal(0.0, 0.5 * cfg.attitude_sigma_rad)),
                        fp.roll_rad + float(rng.normal(0.0, 0.5 * cfg.attitude_sigma_rad)),
                    ),
                    1,
                )
            )
            continue
        if kind == 0:
            o = route.obstacles[tall[int(rng.integers(len(tall)))]]
            proj = route.project(o.north_m, o.east_m)
            s = proj.s_m - float(rng.uniform(1.0, 10.0))
            lat = proj.lateral_m + float(rng.uniform(-1.0, 1.0))
            yaw_err = float(rng.normal(0.0, 0.1))
        else:
            bend = _bend_s(route, rng, labels.far_lookahead_m) if kind == 2 else None
            s = bend if bend is not None else float(rng.uniform(0.0, route.length_m))
            if rng.random() < cfg.uniform_frac:
                lat = float(rng.uniform(-1.0, 1.0)) * cfg.max_lateral_frac * hw
            else:
                lat = float(rng.normal(0.0, cfg.lateral_sigma_frac * hw))
            yaw_err = float(rng.normal(0.0, cfg.heading_sigma_rad))
        lim = cfg.max_lateral_frac * hw
        lat = min(max(lat, -lim), lim)
        yaw_err = min(max(yaw_err, -cfg.max_heading_rad), cfg.max_heading_rad)
        s = min(max(s, 0.0), route.length_m)
        p = route.pose_at(s)
        rn, re = p.right
        trim = math.atan(
            _DRAG_PER_S * float(rng.uniform(0.0, cfg.cruise_speed_max_m_s)) / GRAVITY_M_S2
        )
        pose = DronePose(
            p.north_m + lat * rn,
            p.east_m + lat * re,
            -alt,
            p.heading_rad + yaw_err,
            float(rng.normal(0.0, cfg.attitude_sigma_rad)) - trim,
            float(rng.normal(0.0, cfg.attitude_sigma_rad)),
        )
        poses.append((s, pose, int(kind)))
    poses.sort(key=lambda sp: sp[0])
    return [(pose, int(rng.integers(0, 2**31 - 1)), kind) for _, pose, kind in poses]


def _look(job: _Job, cfg: SampleConfig) -> Route:
    """The route as variant ``job.variant`` looks: its own look (variant 0), perturbed
    textures, or (a ``random_look_frac`` share of the variants) a random look."""
    if cfg.random_look_frac > 0.0:
        look_rng = np.random.default_rng([job.seed, 5])
        if look_rng.random() < cfg.random_look_frac:
            return random_look(job.route, look_rng)
    if job.variant > 0:
        return vary_textures(job.route, np.random.default_rng([job.seed, 3]), cfg.texture_strength)
    return job.route


def sample_frames(
    routes: Sequence[Route | str],
    n_frames: int,
    seed: int,
    config: SampleConfig | None = None,
    camera: CameraConfig | None = None,
    labels: LabelConfig | None = None,
    visited: Mapping[str, Sequence[DronePose]] | None = None,
    skip: int = 0,
) -> Iterator[Frame]:
    """``n_frames`` labelled frames spread over ``routes`` by length (see module doc).

    Frames come grouped a few routes at a time, in increasing arc length within each
    route (so the map cache is reused); shuffle before training. ``visited`` (route
    name -> poses a model's flights went through) adds ``config.visited_frac`` of frames
    there. The first ``skip`` frames are planned but neither rendered nor yielded: the
    sequence resumes where a run that took ``skip`` frames stopped.
    """
    if n_frames < 0:
        raise ConfigError(f"dataset: n_frames must be >= 0, got {n_frames}")
    cfg = config or SampleConfig()
    cam = camera or CameraConfig()
    rs = as_routes(routes)
    seen = visited or {}
    variants = max(1, cfg.texture_variants)
    counts = _allocate(n_frames, [r.length_m for r in rs for _ in range(variants)])
    jobs = [
        _Job(r, v, seed * 1_000_003 + i * 97 + v, counts[i * variants + v], seen.get(r.name, ()))
        for i, r in enumerate(rs)
        for v in range(variants)
    ]
    jobs = [j for j in jobs if j.n > 0]
    rng = np.random.default_rng([seed, 2])
    for g0 in range(0, len(jobs), _ACTIVE_ROUTES):
        group = jobs[g0 : g0 + _ACTIVE_ROUTES]
        size = sum(j.n for j in group)
        order = np.concatenate([np.full(j.n, k) for k, j in enumerate(group)])
        rng.shuffle(order)  # round-robin over the group's routes
        if skip >= size:
            skip -= size
            continue
        plans = [_plan(j, cfg, labels or LabelConfig()) for j in group]
        cursor = [0] * len(group)
        for k in order:
            j = group[int(k)]
            pose, frame_seed, kind = plans[int(k)][cursor[int(k)]]
            cursor[int(k)] += 1
            if skip > 0:
                skip -= 1
                continue
            if j.renderer is None:
                j.renderer = Renderer(
                    _look(j, cfg), cam, texture_seed=j.seed % (2**31), noise_seed=j.seed
                )
            look_rng = np.random.default_rng([frame_seed, 4])
            ap = Appearance.sample(look_rng, cfg.appearance_strength)
            img = j.renderer.render(pose, ap, frame_seed)
            yield Frame(
                img,
                labels_for(j.route, pose, config=labels),
                pose,
                j.route.name,
                j.variant,
                ap,
                PLACEMENTS[kind],
            )
        for j in group:
            j.renderer = None  # free the map caches before the next group


def stream_frames(
    routes: Sequence[Route | str],
    seed: int,
    frames_per_route: int = 300,
    config: SampleConfig | None = None,
    camera: CameraConfig | None = None,
    labels: LabelConfig | None = None,
    visited: Mapping[str, Sequence[DronePose]] | None = None,
    skip: int = 0,
) -> Iterator[Frame]:
    """An endless :func:`sample_frames`: round after round, every route in a seeded
    order, a few at a time, ``frames_per_route`` fresh frames each (new poses, looks and
    texture variants every round). For training on frames nobody stored; ``skip``
    resumes the stream after its first ``skip`` frames without rendering them."""
    rs = as_routes(routes)
    rng = np.random.default_rng([seed, 9])
    while True:
        order = rng.permutation(len(rs))
        for g0 in range(0, len(rs), _ACTIVE_ROUTES):
            group = [rs[int(i)] for i in order[g0 : g0 + _ACTIVE_ROUTES]]
            n = frames_per_route * len(group)
            group_seed = int(rng.integers(0, 2**31 - 1))
            if skip >= n:
                skip -= n
                continue
            yield from sample_frames(
                group, n, group_seed, config, camera, labels, visited, skip=skip
            )
            skip = 0
