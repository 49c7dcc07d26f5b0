"""Training data from flight logs: ``a3d model dataset --from-log LOG ...``.

Each log's camera frames (``/camera/image``, logged with ``--log-frames png|jpeg``) get
the project's labels (:mod:`sim.world.labels`: steering towards the centreline points 8
and 16 m ahead; collision where something stands in the corridor ahead) computed at the
pose the vehicle had when the frame was captured (:mod:`train.nav.log_labels`), on a
centreline that is either

* a route: a route file (``a3d.route/1``; its obstacles give collision labels), or a road
  drawn on a map (``.gpx`` / QGroundControl ``.plan``, :mod:`sim.world.route_import`), or
* flown: the mean track of demonstration flights along the road's centre
  (:func:`sim.world.polyline.centreline_from_tracks`), smoothed over ``sigma_m`` (2 m by
  default: a pilot's and a position estimate's jitter of a few metres' wavelength goes,
  while a bend of 10 m radius moves inwards by only 0.2 m, ``sigma**2 / 2R``, and the
  label's nearest look-ahead point is 8 m away, so a wiggle shorter than that barely
  moves it).

The pose comes from ``/sim/vehicle_pose`` (the simulator's truth, on the desk), the
autopilot's local position (``/vehicle/state``), or its global position
(``/vehicle/location``, projected like a drawn road; needed when the road was drawn on a
map, and when flights after a reboot do not share a local origin).

Collision labels where the log can say: from the route file's obstacles, or from
intervals a user marked (``--collision-marks``: ``log,start_s,end_s`` per line, seconds
from the log's first message); otherwise none, and the collision loss is masked for those
frames (``collision_known`` = 0).

Logs stream (:class:`a3d.log_stream.LogStream`): a log is never in memory, only a few
seconds of poses and the frames waiting for them, and the shards being filled. Output:
``OUT/train/shard-NNNNN.npz`` and ``OUT/val/...`` (``val_frac`` of the blocks of
``val_block_s`` seconds of each log go to validation, :func:`is_val_block`: neighbouring
frames are near copies, so a random split would validate on the training frames), and
``OUT/manifest.json`` with every log's counts.
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from a3d import msgs
from a3d.errors import ConfigError
from a3d.geo import GeoOrigin
from a3d.log_stream import LogStream
from a3d.nav.preprocess import INTERPOLATION, center_square
from sim.world.polyline import centreline_from_tracks
from sim.world.route_import import CentrelineRoute, plain_route
from train.nav.data import SOURCE_RESOLUTION_PX
from train.nav.log_labels import (
    THINNED,
    UNDECODABLE,
    Dropped,
    FrameLabeller,
    Labelled,
    LogLabelConfig,
    PoseSample,
)
from train.nav.shards import ShardWriter

LOG_DATASET_FORMAT = "a3d.log-dataset/1"
FRAME_TOPIC = "/camera/image"
SIM_POSE, STATE, LOCATION = "/sim/vehicle_pose", "/vehicle/state", "/vehicle/location"
POSE_SOURCES = ("auto", "sim", "local", "gps")
COLLISION_SOURCES = ("auto", "route", "marks", "none")
DEFAULT_TRACK_SIGMA_M = 2.0
DEFAULT_ROAD_WIDTH_M = 4.0
# A sample of the state this much older than a global-position fix is not its attitude.
_STATE_PAIR_NS = 200_000_000


@dataclass(frozen=True)
class LogDatasetConfig:
    label: LogLabelConfig = field(default_factory=LogLabelConfig)
    pose: str = "auto"
    collision: str = "auto"
    val_frac: float = 0.1
    val_block_s: float = 10.0
    shard_size: int = 500

    def __post_init__(self) -> None:
        if self.pose not in POSE_SOURCES:
            raise ConfigError(f"pose source must be one of {POSE_SOURCES}, got {self.pose!r}")
        if self.collision not in COLLISION_SOURCES:
            raise ConfigError(
                f"collision labels must be one of {COLLISION_SOURCES}, got {self.collision!r}"
            )
        if not 0.0 <= self.val_frac <= 0.5:
            raise ConfigError(f"--val-frac must be within [0, 0.5], got {self.val_frac}")
        if not self.val_block_s > 0 or self.shard_size < 1:
            raise ConfigError("val block and shard size must be positive")


# -- poses ------------------------------------------------------------------------------


def choose_pose_source(requested: str, topics: set[str], geodetic: bool, where: str) -> str:
    """The pose source for a log with these topics (``auto``: the simulator's truth when
    it is there and the centreline is local, the global position for a drawn road, the
    local position otherwise); ConfigError naming what is missing."""
    source = requested
    if source == "auto":
        source = "gps" if geodetic else ("sim" if SIM_POSE in topics else "local")
    if geodetic and source != "gps":
        raise ConfigError(
            f"{where}: a road drawn on a map needs the global position (--pose gps), not {source}"
        )
    need = {"sim": [SIM_POSE], "local": [STATE], "gps": [STATE, LOCATION]}[source]
    missing = [t for t in need if t not in topics]
    if missing:
        raise ConfigError(
            f"{where}: no pose to label with: the log has no {' or '.join(missing)} "
            f"(pose source {source}; it has {', '.join(sorted(topics)) or 'no topics'})"
        )
    return source


def pose_topics(source: str) -> tuple[str, ...]:
    return {"sim": (SIM_POSE,), "local": (STATE,), "gps": (STATE, LOCATION)}[source]


def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


class PoseReader:
    """Turns a log's pose records into :class:`PoseSample` (None: not a usable pose)."""

    def __init__(self, source: str, origin: GeoOrigin | None) -> None:
        if source == "gps" and origin is None:
            raise ConfigError("global positions need a geodetic origin")
        self.source, self.origin = source, origin
        self._state: tuple[int, msgs.VehicleState] | None = None

    def sample(self, topic: str, t_ns: int, m: Any) -> PoseSample | None:
        if self.source == "gps":
            if topic == STATE:
                self._state = (t_ns, m)
                return None
            if self._state is None or abs(t_ns - self._state[0]) > _STATE_PAIR_NS:
                return None
            assert self.origin is not None
            st = self._state[1]
            n, e, _ = self.origin.to_local(m.latitude, m.longitude, 0.0)
            return _sample(t_ns, n, e, st)
        p = m.position_ned_m
        return _sample(t_ns, p.x, p.y, m, down_m=p.z)


