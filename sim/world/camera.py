"""The pinhole camera on the drone: intrinsics, mounting and the pose it sees from.

Frames: world = local NED (x north, y east, z down). Body = FRD (forward, right, down),
rotated from the world by yaw, pitch, roll (ZYX, PX4's convention: yaw clockwise from
north, pitch nose-up positive, roll right-wing-down positive). Camera = OpenCV (x right,
y down, z forward), looking along the body's forward axis tilted down by ``tilt_down_deg``.
Pixel (u, v) = (column, row), pixel centres at integers, principal point at the image
centre ((W - 1) / 2, (H - 1) / 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from a3d.errors import ConfigError
from sim.world.geometry import wrap_angle

F64 = NDArray[np.float64]

MAX_RESOLUTION_PX = 448
# PX4's MIS_TAKEOFF_ALT default: the altitude a flight holds unless told otherwise.
DEFAULT_ALTITUDE_M = 2.5
# Frames per second of the simulated camera (the HIL camera process and the virtual-time
# flight), as a typical UVC camera.
DEFAULT_RATE_HZ = 30.0


@dataclass(frozen=True)
class DronePose:
    """The vehicle's pose in local NED (``down_m`` < 0 above the ground)."""

    north_m: float
    east_m: float
    down_m: float
    yaw_rad: float
    pitch_rad: float = 0.0
    roll_rad: float = 0.0

    @property
    def altitude_m(self) -> float:
        return -self.down_m

    @staticmethod
    def level(
        north_m: float, east_m: float, yaw_rad: float, altitude_m: float = DEFAULT_ALTITUDE_M
    ) -> DronePose:
        return DronePose(north_m, east_m, -altitude_m, yaw_rad)

    def toward(self, other: DronePose, w: float) -> DronePose:
        """The pose the share ``w`` of the way to ``other`` (linear; the yaw the shorter
        way round, wrapped): a pose between two samples of a flight."""

        def lin(x: float, y: float) -> float:
            return x + w * (y - x)

        def turn(x: float, y: float) -> float:
            return wrap_angle(x + w * wrap_angle(y - x))

        return DronePose(
            lin(self.north_m, other.north_m),
            lin(self.east_m, other.east_m),
            lin(self.down_m, other.down_m),
            turn(self.yaw_rad, other.yaw_rad),
            lin(self.pitch_rad, other.pitch_rad),
            lin(self.roll_rad, other.roll_rad),
        )


@dataclass(frozen=True)
class CameraConfig:
    """Camera intrinsics and mounting. Defaults: a forward camera like the PX4 Vision's,
    90 degrees across, tilted 10 degrees down so the road near the drone is in view."""

    width_px: int = 448
    height_px: int = 448
    hfov_deg: float = 90.0
    tilt_down_deg: float = 10.0
    mount_forward_m: float = 0.1  # camera ahead of the body's centre
    mount_down_m: float = 0.05  # and below it
    near_m: float = 0.1  # near clipping plane for obstacles

    def __post_init__(self) -> None:
        for name, v in (("width_px", self.width_px), ("height_px", self.height_px)):
            if not isinstance(v, int) or not 8 <= v <= MAX_RESOLUTION_PX:
                raise ConfigError(f"camera {name}: expected 8..{MAX_RESOLUTION_PX} px, got {v!r}")
        if not 10.0 <= self.hfov_deg <= 160.0:
            raise ConfigError(f"camera hfov_deg: expected 10..160 degrees, got {self.hfov_deg}")
        if not -60.0 <= self.tilt_down_deg <= 80.0:
            raise ConfigError(
                f"camera tilt_down_deg: expected -60..80 degrees, got {self.tilt_down_deg}"
            )

    @property
    def focal_px(self) -> float:
        return (self.width_px / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)

    @property
    def cx(self) -> float:
        return (self.width_px - 1) / 2.0

    @property
    def cy(self) -> float:
        return (self.height_px - 1) / 2.0

    def K(self) -> F64:
        f = self.focal_px
        return np.array([[f, 0.0, self.cx], [0.0, f, self.cy], [0.0, 0.0, 1.0]])

    def horizon_row(self, pitch_rad: float = 0.0) -> float:
        """Image row of the horizon for a level-rolled drone pitched by ``pitch_rad``."""
        down = math.radians(self.tilt_down_deg) - pitch_rad
        return self.cy - self.focal_px * math.tan(down)


def body_to_world(yaw: float, pitch: float, roll: float) -> F64:
    """R_wb for ZYX Euler angles (columns: body forward, right, down in NED)."""
    cy_, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    rz = np.array([[cy_, -sy, 0.0], [sy, cy_, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


@dataclass(frozen=True)
class CameraView:
    """Where the camera is and how it looks, for one frame."""

    config: CameraConfig
    centre: F64  # camera centre in NED
    R_cw: F64  # world -> camera rotation
    K: F64

    @staticmethod
    def from_pose(config: CameraConfig, pose: DronePose) -> CameraView:
        r_wb = body_to_world(pose.yaw_rad, pose.pitch_rad, pose.roll_rad)
        t = math.radians(config.tilt_down_deg)
        # Camera axes (x right, y down, z forward) expressed in the body frame.
        r_bc = np.array(
            [
                [0.0, -math.sin(t), math.cos(t)],
                [1.0, 0.0, 0.0],
                [0.0, math.cos(t), math.sin(t)],
            ]
        )
        r_wc = r_wb @ r_bc
        offset = r_wb @ np.array([config.mount_forward_m, 0.0, config.mount_down_m])
        centre = np.array([pose.north_m, pose.east_m, pose.down_m]) + offset
        return CameraView(config, centre, r_wc.T, config.K())

    @property
    def height_above_ground_m(self) -> float:
        return float(-self.centre[2])

    def ground_to_image(self) -> F64:
        """3x3 homography: (north, east, 1) on the ground (down = 0) -> image pixel."""
        c = self.centre
        # X_cam = R_cw ([n, e, 0] - C) = R_cw[:, :2] [n, e] - R_cw C
        a = np.column_stack([self.R_cw[:, 0], self.R_cw[:, 1], -self.R_cw @ c])
        return self.K @ a

    def rays(self, u: F64, v: F64) -> F64:
        """[..., 3] world directions (not normalised) through pixels (u, v)."""
        f, cx, cy = self.K[0, 0], self.K[0, 2], self.K[1, 2]
        d_cam = np.stack([(u - cx) / f, (v - cy) / f, np.ones_like(u)], axis=-1)
        return d_cam @ self.R_cw  # (R_cw^T d)^T = d^T R_cw

    def to_camera(self, pts_ned: F64) -> F64:
        """[N, 3] world points -> camera coordinates."""
        return (pts_ned - self.centre) @ self.R_cw.T

    def project(self, pts_cam: F64) -> F64:
        """[N, 3] camera points (z > 0) -> [N, 2] pixels."""
        f, cx, cy = self.K[0, 0], self.K[0, 2], self.K[1, 2]
        z = pts_cam[:, 2]
        return np.stack([f * pts_cam[:, 0] / z + cx, f * pts_cam[:, 1] / z + cy], axis=1)
