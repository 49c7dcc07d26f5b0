from a3d.msgs import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class SchedulerAction(_message.Message):
    __slots__ = ("timestamp_ns", "resolution_px", "location", "jpeg_quality", "policy")
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    RESOLUTION_PX_FIELD_NUMBER: _ClassVar[int]
    LOCATION_FIELD_NUMBER: _ClassVar[int]
    JPEG_QUALITY_FIELD_NUMBER: _ClassVar[int]
    POLICY_FIELD_NUMBER: _ClassVar[int]
    timestamp_ns: int
    resolution_px: int
    location: _common_pb2.Location
    jpeg_quality: int
    policy: str
    def __init__(self, timestamp_ns: _Optional[int] = ..., resolution_px: _Optional[int] = ..., location: _Optional[_Union[_common_pb2.Location, str]] = ..., jpeg_quality: _Optional[int] = ..., policy: _Optional[str] = ...) -> None: ...

class SchedulerState(_message.Message):
    __slots__ = ("timestamp_ns", "complexity", "dynamics", "bandwidth_mbit_s", "edge_cores", "steering_rad", "collision_prob", "bandwidth_history_mbit_s", "link_age_s", "last_action", "last_decisions", "last_transfers")
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    COMPLEXITY_FIELD_NUMBER: _ClassVar[int]
    DYNAMICS_FIELD_NUMBER: _ClassVar[int]
    BANDWIDTH_MBIT_S_FIELD_NUMBER: _ClassVar[int]
    EDGE_CORES_FIELD_NUMBER: _ClassVar[int]
    STEERING_RAD_FIELD_NUMBER: _ClassVar[int]
    COLLISION_PROB_FIELD_NUMBER: _ClassVar[int]
    BANDWIDTH_HISTORY_MBIT_S_FIELD_NUMBER: _ClassVar[int]
    LINK_AGE_S_FIELD_NUMBER: _ClassVar[int]
    LAST_ACTION_FIELD_NUMBER: _ClassVar[int]
    LAST_DECISIONS_FIELD_NUMBER: _ClassVar[int]
    LAST_TRANSFERS_FIELD_NUMBER: _ClassVar[int]
    timestamp_ns: int
    complexity: float
    dynamics: float
    bandwidth_mbit_s: float
    edge_cores: float
    steering_rad: float
    collision_prob: float
    bandwidth_history_mbit_s: _containers.RepeatedScalarFieldContainer[float]
    link_age_s: float
    last_action: int
    last_decisions: int
    last_transfers: int
    def __init__(self, timestamp_ns: _Optional[int] = ..., complexity: _Optional[float] = ..., dynamics: _Optional[float] = ..., bandwidth_mbit_s: _Optional[float] = ..., edge_cores: _Optional[float] = ..., steering_rad: _Optional[float] = ..., collision_prob: _Optional[float] = ..., bandwidth_history_mbit_s: _Optional[_Iterable[float]] = ..., link_age_s: _Optional[float] = ..., last_action: _Optional[int] = ..., last_decisions: _Optional[int] = ..., last_transfers: _Optional[int] = ...) -> None: ...
