"""The flight controller's supervision, in virtual time against a fake vehicle: the
stream's deadlines, the stale-decision hover, the stall action, a pilot takeover and a
lost vehicle link, each to the exact moment (no wall-clock windows: the loop's clock
jumps, so a 20 s scenario takes milliseconds and repeats exactly)."""

from __future__ import annotations

import asyncio
import itertools
import math
from collections.abc import Awaitable, Callable

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from a3d.clock import NS_PER_S
from onboard.core.supervisor import ON_TIME_TOLERANCE_NS, OffboardSupervisor, Telemetry
from onboard.io.flight import CommandLawConfig, Decision, FlightConfig, FlightController, State
from tests.mocks.fake_vehicle import FakeVehicle
from tests.mocks.virtual_time import LoopClock, run_virtual

PERIOD_NS = round(NS_PER_S / 30.0)


def config(**kw: float | str) -> FlightConfig:
    law_keys = {"decision_timeout_s", "v_max_m_s"}
    law = CommandLawConfig(**{k: v for k, v in kw.items() if k in law_keys})  # type: ignore[arg-type]
    rest = {k: v for k, v in kw.items() if k not in law_keys}
    return FlightConfig(law=law, **rest)  # type: ignore[arg-type]


Scenario = Callable[[FlightController, FakeVehicle, LoopClock], Awaitable[None]]


states: list[State] = []  # the controller's state at each scenario's end


def fly(cfg: FlightConfig, scenario: Scenario) -> tuple[FlightController, FakeVehicle]:
    async def main() -> tuple[FlightController, FakeVehicle]:
        clock = LoopClock(asyncio.get_running_loop())
        vehicle = FakeVehicle(clock)
        fc = FlightController(cfg, clock=clock, vehicle=vehicle)
        await fc.connect("fake://")
        await fc.start_offboard()
        try:
            await scenario(fc, vehicle, clock)
            states.append(fc.state)
        finally:
            await fc.shutdown()
        return fc, vehicle

    return run_virtual(main())


def decide(clock: LoopClock, steering: float = 0.1, p: float = 0.0) -> Decision:
    t = clock.now_ns()
    return Decision(steering, p, t - 50_000_000, t)


def test_the_stream_keeps_its_absolute_deadlines() -> None:
    async def scenario(fc: FlightController, v: FakeVehicle, clock: LoopClock) -> None:
        for _ in range(20):
            assert fc.submit(decide(clock))
            await asyncio.sleep(0.2)

    _, v = fly(config(), scenario)
    times = [s.t_ns for s in v.setpoints]
    gaps = [b - a for a, b in itertools.pairwise(times)]
    assert len(times) > 100
    assert max(gaps) <= PERIOD_NS + 1_000  # never a gap longer than one period


def test_a_decision_goes_out_at_once_and_goes_stale_exactly_on_time() -> None:
    sent: dict[str, int] = {}

    async def scenario(fc: FlightController, v: FakeVehicle, clock: LoopClock) -> None:
        await asyncio.sleep(0.31)
        d = decide(clock, steering=0.3)
        sent["ready"] = d.ready_time_ns
        fc.submit(d)
        await asyncio.sleep(0)
        await asyncio.sleep(2.0)

    _, v = fly(config(decision_timeout_s=0.5, stall_action_after_s=5.0), scenario)
    after = [s for s in v.setpoints if s.t_ns >= sent["ready"]]
    assert after[0].t_ns == sent["ready"] and after[0].yaw_rate_rad_s > 0
    first_hover = next(s for s in after if s.forward_m_s == 0.0 and s.yaw_rate_rad_s == 0.0)
    stale_at = sent["ready"] + NS_PER_S // 2
    assert stale_at <= first_hover.t_ns <= stale_at + 200_000


def test_no_fresh_decision_for_too_long_holds() -> None:
    async def scenario(fc: FlightController, v: FakeVehicle, clock: LoopClock) -> None:
        fc.submit(decide(clock))
        await asyncio.sleep(10.0)

    fc, v = fly(config(decision_timeout_s=0.5, stall_action_after_s=3.0), scenario)
    assert states[-1] is State.RELEASED and fc.release_reason == "no fresh decision for 3 s: hold"
    ((t_hold, what),) = v.actions
    assert what == "hold"
    last = v.setpoints[-1].t_ns
    assert last < t_hold and t_hold - last <= PERIOD_NS  # nothing sent after the stall


