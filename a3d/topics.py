"""The topic registry: every topic's name, message type, nominal rate, logging and depth.

One table, as openpilot's ``cereal/services.py``: processes talk only through these
topics, the flight log records the ones marked ``logged``, and a depth of 1 means
"latest value wins" (as uORB); deeper queues are only for events that must not be lost.
"""

from __future__ import annotations

from dataclasses import dataclass

from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf.message import Message

from a3d import msgs
from a3d.errors import ConfigError


@dataclass(frozen=True)
class Topic:
    name: str
    msg_type: type[Message]
    rate_hz: float  # nominal, as the code that logs it runs; 0 for event topics
    logged: bool
    depth: int  # 1 = latest value only
    doc: str
    # The topic (or attachment) the flight log's writer derives this one from
    # (a3d.log_channels); empty for a topic someone writes directly.
    derived_from: str = ""

    @property
    def schema_name(self) -> str:
        return self.msg_type.DESCRIPTOR.full_name


_TOPICS: tuple[Topic, ...] = (
    Topic(
        "/camera/frame",
        msgs.Frame,
        30.0,
        False,
        1,
        "raw camera frames for the onboard pipeline (the HIL camera publishes here)",
    ),
    Topic(
        "/camera/image",
        CompressedImage,
        0.0,
        True,
        4,
        "the frame each decision was made from, for review (foxglove.CompressedImage)",
    ),
    Topic(
        "/sim/vehicle_pose",
        msgs.VehicleState,
        50.0,
        True,
        1,
        "simulator ground-truth pose (HIL only): what the simulated camera renders from",
    ),
    Topic(
        "/vehicle/state",
        msgs.VehicleState,
        10.0,
        True,
        1,
        "vehicle state as the autopilot reports it through MAVSDK",
    ),
    Topic(
        "/vehicle/location",
        LocationFix,
        10.0,
        True,
        1,
        "the autopilot's global position, where it has a geodetic reference (foxglove.LocationFix)",
    ),
    Topic(
        "/vehicle/mode",
        msgs.FlightModeChange,
        0.0,
        True,
        16,
        "flight mode changes (pilot takeover, failsafes)",
    ),
    Topic(
        "/control/setpoint",
        msgs.VelocitySetpoint,
        30.0,
        True,
        1,
        "body velocity + yaw rate setpoints as sent to the autopilot",
    ),
    Topic(
        "/pilot/setpoint",
        msgs.VelocitySetpoint,
        10.0,
        True,
        1,
        "a pilot's setpoint as the autopilot reports it (POSITION_TARGET_LOCAL_NED, in the "
        "body frame), recorded by `a3d onboard record`",
    ),
    Topic(
        "/nav/decision",
        msgs.NavDecision,
        0.0,
        True,
        16,
        "navigation model outputs with their timing trail",
    ),
    Topic(
        "/scheduler/state",
        msgs.SchedulerState,
        0.2,
        True,
        4,
        "scheduler state <c, d, b, s> every tau",
    ),
    Topic(
        "/scheduler/action",
        msgs.SchedulerAction,
        0.2,
        True,
        4,
        "scheduler action <resolution, location, jpeg quality> every tau",
    ),
    Topic(
        "/link/sample",
        msgs.LinkSample,
        1.0,
        True,
        16,
        "drone-edge link measurements (transfers, interface counters, trace)",
    ),
    Topic(
        "/edge/allocation",
        msgs.EdgeAllocation,
        0.2,
        True,
        4,
        "the edge's core allocation for this drone (state sync)",
    ),
    Topic(
        "/analysis/truth",
        msgs.DecisionTruth,
        0.0,
        True,
        16,
        "post-flight: each applied decision against its ground truth (HIL)",
    ),
    Topic(
        "/analysis/qon",
        msgs.QonWindow,
        0.2,
        True,
        16,
        "post-flight: QoN of each window tau (HIL)",
    ),
    Topic(
        "/tf",
        FrameTransforms,
        10.0,
        True,
        1,
        "world -> body -> camera at the reported pose, for Foxglove's 3D panel",
        derived_from="/vehicle/state",
    ),
    Topic(
        "/sim/pose",
        PoseInFrame,
        50.0,
        True,
        1,
        "the simulator's true pose in world, for Foxglove's 3D panel (HIL)",
        derived_from="/sim/vehicle_pose",
    ),
    Topic(
        "/map/scene",
        SceneUpdate,
        0.0,
        True,
        1,
        "the road and the obstacles as one scene, for Foxglove's 3D panel",
        derived_from="map.json",
    ),
)

TOPICS: dict[str, Topic] = {t.name: t for t in _TOPICS}


def topic(name: str) -> Topic:
    """The registered topic ``name``; a clear error for an unknown one."""
    try:
        return TOPICS[name]
    except KeyError:
        known = ", ".join(sorted(TOPICS))
        raise ConfigError(f"unknown topic {name!r}; registered topics: {known}") from None


def logged_topics() -> list[Topic]:
    return [t for t in _TOPICS if t.logged]
