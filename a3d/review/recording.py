"""A flight log as a Rerun recording, laid out for a post-flight review.

What :func:`record_flight` makes of a log (entity paths in brackets):

* the camera with each decision's steering drawn on it [``/camera``], or a note that
  the flight logged no frames;
* a north-up map [``/map``]: the road and obstacles (the log's ``map.json``), the true
  and the reported trajectory, a drone marker that follows the timeline, a legend and a
  scale bar;
* the flight's summary [``/summary``] from the ``a3d.summary`` metadata record (QoN,
  distance, end reason ...), or, for older logs, the same keys in ``a3d.flight``;
* on one timeline, each quantity on its own plot [``/plots/...``]: steering against its
  ground truth with the epsilon band QoN counts as a success, setpoints, the scheduler's
  resolution and where each decision ran, complexity and dynamics, latency, link,
  QoN and the error per decision;
* the events [``/events``]: actions, fallbacks, mode changes (INFO, or WARN for a
  takeover or failsafe, :func:`a3d.mode_changes.is_alert`).
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from a3d import msgs
from a3d.errors import ConfigError
from a3d.flight_log import SUMMARY_METADATA, FlightLogReader
from a3d.mode_changes import is_alert
from a3d.progress import progress_bar
from a3d.qon import EPSILON_RAD
from a3d.review.map import (
    BLUE,
    GREEN,
    GREY,
    ORANGE,
    RED,
    YELLOW,
    legend_and_scale,
    load_map,
    log_map,
    ne_to_xy,
)

TIMELINE = "flight_time"
_LOC = {msgs.Location.LOCATION_ONBOARD: "onboard", msgs.Location.LOCATION_EDGE: "edge"}
_MODE_NAMES = {v: k.removeprefix("FLIGHT_MODE_") for k, v in msgs.FlightMode.items()}

# Series: (entity under /plots, legend name, colour, line width in ui points).
SERIES: dict[str, tuple[str, list[int], float]] = {
    "steering/steering_rad": ("steering", RED, 1.5),
    "steering/truth_steering_rad": ("ground truth", GREEN, 1.5),
    "steering/band_upper_rad": ("truth ± ε", GREY, 0.75),
    "steering/band_lower_rad": ("truth ± ε", GREY, 0.75),
    "setpoint/forward_m_s": ("forward [m/s]", BLUE, 1.0),
    "setpoint/yaw_rate_rad_s": ("yaw rate [rad/s]", ORANGE, 1.0),
    "action/edge_px": ("on the edge", BLUE, 0.0),
    "action/onboard_px": ("on board", ORANGE, 0.0),
    "scene/complexity": ("complexity", ORANGE, 1.5),
    "scene/dynamics": ("dynamics", BLUE, 1.5),
    "latency/end_to_end_ms": ("end to end", RED, 1.0),
    "latency/ready_ms": ("model ready", GREY, 1.0),
    "link/allocated_cores": ("edge cores", GREEN, 1.5),
    "link/state_bandwidth_mbit_s": ("scheduler's estimate [Mbit/s]", BLUE, 1.5),
    "link/bandwidth_mbit_s_transfer": ("per transfer [Mbit/s]", GREY, 0.0),
    "link/bandwidth_mbit_s_interface": ("interface [Mbit/s]", ORANGE, 1.0),
    "qon/qon": ("QoN per window", GREEN, 2.0),
    "qon/error_rad": ("|error| [rad]", RED, 0.0),
}
# Plots: (origin under /plots, title), top to bottom.
PLOTS = (
    ("steering", "steering vs ground truth, ε band [rad]"),
    ("setpoint", "setpoints"),
    ("action", "resolution [px] and where each decision ran"),
    ("scene", "complexity / dynamics"),
    ("latency", "latency [ms]"),
    ("link", "bandwidth [Mbit/s] / edge cores"),
    ("qon", "QoN and error per decision"),
)


@dataclass
class _Columns:
    """Scalar series gathered per entity, then sent as columns (fast for long flights)."""

    t: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    v: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))

    def add(self, entity: str, t_s: float, value: float) -> None:
        if math.isfinite(value):
            self.t[entity].append(t_s)
            self.v[entity].append(value)

    def range_of(self, plot: str) -> tuple[float, float] | None:
        entities = [e for e in self.v if e.startswith(plot + "/")]
        vals = [x for e in entities for x in self.v[e]]
        if not vals:
            return None
        lo, hi = float(np.percentile(vals, 0.5)), float(np.percentile(vals, 99.5))
        span = max(hi - lo, 1e-3)
        # Headroom above the data for the legend (a row per series name), so that the
        # legend never covers a series.
        rows = len({SERIES.get(e, (e,))[0] for e in entities})
        return lo - 0.08 * span, hi + (0.1 + 0.25 * rows) * span

    def send(self, rec: Any, rr: Any) -> None:
        for entity, ts in self.t.items():
            rec.send_columns(
                f"/plots/{entity}",
                indexes=[rr.TimeColumn(TIMELINE, duration=np.asarray(ts))],
                columns=rr.Scalars.columns(scalars=np.asarray(self.v[entity])),
            )


@dataclass
class FlightRecording:
    """What :func:`record_flight` found, for the layout and the command's report."""

    counts: dict[str, int]
    duration_s: float
    has_frames: bool
    has_map: bool
    map_bounds: tuple[tuple[float, float], tuple[float, float]] | None
    plot_ranges: dict[str, tuple[float, float]]
    summary_found: bool