def test_a_pilot_takeover_stops_commanding_for_good() -> None:
    async def scenario(fc: FlightController, v: FakeVehicle, clock: LoopClock) -> None:
        fc.submit(decide(clock))
        await asyncio.sleep(1.0)
        v.pilot_takes_over()
        t = clock.now_ns()
        for _ in range(10):  # the app keeps deciding for a while: nothing may be sent
            fc.submit(decide(clock))
            await asyncio.sleep(0.1)
        assert all(s.t_ns <= t for s in v.setpoints)

    fc, v = fly(config(), scenario)
    assert states[-1] is State.RELEASED and fc.release_reason == "pilot takeover"
    assert v.actions == []  # the controller never switches back or commands the pilot


def test_a_dead_vehicle_link_ends_commanding_without_commands() -> None:
    killed: dict[str, int] = {}

    async def scenario(fc: FlightController, v: FakeVehicle, clock: LoopClock) -> None:
        for _ in range(10):
            fc.submit(decide(clock))
            await asyncio.sleep(0.2)
        v.kill_link()
        killed["t"] = clock.now_ns()
        for _ in range(40):  # decisions keep coming: none may be streamed into the void
            fc.submit(decide(clock))
            await asyncio.sleep(0.1)

    cfg = config(link_timeout_s=2.0)
    fc, v = fly(cfg, scenario)
    assert states[-1] is State.RELEASED and fc.link_lost
    assert fc.release_reason.startswith("vehicle link lost: no heartbeat for 2.")
    assert v.actions == []
    # the last heartbeat came at most one beat before the kill; released 2 s after it
    last_sent = v.setpoints[-1].t_ns
    assert killed["t"] + 1.5 * NS_PER_S - PERIOD_NS <= last_sent <= killed["t"] + 2 * NS_PER_S


# -- the pure supervisor -------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(0.001, 1.0),  # time to the next event [s]
            st.floats(-2.0, 2.0),  # steering
            st.floats(0.0, 1.0),  # collision
            st.booleans(),  # a decision (else a tick)
        ),
        min_size=1,
        max_size=60,
    )
)
# A tick 0.13 ms before the deadline is on time: the next deadline stays on the grid.
@example([(1.0, 0.0, 0.0, False), (0.033203125, 0.0, 0.0, False)])
def test_the_supervisor_never_oversleeps_and_hovers_only_when_stale(
    events: list[tuple[float, float, float, bool]],
) -> None:
    cfg = config(decision_timeout_s=0.5, stall_action_after_s=60.0)
    sup = OffboardSupervisor(cfg)
    t = 10 * NS_PER_S
    sup.start(t, 2.5)
    for dt, steer, p, is_decision in events:
        t += round(dt * NS_PER_S)
        if is_decision:
            sup.submit(Decision(steer, p, t - 1, t), t)
        tick = sup.tick(t, Telemetry(altitude_m=2.5))
        # An early-but-on-time wake keeps the absolute deadline: at most a tolerance late.
        assert t < tick.next_wake_ns <= t + PERIOD_NS + ON_TIME_TOLERANCE_NS
        newest = sup.law.newest
        stale = newest is None or t - newest.ready_time_ns > 0.5 * NS_PER_S
        assert tick.setpoint.hover == stale
        c = cfg.law
        assert 0.0 <= tick.setpoint.forward_m_s <= c.v_max_m_s
        assert abs(tick.setpoint.yaw_rate_rad_s) <= c.yaw_rate_max_rad_s + 1e-12
        change = sup.next_change_ns(t)
        if change is not None:
            assert tick.next_wake_ns <= change + 200_000
    assert math.isfinite(sup.setpoint(t, None).forward_m_s)


def test_the_supervisor_validates_its_link_timeout() -> None:
    from a3d.errors import ConfigError

    with pytest.raises(ConfigError, match="link_timeout_s"):
        config(link_timeout_s=0.0)


def test_a_link_lost_while_landing_ends_the_wait_at_once() -> None:
    from onboard.io.flight.vehicle import VehicleError

    waited: dict[str, float] = {}

    async def scenario(fc: FlightController, v: FakeVehicle, clock: LoopClock) -> None:
        fc.submit(decide(clock))
        await asyncio.sleep(1.0)
        v.landing_s = 30.0
        v.kill_link()
        t = clock.now_ns()
        with pytest.raises(VehicleError, match="vehicle link lost while landing"):
            await fc.land()
        waited["s"] = (clock.now_ns() - t) / NS_PER_S

    fly(config(link_timeout_s=2.0), scenario)
    # the last heartbeat was at most half a second before the kill: 2 s later, not 120 s
    assert 1.5 <= waited["s"] <= 2.6
