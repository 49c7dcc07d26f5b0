"""The flight controller flying the mock autopilot through MAVSDK 4, over real UDP.

Ground truth comes from the mock's ``/sim/vehicle_pose`` topic and, for what the
autopilot received, from its ``--setpoint-trace``. Waits are on conditions with
timeouts; the only timed loops are the tests' own decision streams, which play the app.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from dataclasses import dataclass, field
from pathlib import Path

import pytest
import zmq
import zmq.asyncio

from a3d import msgs
from a3d.bus import AsyncSubscriber
from a3d.msgs.vehicle_pb2 import AutopilotFault
from a3d.topics import topic
from hil.autopilot.control import send_fault
from hil.autopilot.process import MockAutopilotProcess
from hil.autopilot.server import read_setpoint_trace
from onboard.io.flight import CommandLawConfig, Decision, FlightConfig, FlightController, State

pytestmark = pytest.mark.hil

FM = msgs.FlightMode
# Faster climbs and descents than PX4's defaults, so each test flies in a few seconds.
FAST = (
    "--param",
    "MPC_TKO_SPEED=3",
    "--param",
    "MPC_LAND_SPEED=1.5",
    "--param",
    "COM_DISARM_PRFLT=-1",
)
ALT_M = 2.5


@dataclass
class Flight:
    mock: MockAutopilotProcess
    fc: FlightController
    trace: Path
    pose: msgs.VehicleState = field(default_factory=msgs.VehicleState)
    setpoints: list[msgs.VelocitySetpoint] = field(default_factory=list)
    modes: list[msgs.FlightModeChange] = field(default_factory=list)

    def horizontal(self) -> tuple[float, float]:
        p = self.pose.position_ned_m
        return p.x, p.y

    def speed(self) -> float:
        v = self.pose.velocity_ned_m_s
        return math.hypot(v.x, v.y)


async def until(pred: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        await asyncio.sleep(0.01)


async def decisions(
    fc: FlightController, seconds: float, rate_hz: float = 10.0, p: float = 0.0
) -> Decision:
    """Play the app: one decision every 1/rate_hz, on deadlines; returns the last one."""
    loop = asyncio.get_running_loop()
    t, end = loop.time(), loop.time() + seconds
    last = None
    while t < end:
        now = time.monotonic_ns()
        last = Decision(0.0, p, capture_time_ns=now - 30_000_000, ready_time_ns=now)
        assert fc.submit(last)
        t += 1.0 / rate_hz
        await asyncio.sleep(max(0.0, t - loop.time()))
    assert last is not None
    return last


@asynccontextmanager
async def flight(tmp_path: Path, cfg: FlightConfig, *mock_args: str) -> AsyncIterator[Flight]:
    trace = tmp_path / "setpoints.bin"
    mock = MockAutopilotProcess(*FAST, "--setpoint-trace", str(trace), *mock_args).start()
    ctx = zmq.asyncio.Context()
    sub: AsyncSubscriber[msgs.VehicleState] = AsyncSubscriber(
        ctx, mock.pose_endpoint, topic("/sim/vehicle_pose")
    )
    fc = FlightController(cfg)
    f = Flight(mock, fc, trace)
    fc.on_setpoint.append(f.setpoints.append)
    fc.on_mode_change.append(f.modes.append)

    async def follow() -> None:
        while True:
            f.pose = await sub.recv()

    follower = asyncio.create_task(follow())
    try:
        await fc.connect(mock.url)
        await fc.bring_up(ALT_M)
        await until(lambda: f.pose.position_ned_m.z < -(ALT_M - 0.3), 5.0, "the truth at altitude")
        yield f
    finally:
        follower.cancel()
        try:
            if fc.state is not State.CLOSED:
                await fc.shutdown()
        finally:
            sub.close()
            ctx.term()
            mock.stop()


def config(**kw: float) -> FlightConfig:
    law = CommandLawConfig(decision_timeout_s=kw.pop("decision_timeout_s", 0.5))
    return FlightConfig(law=law, **kw)  # type: ignore[arg-type]


async def _square(tmp_path: Path) -> None:
    async with flight(tmp_path, config(stall_action_after_s=3.0)) as f:
        fc = f.fc
        n0, e0 = f.horizontal()
        await fc.start_offboard()
        assert fc.state is State.OFFBOARD and fc.flight_mode == FM.FLIGHT_MODE_OFFBOARD
        t_start = time.monotonic_ns()
        loop = asyncio.get_running_loop()
        for i, (fwd, right) in enumerate(((2.0, 0.0), (0.0, 2.0), (-2.0, 0.0), (0.0, -2.0))):
            t, end = loop.time(), loop.time() + 2.0
            while t < end:
                assert fc.submit_velocity(fwd, right, 0.0, 0.0)
                t += 0.1
                await asyncio.sleep(max(0.0, t - loop.time()))
            n, e = f.horizontal()
            corner = [(n - n0 > 2.5), (e - e0 > 2.5), (n - n0 < 1.5), (abs(e - e0) < 1.5)][i]
            assert corner, f"leg {i}: at ({n - n0:.2f}, {e - e0:.2f}) m"
        await until(lambda: f.speed() < 0.2, 5.0, "a hover after the square")
        n, e = f.horizontal()
        assert math.hypot(n - n0, e - e0) < 0.8, f"square ends ({n - n0:.2f}, {e - e0:.2f}) m off"
        sent = [s for s in f.setpoints if s.timestamp_ns >= t_start]
        rate = len(sent) / ((sent[-1].timestamp_ns - sent[0].timestamp_ns) / 1e9)
        assert rate >= 20.0, f"setpoint rate {rate:.1f} Hz"
        await fc.land()
        await until(lambda: not f.pose.in_air and not f.pose.armed, 5.0, "on the ground, disarmed")
        n, e = f.horizontal()
        assert math.hypot(n - n0, e - e0) < 1.0 and abs(f.pose.position_ned_m.z) < 1e-6
        assert [m.current for m in f.modes][-2:] == [FM.FLIGHT_MODE_OFFBOARD, FM.FLIGHT_MODE_LAND]
        assert fc.state is State.LANDED


def test_bring_up_square_in_body_velocity_land(tmp_path: Path) -> None:
    asyncio.run(_square(tmp_path))


async def _watchdog(tmp_path: Path) -> None:
    limit = 0.5
    cfg = config(decision_timeout_s=limit, stall_action_after_s=4.0)
    period_ns = round(1e9 / cfg.setpoint_rate_hz)
    async with flight(tmp_path, cfg) as f:
        fc = f.fc
        await fc.start_offboard()
        last = await decisions(fc, 1.5)
        assert f.speed() > 1.0 and not f.setpoints[-1].hover
        await until(lambda: f.setpoints[-1].hover, 2.0, "a hover setpoint")
        first_hover = next(
            s for s in f.setpoints if s.hover and s.timestamp_ns > last.ready_time_ns
        )
        late_ns = first_hover.timestamp_ns - last.ready_time_ns
        # Within the limit plus one setpoint period (+10 ms for the scheduler of a busy box).
        assert late_ns <= limit * 1e9 + period_ns + 10_000_000, (
            f"hover {late_ns / 1e6:.1f} ms after"
        )
        assert first_hover.forward_m_s == 0.0 and first_hover.yaw_rate_rad_s == 0.0
        await until(lambda: f.speed() < 0.3, 3.0, "the drone slowing to a hover")
        await fc.land()
    # What the autopilot received: the first zero forward setpoint after the decisions.
    received = read_setpoint_trace(f.trace)
    after = [r for r in received if r.timestamp_ns > last.ready_time_ns]
    first_zero = next(r for r in after if r.forward_m_s == 0.0)
    assert first_zero.timestamp_ns - last.ready_time_ns <= limit * 1e9 + period_ns + 10_000_000


def test_stale_decisions_bring_velocity_to_zero_in_time(tmp_path: Path) -> None:
    asyncio.run(_watchdog(tmp_path))


async def _takeover(tmp_path: Path) -> None:
    async with flight(tmp_path, config(stall_action_after_s=4.0)) as f:
        fc = f.fc
        await fc.start_offboard()
        await decisions(fc, 1.0)
        streaming = asyncio.create_task(decisions(fc, 5.0))
        reply = await asyncio.to_thread(
            send_fault, f.mock.control_endpoint, AutopilotFault(kind=AutopilotFault.PILOT_TAKEOVER)
        )
        assert reply.accepted, reply.message
        await until(lambda: fc.state is State.RELEASED, 3.0, "the controller letting go")
        assert fc.release_reason == "pilot takeover" and not fc.commanding
        change = next(m for m in f.modes if m.current == FM.FLIGHT_MODE_POSCTL)
        assert change.previous == FM.FLIGHT_MODE_OFFBOARD and change.reason == "pilot takeover"
        assert all(s.timestamp_ns < change.timestamp_ns for s in f.setpoints)
        n_sent = len(f.setpoints)
        await streaming  # the app keeps deciding for a while: nothing may be sent
        assert len(f.setpoints) == n_sent
        # MAVSDK's own re-sending ends ~3 s after the mode left OFFBOARD; the mock stays
        # with the pilot: nobody switched it back.
        assert f.pose.flight_mode == FM.FLIGHT_MODE_POSCTL
        received = read_setpoint_trace(f.trace)
        assert received[-1].timestamp_ns < change.timestamp_ns + 4_000_000_000
        assert f.mock.alive()


def test_pilot_takeover_stops_commanding_for_good(tmp_path: Path) -> None:
    asyncio.run(_takeover(tmp_path))


async def _stall_action(tmp_path: Path) -> None:
    async with flight(tmp_path, config(decision_timeout_s=0.5, stall_action_after_s=1.5)) as f:
        fc = f.fc
        await fc.start_offboard()
        await decisions(fc, 0.5)
        t0 = time.monotonic()
        await until(lambda: fc.state is State.RELEASED, 3.0, "the stall action")
        assert 1.4 <= time.monotonic() - t0 <= 2.2
        assert fc.release_reason.startswith("no fresh decision")
        await until(lambda: f.pose.flight_mode == FM.FLIGHT_MODE_HOLD, 2.0, "Hold")
        await fc.land()


def test_no_decisions_for_too_long_holds(tmp_path: Path) -> None:
    asyncio.run(_stall_action(tmp_path))


async def _loop_stall(tmp_path: Path) -> None:
    cfg = config(
        decision_timeout_s=1.0,
        stall_action_after_s=10.0,
        loop_stall_hover_s=0.3,
        loop_stall_action_s=1.2,
    )
    async with flight(tmp_path, cfg) as f:
        fc = f.fc
        await fc.start_offboard()
        await decisions(fc, 1.0)
        blocked_ns = time.monotonic_ns()
        time.sleep(2.0)  # the app blocks its own event loop: only the guard thread can act
        received = read_setpoint_trace(f.trace)
        during = [r for r in received if r.timestamp_ns > blocked_ns + 100_000_000]
        zero = next(r for r in during if r.forward_m_s == 0.0)
        assert (
            zero.timestamp_ns - blocked_ns < 0.3e9 + 0.2e9
        )  # hover at ~0.3 s (+ the guard's poll)
        await until(lambda: fc.state is State.RELEASED, 2.0, "the controller noticing the hold")
        assert fc.release_reason == "event loop stalled: hold"
        await until(lambda: f.pose.flight_mode == FM.FLIGHT_MODE_HOLD, 2.0, "Hold")
        await fc.land()


def test_blocked_event_loop_hovers_then_holds(tmp_path: Path) -> None:
    asyncio.run(_loop_stall(tmp_path))