def _series_styles(rec: Any, rr: Any, present: Iterable[str]) -> None:
    for entity in present:
        name, color, width = SERIES.get(entity, (entity.rsplit("/", 1)[-1], GREY, 1.0))
        path = f"/plots/{entity}"
        if width > 0:
            rec.log(path, rr.SeriesLines(colors=[color], widths=[width], names=[name]), static=True)
        else:
            rec.log(
                path,
                rr.SeriesPoints(colors=[color], names=[name], markers=["circle"], marker_sizes=[2]),
                static=True,
            )


def _value(meta: Mapping[str, str], key: str, fmt: str = "{:.1f}") -> str:
    raw = meta.get(key, "")
    try:
        x = float(raw)
    except ValueError:
        return raw or "?"
    return fmt.format(x) if math.isfinite(x) else "?"


def summary_text(reader: FlightLogReader) -> tuple[str, bool]:
    """The summary panel's markdown, and whether the log carries a flight summary."""
    flight = reader.flight_metadata()
    verdict = reader.metadata.get(SUMMARY_METADATA) or (flight if "qon" in flight else {})
    route = flight.get("route", "?")
    policy = flight.get("policy", "?")
    clock = flight.get("clock", "real")
    lines = [f"### {route} · {policy} · {clock} clock", ""]
    if not verdict:
        lines.append("This log has no flight summary (only analysed HIL flights carry one).")
    else:
        outcome = verdict.get("outcome", "") or (
            "completed" if verdict.get("completed", "").lower() == "true" else "ended"
        )
        lines += [
            f"**{outcome}**: {verdict.get('end_reason', '?')}",
            "",
            "| | |",
            "|---|---|",
            f"| QoN | **{_value(verdict, 'qon', '{:.3f}')}** "
            f"(ε = {_value(verdict, 'epsilon_rad', '{:g}')} rad) |",
            f"| distance | **{_value(verdict, 'distance_m')} m** in "
            f"{_value(verdict, 'duration_s')} s |",
            f"| decisions | {verdict.get('decisions', '?')}, offload ratio "
            f"{_value(verdict, 'offload_ratio', '{:.2f}')}, {verdict.get('fallbacks', '?')} "
            "fallbacks |",
            f"| latency p50 / p95 | {_value(verdict, 'latency_ms_p50', '{:.0f}')} / "
            f"{_value(verdict, 'latency_ms_p95', '{:.0f}')} ms |",
        ]
    extra = [(k, flight[k]) for k in ("trace", "seed", "drone_id", "v_max_m_s") if k in flight]
    if extra:
        lines += ["", " · ".join(f"{k} `{v}`" for k, v in extra)]
    if reader.truncated:
        lines += ["", f"**Log {reader.damage_note}.**"]
    return "\n".join(lines), bool(verdict)


def _steering_vectors(steering_rad: np.ndarray, width: int, height: int) -> np.ndarray:
    """Arrows from the image's bottom centre, turned by the steering angle (right +)."""
    length = 0.35 * height
    return np.stack([length * np.sin(steering_rad), -length * np.cos(steering_rad)], axis=1)