def _sample(
    t_ns: int, n: float, e: float, st: msgs.VehicleState, down_m: float | None = None
) -> PoseSample | None:
    from sim.world.camera import DronePose

    d = st.position_ned_m.z if down_m is None else down_m
    if not _finite(n, e, d, st.yaw_rad):
        return None
    pitch = st.pitch_rad if math.isfinite(st.pitch_rad) else 0.0
    roll = st.roll_rad if math.isfinite(st.roll_rad) else 0.0
    return PoseSample(t_ns, DronePose(n, e, d, st.yaw_rad, pitch, roll), bool(st.in_air))


def first_fix(path: Path) -> GeoOrigin:
    """The first global position in a log: the origin a flown centreline is drawn around."""
    stream = LogStream(path)
    for rec in stream.records(LOCATION):
        m: Any = rec.msg
        if _finite(m.latitude, m.longitude):
            return GeoOrigin(m.latitude, m.longitude, 0.0)
    raise ConfigError(f"{path}: no global position (/vehicle/location) in the log")


def flown_track(
    path: Path, source: str, origin: GeoOrigin | None, min_altitude_m: float
) -> NDArray[np.float64]:
    """[N, 2] (north, east) of the log's poses while flying, in time order."""
    stream = LogStream(path)
    reader = PoseReader(source, origin)
    points = []
    for rec in stream.records(*pose_topics(source)):
        s = reader.sample(rec.topic, rec.time_ns, rec.msg)
        if s is not None and s.in_air and s.pose.altitude_m >= min_altitude_m:
            points.append((rec.time_ns, s.pose.north_m, s.pose.east_m))
    points.sort()
    return np.array([(n, e) for _, n, e in points], np.float64).reshape(-1, 2)


def flown_centreline(
    logs: Sequence[Path],
    pose: str,
    road_width_m: float,
    sigma_m: float,
    min_altitude_m: float,
) -> CentrelineRoute:
    """The smoothed mean track of ``logs`` as a route of ``road_width_m``."""
    topics = LogStream(logs[0]).topics()
    source = choose_pose_source(pose, topics, False, str(logs[0]))
    origin = first_fix(logs[0]) if source == "gps" else None
    tracks = [flown_track(p, source, origin, min_altitude_m) for p in logs]
    cl = centreline_from_tracks(tracks, sigma_m)
    names = ", ".join(p.name for p in logs)
    route = plain_route(
        "flown", cl, road_width_m, f"the mean track of {names}, sigma {sigma_m:g} m"
    )
    return CentrelineRoute(route, origin, "flown")


# -- frames -----------------------------------------------------------------------------


