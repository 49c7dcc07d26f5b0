"""``a3d review LOG.mcap``: a flight log in Rerun, laid out for a post-flight review.

The views: the camera with each decision's steering drawn on it; a top-down map with the
route (when the log carries one, see :data:`MAP_ATTACHMENT`) and the trajectory; and, on
one shared timeline, steering/collision, end-to-end latency, bandwidth and edge
allocation, QoN, and a text log of scheduler actions, fallbacks and flight-mode changes.
"""

from __future__ import annotations

import argparse
import json
import math
from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from a3d import msgs
from a3d.errors import ConfigError
from a3d.flight_log import FlightLogReader, LogRecord

TIMELINE = "flight_time"
#: Attachment with the flown route, top-down: ``{"lines": [{"name", "points_ne_m":
#: [[north, east], ...], "color": [r, g, b]}], "polygons": [...same keys...]}``.
MAP_ATTACHMENT = "map.json"

_LOC = {msgs.Location.LOCATION_ONBOARD: "onboard", msgs.Location.LOCATION_EDGE: "edge"}
_MODE_NAMES = {v: k.removeprefix("FLIGHT_MODE_") for k, v in msgs.FlightMode.items()}


def _ne_to_xy(points_ne: Iterable[Iterable[float]]) -> np.ndarray:
    """Map view coordinates: x = east, y = -north, so that north is up on screen."""
    a = np.asarray(list(points_ne), dtype=np.float64).reshape(-1, 2)
    return np.stack([a[:, 1], -a[:, 0]], axis=1)


def _blueprint() -> Any:
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(origin="/camera", name="camera"),
                rrb.TextLogView(origin="/events", name="events"),
                row_shares=[3, 2],
            ),
            rrb.Spatial2DView(origin="/map", name="map (north up)"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="/plots/decision", name="steering [rad] / collision"),
                rrb.TimeSeriesView(origin="/plots/latency", name="end-to-end latency [ms]"),
                rrb.TimeSeriesView(origin="/plots/link", name="bandwidth [Mbit/s] / edge cores"),
                rrb.TimeSeriesView(origin="/plots/qon", name="QoN"),
            ),
            column_shares=[2, 2, 3],
        ),
        collapse_panels=True,
    )


class _Columns:
    """Scalar series gathered per entity, then sent as columns (fast for long flights)."""

    def __init__(self) -> None:
        self.t: dict[str, list[float]] = defaultdict(list)
        self.v: dict[str, list[float]] = defaultdict(list)

    def add(self, entity: str, t_s: float, value: float) -> None:
        if math.isfinite(value):
            self.t[entity].append(t_s)
            self.v[entity].append(value)

    def send(self, rr: Any) -> None:
        for entity, ts in self.t.items():
            rr.send_columns(
                entity,
                indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(ts))],
                columns=rr.Scalars.columns(scalars=np.asarray(self.v[entity])),
            )


def _log_map(rr: Any, reader: FlightLogReader) -> None:
    raw = reader.attachments.get(MAP_ATTACHMENT)
    if raw is None:
        return
    try:
        m = json.loads(raw)
        for kind, archetype in (("lines", rr.LineStrips2D), ("polygons", rr.LineStrips2D)):
            for item in m.get(kind, []):
                pts = _ne_to_xy(item["points_ne_m"])
                if kind == "polygons":
                    pts = np.vstack([pts, pts[:1]])
                color = item.get("color", [160, 160, 160])
                rr.log(f"/map/{kind}/{item['name']}", archetype([pts], colors=[color]), static=True)
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError(
            f"{reader.path}: attachment {MAP_ATTACHMENT} is malformed: {exc}"
        ) from None


def _steering_arrow(rr: Any, steering_rad: float, width: int, height: int) -> Any:
    # An arrow from the bottom centre, turned by the steering angle (right positive).
    length = 0.35 * height
    origin = [width / 2, height * 0.95]
    vec = [length * math.sin(steering_rad), -length * math.cos(steering_rad)]
    return rr.Arrows2D(origins=[origin], vectors=[vec], colors=[[255, 64, 64]], radii=2.0)