def review_frame(data: bytes, fmt: str) -> tuple[bytes, str]:
    """A frame as the viewer gets it: PNG frames (exact, for replay) become JPEG q90,
    several times smaller, so that a long flight loads quickly in a web viewer."""
    import cv2

    if fmt != "png":
        return data, "image/jpeg"
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        return data, "image/png"
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 90])
    return (buf.tobytes(), "image/jpeg") if ok else (data, "image/png")


@dataclass
class _Timed:
    """Time-varying entities gathered as columns: one chunk each, not one per message."""

    t: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    rows: dict[str, list[Any]] = field(default_factory=lambda: defaultdict(list))

    def add(self, entity: str, t_s: float, row: Any) -> None:
        self.t[entity].append(t_s)
        self.rows[entity].append(row)

    def index(self, rr: Any, entity: str, lo: int = 0, hi: int | None = None) -> list[Any]:
        return [rr.TimeColumn(TIMELINE, duration=np.asarray(self.t[entity][lo:hi]))]


def _send_timed(rec: Any, rr: Any, timed: _Timed, image_size: tuple[int, int]) -> None:
    images = timed.rows.get("/camera/image", [])
    for lo in range(0, len(images), 50):  # chunks of 50 frames
        part = images[lo : lo + 50]
        rec.send_columns(
            "/camera/image",
            indexes=timed.index(rr, "/camera/image", lo, lo + 50),
            columns=rr.EncodedImage.columns(
                blob=[d for d, _ in part], media_type=[m for _, m in part]
            ),
        )
    steer = np.asarray(timed.rows.get("/camera/steering", []), dtype=np.float64)
    if steer.size:
        w, h = image_size
        rec.log("/camera/steering", rr.Arrows2D.from_fields(colors=[RED], radii=[2.0]), static=True)
        rec.send_columns(
            "/camera/steering",
            indexes=timed.index(rr, "/camera/steering"),
            columns=rr.Arrows2D.columns(
                origins=np.tile([w / 2, h * 0.95], (len(steer), 1)),
                vectors=_steering_vectors(steer, w, h),
            ),
        )
    marker = np.asarray(timed.rows.get("/map/drone", []), dtype=np.float64).reshape(-1, 3)
    if marker.size:
        rec.log("/map/drone", rr.Points2D.from_fields(colors=[ORANGE], radii=[-7.0]), static=True)
        rec.send_columns(
            "/map/drone",
            indexes=timed.index(rr, "/map/drone"),
            columns=rr.Points2D.columns(positions=marker[:, :2]),
        )
        heading = np.stack([np.sin(marker[:, 2]), -np.cos(marker[:, 2])], axis=1) * 6.0
        rec.log(
            "/map/drone/heading",
            rr.Arrows2D.from_fields(colors=[ORANGE], radii=[-2.0]),
            static=True,
        )
        rec.send_columns(
            "/map/drone/heading",
            indexes=timed.index(rr, "/map/drone"),
            columns=rr.Arrows2D.columns(origins=marker[:, :2], vectors=heading),
        )
    events = timed.rows.get("/events", [])
    if events:
        rec.send_columns(
            "/events",
            indexes=timed.index(rr, "/events"),
            columns=rr.TextLog.columns(text=[e for e, _ in events], level=[v for _, v in events]),
        )


def _mode_text(m: msgs.FlightModeChange) -> str:
    prev, cur = _MODE_NAMES.get(m.previous, "?"), _MODE_NAMES.get(m.current, "?")
    return f"mode {prev} -> {cur}" + (f": {m.reason}" if m.reason else "")