def frame_image(data: bytes) -> NDArray[np.uint8] | None:
    """A logged frame as the model's training frames are: grayscale, the centred square,
    448 px (the runtime's interpolation); None if it does not decode."""
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
    if img is None:
        return None
    sq = center_square(np.asarray(img, np.uint8))
    side = SOURCE_RESOLUTION_PX
    if sq.shape[0] != side:
        return np.asarray(cv2.resize(sq, (side, side), interpolation=INTERPOLATION), np.uint8)
    return np.ascontiguousarray(sq, dtype=np.uint8)


def read_marks(path: Path) -> dict[str, list[tuple[float, float]]]:
    """``log,start_s,end_s`` lines (a header line allowed) by log file name."""
    out: dict[str, list[tuple[float, float]]] = {}
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the collision marks: {exc.strerror}") from None
    for i, row in enumerate(csv.reader(text.splitlines()), start=1):
        if not row or row[0].strip().startswith("#") or row[0].strip() == "log":
            continue
        try:
            name, a, b = row[0].strip(), float(row[1]), float(row[2])
        except (IndexError, ValueError):
            raise ConfigError(f"{path}:{i}: expected log,start_s,end_s, got {row}") from None
        if not (0 <= a < b):
            raise ConfigError(f"{path}:{i}: need 0 <= start_s < end_s, got {a:g}, {b:g}")
        out.setdefault(Path(name).name, []).append((a, b))
    return out


@dataclass
class LogReport:
    path: str
    pose: str
    frames: int = 0
    labelled: int = 0
    train: int = 0
    val: int = 0
    collision_frames: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    truncated: bool = False
    duration_s: float = 0.0

    def line(self) -> str:
        drops = ", ".join(f"{n} {why}" for why, n in sorted(self.dropped.items()) if n)
        return (
            f"{self.path}: {self.frames} frames, {self.labelled} labelled ({self.train} "
            f"train, {self.val} val; pose {self.pose})"
            + (f"; dropped {drops}" if drops else "")
            + ("; the log ends early (truncated)" if self.truncated else "")
        )


def _records(stream: LogStream, source: str) -> Iterator[Any]:
    yield from stream.records(FRAME_TOPIC, *pose_topics(source))


def is_val_block(block: int, log_index: int, val_frac: float) -> bool:
    """Whether block ``block`` (of ``val_block_s`` seconds) of the ``log_index``-th log
    goes to validation: ``val_frac`` of the blocks, the first one at about half the
    period (block 4 of every 10), so a log of a minute or two has one (a demonstration
    of 80 s is 8 blocks), and each later log's shifted back by one block, so the logs of
    one road validate on different stretches of it."""
    if val_frac <= 0:
        return False
    b = block + log_index
    return math.floor((b + 1) * val_frac + 0.5) > math.floor(b * val_frac + 0.5)


