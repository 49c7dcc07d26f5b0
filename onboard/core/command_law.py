"""From a navigation decision to a body-velocity setpoint: the command law, pure.

A decision carries a steering angle ``theta`` (rad, right positive) and a collision
probability ``p``. As DroNet does, the forward speed is ``v = v_max (1 - p)`` and both
outputs are low-pass filtered per decision::

    v_k     = (1 - alpha) v_{k-1}     + alpha v_max (1 - p_k)        alpha = 0.3
    theta_k = (1 - beta)  theta_{k-1} + beta  theta_k(measured)      beta  = 0.5

Two laws turn the filtered outputs into a yaw rate (``CommandLawConfig.law``):

* ``pursuit`` (the default): pursuit of the look-ahead point the steering encodes. The
  steering label is a blend of the bearings to centreline points ``L_near`` and
  ``L_far`` down the road (``sim.world.labels``); on an arc of radius R each bearing is
  half the angle its point subtends, ``s / 2R``, so the blend is ``theta = L / 2R`` with
  ``L = (1 - w) L_near + w L_far`` (12 m: the label's ``lookahead_m``). The curvature the
  steering asks for is ``kappa = gain * 2 theta / L``, and the yaw rate is
  ``kappa * v``, v the forward speed the law commands (after the filter, the collision
  slow-down and the limits): the path's radius follows the perceived road at any
  speed, and a drone slowed by a collision probability turns on the same arc, slower.
  ``gain`` > 1 steers more than the bare geometry (``pursuit_gain``, 3: the model's
  steering is smaller than its label and the filters and the latency lag the bend, so
  the bare geometry runs wide; tuned on campus at 0.1 s latency, seeds 100-101 at
  1-6 m/s, experiments/2026-12-25-command-law.md).
* ``dronet``: the paper's, ``yaw_rate = yaw_gain * theta_k`` whatever the speed (the same
  steering gives half the turn radius at half the speed).

Limits (the shipped PX4 parameters, ``firmware_params/px4_vision_a3d.params``): the
yaw rate never exceeds ``yaw_rate_max_rad_s`` (60 deg/s, below ``MC_YAWRATE_MAX``). The
pursuit law also keeps the forward speed at ``forward_speed_max_m_s`` (5 m/s,
``MPC_XY_VEL_MAX``, which PX4 would clip it to anyway, so the yaw rate is computed from
the speed the drone really flies), and where ``kappa * v`` would exceed the yaw-rate
limit it slows down to ``yaw_rate_max / kappa`` rather than clip the yaw rate: the
drone keeps the curvature and takes the bend slower instead of running wide. DroNet's
law clips the yaw rate and sends ``v`` up to ``v_max`` unchanged, as it always did (a
PX4 with the shipped parameters clips it to 5 m/s, the virtual drone does not).

A small altitude hold (``down = k (altitude - target)``, clipped) keeps the flight level,
since a zero vertical velocity setpoint lets the altitude drift.

Everything here takes time as an argument. :meth:`CommandLaw.setpoint` is what the
setpoint keeper sends at ``now_ns``; when the newest decision is older than
``decision_timeout_s`` it is a hover (all zero, ``hover`` set) and the filters restart from
rest, so a drone that hovered accelerates smoothly again. Rad/s throughout: degrees only
appear at the MAVSDK boundary.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from a3d.errors import ConfigError

PURSUIT, DRONET = "pursuit", "dronet"
COMMAND_LAWS: tuple[str, ...] = (PURSUIT, DRONET)
# What a flight log without a ``command_law`` key flew (every log before the key existed).
LEGACY_COMMAND_LAW = DRONET
# The steering label's look-ahead: (1 - w) L_near + w L_far of sim.world.labels.LabelConfig
# (8 and 16 m, w = 0.5); a test keeps the two equal.
LABEL_LOOKAHEAD_M = 12.0
# The shipped parameter file's MPC_XY_VEL_MAX and MC_YAWRATE_MAX (a test reads the file).
PX4_XY_VEL_MAX_M_S = 5.0
PX4_YAWRATE_MAX_RAD_S = math.radians(200.0)


@dataclass(frozen=True)
class CommandLawConfig:
    law: str = PURSUIT  # pursuit | dronet (module docstring)
    v_max_m_s: float = 3.0  # the paper's prototype speed
    alpha_velocity: float = 0.3  # DroNet's low-pass on the forward speed
    beta_yaw: float = 0.5  # DroNet's low-pass on the steering angle
    yaw_gain_per_s: float = 1.0  # dronet: yaw rate per radian of steering
    # pursuit: the distance the steering's bearing is to (the label's look-ahead), and
    # the steering gain over the bare geometry (kappa = gain * 2 theta / lookahead).
    lookahead_m: float = LABEL_LOOKAHEAD_M
    pursuit_gain: float = 3.0  # tuned (module docstring): 1 runs wide at 3 m/s, 2.4 at 6
    forward_speed_max_m_s: float = PX4_XY_VEL_MAX_M_S  # pursuit: <= MPC_XY_VEL_MAX
    yaw_rate_max_rad_s: float = math.radians(60.0)  # <= MC_YAWRATE_MAX
    # Newest decision older (since it was ready) than this: hover. The slowest onboard
    # pipeline of the paper (448 px on a Jetson Nano) takes ~0.7 s a decision.
    decision_timeout_s: float = 1.5
    max_capture_age_s: float = 2.0  # a decision about an older frame is never applied
    altitude_gain_per_s: float = 0.8
    vertical_speed_max_m_s: float = 1.0  # <= MPC_Z_VEL_MAX_DN

    def __post_init__(self) -> None:
        if self.law not in COMMAND_LAWS:
            raise ConfigError(f"command law: {self.law!r} is not one of {', '.join(COMMAND_LAWS)}")
        checks = {
            "v_max_m_s": 0.0 <= self.v_max_m_s <= 20.0,
            "alpha_velocity": 0.0 < self.alpha_velocity <= 1.0,
            "beta_yaw": 0.0 < self.beta_yaw <= 1.0,
            "yaw_gain_per_s": 0.0 <= self.yaw_gain_per_s <= 20.0,
            "lookahead_m": 0.5 <= self.lookahead_m <= 100.0,
            "pursuit_gain": 0.0 < self.pursuit_gain <= 10.0,
            "forward_speed_max_m_s": 0.0 < self.forward_speed_max_m_s <= 20.0,
            "yaw_rate_max_rad_s": 0.0 <= self.yaw_rate_max_rad_s <= PX4_YAWRATE_MAX_RAD_S,
            "decision_timeout_s": 0.0 < self.decision_timeout_s <= 60.0,
            "max_capture_age_s": 0.0 < self.max_capture_age_s <= 60.0,
            "altitude_gain_per_s": 0.0 <= self.altitude_gain_per_s <= 10.0,
            "vertical_speed_max_m_s": 0.0 <= self.vertical_speed_max_m_s <= 5.0,
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if not (ok and math.isfinite(value)):
                raise ConfigError(f"command law: {name} = {value} is out of range")


@dataclass(frozen=True)
class Decision:
    """What the law needs of a NavDecision (see :func:`from_nav_decision`)."""

    steering_rad: float
    collision_prob: float
    capture_time_ns: int
    ready_time_ns: int


@dataclass(frozen=True)
class BodySetpoint:
    forward_m_s: float
    right_m_s: float
    down_m_s: float
    yaw_rate_rad_s: float
    hover: bool
    decision_capture_time_ns: int  # 0 before the first decision and while hovering


HOVER = BodySetpoint(0.0, 0.0, 0.0, 0.0, True, 0)


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class CommandLaw:
    def __init__(self, cfg: CommandLawConfig | None = None) -> None:
        self.cfg = cfg or CommandLawConfig()
        self._v = 0.0
        self._theta = 0.0
        self._newest: Decision | None = None
        self.rejected = 0

    @property
    def newest(self) -> Decision | None:
        return self._newest

    def reset(self) -> None:
        """Back to rest: the next decision starts the filters from zero."""
        self._v = 0.0
        self._theta = 0.0

    def update(self, d: Decision, now_ns: int) -> str:
        """Filter a new decision in; returns "" or why it was refused (nothing changes then).

        A decision with NaN outputs, about a frame older than the newest one already applied
        (a late offload reply overtaken by a local result), or about a frame older than
        ``max_capture_age_s``, must not steer the drone.
        """
        why = ""
        if not (math.isfinite(d.steering_rad) and math.isfinite(d.collision_prob)):
            why = f"not finite: steering {d.steering_rad}, collision {d.collision_prob}"
        elif self._newest is not None and d.capture_time_ns <= self._newest.capture_time_ns:
            why = "about a frame older than the newest decision"
        elif now_ns - d.capture_time_ns > self.cfg.max_capture_age_s * 1e9:
            why = f"its frame is {(now_ns - d.capture_time_ns) / 1e9:.2f} s old"
        if why:
            self.rejected += 1
            return why
        theta = _clip(d.steering_rad, -math.pi, math.pi)
        p = _clip(d.collision_prob, 0.0, 1.0)
        c = self.cfg
        self._v = (1.0 - c.alpha_velocity) * self._v + c.alpha_velocity * c.v_max_m_s * (1.0 - p)
        self._theta = (1.0 - c.beta_yaw) * self._theta + c.beta_yaw * theta
        self._newest = d
        return ""

    def stale(self, now_ns: int) -> bool:
        """Whether the newest decision is too old to fly on (or there is none yet)."""
        if self._newest is None:
            return True
        return now_ns - self._newest.ready_time_ns > self.cfg.decision_timeout_s * 1e9

    def setpoint(
        self, now_ns: int, altitude_m: float | None = None, target_altitude_m: float | None = None
    ) -> BodySetpoint:
        """The setpoint to send at ``now_ns`` (a hover when the decisions have gone stale)."""
        c = self.cfg
        down = 0.0
        if (
            altitude_m is not None
            and target_altitude_m is not None
            and math.isfinite(altitude_m)
            and math.isfinite(target_altitude_m)
        ):
            vmax = c.vertical_speed_max_m_s
            down = _clip(c.altitude_gain_per_s * (altitude_m - target_altitude_m), -vmax, vmax)
        if self.stale(now_ns):
            self.reset()
            return BodySetpoint(0.0, 0.0, down, 0.0, True, 0)
        assert self._newest is not None
        forward, yaw_rate = self._turn()
        return BodySetpoint(forward, 0.0, down, yaw_rate, False, self._newest.capture_time_ns)

    def _turn(self) -> tuple[float, float]:
        """(forward speed, yaw rate) of the filtered outputs under the configured law."""
        c = self.cfg
        rmax = c.yaw_rate_max_rad_s
        if c.law == DRONET:
            yaw_rate = _clip(c.yaw_gain_per_s * self._theta, -rmax, rmax)
            return _clip(self._v, 0.0, c.v_max_m_s), yaw_rate
        kappa = self.curvature_per_m()
        forward = _clip(self._v, 0.0, min(c.v_max_m_s, c.forward_speed_max_m_s))
        if abs(kappa) * forward > rmax:  # keep the curvature: slower, not wider
            return rmax / abs(kappa), math.copysign(rmax, kappa)
        return forward, kappa * forward

    def curvature_per_m(self) -> float:
        """The path curvature the filtered steering asks for (1/m, right positive) under
        the pursuit law (what a setpoint flies: ``yaw_rate / forward``)."""
        return self.cfg.pursuit_gain * 2.0 * self._theta / self.cfg.lookahead_m


def from_nav_decision(msg: object) -> Decision:
    """A :class:`Decision` from an ``a3d.msgs.NavDecision`` (duck-typed: any object with
    ``steering_rad``, ``collision_prob``, ``capture_time_ns`` and ``ready_time_ns``)."""
    ready = int(getattr(msg, "ready_time_ns", 0)) or int(getattr(msg, "timestamp_ns", 0))
    return Decision(
        steering_rad=float(getattr(msg, "steering_rad", math.nan)),
        collision_prob=float(getattr(msg, "collision_prob", math.nan)),
        capture_time_ns=int(getattr(msg, "capture_time_ns", 0)),
        ready_time_ns=ready,
    )