def log_flight(rr: Any, reader: FlightLogReader) -> dict[str, int]:
    """Send the whole flight to the active Rerun recording. Returns counts per topic."""
    records = list(reader.messages())
    if not records:
        raise ConfigError(f"{reader.path}: the log holds no messages")
    t0 = records[0].time_ns
    cols = _Columns()
    counts: dict[str, int] = defaultdict(int)
    traj: dict[str, list[tuple[float, float]]] = defaultdict(list)
    image_size = (448, 448)
    last_action: tuple[int, int, int] | None = None
    _log_map(rr, reader)

    def at(r: LogRecord) -> float:
        return (r.time_ns - t0) / 1e9

    for r in records:
        counts[r.topic] += 1
        t = at(r)
        m = r.msg
        if r.topic == "/camera/image":
            rr.set_time(TIMELINE, duration=t)
            media = "image/png" if m.format == "png" else "image/jpeg"  # type: ignore[attr-defined]
            rr.log("/camera/image", rr.EncodedImage(contents=m.data, media_type=media))  # type: ignore[attr-defined]
        elif isinstance(m, msgs.NavDecision):
            cols.add("/plots/decision/steering_rad", t, m.steering_rad)
            cols.add("/plots/decision/collision_prob", t, m.collision_prob)
            if m.applied_time_ns:
                cols.add(
                    "/plots/latency/end_to_end_ms", t, (m.applied_time_ns - m.capture_time_ns) / 1e6
                )
            if m.ready_time_ns and m.capture_time_ns:
                cols.add("/plots/latency/ready_ms", t, (m.ready_time_ns - m.capture_time_ns) / 1e6)
            rr.set_time(TIMELINE, duration=t)
            if math.isfinite(m.steering_rad):
                rr.log("/camera/steering", _steering_arrow(rr, m.steering_rad, *image_size))
            if m.fallback != msgs.NavDecision.Fallback.FALLBACK_NONE:
                reason = msgs.NavDecision.Fallback.Name(m.fallback).removeprefix("FALLBACK_")
                rr.log(
                    "/events/fallback", rr.TextLog(f"fell back to onboard: {reason}", level="WARN")
                )
        elif isinstance(m, msgs.SchedulerAction):
            cols.add("/plots/decision/resolution_px_div_1000", t, m.resolution_px / 1000)
            key = (m.resolution_px, m.location, m.jpeg_quality)
            if key != last_action:
                last_action = key
                rr.set_time(TIMELINE, duration=t)
                where = _LOC.get(m.location, "?")
                q = f" q{m.jpeg_quality}" if m.location == msgs.Location.LOCATION_EDGE else ""
                rr.log(
                    "/events/action",
                    rr.TextLog(
                        f"action: {m.resolution_px} px {where}{q} ({m.policy})", level="INFO"
                    ),
                )
        elif isinstance(m, msgs.SchedulerState):
            cols.add("/plots/link/state_bandwidth_mbit_s", t, m.bandwidth_mbit_s)
            cols.add("/plots/decision/complexity", t, m.complexity)
            cols.add("/plots/decision/dynamics", t, m.dynamics)
        elif isinstance(m, msgs.LinkSample):
            cols.add(f"/plots/link/bandwidth_mbit_s/{m.source or 'sample'}", t, m.bandwidth_mbit_s)
        elif isinstance(m, msgs.EdgeAllocation):
            cols.add("/plots/link/allocated_cores", t, m.allocated_cores)
        elif isinstance(m, msgs.VelocitySetpoint):
            cols.add("/plots/decision/setpoint_forward_m_s", t, m.forward_m_s)
            cols.add("/plots/decision/setpoint_yaw_rate_rad_s", t, m.yaw_rate_rad_s)
        elif isinstance(m, msgs.VehicleState):
            p = m.position_ned_m
            traj[r.topic].append((p.x, p.y))
        elif isinstance(m, msgs.FlightModeChange):
            rr.set_time(TIMELINE, duration=t)
            rr.log(
                "/events/mode",
                rr.TextLog(
                    f"mode {_MODE_NAMES.get(m.previous, '?')} -> {_MODE_NAMES.get(m.current, '?')}"
                    + (f": {m.reason}" if m.reason else ""),
                    level="WARN",
                ),
            )
        elif isinstance(m, msgs.QonWindow):
            cols.add("/plots/qon/qon", t, m.qon)
        elif isinstance(m, msgs.DecisionTruth):
            cols.add("/plots/decision/truth_steering_rad", t, m.truth_steering_rad)
            cols.add("/plots/qon/error_rad", t, m.error_rad)
    cols.send(rr)
    colors = {"/sim/vehicle_pose": [64, 200, 64], "/vehicle/state": [64, 128, 255]}
    for topic_name, pts in traj.items():
        xy = _ne_to_xy(pts)
        rr.log(
            f"/map/trajectory{topic_name}",
            rr.LineStrips2D([xy], colors=[colors[topic_name]]),
            static=True,
        )
    return dict(counts)


def review(log_path: str | Path, save: str | Path | None = None) -> dict[str, int]:
    """Open ``log_path`` in a Rerun viewer, or write a recording to ``save``."""
    import rerun as rr

    reader = FlightLogReader(log_path)
    rr.init("a3d_review", recording_id=Path(log_path).stem, spawn=False)
    if save is not None:
        rr.save(str(save), default_blueprint=_blueprint())
    else:
        rr.spawn(default_blueprint=_blueprint())
    counts = log_flight(rr, reader)
    if reader.truncated:
        rr.log(
            "/events/log",
            rr.TextLog("the log ends early (crash?): showing what is complete", level="WARN"),
            static=True,
        )
    rr.disconnect()
    return counts


def _cmd_review(ns: argparse.Namespace) -> int:
    counts = review(ns.log, ns.save)
    total = sum(counts.values())
    where = f"wrote {ns.save}" if ns.save else "sent to the Rerun viewer"
    print(f"{ns.log}: {total} messages on {len(counts)} topics, {where}")
    return 0


def register(sub: argparse._SubParsersAction[Any]) -> None:
    p = sub.add_parser(
        "review",
        help="open a flight log (MCAP) in Rerun",
        description="Open a flight log in Rerun with a layout for post-flight review: camera "
        "with steering, map with route and trajectory, decision/latency/link/QoN plots on "
        "one timeline, and the events (actions, fallbacks, mode changes).",
    )
    p.add_argument("log", type=Path, help="the flight's .mcap file")
    p.add_argument(
        "--save",
        type=Path,
        metavar="OUT.rrd",
        help="write a Rerun recording instead of spawning a viewer",
    )
    p.set_defaults(func=_cmd_review)
