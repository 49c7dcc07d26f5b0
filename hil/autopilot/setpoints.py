"""Offboard setpoints as PX4 reads SET_POSITION_TARGET_LOCAL_NED, with its checks.

The type mask says which fields are *ignored*. PX4 accepts position, velocity, or both
(velocity as feed-forward), each with a yaw or a yaw-rate, in ``MAV_FRAME_LOCAL_NED`` or
``MAV_FRAME_BODY_NED``. In BODY_NED PX4 rotates velocity and position by the current
yaw only, keeping them level ("yaw-rotated and level"), so the rotation happens here,
at the moment the setpoint arrives, with the yaw of that moment.

A setpoint whose used fields are not finite, or absurd (beyond what any multirotor can
do), is rejected: it neither moves the vehicle nor counts as a sign of life of the
offboard link, so a stream of garbage ends in the offboard-loss failsafe as silence would.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.dynamics import body_to_ned

# POSITION_TARGET_TYPEMASK bits: a set bit means "ignore this field".
IGNORE_X, IGNORE_Y, IGNORE_Z = 1, 2, 4
IGNORE_VX, IGNORE_VY, IGNORE_VZ = 8, 16, 32
IGNORE_AX, IGNORE_AY, IGNORE_AZ = 64, 128, 256
FORCE_SET = 512
IGNORE_YAW, IGNORE_YAW_RATE = 1024, 2048

MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_LOCAL_OFFSET_NED = 7
MAV_FRAME_BODY_NED = 8
MAV_FRAME_BODY_OFFSET_NED = 9

MAX_ABS_POSITION_M = 1.0e5
MAX_ABS_VELOCITY_M_S = 100.0
MAX_ABS_YAW_RATE_RAD_S = 50.0


@dataclass(frozen=True)
class OffboardSetpoint:
    """A setpoint in the local frame, NaN-free: None means "not controlled"."""

    received_s: float
    position_ned_m: tuple[float, float, float] | None
    velocity_ned_m_s: tuple[float, float, float] | None
    yaw_rad: float | None
    yaw_rate_rad_s: float | None
    frame: int
    body_velocity_m_s: tuple[float, float, float] | None = None  # as sent, for the trace


class SetpointRejected(ValueError):
    """Why PX4 would not use a setpoint (the text goes into a STATUSTEXT)."""


def _triple(
    mask: int, bits: tuple[int, int, int], values: tuple[float, float, float], what: str
) -> tuple[float, float, float] | None:
    used = [not (mask & b) for b in bits]
    if not any(used):
        return None
    if not all(used):
        raise SetpointRejected(f"{what} must be set on all three axes or none")
    if not all(math.isfinite(v) for v in values):
        raise SetpointRejected(f"{what} is not finite: {values}")
    return values


def decode_local_ned(
    *,
    received_s: float,
    frame: int,
    type_mask: int,
    position: tuple[float, float, float],
    velocity: tuple[float, float, float],
    yaw: float,
    yaw_rate: float,
    vehicle_position_ned_m: tuple[float, float, float],
    vehicle_yaw_rad: float,
) -> OffboardSetpoint:
    """A SET_POSITION_TARGET_LOCAL_NED as PX4 would use it, or SetpointRejected."""
    if frame not in (
        MAV_FRAME_LOCAL_NED,
        MAV_FRAME_LOCAL_OFFSET_NED,
        MAV_FRAME_BODY_NED,
        MAV_FRAME_BODY_OFFSET_NED,
    ):
        raise SetpointRejected(f"frame {frame} is not supported in offboard")
    pos = _triple(type_mask, (IGNORE_X, IGNORE_Y, IGNORE_Z), position, "position")
    vel = _triple(type_mask, (IGNORE_VX, IGNORE_VY, IGNORE_VZ), velocity, "velocity")
    acc_used = (type_mask & (IGNORE_AX | IGNORE_AY | IGNORE_AZ)) != (
        IGNORE_AX | IGNORE_AY | IGNORE_AZ
    )
    if pos is None and vel is None:
        # Acceleration-only and thrust setpoints need a thrust model the mock lacks.
        what = (
            "acceleration setpoints are" if acc_used else "a setpoint without position/velocity is"
        )
        raise SetpointRejected(f"{what} not supported by the mock")
    yaw_sp = None if type_mask & IGNORE_YAW else yaw
    rate_sp = None if type_mask & IGNORE_YAW_RATE else yaw_rate
    for name, v in (("yaw", yaw_sp), ("yaw rate", rate_sp)):
        if v is not None and not math.isfinite(v):
            raise SetpointRejected(f"{name} is not finite: {v}")
    if pos is not None and max(abs(x) for x in pos) > MAX_ABS_POSITION_M:
        raise SetpointRejected(f"position {pos} is out of range")
    if vel is not None and max(abs(x) for x in vel) > MAX_ABS_VELOCITY_M_S:
        raise SetpointRejected(f"velocity {vel} is out of range")
    if rate_sp is not None and abs(rate_sp) > MAX_ABS_YAW_RATE_RAD_S:
        raise SetpointRejected(f"yaw rate {rate_sp} is out of range")

    body_vel = None
    if frame in (MAV_FRAME_BODY_NED, MAV_FRAME_BODY_OFFSET_NED):
        if vel is not None:
            body_vel = vel
            n, e = body_to_ned(vel[0], vel[1], vehicle_yaw_rad)
            vel = (n, e, vel[2])
        if pos is not None:
            n, e = body_to_ned(pos[0], pos[1], vehicle_yaw_rad)
            px, py, pz = vehicle_position_ned_m
            pos = (px + n, py + e, pz + pos[2])
        if yaw_sp is not None:
            yaw_sp = vehicle_yaw_rad + yaw_sp
    elif frame == MAV_FRAME_LOCAL_OFFSET_NED and pos is not None:
        px, py, pz = vehicle_position_ned_m
        pos = (px + pos[0], py + pos[1], pz + pos[2])
    return OffboardSetpoint(received_s, pos, vel, yaw_sp, rate_sp, frame, body_vel)
