"""The command law and the watchdogs, pure: time is an argument, no MAVSDK."""

from __future__ import annotations

import math
import threading
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from a3d import msgs
from a3d.errors import ConfigError
from onboard.core.command_law import (
    DRONET,
    CommandLaw,
    CommandLawConfig,
    Decision,
    from_nav_decision,
)
from onboard.io.flight.controller import FlightConfig
from onboard.io.flight.stall_guard import LoopStallGuard

S = 1_000_000_000


def dec(t_s: float, steering: float = 0.0, p: float = 0.0) -> Decision:
    t = round(t_s * S)
    return Decision(steering, p, capture_time_ns=t - 50_000_000, ready_time_ns=t)


def test_speed_is_v_max_one_minus_p_low_passed_as_dronet() -> None:
    law = CommandLaw(CommandLawConfig(v_max_m_s=3.0))
    assert law.update(dec(1.0, p=0.0), S) == ""
    sp = law.setpoint(S)
    assert sp.forward_m_s == pytest.approx(0.3 * 3.0)  # alpha 0.3 of a step from rest
    for k in range(2, 40):
        law.update(dec(k * 0.1 + 1.0, p=0.2), round((k * 0.1 + 1.0) * S))
    assert law.setpoint(round(4.9 * S)).forward_m_s == pytest.approx(3.0 * 0.8, rel=1e-3)


def test_dronet_yaw_rate_is_gain_times_filtered_steering_and_clipped() -> None:
    cfg = CommandLawConfig(law=DRONET, yaw_gain_per_s=1.0, yaw_rate_max_rad_s=1.0)
    law = CommandLaw(cfg)
    law.update(dec(1.0, steering=0.4), S)
    assert law.setpoint(S).yaw_rate_rad_s == pytest.approx(0.5 * 0.4)  # beta 0.5
    law.update(dec(1.1, steering=math.pi / 2), round(1.1 * S))
    law.update(dec(1.2, steering=math.pi / 2), round(1.2 * S))
    assert law.setpoint(round(1.2 * S)).yaw_rate_rad_s == 1.0  # clipped
    law.update(dec(1.3, steering=-3.0), round(1.3 * S))
    assert law.setpoint(round(1.3 * S)).yaw_rate_rad_s < 0  # left is negative


def test_stale_decisions_mean_hover_and_a_fresh_start() -> None:
    law = CommandLaw(CommandLawConfig(decision_timeout_s=0.5))
    assert law.setpoint(0).hover  # nothing yet
    for k in range(10):
        law.update(dec(1.0 + 0.1 * k), round((1.0 + 0.1 * k) * S))
    last_ready = round(1.9 * S)
    assert not law.setpoint(last_ready + round(0.5 * S)).hover
    sp = law.setpoint(last_ready + round(0.5 * S) + 1)
    assert sp.hover and sp.forward_m_s == 0.0 and sp.yaw_rate_rad_s == 0.0
    assert sp.decision_capture_time_ns == 0
    # Decisions resume: the filter starts from rest again, not from the old speed.
    law.update(dec(3.0), 3 * S)
    assert law.setpoint(3 * S).forward_m_s == pytest.approx(0.3 * 3.0)


def test_invalid_old_and_out_of_order_decisions_are_refused() -> None:
    law = CommandLaw(CommandLawConfig(max_capture_age_s=1.0))
    assert "not finite" in law.update(Decision(math.nan, 0.1, S, S), S)
    assert "not finite" in law.update(Decision(0.1, math.inf, S, S), S)
    assert law.update(dec(2.0), 2 * S) == ""
    assert "older than the newest" in law.update(dec(1.9), 2 * S)
    assert "s old" in law.update(Decision(0.0, 0.0, 3 * S, 5 * S), 5 * S)
    assert law.rejected == 4
    # Out-of-range values are clipped, not refused.
    assert law.update(Decision(99.0, -5.0, round(2.1 * S), round(2.1 * S)), round(2.1 * S)) == ""
    sp = law.setpoint(round(2.1 * S))
    assert (
        sp.forward_m_s <= law.cfg.v_max_m_s and abs(sp.yaw_rate_rad_s) <= law.cfg.yaw_rate_max_rad_s
    )


def test_altitude_hold() -> None:
    law = CommandLaw(CommandLawConfig(altitude_gain_per_s=0.5, vertical_speed_max_m_s=1.0))
    assert law.setpoint(0, altitude_m=5.4, target_altitude_m=5.0).down_m_s == pytest.approx(0.2)
    assert law.setpoint(0, altitude_m=1.0, target_altitude_m=5.0).down_m_s == -1.0  # climb, clipped
    assert law.setpoint(0, altitude_m=math.nan, target_altitude_m=5.0).down_m_s == 0.0


@given(
    st.lists(st.tuples(st.floats(-10, 10), st.floats(-2, 3)), min_size=1, max_size=50),
    st.floats(0.1, 10.0),
)
@pytest.mark.parametrize("name", ["pursuit", "dronet"])
def test_setpoints_stay_within_limits(
    name: str, seq: list[tuple[float, float]], v_max: float
) -> None:
    cfg = CommandLawConfig(law=name, v_max_m_s=v_max)
    law = CommandLaw(cfg)
    for i, (steer, p) in enumerate(seq):
        t = (i + 1) * S // 10
        law.update(Decision(steer, p, t, t), t)
        sp = law.setpoint(t, 3.0, 5.0)
        assert 0.0 <= sp.forward_m_s <= v_max
        assert abs(sp.yaw_rate_rad_s) <= cfg.yaw_rate_max_rad_s
        assert abs(sp.down_m_s) <= cfg.vertical_speed_max_m_s
        assert sp.right_m_s == 0.0


def test_from_nav_decision_and_config_checks() -> None:
    m = msgs.NavDecision(steering_rad=0.2, collision_prob=0.1, capture_time_ns=5, ready_time_ns=9)
    assert from_nav_decision(m) == Decision(0.2, 0.1, 5, 9)
    with pytest.raises(ConfigError, match="alpha_velocity"):
        CommandLawConfig(alpha_velocity=0.0)
    with pytest.raises(ConfigError, match="'carrot' is not one of pursuit, dronet"):
        CommandLawConfig(law="carrot")
    with pytest.raises(ConfigError, match="yaw_rate_max_rad_s"):  # above MC_YAWRATE_MAX
        CommandLawConfig(yaw_rate_max_rad_s=math.radians(250.0))
    with pytest.raises(ConfigError, match="setpoint_rate_hz"):
        FlightConfig(setpoint_rate_hz=10.0)
    with pytest.raises(ConfigError, match="stall_action"):
        FlightConfig(stall_action="spin")  # type: ignore[arg-type]


def test_stall_guard_hovers_then_acts_when_the_ticks_stop() -> None:
    tick = [time.monotonic_ns()]
    hovered, acted = threading.Event(), threading.Event()
    guard = LoopStallGuard(
        last_tick_ns=lambda: tick[0],
        commanding=lambda: True,
        hover=hovered.set,
        action=acted.set,
        hover_after_s=0.1,
        action_after_s=0.3,
        check_every_s=0.01,
    )
    guard.start()
    try:
        assert hovered.wait(2.0)
        t_hover = (time.monotonic_ns() - tick[0]) / 1e9  # since the last tick
        assert acted.wait(2.0)
        t_act = (time.monotonic_ns() - tick[0]) / 1e9
        assert 0.1 <= t_hover < t_act and t_act >= 0.3
        assert guard.hovers == 1 and guard.actions == 1  # once each per stall
    finally:
        guard.stop()
