"""The fault matrix on a short route: each part killed mid-flight, in real time (every part
a process) and in virtual time, with the same effects: a dead edge or link makes the drone
compute on board and fly on; a dead camera hovers it, then the stall action lands it; a
dead autopilot ends commanding within the link timeout, and the flight exits non-zero.
Every log stays whole, and the setpoint stream never pauses while the drone is commanded.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from hil.scenario.fault_matrix import CLOCKS, FaultRow, fault_matrix
from sim.flight.spec import FlightSpec
from tests.hil.test_flight import MAX_SETPOINT_GAP_S
from tests.sim.test_virtual_flight import route_file  # noqa: F401 (a fixture)

pytestmark = pytest.mark.hil
KILL_S = 6.0


@pytest.mark.parametrize("clock", CLOCKS)
def test_each_part_killed_mid_flight(route_file: Path, tmp_path: Path, clock: str) -> None:  # noqa: F811
    spec = FlightSpec(
        route=str(route_file),
        policy="offload",
        traces=("const:20",),  # the edge serves before the kill whatever the machine's load
        time_limit_s=60.0,
        extra_onboard_args=("--edge-warmup-s", "8"),
    )
    rows = {r.part: r for r in fault_matrix(spec, KILL_S, tmp_path, clocks=[clock])}
    for r in rows.values():
        assert r.log_complete, r
        assert r.max_setpoint_gap_s < MAX_SETPOINT_GAP_S, r
    for part in ("edge", "link"):
        r = rows[part]
        assert r.completed and r.exit_code == 0, r
        assert r.decisions_after_kill > 0 and r.fallbacks_after_kill == r.decisions_after_kill, r
    cam: FaultRow = rows["camera"]
    assert not cam.completed and cam.decisions_after_kill <= 1, cam
    assert "no fresh decision" in cam.end_reason or "camera" in cam.end_reason, cam
    ap: FaultRow = rows["autopilot"]
    assert not ap.completed and ap.exit_code != 0, ap
    assert "vehicle link lost" in ap.end_reason, ap
