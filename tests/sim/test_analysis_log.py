"""The analysed (final) log: derived channels written once, measured rates, the summary."""

from __future__ import annotations

import json
import math
from pathlib import Path

from mcap.reader import make_reader

from a3d import msgs
from a3d.flight_log import SUMMARY_METADATA, FlightLogReader, FlightLogWriter
from sim.flight.analysis import (
    DecisionStats,
    FlightAnalysis,
    RunnerVerdict,
    _write_final,
    summary_metadata_of,
)
from sim.flight.spec import DroneSummary

T0 = 7_000_000_000


def test_the_final_log_derives_each_channel_once_and_measures_rates(tmp_path: Path) -> None:
    raw = tmp_path / "raw.mcap"
    w = FlightLogWriter(raw, monotonic_ns=T0, unix_ns=10**18)
    w.attach("map.json", "application/json", json.dumps({"lines": [], "polygons": []}).encode(), T0)
    for i in range(40):  # 8 Hz for 4.875 s
        st = msgs.VehicleState(timestamp_ns=T0 + i * 125_000_000, yaw_rad=0.1)
        w.write("/vehicle/state", st)
    w.close()
    reader = FlightLogReader(raw)
    assert reader.count("/tf") == 40 and reader.count("/map/scene") == 1
    result = FlightAnalysis(DecisionStats(0, 100.0, 200.0, 0.25, 1), 0.5, [0.5], math.nan)
    verdict = RunnerVerdict("off_road", "left the road", False, 45.5, 22.2)
    final = tmp_path / "final.mcap"
    _write_final(
        reader, list(reader.messages()), [], [], final, result, verdict, {"drone_id": "d0"}, 0.13
    )

    log = FlightLogReader(final)
    assert log.count("/tf") == 40 and log.count("/map/scene") == 1  # not doubled
    scene = next(log.messages("/map/scene"))
    assert scene.time_ns == T0  # at the flight's start, not the clock's origin
    verdict = log.metadata[SUMMARY_METADATA]
    assert verdict["outcome"] == "off_road" and verdict["completed"] == "false"
    assert verdict["distance_m"] == "45.50" and verdict["qon"] == "0.5000"
    assert verdict["fallbacks"] == "1" and verdict["epsilon_rad"] == "0.13"
    flight = log.flight_metadata()
    assert flight["qon"] == "0.5000" and flight["drone_id"] == "d0"  # and in a3d.flight
    assert flight["end_reason"] == "left the road"
    with open(final, "rb") as f:
        rates = {
            c.topic: c.metadata["rate_hz"] for c in make_reader(f).get_summary().channels.values()
        }  # type: ignore[union-attr]
    assert rates["/vehicle/state"] == "8" and rates["/tf"] == "8"  # measured, not nominal 10


def test_a_virtual_flights_summary_is_the_same_record() -> None:
    d = DroneSummary(
        drone_id="d0",
        route="campus",
        policy="a3d",
        trace="synthetic:synth_b1_0",
        completed=True,
        outcome="finished",
        end_reason="reached the end of the route",
        distance_m=299.7,
        duration_s=111.6,
        decisions=599,
        qon=0.937,
        latency_ms_p50=167.0,
        latency_ms_p95=267.0,
        offload_ratio=0.9,
        fallbacks=0,
        log_path="x.mcap",
    )
    rec = summary_metadata_of(d)
    assert rec["qon"] == "0.9370" and rec["distance_m"] == "299.70" and rec["completed"] == "true"
    assert set(rec) == {
        "outcome",
        "end_reason",
        "completed",
        "distance_m",
        "duration_s",
        "decisions",
        "qon",
        "latency_ms_p50",
        "latency_ms_p95",
        "offload_ratio",
        "fallbacks",
        "epsilon_rad",
    }
