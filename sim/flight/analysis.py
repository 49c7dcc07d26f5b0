"""After a HIL flight: the ground truth of every decision, QoN, latency, the final log.

The ground truth of a decision is the model's 448 px, JPEG-95 prediction on the frame
rendered at the pose where the decision was *applied* (paper Sec. III-A): the drone's
true pose at ``applied_time_ns``, interpolated between the simulator's logged poses, seen
through the same camera and appearance as in flight. QoN (Eq. 2) is computed per window
of tau seconds; the flight's QoN is the mean over its windows, as the scheduler's reward.

The final log is the flight's raw log with ``/analysis/truth`` and ``/analysis/qon`` added,
the summary in its metadata (:func:`summary_metadata`, the ``a3d.summary`` record) and
each channel's ``rate_hz`` as measured, so one file holds the flight and its verdict.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from google.protobuf.message import Message

from a3d import msgs
from a3d.clock import NS_PER_S, ns_to_s
from a3d.flight_log import FLIGHT_METADATA, SUMMARY_METADATA, FlightLogReader, FlightLogWriter
from a3d.nav.edge_view import truth_steering_rad
from a3d.nav.engines import NavEngine
from a3d.qon import EPSILON_RAD, WINDOW_S, windowed_qon
from a3d.safe_output import temp_name
from a3d.topics import TOPICS
from sim.flight.monitor import FlightMonitor
from sim.flight.spec import DroneSummary, FlightSpec
from sim.world.appearance import Appearance
from sim.world.camera import DronePose
from sim.world.renderer import Renderer


@dataclass(frozen=True)
class DecisionStats:
    """What a flight's applied decisions say about its pipeline, computed the same way
    for a real-time flight's log and a virtual flight's decisions."""

    decisions: int
    latency_ms_p50: float  # capture to applied
    latency_ms_p95: float
    offload_ratio: float
    fallbacks: int

    @classmethod
    def of(cls, applied: Sequence[msgs.NavDecision]) -> DecisionStats:
        lat = np.array([(d.applied_time_ns - d.capture_time_ns) / 1e6 for d in applied])
        n = len(applied)
        return cls(
            decisions=n,
            latency_ms_p50=float(np.percentile(lat, 50)) if n else math.nan,
            latency_ms_p95=float(np.percentile(lat, 95)) if n else math.nan,
            offload_ratio=(
                sum(d.location == msgs.Location.LOCATION_EDGE for d in applied) / n if n else 0.0
            ),
            fallbacks=sum(d.fallback != msgs.NavDecision.Fallback.FALLBACK_NONE for d in applied),
        )


@dataclass(frozen=True)
class RunnerVerdict:
    """How the runner saw a real-time flight end (its monitor's verdict), the part of the
    ``a3d.summary`` record the log analysis cannot tell."""

    outcome: str
    end_reason: str
    completed: bool
    distance_m: float
    duration_s: float

    @classmethod
    def of(cls, monitor: FlightMonitor, end_reason: str) -> RunnerVerdict:
        return cls(
            monitor.outcome, end_reason, monitor.completed, monitor.distance_m, monitor.duration_s
        )


@dataclass(frozen=True)
class FlightAnalysis:
    stats: DecisionStats  # of the applied decisions
    qon: float  # mean of the window QoNs
    qon_windows: list[float]
    mean_abs_error_rad: float

    def verdict_values(self) -> dict[str, Any]:
        """The values of the ``a3d.summary`` record this analysis gives."""
        return {**asdict(self.stats), "qon": self.qon}


def drone_summary(
    monitor: FlightMonitor,
    stats: DecisionStats,
    qon: float,
    *,
    drone_id: str,
    spec: FlightSpec,
    trace: str,
    log_path: Path,
    end_reason: str | None = None,
    exit_code: int = 0,
) -> DroneSummary:
    """A drone's summary, built by one rule for the real-time and the virtual-time flight:
    the monitor's verdict, the decisions' statistics and the flight's QoN."""
    return DroneSummary(
        exit_code=exit_code,
        drone_id=drone_id,
        route=spec.route,
        policy=spec.policy,
        trace=trace,
        completed=monitor.completed,
        outcome=monitor.outcome,
        end_reason=monitor.reason if end_reason is None else end_reason,
        distance_m=monitor.distance_m,
        duration_s=monitor.duration_s,
        decisions=stats.decisions,
        qon=qon,
        latency_ms_p50=stats.latency_ms_p50,
        latency_ms_p95=stats.latency_ms_p95,
        offload_ratio=stats.offload_ratio,
        fallbacks=stats.fallbacks,
        log_path=str(log_path),
    )


# The ``a3d.summary`` record's keys (``a3d.flight_log``) and how each value is written.
_SUMMARY_FORMAT: dict[str, Callable[[Any], str]] = {
    "outcome": str,
    "end_reason": str,
    "completed": lambda x: str(bool(x)).lower(),
    "distance_m": "{:.2f}".format,
    "duration_s": "{:.2f}".format,
    "decisions": str,
    "qon": "{:.4f}".format,
    "latency_ms_p50": "{:.1f}".format,
    "latency_ms_p95": "{:.1f}".format,
    "offload_ratio": "{:.4f}".format,
    "fallbacks": str,
}


def summary_metadata(values: Mapping[str, Any], epsilon_rad: float = EPSILON_RAD) -> dict[str, str]:
    """The ``a3d.summary`` metadata record of a flight from its verdict's values (the
    fields of a :class:`DroneSummary`, or a :class:`FlightAnalysis`'s and the runner's)."""
    out = {key: fmt(values[key]) for key, fmt in _SUMMARY_FORMAT.items()}
    out["epsilon_rad"] = f"{epsilon_rad:g}"
    return out


def summary_metadata_of(d: DroneSummary, epsilon_rad: float = EPSILON_RAD) -> dict[str, str]:
    """:func:`summary_metadata` of a drone's summary (the virtual-time flight's)."""
    return summary_metadata(asdict(d), epsilon_rad)


def measured_rates_hz(records: list[tuple[str, int]]) -> dict[str, float]:
    """Each topic's logged rate: messages per second over its own span (0 for one)."""
    first: dict[str, int] = {}
    last: dict[str, int] = {}
    count: dict[str, int] = {}
    for name, t in records:
        first.setdefault(name, t)
        last[name] = t
        count[name] = count.get(name, 0) + 1
    return {
        name: (count[name] - 1) / ns_to_s(last[name] - first[name])
        if last[name] > first[name]
        else 0.0
        for name in count
    }


def _interp_pose(times: list[int], states: list[msgs.VehicleState], t: int) -> DronePose | None:
    if not times:
        return None
    i = bisect.bisect_left(times, t)
    if i == 0 or i == len(times):
        s = states[min(i, len(times) - 1)]
        p = s.position_ned_m
        return DronePose(p.x, p.y, p.z, s.yaw_rad, s.pitch_rad, s.roll_rad)
    t0, t1 = times[i - 1], times[i]
    a, b = states[i - 1], states[i]
    w = (t - t0) / (t1 - t0) if t1 > t0 else 0.0

    pa, pb = a.position_ned_m, b.position_ned_m
    pose_a = DronePose(pa.x, pa.y, pa.z, a.yaw_rad, a.pitch_rad, a.roll_rad)
    return pose_a.toward(DronePose(pb.x, pb.y, pb.z, b.yaw_rad, b.pitch_rad, b.roll_rad), w)


def truth_at(
    renderer: Renderer, appearance: Appearance, engine: NavEngine, pose: DronePose, seed: int
) -> float:
    """The ideal decision for the scene at ``pose``: 448 px, JPEG 95, no latency
    (:func:`~a3d.nav.edge_view.truth_steering_rad`)."""
    return truth_steering_rad(engine, renderer.render(pose, appearance, frame_seed=seed))


def qon_windows(
    truths: Sequence[msgs.DecisionTruth],
    end_ns: int,
    window_s: float = WINDOW_S,
    epsilon_rad: float = EPSILON_RAD,
) -> list[msgs.QonWindow]:
    """A flight's QoN windows (Eq. 2): tau-long windows from its first applied decision
    to the flight's end, each over the decisions applied inside it (the same definition
    for the real-time analysis, the virtual flight and the studies' re-computation)."""
    if not truths:
        return []
    start = min(t.timestamp_ns for t in truths)
    stop = max(end_ns, max(t.timestamp_ns for t in truths) + 1)
    qons = windowed_qon(
        [ns_to_s(t.timestamp_ns - start) for t in truths],
        [t.steering_rad for t in truths],
        [t.truth_steering_rad for t in truths],
        0.0,
        ns_to_s(stop - start),
        window_s,
        epsilon_rad,
    )
    out = []
    for k, q in enumerate(qons):
        w0 = start + round(k * window_s * NS_PER_S)
        w1 = start + round((k + 1) * window_s * NS_PER_S)
        inside = [t for t in truths if w0 <= t.timestamp_ns < w1]
        out.append(
            msgs.QonWindow(
                timestamp_ns=w1,
                window_start_ns=w0,
                qon=float(q),
                decisions=len(inside),
                successes=sum(
                    abs(t.steering_rad - t.truth_steering_rad) <= epsilon_rad + 1e-12
                    for t in inside
                ),
                epsilon_rad=epsilon_rad,
            )
        )
    return out


def flight_qon(windows: Sequence[msgs.QonWindow]) -> float:
    """A flight's QoN: the mean over its windows (0 when it applied nothing)."""
    return float(np.mean([w.qon for w in windows])) if windows else 0.0


def analyse_flight(
    raw_log: Path,
    final_log: Path,
    renderer: Renderer,
    appearance: Appearance,
    engine: NavEngine,
    *,
    verdict: RunnerVerdict,
    metadata: Mapping[str, str] | None = None,
    epsilon_rad: float = EPSILON_RAD,
    window_s: float = WINDOW_S,
    end_ns: int | None = None,
) -> FlightAnalysis:
    """Ground truth and QoN of a real-time flight's raw log, written with the raw log's
    records, ``verdict`` and ``metadata`` (extra ``a3d.flight`` entries) into ``final_log``."""
    reader = FlightLogReader(raw_log)
    records = list(reader.messages())
    poses = [(r.time_ns, r.msg) for r in records if r.topic == "/sim/vehicle_pose"]
    times = [t for t, _ in poses]
    states: list[Any] = [s for _, s in poses]
    decisions = [r.msg for r in records if r.topic == "/nav/decision"]
    applied = [
        d
        for d in decisions
        if isinstance(d, msgs.NavDecision) and d.applied_time_ns and math.isfinite(d.steering_rad)
    ]
    truths: list[msgs.DecisionTruth] = []
    for i, d in enumerate(applied):
        pose = _interp_pose(times, states, d.applied_time_ns)
        if pose is None or pose.altitude_m < 0.2:
            continue
        truth = truth_at(renderer, appearance, engine, pose, i)
        err = abs(d.steering_rad - truth)
        truths.append(
            msgs.DecisionTruth(
                timestamp_ns=d.applied_time_ns,
                capture_time_ns=d.capture_time_ns,
                steering_rad=d.steering_rad,
                truth_steering_rad=truth,
                error_rad=err,
                success=err <= epsilon_rad + 1e-12,
            )
        )
    windows = qon_windows(truths, end_ns or 0, window_s, epsilon_rad)
    result = FlightAnalysis(
        stats=DecisionStats.of(applied),
        qon=flight_qon(windows),
        qon_windows=[w.qon for w in windows],
        mean_abs_error_rad=float(np.mean([t.error_rad for t in truths])) if truths else math.nan,
    )
    _write_final(
        reader, records, truths, windows, final_log, result, verdict, metadata or {}, epsilon_rad
    )
    return result


def _write_final(
    reader: FlightLogReader,
    records: list[Any],
    truths: list[msgs.DecisionTruth],
    windows: list[msgs.QonWindow],
    path: Path,
    result: FlightAnalysis,
    runner: RunnerVerdict,
    metadata: Mapping[str, str],
    epsilon_rad: float,
) -> None:
    verdict = summary_metadata({**asdict(runner), **result.verdict_values()}, epsilon_rad)
    meta = dict(reader.flight_metadata())
    meta.update(metadata)
    meta.update(verdict)
    meta["analysed_from"] = str(reader.path)
    offset = reader.offset_ns
    # The channels the writer derives (Foxglove's transforms, scene) are derived again
    # from what they came from, so each is written by one rule.
    extra: list[tuple[str, int, Message]] = [("/analysis/truth", t.timestamp_ns, t) for t in truths]
    extra += [("/analysis/qon", q.timestamp_ns, q) for q in windows]
    merged = [
        (r.topic, r.time_ns, r.msg) for r in records if not TOPICS[r.topic].derived_from
    ] + extra
    merged.sort(key=lambda x: x[1])
    start_ns = merged[0][1] if merged else 0
    rates = measured_rates_hz(
        [(r.topic, r.time_ns) for r in records] + [(name, t) for name, t, _ in extra]
    )
    # Same clock offset as the raw log, so every time stays exactly what it was.
    # Replaces the raw log (read whole above) in one rename once it is complete.
    w = FlightLogWriter(
        path,
        metadata=meta,
        monotonic_ns=0,
        unix_ns=offset,
        rates_hz=rates,
        overwrite=True,
        writing=temp_name(path, "analysis"),
    )
    try:
        for name, record in reader.metadata.items():
            if name not in (FLIGHT_METADATA, SUMMARY_METADATA):  # e.g. the app's statistics
                w.add_metadata(name, record)
        w.add_metadata(SUMMARY_METADATA, verdict)
        for name, data in reader.attachments.items():
            media = "application/json" if name.endswith(".json") else "application/octet-stream"
            # At the flight's start: the scene derived from the map must not stretch the
            # log's time range back to the clock's origin.
            w.attach(name, media, data, start_ns)
        for topic_name, t, m in merged:
            w.write(topic_name, m, t)
    finally:
        w.close()
