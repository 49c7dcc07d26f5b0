"""When a flight ends: the route's end, leaving the road, a stall, the time limit."""

from __future__ import annotations

from a3d import msgs
from a3d.clock import NS_PER_S
from sim.flight.monitor import STALL_PROGRESS_M, FlightMonitor
from sim.world.route import Route
from sim.world.route_io import parse_route


def _straight(length_m: float = 100.0) -> Route:
    return parse_route(
        {
            "schema": "a3d.route/1",
            "name": "t",
            "road": {"width_m": 6.0, "surface": {"kind": "asphalt"}},
            "centreline": [{"type": "straight", "length_m": length_m}],
        }
    )


def _fly(m: FlightMonitor, track: list[tuple[float, float, float]]) -> bool:
    """Feed (t_s, north_m, east_m) poses at 2.5 m altitude; True once the flight ended."""
    for t_s, north_m, east_m in track:
        pose = msgs.VehicleState(position_ned_m=msgs.Vector3(x=north_m, y=east_m, z=-2.5))
        if m.on_pose(pose, int(t_s * NS_PER_S)):
            return True
    return False


def test_a_hovering_flight_ends_as_stalled_where_it_stopped() -> None:
    m = FlightMonitor(_straight(), time_limit_s=600.0, stall_s=30.0)
    flying = [(0.1 * k, 0.3 * k, 0.0) for k in range(100)]  # 30 m at 3 m/s
    hover = [(10.0 + 0.1 * k, 30.0, 0.0) for k in range(400)]  # 40 s in one place
    assert _fly(m, flying + hover)
    assert m.outcome == "stalled" and not m.completed
    assert m.reason.startswith("stalled at s = 30.0 m")
    # 30 s after its last progress (arriving at s = 30 m at t = 10 s), on the next pose.
    assert m.end_ns == int(40.1 * NS_PER_S)
    assert m.distance_m == 30.0


def test_creeping_on_is_not_a_stall_and_the_time_limit_still_holds() -> None:
    creep = 0.8 * STALL_PROGRESS_M / 20.0  # m/s: one STALL_PROGRESS_M in 25 s
    m = FlightMonitor(_straight(), time_limit_s=100.0, stall_s=30.0)
    assert _fly(m, [(0.5 * k, 5.0 + creep * 0.5 * k, 0.0) for k in range(400)])
    assert m.outcome == "time_limit" and m.reason.startswith("time limit of 100 s")


def test_the_route_end_and_the_road_edge_end_a_flight() -> None:
    done = FlightMonitor(_straight(20.0))
    assert _fly(done, [(0.1 * k, 0.3 * k, 0.0) for k in range(100)])
    assert done.completed and done.outcome == "finished"
    off = FlightMonitor(_straight())
    assert _fly(off, [(0.1 * k, 0.3 * k, 0.05 * k) for k in range(100)])
    assert off.outcome == "off_road" and "left the road" in off.reason


def test_duration_runs_from_take_off_to_the_end_and_is_zero_without_a_take_off() -> None:
    m = FlightMonitor(_straight(20.0))
    assert m.duration_s == 0.0  # not ended
    assert _fly(m, [(5.0 + 0.1 * k, 0.3 * k, 0.0) for k in range(100)])
    assert abs(m.duration_s - (m.end_ns - 5 * NS_PER_S) / NS_PER_S) < 1e-9 and m.duration_s > 6.0
    grounded = FlightMonitor(_straight())
    grounded.stop("Ctrl-C", 30 * NS_PER_S)  # before it ever took off
    assert grounded.duration_s == 0.0  # not the 30 s since the clock's origin
    at_origin = FlightMonitor(_straight(20.0))  # a virtual clock: airborne at 0 ns
    assert _fly(at_origin, [(0.1 * k, 0.3 * k, 0.0) for k in range(100)])
    assert at_origin.airborne_ns == 0 and at_origin.duration_s > 6.0
