"""The flight log's Foxglove channels: well-known schemas derived from our messages.

Foxglove's 3D and Map panels read only its own schemas, so the log carries, beside our
messages, channels in them (one rule each, written by the flight log's writer):

* ``/tf`` (``foxglove.FrameTransforms``), from every ``/vehicle/state``: ``world`` ->
  ``body`` (the reported pose) -> ``camera`` (the camera's mount, optical axes);
* ``/sim/pose`` (``foxglove.PoseInFrame`` in ``world``), from every
  ``/sim/vehicle_pose``: the simulator's true pose, beside the reported one;
* ``/map/scene`` (``foxglove.SceneUpdate``), from the route attachment
  :data:`MAP_ATTACHMENT`: the road and the obstacles as one scene;
* ``/vehicle/location`` (``foxglove.LocationFix``): the autopilot's global position,
  logged by the onboard app where the vehicle has a geodetic reference (a GNSS fix, or
  the mock autopilot's home).

Frames follow ROS REP 103 so that Foxglove's grid is the ground: ``world`` is east-north-
up with its origin at the local NED origin, ``body`` is forward-left-up, ``camera`` is
the optical frame (z forward, x right, y down) that ``/camera/image`` is in.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.Color_pb2 import Color
from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.Point3_pb2 import Point3
from foxglove_schemas_protobuf.Pose_pb2 import Pose
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf.message import Message
from google.protobuf.timestamp_pb2 import Timestamp

from a3d import msgs

#: Attachment with the flown route, top-down: ``{"lines": [{"name", "points_ne_m":
#: [[north, east], ...], "color": [r, g, b]}], "polygons": [...same keys, and optionally
#: "height_m"...]}``. Review draws it; the writer turns it into ``/map/scene``.
MAP_ATTACHMENT = "map.json"

WORLD_FRAME = "world"
BODY_FRAME = "body"
CAMERA_FRAME = "camera"

#: Metadata keys (of ``a3d.flight``) that place the camera on the body; absent: the
#: camera frame sits at the body's centre, looking straight ahead.
CAMERA_MOUNT_KEYS = ("camera_tilt_down_deg", "camera_forward_m", "camera_down_m")

# NED -> ENU (swap north and east, flip down) and FRD -> FLU (flip right and down).
_NED_TO_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_FRD_TO_FLU = np.diag([1.0, -1.0, -1.0])
# Optical frame (x right, y down, z forward) in FLU body axes, before any tilt.
_FLU_FROM_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


@dataclass(frozen=True)
class CameraMount:
    tilt_down_deg: float = 0.0
    forward_m: float = 0.0
    down_m: float = 0.0

    @staticmethod
    def from_metadata(meta: Mapping[str, str]) -> CameraMount:
        def value(key: str) -> float:
            try:
                v = float(meta.get(key, "0"))
            except ValueError:
                return 0.0
            return v if math.isfinite(v) else 0.0

        return CameraMount(*(value(k) for k in CAMERA_MOUNT_KEYS))


def timestamp(unix_ns: int) -> Timestamp:
    ts = Timestamp()
    ts.seconds, ts.nanos = divmod(max(0, unix_ns), 1_000_000_000)
    return ts


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quaternion(r: np.ndarray) -> Quaternion:
    """The unit quaternion of rotation matrix ``r`` (Shepperd's method, w >= 0)."""
    m = np.asarray(r, dtype=np.float64)
    tr = float(np.trace(m))
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w, x = 0.25 * s, (m[2, 1] - m[1, 2]) / s
        y, z = (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        w, x = (m[2, 1] - m[1, 2]) / s, 0.25 * s
        y, z = (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        w, x = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s
        y, z = 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        w, x = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s
        y, z = (m[1, 2] + m[2, 1]) / s, 0.25 * s
    if w < 0:
        w, x, y, z = -w, -x, -y, -z
    return Quaternion(x=float(x), y=float(y), z=float(z), w=float(w))


def body_rotation_enu(state: msgs.VehicleState) -> np.ndarray:
    """The FLU body's orientation in ENU from the state's NED Euler angles (ZYX)."""
    r_ned_frd = _rot_z(state.yaw_rad) @ _rot_y(state.pitch_rad) @ _rot_x(state.roll_rad)
    return np.asarray(_NED_TO_ENU @ r_ned_frd @ _FRD_TO_FLU)


def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


def body_pose(state: msgs.VehicleState) -> Pose | None:
    """The body's pose in ``world`` (None for a state without a finite pose)."""
    p = state.position_ned_m
    if not _finite(p.x, p.y, p.z, state.roll_rad, state.pitch_rad, state.yaw_rad):
        return None
    return Pose(
        position=Vector3(x=p.y, y=p.x, z=-p.z), orientation=quaternion(body_rotation_enu(state))
    )


def camera_in_body(mount: CameraMount) -> Pose:
    """The camera's optical frame in ``body``: ahead, below, tilted down."""
    # Tilting down is a positive rotation about the body's y axis (left) in FLU.
    r = _rot_y(math.radians(mount.tilt_down_deg)) @ _FLU_FROM_OPTICAL
    return Pose(
        position=Vector3(x=mount.forward_m, y=0.0, z=-mount.down_m), orientation=quaternion(r)
    )


def _transform(parent: str, child: str, pose: Pose, unix_ns: int) -> FrameTransform:
    return FrameTransform(
        timestamp=timestamp(unix_ns),
        parent_frame_id=parent,
        child_frame_id=child,
        translation=Vector3(x=pose.position.x, y=pose.position.y, z=pose.position.z),
        rotation=pose.orientation,
    )


def frame_transforms(
    state: msgs.VehicleState, mount: CameraMount, unix_ns: int
) -> FrameTransforms | None:
    """``world`` -> ``body`` -> ``camera`` at the state's pose."""
    pose = body_pose(state)
    if pose is None:
        return None
    return FrameTransforms(
        transforms=[
            _transform(WORLD_FRAME, BODY_FRAME, pose, unix_ns),
            _transform(BODY_FRAME, CAMERA_FRAME, camera_in_body(mount), unix_ns),
        ]
    )


def pose_in_world(state: msgs.VehicleState, unix_ns: int) -> PoseInFrame | None:
    pose = body_pose(state)
    if pose is None:
        return None
    return PoseInFrame(timestamp=timestamp(unix_ns), frame_id=WORLD_FRAME, pose=pose)


def location_fix(
    lat_deg: float, lon_deg: float, alt_amsl_m: float, unix_ns: int
) -> LocationFix | None:
    """The vehicle's global position as Foxglove's Map panel reads it."""
    if not (_finite(lat_deg, lon_deg, alt_amsl_m) and -90 <= lat_deg <= 90):
        return None
    return LocationFix(
        timestamp=timestamp(unix_ns),
        frame_id=BODY_FRAME,
        latitude=lat_deg,
        longitude=lon_deg,
        altitude=alt_amsl_m,
        position_covariance_type=LocationFix.PositionCovarianceType.UNKNOWN,
    )


def _color(rgb: Iterable[float], alpha: float = 1.0) -> Color:
    r, g, b = (float(c) / 255.0 for c in list(rgb)[:3])
    return Color(r=r, g=g, b=b, a=alpha)


def _enu_points(points_ne: Iterable[Iterable[float]], z: float = 0.0) -> list[Point3]:
    return [Point3(x=float(e), y=float(n), z=z) for n, e in points_ne]


def _outline(
    entity_id: str, item: Mapping[str, Any], kind: Any, thickness_m: float, unix_ns: int
) -> SceneEntity:
    """A map item's points as a line on the ground."""
    return SceneEntity(
        timestamp=timestamp(unix_ns),
        frame_id=WORLD_FRAME,
        id=entity_id,
        lines=[
            LinePrimitive(
                type=kind,
                pose=Pose(orientation=Quaternion(w=1.0)),
                thickness=thickness_m,
                points=_enu_points(item["points_ne_m"]),
                color=_color(item.get("color", [160, 160, 160])),
            )
        ],
    )


def scene_update(map_json: bytes, unix_ns: int) -> SceneUpdate | None:
    """The route (``map.json``) as one scene: road lines on the ground, obstacles as
    their outline and, where the map gives their height, upright cylinders."""
    try:
        m = json.loads(map_json)
        entities = [
            _outline(f"road/{item['name']}", item, LinePrimitive.Type.LINE_STRIP, 0.15, unix_ns)
            for item in m.get("lines", [])
        ]
        for item in m.get("polygons", []):
            entity = _outline(
                f"obstacle/{item['name']}", item, LinePrimitive.Type.LINE_LOOP, 0.1, unix_ns
            )
            pts = np.asarray(item["points_ne_m"], dtype=np.float64).reshape(-1, 2)
            height = float(item.get("height_m", 0.0))
            if height > 0 and len(pts):
                n0, e0 = pts.mean(axis=0)
                radius = float(np.max(np.hypot(pts[:, 0] - n0, pts[:, 1] - e0)))
                entity.cylinders.append(
                    CylinderPrimitive(
                        pose=Pose(
                            position=Vector3(x=float(e0), y=float(n0), z=height / 2),
                            orientation=Quaternion(w=1.0),
                        ),
                        size=Vector3(x=2 * radius, y=2 * radius, z=height),
                        bottom_scale=1.0,
                        top_scale=1.0,
                        color=_color(item.get("color", [220, 80, 60]), 0.8),
                    )
                )
            entities.append(entity)
    except (ValueError, KeyError, TypeError):
        return None  # review names a malformed map; the log just goes without a scene
    return SceneUpdate(entities=entities)


class Deriver:
    """The Foxglove messages one log derives from its own messages (see the module)."""

    def __init__(self, metadata: Mapping[str, str]) -> None:
        self.mount = CameraMount.from_metadata(metadata)

    def from_message(
        self, topic_name: str, msg: Message, unix_ns: int
    ) -> list[tuple[str, Message]]:
        if not isinstance(msg, msgs.VehicleState):
            return []
        if topic_name == "/vehicle/state":
            tf = frame_transforms(msg, self.mount, unix_ns)
            return [("/tf", tf)] if tf is not None else []
        if topic_name == "/sim/vehicle_pose":
            pose = pose_in_world(msg, unix_ns)
            return [("/sim/pose", pose)] if pose is not None else []
        return []

    def from_attachment(self, name: str, data: bytes, unix_ns: int) -> list[tuple[str, Message]]:
        if name != MAP_ATTACHMENT:
            return []
        scene = scene_update(data, unix_ns)
        return [("/map/scene", scene)] if scene is not None else []
