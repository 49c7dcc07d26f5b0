from a3d.msgs import common_pb2 as _common_pb2
from a3d.msgs import scheduler_pb2 as _scheduler_pb2
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class NavDecision(_message.Message):
    __slots__ = ("timestamp_ns", "frame_sequence", "steering_rad", "collision_prob", "capture_time_ns", "sent_time_ns", "received_time_ns", "ready_time_ns", "applied_time_ns", "action", "location", "fallback", "request_bytes")
    class Fallback(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        FALLBACK_NONE: _ClassVar[NavDecision.Fallback]
        FALLBACK_EDGE_LATE: _ClassVar[NavDecision.Fallback]
        FALLBACK_EDGE_ERROR: _ClassVar[NavDecision.Fallback]
        FALLBACK_EDGE_ABSENT: _ClassVar[NavDecision.Fallback]
    FALLBACK_NONE: NavDecision.Fallback
    FALLBACK_EDGE_LATE: NavDecision.Fallback
    FALLBACK_EDGE_ERROR: NavDecision.Fallback
    FALLBACK_EDGE_ABSENT: NavDecision.Fallback
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    FRAME_SEQUENCE_FIELD_NUMBER: _ClassVar[int]
    STEERING_RAD_FIELD_NUMBER: _ClassVar[int]
    COLLISION_PROB_FIELD_NUMBER: _ClassVar[int]
    CAPTURE_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    SENT_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    RECEIVED_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    READY_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    APPLIED_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    LOCATION_FIELD_NUMBER: _ClassVar[int]
    FALLBACK_FIELD_NUMBER: _ClassVar[int]
    REQUEST_BYTES_FIELD_NUMBER: _ClassVar[int]
    timestamp_ns: int
    frame_sequence: int
    steering_rad: float
    collision_prob: float
    capture_time_ns: int
    sent_time_ns: int
    received_time_ns: int
    ready_time_ns: int
    applied_time_ns: int
    action: _scheduler_pb2.SchedulerAction
    location: _common_pb2.Location
    fallback: NavDecision.Fallback
    request_bytes: int
    def __init__(self, timestamp_ns: _Optional[int] = ..., frame_sequence: _Optional[int] = ..., steering_rad: _Optional[float] = ..., collision_prob: _Optional[float] = ..., capture_time_ns: _Optional[int] = ..., sent_time_ns: _Optional[int] = ..., received_time_ns: _Optional[int] = ..., ready_time_ns: _Optional[int] = ..., applied_time_ns: _Optional[int] = ..., action: _Optional[_Union[_scheduler_pb2.SchedulerAction, _Mapping]] = ..., location: _Optional[_Union[_common_pb2.Location, str]] = ..., fallback: _Optional[_Union[NavDecision.Fallback, str]] = ..., request_bytes: _Optional[int] = ...) -> None: ...
