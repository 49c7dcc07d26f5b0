"""A multirotor as its autopilot's velocity loop makes it behave: pure, fixed-step, seeded.

The mock autopilot does not simulate motors and attitude loops. It models what PX4's
position/velocity controller turns a velocity setpoint into: a first-order response of
the ground velocity (time constant ``velocity_tau_s``) with acceleration limits
(horizontal, up, down, and the tilt limit), and a first-order yaw-rate response with a
yaw acceleration limit. Wind enters twice: its mean only tilts the vehicle (the velocity
loop's integrator cancels it, as PX4's does), its gusts (an Ornstein-Uhlenbeck process)
push the vehicle off its setpoint until the loop catches up. With the motors off the
vehicle falls with gravity and air drag until it hits the ground.

Roll and pitch follow from the specific force the thrust must supply, so the simulated
camera tilts as a real one would when the drone accelerates into a turn.

Everything here takes time as a number and owns its random generator: the same seed and
the same commands give the same trajectory, bit for bit, in real or virtual time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

GRAVITY_M_S2 = 9.80665


@dataclass(frozen=True)
class MultirotorConfig:
    rate_hz: float = 250.0  # integration rate: one step is 1 / rate_hz
    velocity_tau_s: float = 0.35  # closed-loop velocity response
    yaw_rate_tau_s: float = 0.12
    max_acc_hor_m_s2: float = 10.0  # MPC_ACC_HOR_MAX
    max_acc_up_m_s2: float = 4.0  # MPC_ACC_UP_MAX
    max_acc_down_m_s2: float = 5.0  # MPC_ACC_DOWN_MAX
    max_tilt_rad: float = math.radians(45.0)  # MPC_TILTMAX_AIR
    max_yaw_acc_rad_s2: float = math.radians(720.0)
    drag_per_s: float = 0.35  # linear air drag, acceleration per unit airspeed

    def __post_init__(self) -> None:
        for name in ("rate_hz", "velocity_tau_s", "yaw_rate_tau_s", "drag_per_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"MultirotorConfig.{name} must be positive")


@dataclass(frozen=True)
class WindConfig:
    mean_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_std_m_s: float = 0.0  # standard deviation of each horizontal gust component
    gust_tau_s: float = 3.0  # correlation time of the gusts


@dataclass(frozen=True)
class Command:
    """What the autopilot asks of the airframe for the next steps."""

    velocity_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rate_rad_s: float = 0.0
    motors_on: bool = True


@dataclass(frozen=True)
class State:
    t_s: float = 0.0
    position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    acceleration_ned_m_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0
    yaw_rate_rad_s: float = 0.0
    on_ground: bool = True
    touchdown_speed_m_s: float = 0.0  # vertical speed at the last ground contact

    @property
    def altitude_m(self) -> float:
        """Height above the ground (the home altitude: the world is flat)."""
        return -self.position_ned_m[2]


def wrap_pi(a: float) -> float:
    """``a`` wrapped into [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


@dataclass
class Multirotor:
    """The airframe model: ``advance(command, t_s)`` integrates up to ``t_s`` in fixed steps."""

    config: MultirotorConfig = field(default_factory=MultirotorConfig)
    wind: WindConfig = field(default_factory=WindConfig)
    seed: int = 0
    state: State = field(default_factory=State)

    def __post_init__(self) -> None:
        self._rng = np.random.Generator(np.random.PCG64(self.seed))
        self._gust = (0.0, 0.0)
        self._dt = 1.0 / self.config.rate_hz
        self._steps = 0
        self._t0 = self.state.t_s

    @property
    def dt_s(self) -> float:
        return self._dt

    @property
    def gust_ned_m_s(self) -> tuple[float, float]:
        return self._gust

    def reset(self, state: State) -> None:
        """Put the airframe somewhere (start pose, after a reboot); the wind goes on."""
        self.state = state
        self._steps = 0
        self._t0 = state.t_s

    def advance(self, command: Command, t_s: float) -> State:
        """Integrate with ``command`` held until ``t_s``; returns the state at the last step.

        Steps land on ``t0 + k * dt`` exactly (no accumulated float drift), so the same
        sequence of commands and times gives the same trajectory however it is chunked.
        """
        while self._t0 + (self._steps + 1) * self._dt <= t_s + 1e-12:
            self._steps += 1
            self.state = self._step(self.state, command, self._t0 + self._steps * self._dt)
        return self.state

    def _step_gust(self) -> tuple[float, float]:
        w = self.wind
        if w.gust_std_m_s <= 0.0:
            return (0.0, 0.0)
        a = math.exp(-self._dt / w.gust_tau_s)
        s = w.gust_std_m_s * math.sqrt(1.0 - a * a)
        n = self._rng.standard_normal(2)
        self._gust = (a * self._gust[0] + s * float(n[0]), a * self._gust[1] + s * float(n[1]))
        return self._gust

    def _step(self, s: State, cmd: Command, t_s: float) -> State:
        c, dt = self.config, self._dt
        gust = self._step_gust()
        vx, vy, vz = s.velocity_ned_m_s
        wx, wy, wz = self.wind.mean_ned_m_s
        if cmd.motors_on:
            tx, ty, tz = (x if math.isfinite(x) else 0.0 for x in cmd.velocity_ned_m_s)
            ax, ay = (tx - vx) / c.velocity_tau_s, (ty - vy) / c.velocity_tau_s
            az = (tz - vz) / c.velocity_tau_s
            a_hor_max = min(c.max_acc_hor_m_s2, GRAVITY_M_S2 * math.tan(c.max_tilt_rad))
            a_hor = math.hypot(ax, ay)
            if a_hor > a_hor_max:
                ax, ay = ax * a_hor_max / a_hor, ay * a_hor_max / a_hor
            az = _clip(az, -c.max_acc_up_m_s2, c.max_acc_down_m_s2)
            # A gust is a velocity disturbance the loop has not yet rejected: the drag of
            # the extra airspeed pushes the vehicle with it.
            ax += c.drag_per_s * gust[0]
            ay += c.drag_per_s * gust[1]
            yr_cmd = cmd.yaw_rate_rad_s if math.isfinite(cmd.yaw_rate_rad_s) else 0.0
            yaw_acc = _clip(
                (yr_cmd - s.yaw_rate_rad_s) / c.yaw_rate_tau_s,
                -c.max_yaw_acc_rad_s2,
                c.max_yaw_acc_rad_s2,
            )
        else:
            # Free fall: gravity and the drag of the airspeed, no thrust, no yaw control.
            ax = c.drag_per_s * (wx + gust[0] - vx)
            ay = c.drag_per_s * (wy + gust[1] - vy)
            az = GRAVITY_M_S2 + c.drag_per_s * (wz - vz)
            yaw_acc = -s.yaw_rate_rad_s / c.yaw_rate_tau_s
        vx, vy, vz = vx + ax * dt, vy + ay * dt, vz + az * dt
        px, py, pz = s.position_ned_m
        px, py, pz = px + vx * dt, py + vy * dt, pz + vz * dt
        yaw_rate = s.yaw_rate_rad_s + yaw_acc * dt
        yaw = wrap_pi(s.yaw_rad + yaw_rate * dt)
        on_ground, touchdown = False, s.touchdown_speed_m_s
        if pz >= 0.0:
            # The ground: it stops the fall and holds the vehicle while it pushes down.
            if not s.on_ground:
                touchdown = max(vz, 0.0)
            pz, on_ground = 0.0, True
            vz = min(vz, 0.0)
            if vz == 0.0:
                # Resting on its legs: friction holds it in place and against turning.
                vx = vy = yaw_rate = 0.0
                ax = ay = az = 0.0
        roll, pitch = self._attitude(ax, ay, az, yaw, (vx, vy, vz), gust, cmd.motors_on)
        if on_ground and vz == 0.0:
            roll = pitch = 0.0
        return replace(
            s,
            t_s=t_s,
            position_ned_m=(px, py, pz),
            velocity_ned_m_s=(vx, vy, vz),
            acceleration_ned_m_s2=(ax, ay, az),
            roll_rad=roll,
            pitch_rad=pitch,
            yaw_rad=yaw,
            yaw_rate_rad_s=yaw_rate,
            on_ground=on_ground,
            touchdown_speed_m_s=touchdown,
        )

    def _attitude(
        self,
        ax: float,
        ay: float,
        az: float,
        yaw: float,
        v: tuple[float, float, float],
        gust: tuple[float, float],
        motors_on: bool,
    ) -> tuple[float, float]:
        """Roll and pitch that point the thrust along the specific force it must supply."""
        if not motors_on:
            return 0.0, 0.0
        c = self.config
        wx, wy, wz = self.wind.mean_ned_m_s
        # Thrust = m (a - g - drag), drag pulling the vehicle toward the air's velocity.
        fx = ax - c.drag_per_s * (wx + gust[0] - v[0])
        fy = ay - c.drag_per_s * (wy + gust[1] - v[1])
        fz = az - GRAVITY_M_S2 - c.drag_per_s * (wz - v[2])
        up = max(-fz, 1e-3)
        fwd = math.cos(yaw) * fx + math.sin(yaw) * fy
        right = -math.sin(yaw) * fx + math.cos(yaw) * fy
        pitch = -math.atan2(fwd, up)
        roll = math.atan2(right, math.hypot(fwd, up))
        lim = c.max_tilt_rad
        return _clip(roll, -lim, lim), _clip(pitch, -lim, lim)


def body_to_ned(forward: float, right: float, yaw_rad: float) -> tuple[float, float]:
    """A level body-frame horizontal vector in NED (PX4's BODY_NED: yaw-rotated, level)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return c * forward - s * right, s * forward + c * right


def ned_to_body(north: float, east: float, yaw_rad: float) -> tuple[float, float]:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return c * north + s * east, -s * north + c * east