def label_log(
    path: Path,
    centreline: CentrelineRoute,
    cfg: LogDatasetConfig,
    writers: dict[str, ShardWriter],
    collision: str,
    marks: Sequence[tuple[float, float]] = (),
    log_index: int = 0,
) -> LogReport:
    """Stream one log's labelled frames into the writers; its report. ConfigError (one
    line) for a log that cannot be labelled at all."""
    stream = LogStream(path)
    topics = stream.topics()
    if FRAME_TOPIC not in topics:
        raise ConfigError(
            f"{path}: no camera frames ({FRAME_TOPIC}): record the flight with "
            "--log-frames png or jpeg"
        )
    source = choose_pose_source(cfg.pose, topics, centreline.geodetic, str(path))
    reader = PoseReader(source, centreline.origin)
    label_cfg = cfg.label
    if centreline.kind == "flown" and not label_cfg.drop_beyond_end:
        label_cfg = replace(label_cfg, drop_beyond_end=True)
    labeller: FrameLabeller[bytes] = FrameLabeller(centreline.route, label_cfg)
    report = LogReport(str(path), source)
    t_first: list[int] = []

    def take(results: Iterator[Labelled[bytes] | Dropped[bytes]]) -> None:
        for r in results:
            if isinstance(r, Dropped):
                continue
            img = frame_image(r.value)
            if img is None:
                labeller.dropped[UNDECODABLE] += 1
                continue
            t0 = stream.first_time_ns if stream.first_time_ns is not None else r.t_ns
            t_s = (r.t_ns - t0) / 1e9
            t_first.append(r.t_ns)
            lab = r.labels
            if collision == "route":
                coll, known = lab.collision, 1
            elif collision == "marks":
                coll, known = int(any(a <= t_s <= b for a, b in marks)), 1
            else:
                coll, known = 0, 0
            block = int(t_s // cfg.val_block_s)
            split = "val" if is_val_block(block, log_index, cfg.val_frac) else "train"
            writers[split].add(
                {
                    "images": img,
                    "steering_rad": lab.steering_rad,
                    "collision": coll,
                    "collision_known": known,
                    "road_pose": (lab.lateral_offset_frac, lab.heading_error_rad),
                    "lateral_offset_m": lab.lateral_offset_m,
                    "heading_error_rad": lab.heading_error_rad,
                    "s_m": lab.s_m,
                    "altitude_m": r.pose.altitude_m,
                    "time_s": t_s,
                    "capture_time_ns": r.t_ns,
                    "log": path.name,
                }
            )
            setattr(report, split, getattr(report, split) + 1)
            report.collision_frames += coll

    for rec in _records(stream, source):
        if rec.topic == FRAME_TOPIC:
            report.frames += 1
            take(labeller.add_frame(rec.time_ns, bytes(rec.msg.data)))
        else:
            s = reader.sample(rec.topic, rec.time_ns, rec.msg)
            if s is not None:
                take(labeller.add_pose(s))
    take(labeller.finish())
    report.labelled = report.train + report.val
    report.dropped = dict(labeller.dropped)
    report.truncated = stream.truncated
    if t_first:
        report.duration_s = (max(t_first) - min(t_first)) / 1e9
    if report.frames == 0:
        raise ConfigError(f"{path}: the log has a camera channel but no frame on it")
    if report.labelled == 0:
        real = {k: n for k, n in report.dropped.items() if k != THINNED}
        why = max(real, key=lambda k: real[k]) if real else THINNED
        raise ConfigError(
            f"{path}: none of its {report.frames} frames could be labelled (most: {why}; "
            f"{_hint(why)})"
        )
    return report


def _hint(reason: str) -> str:
    from train.nav import log_labels as ll

    return {
        ll.OFF_CENTRELINE: "is it the route this flight flew, in the same frame?",
        ll.NO_POSE: "the log holds no pose at the frames' times",
        ll.POSE_TOO_OLD: "the poses stop or are far apart; raise --max-pose-age-s?",
        ll.NOT_FLYING: "was the vehicle on the ground? see --min-altitude-m",
        ll.FACING_AWAY: "was it flown the other way along the centreline?",
        ll.UNDECODABLE: "the logged frames do not decode as png or jpeg",
    }.get(reason, "see the counts")


def collision_source(cfg: LogDatasetConfig, centreline: CentrelineRoute, marks: bool) -> str:
    """``auto``: the route file's obstacles when a route file is given (the simulator's
    routes list every obstacle), else the marks when there are, else none."""
    if cfg.collision != "auto":
        if cfg.collision == "marks" and not marks:
            raise ConfigError("--collision marks needs --collision-marks FILE")
        if cfg.collision == "route" and centreline.kind != "file":
            raise ConfigError("--collision route needs a route file (a3d.route/1) with --route")
        return cfg.collision
    if marks:
        return "marks"
    if centreline.kind == "file":
        return "route"
    return "none"


def write_log_dataset(
    logs: Sequence[Path],
    out: Path,
    centreline: CentrelineRoute,
    cfg: LogDatasetConfig,
    marks_file: Path | None = None,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Label every log into ``out`` (see module doc); returns the manifest."""
    if not logs:
        raise ConfigError("give at least one --from-log LOG")
    t0 = time.monotonic()
    marks = read_marks(marks_file) if marks_file is not None else {}
    collision = collision_source(cfg, centreline, bool(marks))
    writers = {s: ShardWriter(out / s, cfg.shard_size) for s in ("train", "val")}
    reports = []
    for i, path in enumerate(logs):
        r = label_log(path, centreline, cfg, writers, collision, marks.get(path.name, ()), i)
        writers["train"].flush()  # a shard holds one log's frames: a log can be left out
        writers["val"].flush()
        log(r.line())
        reports.append(r)
    route = centreline.route
    manifest = {
        "format": LOG_DATASET_FORMAT,
        "frames": sum(r.labelled for r in reports),
        "train_frames": writers["train"].frames,
        "val_frames": writers["val"].frames,
        "shards": {s: [p.name for p in w.paths] for s, w in writers.items()},
        "logs": [asdict(r) for r in reports],
        "centreline": {
            "name": route.name,
            "source": route.source,
            "length_m": round(route.length_m, 2),
            "road_width_m": route.road_width_m,
            "geodetic_origin": asdict(centreline.origin) if centreline.origin else None,
        },
        "collision_labels": collision,
        "config": asdict(cfg),
        "seconds": round(time.monotonic() - t0, 1),
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    return manifest
