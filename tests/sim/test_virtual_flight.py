"""The virtual-time flight: same cores, no processes, deterministic, far faster than real time."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from a3d import msgs
from a3d.flight_log import FlightLogReader
from hil.scenario.runner import run_flight
from sim.flight.spec import FlightSpec
from tests.hil.test_flight import ROUTE
from tests.mocks.single_resolution_weights import write_straight_dronet

SUMMARY_KEYS = {
    "route",
    "policy",
    "completed",
    "distance_m",
    "duration_s",
    "decisions",
    "qon",
    "latency_ms_p50",
    "latency_ms_p95",
    "offload_ratio",
    "log_path",
}


@pytest.fixture(scope="module")
def route_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("route") / "test_straight.json"
    path.write_text(json.dumps(ROUTE))
    return path


def _fly(route: Path, tmp: Path, name: str, **kw: object) -> dict[str, object]:
    spec = FlightSpec(route=str(route), clock="virtual", log=tmp / f"{name}.mcap", **kw)  # type: ignore[arg-type]
    return json.loads(run_flight(spec).to_json())  # type: ignore[no-any-return]


def test_virtual_offload_flight(route_file: Path, tmp_path: Path) -> None:
    s = _fly(route_file, tmp_path, "v", policy="offload")
    assert s.keys() >= SUMMARY_KEYS
    assert s["completed"] is True and s["offload_ratio"] > 0.8
    assert 0 < s["duration_s"] <= spec_time(s)  # from take-off, within the virtual flight
    assert 100 < s["latency_ms_p50"] < 600  # offloaded: faster than the UP Core's 0.6 s
    spec = s["spec"]
    # how much faster than real time is a benchmark's business (bench/bench_flight.py)
    assert isinstance(spec, dict) and spec["virtual_time_s"] > 0 and spec["speed_up"] > 0
    log = FlightLogReader(str(s["log_path"]))
    assert log.count("/analysis/truth") == s["decisions"] and log.count("/sim/vehicle_pose") > 0
    d = next(r.msg for r in log.messages("/nav/decision"))
    assert isinstance(d, msgs.NavDecision) and d.applied_time_ns >= d.ready_time_ns > 0


def test_the_edge_is_warmed_up_before_take_off(route_file: Path, tmp_path: Path) -> None:
    """As the onboard app does: one offload before offboard begins, so the scheduler's
    first state already has a bandwidth estimate (training starts warm too)."""
    s = _fly(route_file, tmp_path, "w", policy="local")
    log = FlightLogReader(str(s["log_path"]))
    first_sample = next(r.msg for r in log.messages("/link/sample"))
    offboard = next(r.msg for r in log.messages("/vehicle/mode"))
    state = next(r.msg for r in log.messages("/scheduler/state"))
    assert isinstance(first_sample, msgs.LinkSample) and first_sample.outcome == "ok"
    assert isinstance(offboard, msgs.FlightModeChange)
    assert offboard.current == msgs.FlightMode.FLIGHT_MODE_OFFBOARD
    assert 0 < first_sample.timestamp_ns <= offboard.timestamp_ns
    assert isinstance(state, msgs.SchedulerState)
    assert state.bandwidth_mbit_s == pytest.approx(first_sample.bandwidth_mbit_s)
    # the airframe is logged while it waits (not in offboard yet), once per pose tick
    poses = [r.msg for r in log.messages("/sim/vehicle_pose")]
    stamps = [m.timestamp_ns for m in poses]  # type: ignore[attr-defined]
    assert stamps == sorted(set(stamps)) and stamps[0] == 0
    assert poses[0].flight_mode == msgs.FlightMode.FLIGHT_MODE_HOLD  # type: ignore[attr-defined]


def spec_time(summary: dict[str, object]) -> float:
    spec = summary["spec"]
    assert isinstance(spec, dict)
    return float(spec["virtual_time_s"])


def test_virtual_flights_repeat_exactly(route_file: Path, tmp_path: Path) -> None:
    a = _fly(route_file, tmp_path, "a", policy="dynamic", seed=3)
    b = _fly(route_file, tmp_path, "b", policy="dynamic", seed=3)
    for k in ("distance_m", "decisions", "qon", "latency_ms_p50", "offload_ratio"):
        assert a[k] == b[k], k


def test_virtual_local_is_slower_than_offload(route_file: Path, tmp_path: Path) -> None:
    local = _fly(route_file, tmp_path, "l", policy="local")
    assert local["offload_ratio"] == 0.0
    assert local["latency_ms_p50"] == pytest.approx(600, abs=40)  # UP Core 0.588 s + a tick


def test_virtual_drones_share_the_edge(route_file: Path, tmp_path: Path) -> None:
    s = _fly(route_file, tmp_path, "fleet", policy="offload", drones=2, edge_cores=4.0)
    drones = s["drones"]
    assert isinstance(drones, list) and len(drones) == 2
    logs = [FlightLogReader(str(d["log_path"])) for d in drones]
    cores = [next(r.msg for r in lg.messages("/edge/allocation")) for lg in logs]
    total = sum(c.enforced_cores for c in cores)  # type: ignore[attr-defined]
    assert 0 < total <= 4.0 + 1e-9


def test_forced_latency_flies_448_onboard_at_that_latency(route_file: Path, tmp_path: Path) -> None:
    s = _fly(route_file, tmp_path, "L", forced_latency_s=0.3, time_limit_s=20.0)
    spec = s["spec"]
    assert isinstance(spec, dict)
    assert (spec["policy"], spec["action"], spec["device_profile"]) == (
        "fixed",
        "448/onboard",
        "const:0.3",
    )
    assert s["offload_ratio"] == 0.0
    # applied at the first keeper tick (30 Hz) after the decision is ready
    assert 300.0 <= s["latency_ms_p50"] <= 300.0 + 1000.0 / 30 + 1e-6


@pytest.mark.parametrize(
    ("part", "ends", "reason"),
    [
        ("edge", False, ""),  # the drone falls back and flies on
        ("link", False, ""),
        ("autopilot", True, "vehicle link lost"),  # no heartbeat: commanding ends
        ("camera", True, "no fresh decision"),  # no frames: hover, then the stall action
    ],
)
def test_faults_act_in_virtual_time(
    route_file: Path, tmp_path: Path, part: str, ends: bool, reason: str
) -> None:
    s = _fly(
        route_file, tmp_path, part, policy="offload", traces=("const:20",), kills=((part, 5.0),)
    )
    log = FlightLogReader(str(s["log_path"]))
    (kill_ns,) = [int(v) for k, v in log.flight_metadata().items() if k.startswith("killed_")]
    assert 5e9 <= kill_ns < 6e9  # --kill PART@S: S seconds after take-off, as in real time
    after = [
        r.msg
        for r in log.messages("/nav/decision")
        if isinstance(r.msg, msgs.NavDecision) and r.msg.capture_time_ns > kill_ns
    ]
    before = [
        r.msg
        for r in log.messages("/nav/decision")
        if isinstance(r.msg, msgs.NavDecision) and r.msg.capture_time_ns < kill_ns
    ]
    assert any(d.location == msgs.Location.LOCATION_EDGE for d in before)  # it was serving
    if not ends:
        assert s["completed"] is True and s["exit_code"] == 0
        assert after and all(
            d.fallback == msgs.NavDecision.Fallback.FALLBACK_EDGE_ABSENT for d in after
        )
        return
    assert s["completed"] is False and s["exit_code"] == 1
    assert reason in str(s["end_reason"])
    last = [r.msg for r in log.messages("/vehicle/mode")][-1]
    assert isinstance(last, msgs.FlightModeChange) and reason in last.reason


def test_a_bad_kill_is_refused_before_take_off(route_file: Path, tmp_path: Path) -> None:
    from a3d.errors import ConfigError

    with pytest.raises(ConfigError, match="no part 'bogus'"):
        _fly(route_file, tmp_path, "bogus", kills=(("bogus", 5.0),))
    with pytest.raises(ConfigError, match="no drone 'd3'"):
        _fly(route_file, tmp_path, "d3", kills=(("d3-camera", 5.0),))


def test_a_single_resolution_set_flies_and_the_log_says_at_what(
    route_file: Path, tmp_path: Path
) -> None:
    """The original DroNet's kind of weight set (200 px only) flies the scheduler's
    actions at its own resolution, on board and on the edge; the log names the set (a
    replay loads it) and says that the actions' resolutions chose nothing."""
    weights = write_straight_dronet(tmp_path / "dronet")
    s = _fly(route_file, tmp_path, "dronet", policy="a3d", weights=str(weights), time_limit_s=20.0)
    assert isinstance(s["decisions"], int) and s["decisions"] > 10, s
    log = FlightLogReader(str(s["log_path"]))
    meta = log.flight_metadata()
    assert meta["weights"] == str(weights)
    assert "serves 200 px only (dronet crop)" in meta["model_input"]
    ds = [r.msg for r in log.messages("/nav/decision") if isinstance(r.msg, msgs.NavDecision)]
    assert {d.location for d in ds} >= {msgs.Location.LOCATION_EDGE}
    # the scheduler chose among its own resolutions; none of them is the set's
    assert {d.action.resolution_px for d in ds} <= {448, 224, 112}
    shipped = FlightLogReader(str(_fly(route_file, tmp_path, "v3", time_limit_s=3.0)["log_path"]))
    assert shipped.flight_metadata()["weights"] == "shipped"
    assert shipped.flight_metadata()["model_input"] == "112, 224, 448 px, centre-square crop"