def record_flight(
    rec: Any, rr: Any, reader: FlightLogReader, *, quiet: bool = False
) -> FlightRecording:
    """Log the whole flight into the recording ``rec`` (see the module)."""
    records = list(reader.messages())
    if not records:
        raise ConfigError(f"{reader.path}: the log holds no messages")
    t0 = records[0].time_ns
    cols = _Columns()
    timed = _Timed()
    counts: dict[str, int] = defaultdict(int)
    traj: dict[str, list[tuple[float, float]]] = defaultdict(list)
    image_size = (448, 448)
    last_action: tuple[int, int, int] | None = None
    epsilon = float(reader.metadata.get(SUMMARY_METADATA, {}).get("epsilon_rad", EPSILON_RAD))
    marker_topic = next((t for t in ("/sim/vehicle_pose", "/vehicle/state") if reader.count(t)), "")
    next_marker_s = 0.0
    has_truth = reader.count("/analysis/truth") > 0
    with progress_bar(len(records), f"review {reader.path.name}", unit="msg", quiet=quiet) as bar:
        for r in records:
            bar.update(1)
            counts[r.topic] += 1
            t = (r.time_ns - t0) / 1e9
            m = r.msg
            if r.topic == "/camera/image":
                timed.add("/camera/image", t, review_frame(m.data, m.format))  # type: ignore[attr-defined]
            elif isinstance(m, msgs.NavDecision):
                if m.applied_time_ns:
                    e2e = (m.applied_time_ns - m.capture_time_ns) / 1e6
                    cols.add("latency/end_to_end_ms", t, e2e)
                if m.ready_time_ns and m.capture_time_ns:
                    cols.add("latency/ready_ms", t, (m.ready_time_ns - m.capture_time_ns) / 1e6)
                side = "edge" if m.location == msgs.Location.LOCATION_EDGE else "onboard"
                cols.add(f"action/{side}_px", t, m.action.resolution_px or math.nan)
                if not has_truth:
                    cols.add("steering/steering_rad", t, m.steering_rad)
                if math.isfinite(m.steering_rad):
                    timed.add("/camera/steering", t, m.steering_rad)
                if m.fallback != msgs.NavDecision.Fallback.FALLBACK_NONE:
                    reason = msgs.NavDecision.Fallback.Name(m.fallback).removeprefix("FALLBACK_")
                    timed.add("/events", t, (f"fell back to onboard: {reason}", "WARN"))
            elif isinstance(m, msgs.SchedulerAction):
                key = (m.resolution_px, m.location, m.jpeg_quality)
                if key != last_action:
                    last_action = key
                    where = _LOC.get(m.location, "?")
                    q = f" q{m.jpeg_quality}" if m.location == msgs.Location.LOCATION_EDGE else ""
                    timed.add("/events", t, (f"action: {m.resolution_px} px {where}{q}", "INFO"))
            elif isinstance(m, msgs.SchedulerState):
                cols.add("link/state_bandwidth_mbit_s", t, m.bandwidth_mbit_s)
                cols.add("scene/complexity", t, m.complexity)
                cols.add("scene/dynamics", t, m.dynamics)
            elif isinstance(m, msgs.LinkSample):
                cols.add(f"link/bandwidth_mbit_s_{m.source or 'sample'}", t, m.bandwidth_mbit_s)
            elif isinstance(m, msgs.EdgeAllocation):
                cols.add("link/allocated_cores", t, m.allocated_cores)
            elif isinstance(m, msgs.VelocitySetpoint):
                cols.add("setpoint/forward_m_s", t, m.forward_m_s)
                cols.add("setpoint/yaw_rate_rad_s", t, m.yaw_rate_rad_s)
            elif isinstance(m, msgs.VehicleState):
                p = m.position_ned_m
                traj[r.topic].append((p.x, p.y))
                if r.topic == marker_topic and t >= next_marker_s:
                    next_marker_s = t + 0.2
                    x, y = ne_to_xy([(p.x, p.y)])[0]
                    timed.add("/map/drone", t, (x, y, m.yaw_rad))
            elif isinstance(m, msgs.FlightModeChange):
                timed.add("/events", t, (_mode_text(m), "WARN" if is_alert(m) else "INFO"))
            elif isinstance(m, msgs.QonWindow):
                cols.add("qon/qon", t, m.qon)
            elif isinstance(m, msgs.DecisionTruth):
                cols.add("steering/steering_rad", t, m.steering_rad)
                cols.add("steering/truth_steering_rad", t, m.truth_steering_rad)
                cols.add("steering/band_upper_rad", t, m.truth_steering_rad + epsilon)
                cols.add("steering/band_lower_rad", t, m.truth_steering_rad - epsilon)
                cols.add("qon/error_rad", t, m.error_rad)
    if reader.truncated:
        timed.add("/events", 0.0, (f"log {reader.damage_note}", "WARN"))
    _send_timed(rec, rr, timed, image_size)
    duration = (records[-1].time_ns - t0) / 1e9
    has_frames = counts.get("/camera/image", 0) > 0
    if not has_frames:
        rec.log(
            "/camera/note",
            rr.TextDocument(
                "**This flight logged no camera frames.**\n\nVirtual-time flights and "
                "`--log-frames none` log none; the steering is in the plots.",
                media_type="text/markdown",
            ),
            static=True,
        )
    text, summary_found = summary_text(reader)
    rec.log("/summary", rr.TextDocument(text, media_type="text/markdown"), static=True)
    route_map = load_map(reader)
    drawn = log_map(rec, rr, route_map) if route_map is not None else []
    legend: list[tuple[str, list[int]]] = []
    if route_map is not None:
        legend += [("road", GREY), ("centreline", YELLOW)]
        if route_map.get("polygons"):
            legend.append(("obstacle", RED))
    colors = {"/sim/vehicle_pose": GREEN, "/vehicle/state": BLUE}
    names = {"/sim/vehicle_pose": "true path", "/vehicle/state": "reported path"}
    for topic_name, pts in traj.items():
        xy = ne_to_xy(pts)
        rec.log(
            f"/map/trajectory{topic_name}",
            rr.LineStrips2D([xy], colors=[colors[topic_name]], radii=[-1.0]),
            static=True,
        )
        drawn.append(xy)
        legend.append((names[topic_name], colors[topic_name]))
    if marker_topic:
        legend.append(("drone (at the time cursor)", ORANGE))
    bounds = None
    if drawn:
        allpts = np.vstack(drawn)
        lo, hi = allpts.min(axis=0), allpts.max(axis=0)
        pad = 0.06 * max(float(np.max(hi - lo)), 10.0)
        lo, hi = lo - pad, hi + pad
        # Room above the drawing for the legend rows.
        lo = lo - np.array([0.0, 0.045 * (hi - lo)[1] * (len(legend) + 1)])
        legend_and_scale(rec, rr, lo, hi, legend)
        bounds = ((float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1])))
    _series_styles(rec, rr, cols.t.keys())
    cols.send(rec, rr)
    ranges = {p: rng for p, _ in PLOTS if (rng := cols.range_of(p)) is not None}
    return FlightRecording(
        dict(counts), duration, has_frames, route_map is not None, bounds, ranges, summary_found
    )


