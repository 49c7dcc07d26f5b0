"""The multirotor model: first-order response, limits, ground, free fall, determinism."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.dynamics import (
    GRAVITY_M_S2,
    Command,
    Multirotor,
    MultirotorConfig,
    State,
    WindConfig,
    body_to_ned,
    ned_to_body,
    wrap_pi,
)


def airborne(**kw: float) -> State:
    return State(position_ned_m=(0.0, 0.0, -10.0), on_ground=False, **kw)  # type: ignore[arg-type]


def test_velocity_follows_a_first_order_response() -> None:
    cfg = MultirotorConfig(max_acc_hor_m_s2=1e3, max_tilt_rad=math.radians(89))
    m = Multirotor(cfg, state=airborne())
    tau = cfg.velocity_tau_s
    s = m.advance(Command((2.0, 0.0, 0.0)), tau)
    # One time constant: 63 % of the step (Euler at 250 Hz is within a percent of it).
    assert s.velocity_ned_m_s[0] == pytest.approx(2.0 * (1 - math.exp(-1)), rel=0.02)
    s = m.advance(Command((2.0, 0.0, 0.0)), 8 * tau)
    assert s.velocity_ned_m_s[0] == pytest.approx(2.0, abs=1e-3)


def test_acceleration_limits_hold() -> None:
    cfg = MultirotorConfig(max_acc_hor_m_s2=2.0, max_acc_up_m_s2=1.0)
    m = Multirotor(cfg, state=airborne())
    s = m.advance(Command((10.0, 0.0, -10.0)), 0.5)
    assert s.velocity_ned_m_s[0] == pytest.approx(1.0, abs=0.02)  # 2 m/s^2 for 0.5 s
    assert s.velocity_ned_m_s[2] == pytest.approx(-0.5, abs=0.02)  # 1 m/s^2 up


def test_tilt_follows_the_acceleration() -> None:
    m = Multirotor(MultirotorConfig(), state=airborne(yaw_rad=math.pi / 2))  # facing east
    s = m.advance(Command((0.0, 3.0, 0.0)), 0.1)  # accelerate east = forward
    assert s.pitch_rad < -0.05  # nose down
    assert abs(s.roll_rad) < 0.02
    s = m.advance(Command((3.0, 3.0, 0.0)), 0.2)  # now also north = to the left
    assert s.roll_rad < -0.02  # left wing down


def test_yaw_rate_and_wrap() -> None:
    m = Multirotor(MultirotorConfig(), state=airborne(yaw_rad=3.0))
    s = m.advance(Command(yaw_rate_rad_s=1.0), 2.0)
    assert s.yaw_rate_rad_s == pytest.approx(1.0, abs=1e-3)
    assert -math.pi <= s.yaw_rad < math.pi
    assert wrap_pi(s.yaw_rad - 3.0) == pytest.approx(wrap_pi(2.0 - 0.12), abs=0.05)


def test_ground_holds_and_motors_off_falls() -> None:
    m = Multirotor(MultirotorConfig(), state=State())
    s = m.advance(Command((0.0, 0.0, 1.0)), 1.0)  # pushing down on the ground
    assert s.on_ground and s.position_ned_m[2] == 0.0
    m = Multirotor(MultirotorConfig(), state=airborne())
    s = m.advance(Command(motors_on=False), 0.5)
    assert s.velocity_ned_m_s[2] > 0.8 * GRAVITY_M_S2 * 0.5  # falling, drag slows it a little
    s = m.advance(Command(motors_on=False), 5.0)
    assert s.on_ground and s.touchdown_speed_m_s > 5.0


def test_nan_command_is_ignored() -> None:
    m = Multirotor(MultirotorConfig(), state=airborne())
    s = m.advance(Command((math.nan, 0.0, math.inf), yaw_rate_rad_s=math.nan), 1.0)
    assert all(math.isfinite(x) for x in (*s.position_ned_m, *s.velocity_ned_m_s, s.yaw_rad))


def _trajectory(seed: int, chunks: list[float]) -> list[tuple[float, ...]]:
    m = Multirotor(
        MultirotorConfig(),
        WindConfig((1.0, -2.0, 0.0), gust_std_m_s=1.5),
        seed=seed,
        state=airborne(),
    )
    out, t = [], 0.0
    for i, dt in enumerate(chunks):
        t += dt
        s = m.advance(Command((math.sin(i), 1.0, 0.0), 0.3), t)
        out.append((*s.position_ned_m, s.yaw_rad, s.roll_rad))
    return out


def test_same_seed_same_trajectory_however_chunked() -> None:
    a = _trajectory(7, [0.5] * 8)
    b = _trajectory(7, [0.5] * 8)
    assert a == b
    c = _trajectory(8, [0.5] * 8)
    assert a != c  # gusts differ with the seed
    # Chunking: the state at t = 4 s does not depend on how the time was cut up.
    m1 = Multirotor(MultirotorConfig(), seed=3, state=airborne())
    m2 = Multirotor(MultirotorConfig(), seed=3, state=airborne())
    cmd = Command((1.0, 0.5, -0.2), 0.4)
    m1.advance(cmd, 4.0)
    for k in range(1, 41):
        m2.advance(cmd, k * 0.1)
    assert m1.state == m2.state


def test_mean_wind_tilts_but_does_not_push() -> None:
    m = Multirotor(MultirotorConfig(), WindConfig((0.0, 5.0, 0.0)), state=airborne())
    s = m.advance(Command(), 5.0)
    assert math.hypot(s.position_ned_m[0], s.position_ned_m[1]) < 1e-9  # the loop holds
    assert s.roll_rad < -0.05  # leaning west into a wind blowing toward east


@settings(max_examples=200, deadline=None)
@given(st.floats(-10, 10), st.floats(-10, 10), st.floats(-math.pi, math.pi))
def test_body_ned_round_trip(f: float, r: float, yaw: float) -> None:
    n, e = body_to_ned(f, r, yaw)
    assert math.hypot(n, e) == pytest.approx(math.hypot(f, r), abs=1e-9)
    f2, r2 = ned_to_body(n, e, yaw)
    assert (f2, r2) == pytest.approx((f, r), abs=1e-9)
