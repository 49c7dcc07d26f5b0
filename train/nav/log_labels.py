"""Labels for a flight log's frames: the pose at each capture time, the geometric labels
there, and why a frame gets none.

Pure: poses and frames go in as (time, value) in the order the log holds them (time
order, give or take what a writer's queue reorders), results come out once the poses
around a frame are known. :mod:`train.nav.log_dataset` streams logs through it.

The pose at a capture time is interpolated between the poses just before and just after
it (yaw along the shorter way round) when both are within ``max_pose_age_s`` of it, else
the nearer one is used when within that age; a frame with no pose that near is dropped
("pose too old"), one before the first pose or in a log without any ("no pose") too.
(Telemetry poses are stamped when the onboard app logs them, a few tens of ms after the
autopilot's estimate: at 3 m/s, 50 ms are 15 cm along the road.)
Then the drop rules, counted per reason: not flying (below ``min_altitude_m``, or the
telemetry says on the ground), off the centreline (farther than ``max_offset_m`` from it),
facing away (heading more than ``max_heading_rad`` from the road's), beyond the
centreline's end (a flown centreline: its look-ahead points would be past the track).
"""

from __future__ import annotations

import bisect
import math
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Generic, TypeVar

from a3d.errors import ConfigError
from sim.world.camera import DronePose
from sim.world.labels import LabelConfig, Labels, labels_for
from sim.world.route import Route

T = TypeVar("T")

NO_POSE = "no pose"
POSE_TOO_OLD = "pose too old"
NOT_FLYING = "not flying"
OFF_CENTRELINE = "off the centreline"
FACING_AWAY = "facing away from the road"
BEYOND_END = "beyond the centreline's end"
UNDECODABLE = "undecodable image"
THINNED = "thinned (--every-s)"
DROP_REASONS = (
    NO_POSE,
    POSE_TOO_OLD,
    NOT_FLYING,
    OFF_CENTRELINE,
    FACING_AWAY,
    BEYOND_END,
    UNDECODABLE,
    THINNED,
)


@dataclass(frozen=True)
class LogLabelConfig:
    labels: LabelConfig = field(default_factory=LabelConfig)
    max_pose_age_s: float = 0.2
    # None: the road's half width (a frame over the road's edge is not one to learn from
    # the way a flight off the road ends).
    max_offset_m: float | None = None
    max_heading_rad: float = math.pi / 2
    min_altitude_m: float = 1.0
    every_s: float = 0.0  # at most one frame per this many seconds (0: all)
    # The centreline was flown, not drawn: drop frames whose far look-ahead point lies
    # past its end (beyond the track, the centreline's continuation is a guess).
    drop_beyond_end: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.max_pose_age_s) and self.max_pose_age_s > 0):
            raise ConfigError(f"max pose age must be > 0 s, got {self.max_pose_age_s}")
        if self.max_offset_m is not None and not self.max_offset_m > 0:
            raise ConfigError(f"max offset must be > 0 m, got {self.max_offset_m}")
        if not 0 < self.max_heading_rad <= math.pi:
            raise ConfigError(f"max heading error must be in (0, pi], got {self.max_heading_rad}")
        if not self.every_s >= 0:
            raise ConfigError(f"--every-s must be >= 0, got {self.every_s}")


@dataclass(frozen=True)
class PoseSample:
    t_ns: int
    pose: DronePose
    in_air: bool = True


def interpolate(a: PoseSample, b: PoseSample, t_ns: int) -> DronePose:
    """The pose at ``t_ns`` between ``a`` and ``b`` (linear; angles the shorter way)."""
    if b.t_ns == a.t_ns:
        return a.pose
    w = (t_ns - a.t_ns) / (b.t_ns - a.t_ns)
    return a.pose.toward(b.pose, w)


@dataclass(frozen=True)
class Labelled(Generic[T]):
    """A frame that got labels (``value`` is what came in with it, e.g. its image)."""

    t_ns: int
    value: T
    pose: DronePose
    labels: Labels


@dataclass(frozen=True)
class Dropped(Generic[T]):
    t_ns: int
    value: T
    reason: str