def blueprint(found: FlightRecording) -> Any:
    """The review layout for what the log holds."""
    import rerun as rr
    import rerun.blueprint as rrb

    whole = rr.TimeRange(
        start=rr.TimeRangeBoundary.absolute(seconds=0.0),
        end=rr.TimeRangeBoundary.absolute(seconds=max(found.duration_s, 1.0)),
    )
    plots = []
    for origin, title in PLOTS:
        rng = found.plot_ranges.get(origin)
        plots.append(
            rrb.TimeSeriesView(
                origin=f"/plots/{origin}",
                name=title,
                axis_x=rrb.TimeAxis(view_range=whole, link=rrb.components.LinkAxis.Independent),
                axis_y=rrb.ScalarAxis(range=rng) if rng is not None else None,
                plot_legend=rrb.PlotLegend(corner=rrb.Corner2D.RightTop, visible=True),
                time_ranges=rrb.VisibleTimeRange(
                    TIMELINE,
                    start=rr.TimeRangeBoundary.infinite(),
                    end=rr.TimeRangeBoundary.infinite(),
                ),
            )
        )
    camera = (
        rrb.Spatial2DView(origin="/camera", name="camera and steering")
        if found.has_frames
        else rrb.TextDocumentView(origin="/camera/note", name="camera")
    )
    bounds = None
    if found.map_bounds is not None:
        bounds = rrb.VisualBounds2D(x_range=found.map_bounds[0], y_range=found.map_bounds[1])
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                camera,
                rrb.TextDocumentView(origin="/summary", name="flight summary"),
                rrb.TextLogView(
                    origin="/events",
                    name="events",
                    columns=rrb.archetypes.TextLogColumns(
                        timeline_columns=[rrb.encodings.TimelineColumn(TIMELINE)],
                        text_log_columns=[
                            rrb.encodings.TextLogColumn("LogLevel"),
                            rrb.encodings.TextLogColumn("Body"),
                            rrb.encodings.TextLogColumn("EntityPath", visible=False),
                        ],
                    ),
                ),
                row_shares=[5, 3, 3],
            ),
            rrb.Spatial2DView(origin="/map", name="map (north up)", visual_bounds=bounds),
            rrb.Vertical(*plots, row_shares=[4, 2, 2, 2, 2, 2, 2]),
            column_shares=[2, 2, 3],
        ),
        rrb.TimePanel(timeline=TIMELINE, state="collapsed"),
        collapse_panels=True,
    )
