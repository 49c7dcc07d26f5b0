"""What a study reads back from its flights' logs: QoN at other epsilons, and the
per-decision latency and error the multi-drone CDFs plot.

Both come from the ``/analysis/truth`` messages every analysed flight log has (one per
applied decision: its steering, the ground truth at its apply time, its capture time)
and the ``/analysis/qon`` windows (which say the span QoN was taken over). QoN at another
epsilon is Eq. (2) again (:func:`a3d.qon.windowed_qon`) over the same windows: no flight
is flown again.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from a3d import msgs
from a3d.clock import ns_to_s
from a3d.flight_log import FlightLogReader
from a3d.qon import WINDOW_S, windowed_qon
from sim.flight.analysis import flight_qon as mean_over_windows


@dataclass(frozen=True)
class LoggedDecisions:
    """The applied decisions of one drone's flight, as its analysis recorded them."""

    applied_s: np.ndarray  # apply time, seconds from the first window's start
    steering_rad: np.ndarray
    truth_rad: np.ndarray
    latency_ms: np.ndarray  # apply - capture
    span_s: float  # the span QoN's windows cover
    window_s: float


def read_decisions(path: str | Path) -> LoggedDecisions:
    reader = FlightLogReader(path)
    truths = [
        m for r in reader.messages("/analysis/truth") if isinstance(m := r.msg, msgs.DecisionTruth)
    ]
    windows = [
        m for r in reader.messages("/analysis/qon") if isinstance(m := r.msg, msgs.QonWindow)
    ]
    if windows:
        start = windows[0].window_start_ns
        span_s = ns_to_s(windows[-1].timestamp_ns - start)
        window_s = ns_to_s(windows[0].timestamp_ns - windows[0].window_start_ns)
    else:
        start = truths[0].timestamp_ns if truths else 0
        span_s, window_s = 0.0, WINDOW_S
    return LoggedDecisions(
        applied_s=np.array([ns_to_s(t.timestamp_ns - start) for t in truths], dtype=np.float64),
        steering_rad=np.array([t.steering_rad for t in truths], dtype=np.float64),
        truth_rad=np.array([t.truth_steering_rad for t in truths], dtype=np.float64),
        latency_ms=np.array(
            [(t.timestamp_ns - t.capture_time_ns) / 1e6 for t in truths], dtype=np.float64
        ),
        span_s=span_s,
        window_s=window_s,
    )


def flight_qon(d: LoggedDecisions, epsilon_rad: float) -> float:
    """The flight's QoN at ``epsilon_rad``: the mean over its windows, as its summary."""
    if d.applied_s.size == 0:
        return 0.0
    q = windowed_qon(
        d.applied_s, d.steering_rad, d.truth_rad, 0.0, d.span_s, d.window_s, epsilon_rad
    )
    # the flight's QoN as its analysis takes it: the mean over its windows
    return mean_over_windows([msgs.QonWindow(qon=float(x)) for x in q])


def drone_logs(summary: Mapping[str, Any]) -> list[str]:
    """The log of each drone of a flight's summary."""
    drones = summary.get("drones") or []
    return [str(d["log_path"]) for d in drones] if drones else [str(summary["log_path"])]


def qon_at_epsilons(summary: Mapping[str, Any], epsilons: Sequence[float]) -> dict[float, float]:
    """A flight's QoN at each epsilon (the mean over its drones, as its summary's QoN)."""
    per_drone = [read_decisions(p) for p in drone_logs(summary)]
    return {
        e: float(np.mean([flight_qon(d, e) for d in per_drone])) if per_drone else math.nan
        for e in epsilons
    }


def pooled_decisions(summaries: Iterable[Mapping[str, Any]]) -> tuple[np.ndarray, np.ndarray]:
    """(latency ms, |error| rad) of every applied decision of every drone of the flights."""
    lat: list[np.ndarray] = []
    err: list[np.ndarray] = []
    for s in summaries:
        for p in drone_logs(s):
            d = read_decisions(p)
            lat.append(d.latency_ms)
            err.append(np.abs(d.steering_rad - d.truth_rad))
    if not lat:
        return np.zeros(0), np.zeros(0)
    return np.concatenate(lat), np.concatenate(err)