class FrameLabeller(Generic[T]):
    """Pairs frames with poses by time and labels them on ``route`` (see module doc).

    Call :meth:`add_pose` and :meth:`add_frame` in log order; each returns the frames
    it settled. :meth:`finish` settles the rest. ``dropped`` counts the reasons.
    """

    def __init__(self, route: Route, cfg: LogLabelConfig) -> None:
        self.route = route
        self.cfg = cfg
        self.max_age_ns = round(cfg.max_pose_age_s * 1e9)
        # Poses older than this behind the newest are forgotten (a frame arriving that
        # late finds none near it: "pose too old").
        self.keep_ns = max(10 * self.max_age_ns, 5_000_000_000)
        self._times: list[int] = []
        self._poses: list[PoseSample] = []
        self._pending: list[tuple[int, T]] = []
        self._newest_pose_ns: int | None = None
        self._first_pose_ns: int | None = None
        self._last_kept_ns: int | None = None
        self._s_hint: float | None = None
        self.dropped: Counter[str] = Counter()
        self.labelled = 0
        self.max_offset_m = cfg.max_offset_m if cfg.max_offset_m is not None else route.half_width_m

    def add_pose(self, sample: PoseSample) -> Iterator[Labelled[T] | Dropped[T]]:
        i = bisect.bisect_right(self._times, sample.t_ns)
        self._times.insert(i, sample.t_ns)
        self._poses.insert(i, sample)
        newest = self._times[-1]
        self._newest_pose_ns = newest
        if self._first_pose_ns is None or sample.t_ns < self._first_pose_ns:
            self._first_pose_ns = sample.t_ns
        cut = bisect.bisect_left(self._times, newest - self.keep_ns)
        if cut > 0:
            del self._times[:cut], self._poses[:cut]
        # A frame is settled once a pose more than the age limit after it has come: every
        # pose that could bracket it is in by then.
        ready = [f for f in self._pending if f[0] + self.max_age_ns < newest]
        if ready:
            self._pending = [f for f in self._pending if f[0] + self.max_age_ns >= newest]
            for t, v in ready:
                yield self._settle(t, v)

    def add_frame(self, t_ns: int, value: T) -> Iterator[Labelled[T] | Dropped[T]]:
        every_ns = round(self.cfg.every_s * 1e9)
        if every_ns and self._last_kept_ns is not None and t_ns - self._last_kept_ns < every_ns:
            self.dropped[THINNED] += 1
            yield Dropped(t_ns, value, THINNED)
            return
        self._last_kept_ns = t_ns
        newest = self._newest_pose_ns
        if newest is not None and t_ns + self.max_age_ns < newest:
            yield self._settle(t_ns, value)
        else:
            self._pending.append((t_ns, value))

    def finish(self) -> Iterator[Labelled[T] | Dropped[T]]:
        pending, self._pending = self._pending, []
        for t, v in sorted(pending, key=lambda f: f[0]):
            yield self._settle(t, v)

    def pose_at(self, t_ns: int) -> tuple[PoseSample | None, str]:
        """The (interpolated) pose at ``t_ns``, or None and why not."""
        if not self._times:
            return None, NO_POSE
        i = bisect.bisect_right(self._times, t_ns)
        before = self._poses[i - 1] if i > 0 else None
        after = self._poses[i] if i < len(self._poses) else None
        near_b = before is not None and t_ns - before.t_ns <= self.max_age_ns
        near_a = after is not None and after.t_ns - t_ns <= self.max_age_ns
        if near_b and near_a:
            assert before is not None and after is not None
            pose = interpolate(before, after, t_ns)
            return PoseSample(t_ns, pose, before.in_air and after.in_air), ""
        if near_b or near_a:
            return (before if near_b else after), ""
        if self._first_pose_ns is not None and t_ns < self._first_pose_ns:
            return None, NO_POSE  # before the pose stream began (e.g. telemetry not up yet)
        return None, POSE_TOO_OLD

    def _drop(self, t_ns: int, value: T, reason: str) -> Dropped[T]:
        self.dropped[reason] += 1
        return Dropped(t_ns, value, reason)

    def _settle(self, t_ns: int, value: T) -> Labelled[T] | Dropped[T]:
        sample, why = self.pose_at(t_ns)
        if sample is None:
            return self._drop(t_ns, value, why)
        pose = sample.pose
        if not sample.in_air or pose.altitude_m < self.cfg.min_altitude_m:
            return self._drop(t_ns, value, NOT_FLYING)
        lab = labels_for(self.route, pose, self._s_hint, self.cfg.labels)
        proj = self.route.project(pose.north_m, pose.east_m, self._s_hint)
        if proj.distance_m > self.max_offset_m:
            return self._drop(t_ns, value, OFF_CENTRELINE)
        self._s_hint = lab.s_m
        if abs(lab.heading_error_rad) > self.cfg.max_heading_rad:
            return self._drop(t_ns, value, FACING_AWAY)
        far = self.cfg.labels.far_lookahead_m
        if self.cfg.drop_beyond_end and lab.s_m + far > self.route.length_m:
            return self._drop(t_ns, value, BEYOND_END)
        self.labelled += 1
        return Labelled(t_ns, value, pose, lab)
