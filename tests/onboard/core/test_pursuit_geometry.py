"""The pursuit command law's geometry: the path it flies, whatever the speed.

The law is integrated with the mock autopilot's multirotor model (``sim.dynamics``): the
setpoint keeper's 30 Hz stream, decisions at 10 Hz, the body velocity turned into NED
by the vehicle's yaw, as the virtual drone does.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_params import load_params, shipped_path
from onboard.core.command_law import (
    DRONET,
    LABEL_LOOKAHEAD_M,
    PURSUIT,
    PX4_XY_VEL_MAX_M_S,
    PX4_YAWRATE_MAX_RAD_S,
    CommandLaw,
    CommandLawConfig,
    Decision,
)
from sim.dynamics import Command, Multirotor, State, body_to_ned
from sim.world.labels import LabelConfig

S = 1_000_000_000
KEEPER_HZ, DECISION_HZ = 30, 10


def fly_constant(cfg: CommandLawConfig, steering: float, p: float, seconds: float) -> np.ndarray:
    """Positions (north, east) at the keeper's ticks, a constant decision at 10 Hz."""
    law = CommandLaw(cfg)
    body = Multirotor(state=State(position_ned_m=(0.0, 0.0, -2.5), on_ground=False))
    out = []
    for k in range(1, round(seconds * KEEPER_HZ)):
        t_ns = k * S // KEEPER_HZ
        if k % (KEEPER_HZ // DECISION_HZ) == 0:
            law.update(Decision(steering, p, t_ns - 1, t_ns), t_ns)
        sp = law.setpoint(t_ns)
        yaw = body.state.yaw_rad
        vn, ve = body_to_ned(sp.forward_m_s, sp.right_m_s, yaw)
        body.advance(Command((vn, ve, 0.0), sp.yaw_rate_rad_s), t_ns / S)
        out.append(body.state.position_ned_m[:2])
    return np.array(out)


def circle_radius(xy: np.ndarray) -> float:
    """Least-squares circle through the points (Kasa's fit)."""
    x, y = xy[:, 0], xy[:, 1]
    a = np.column_stack([x, y, np.ones_like(x)])
    c, *_ = np.linalg.lstsq(a, x * x + y * y, rcond=None)
    cx, cy = c[0] / 2, c[1] / 2
    return float(math.sqrt(c[2] + cx * cx + cy * cy))


def steady_radius(cfg: CommandLawConfig, steering: float, p: float = 0.0) -> float:
    # long enough for several laps at 1 m/s; the fit uses the settled second half
    xy = fly_constant(cfg, steering, p, seconds=120.0)
    return circle_radius(xy[len(xy) // 2 :])


def test_a_constant_steering_flies_the_same_radius_at_1_3_and_6_m_s() -> None:
    # a 20 m bend (the steering the label gives there, times the law's gain)
    steering = LABEL_LOOKAHEAD_M / (2 * CommandLawConfig().pursuit_gain * 20.0)
    radii = [steady_radius(CommandLawConfig(v_max_m_s=v), steering) for v in (1.0, 3.0, 6.0)]
    # kappa = gain * 2 theta / L: the radius the steering asks for, whatever the speed
    asked = LABEL_LOOKAHEAD_M / (2 * CommandLawConfig().pursuit_gain * steering)
    for r in radii:
        assert r == pytest.approx(asked, rel=0.03), radii
    assert max(radii) / min(radii) < 1.03
    # DroNet's law turns at yaw_gain * theta whatever the speed: the radius follows v
    dronet = [
        steady_radius(CommandLawConfig(law=DRONET, v_max_m_s=v), steering) for v in (1.0, 3.0)
    ]
    assert dronet[1] / dronet[0] == pytest.approx(3.0, rel=0.05)


def test_on_an_arc_the_label_asks_for_the_arcs_curvature() -> None:
    """On an arc of radius R each bearing is s / 2R, so the blended label is L / 2R and
    the law's geometric curvature (gain 1) is exactly 1 / R."""
    cfg = LabelConfig()
    blended = (1 - cfg.far_weight) * cfg.lookahead_m + cfg.far_weight * cfg.far_lookahead_m
    assert blended == LABEL_LOOKAHEAD_M
    law = CommandLaw(CommandLawConfig(pursuit_gain=1.0, beta_yaw=1.0))
    for radius in (7.0, 20.0, 60.0):
        theta = LABEL_LOOKAHEAD_M / (2 * radius)
        law.update(Decision(theta, 0.0, round(radius) * S, round(radius) * S), round(radius) * S)
        assert law.curvature_per_m() == pytest.approx(1 / radius)


def test_the_yaw_rate_follows_the_commanded_speed_as_it_slows_for_a_collision() -> None:
    law = CommandLaw(CommandLawConfig(v_max_m_s=4.0))
    kappas, speeds = [], []
    for k in range(1, 60):
        p = min(1.0, k / 40)  # the collision probability rises to 1: the drone stops
        t = k * S // 10
        law.update(Decision(0.25, p, t - 1, t), t)
        sp = law.setpoint(t)
        speeds.append(sp.forward_m_s)
        if sp.forward_m_s > 1e-9:
            kappas.append(sp.yaw_rate_rad_s / sp.forward_m_s)
            assert kappas[-1] == pytest.approx(law.curvature_per_m(), rel=1e-12)
    # the same curvature while the speed falls from 4 m/s towards 0, once the steering
    # filter has settled: the drone stays on its arc, slower
    settled = kappas[30:]
    assert max(settled) - min(settled) < 1e-6
    assert settled[0] == pytest.approx(2 * 0.25 / LABEL_LOOKAHEAD_M * law.cfg.pursuit_gain)
    assert speeds[30] > 10 * speeds[-1] and speeds[-1] < 0.01
    assert abs(law.setpoint(59 * S // 10).yaw_rate_rad_s) < 0.01 * 0.1


def test_the_forward_speed_is_clipped_to_px4s_limit_and_the_yaw_rate_follows_it() -> None:
    law = CommandLaw(CommandLawConfig(v_max_m_s=6.0))
    for k in range(1, 80):
        law.update(Decision(0.1, 0.0, k * S // 10 - 1, k * S // 10), k * S // 10)
    sp = law.setpoint(79 * S // 10)
    assert sp.forward_m_s == PX4_XY_VEL_MAX_M_S
    assert sp.yaw_rate_rad_s == pytest.approx(law.curvature_per_m() * PX4_XY_VEL_MAX_M_S)
    dronet = CommandLaw(CommandLawConfig(law=DRONET, v_max_m_s=6.0))
    for k in range(1, 80):
        dronet.update(Decision(0.1, 0.0, k * S // 10 - 1, k * S // 10), k * S // 10)
    assert dronet.setpoint(79 * S // 10).forward_m_s == pytest.approx(6.0)  # as it always did


def test_at_the_yaw_rate_limit_the_law_slows_down_and_keeps_the_curvature() -> None:
    cfg = CommandLawConfig(v_max_m_s=5.0, beta_yaw=1.0, alpha_velocity=1.0)
    law = CommandLaw(cfg)
    law.update(Decision(math.pi / 2, 0.0, S - 1, S), S)
    sp = law.setpoint(S)
    kappa = law.curvature_per_m()
    assert 5.0 * kappa > cfg.yaw_rate_max_rad_s  # beyond the limit at v_max
    assert sp.yaw_rate_rad_s == pytest.approx(cfg.yaw_rate_max_rad_s)
    assert sp.forward_m_s == pytest.approx(cfg.yaw_rate_max_rad_s / kappa)
    assert sp.yaw_rate_rad_s / sp.forward_m_s == pytest.approx(kappa)


def test_the_limits_are_the_shipped_parameter_files() -> None:
    params = {p.name: p.value for p in load_params(shipped_path())}
    assert params["MPC_XY_VEL_MAX"] == PX4_XY_VEL_MAX_M_S
    assert pytest.approx(math.radians(params["MC_YAWRATE_MAX"])) == PX4_YAWRATE_MAX_RAD_S
    cfg = CommandLawConfig()
    assert cfg.law == PURSUIT
    assert cfg.forward_speed_max_m_s <= params["MPC_XY_VEL_MAX"]
    assert cfg.yaw_rate_max_rad_s <= math.radians(params["MC_YAWRATE_MAX"])


@given(
    st.lists(st.tuples(st.floats(-4, 4), st.floats(-1, 2)), min_size=1, max_size=40),
    st.floats(0.1, 10.0),
    st.floats(0.1, 5.0),
)
def test_pursuit_setpoints_fly_the_asked_curvature_within_the_limits(
    seq: list[tuple[float, float]], v_max: float, gain: float
) -> None:
    cfg = CommandLawConfig(v_max_m_s=v_max, pursuit_gain=gain)
    law = CommandLaw(cfg)
    for i, (steer, p) in enumerate(seq):
        t = (i + 1) * S // 10
        law.update(Decision(steer, p, t, t), t)
        sp = law.setpoint(t)
        assert 0.0 <= sp.forward_m_s <= min(v_max, cfg.forward_speed_max_m_s) + 1e-12
        assert abs(sp.yaw_rate_rad_s) <= cfg.yaw_rate_max_rad_s * (1 + 1e-12)
        # the yaw rate is the curvature times the speed flown, limits or not
        assert sp.yaw_rate_rad_s == pytest.approx(
            law.curvature_per_m() * sp.forward_m_s, rel=1e-9, abs=1e-12
        )
