from a3d.msgs import edge_pb2 as _edge_pb2
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class OffloadRequest(_message.Message):
    __slots__ = ("protocol_version", "drone_id", "sequence", "capture_time_ns", "resolution_px", "jpeg_quality", "deadline_after_ns", "bandwidth_mbit_s", "timestamp_ns")
    PROTOCOL_VERSION_FIELD_NUMBER: _ClassVar[int]
    DRONE_ID_FIELD_NUMBER: _ClassVar[int]
    SEQUENCE_FIELD_NUMBER: _ClassVar[int]
    CAPTURE_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    RESOLUTION_PX_FIELD_NUMBER: _ClassVar[int]
    JPEG_QUALITY_FIELD_NUMBER: _ClassVar[int]
    DEADLINE_AFTER_NS_FIELD_NUMBER: _ClassVar[int]
    BANDWIDTH_MBIT_S_FIELD_NUMBER: _ClassVar[int]
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    protocol_version: int
    drone_id: str
    sequence: int
    capture_time_ns: int
    resolution_px: int
    jpeg_quality: int
    deadline_after_ns: int
    bandwidth_mbit_s: float
    timestamp_ns: int
    def __init__(self, protocol_version: _Optional[int] = ..., drone_id: _Optional[str] = ..., sequence: _Optional[int] = ..., capture_time_ns: _Optional[int] = ..., resolution_px: _Optional[int] = ..., jpeg_quality: _Optional[int] = ..., deadline_after_ns: _Optional[int] = ..., bandwidth_mbit_s: _Optional[float] = ..., timestamp_ns: _Optional[int] = ...) -> None: ...

class OffloadReply(_message.Message):
    __slots__ = ("protocol_version", "drone_id", "sequence", "capture_time_ns", "steering_rad", "collision_prob", "queue_time_ns", "decode_time_ns", "inference_time_ns", "allocated_cores", "error", "error_detail", "timestamp_ns", "allocation", "inference_cpu_time_ns", "padding_time_ns", "worker_restarts", "worker_threads")
    class Error(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        ERROR_NONE: _ClassVar[OffloadReply.Error]
        ERROR_BAD_REQUEST: _ClassVar[OffloadReply.Error]
        ERROR_VERSION: _ClassVar[OffloadReply.Error]
        ERROR_BAD_IMAGE: _ClassVar[OffloadReply.Error]
        ERROR_TOO_LARGE: _ClassVar[OffloadReply.Error]
        ERROR_UNKNOWN_DRONE: _ClassVar[OffloadReply.Error]
        ERROR_SUPERSEDED: _ClassVar[OffloadReply.Error]
        ERROR_DEADLINE: _ClassVar[OffloadReply.Error]
        ERROR_OVERLOADED: _ClassVar[OffloadReply.Error]
        ERROR_WORKER_RESTARTED: _ClassVar[OffloadReply.Error]
        ERROR_SHUTTING_DOWN: _ClassVar[OffloadReply.Error]
        ERROR_INTERNAL: _ClassVar[OffloadReply.Error]
    ERROR_NONE: OffloadReply.Error
    ERROR_BAD_REQUEST: OffloadReply.Error
    ERROR_VERSION: OffloadReply.Error
    ERROR_BAD_IMAGE: OffloadReply.Error
    ERROR_TOO_LARGE: OffloadReply.Error
    ERROR_UNKNOWN_DRONE: OffloadReply.Error
    ERROR_SUPERSEDED: OffloadReply.Error
    ERROR_DEADLINE: OffloadReply.Error
    ERROR_OVERLOADED: OffloadReply.Error
    ERROR_WORKER_RESTARTED: OffloadReply.Error
    ERROR_SHUTTING_DOWN: OffloadReply.Error
    ERROR_INTERNAL: OffloadReply.Error
    PROTOCOL_VERSION_FIELD_NUMBER: _ClassVar[int]
    DRONE_ID_FIELD_NUMBER: _ClassVar[int]
    SEQUENCE_FIELD_NUMBER: _ClassVar[int]
    CAPTURE_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    STEERING_RAD_FIELD_NUMBER: _ClassVar[int]
    COLLISION_PROB_FIELD_NUMBER: _ClassVar[int]
    QUEUE_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    DECODE_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    INFERENCE_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    ALLOCATED_CORES_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    ERROR_DETAIL_FIELD_NUMBER: _ClassVar[int]
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    ALLOCATION_FIELD_NUMBER: _ClassVar[int]
    INFERENCE_CPU_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    PADDING_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    WORKER_RESTARTS_FIELD_NUMBER: _ClassVar[int]
    WORKER_THREADS_FIELD_NUMBER: _ClassVar[int]
    protocol_version: int
    drone_id: str
    sequence: int
    capture_time_ns: int
    steering_rad: float
    collision_prob: float
    queue_time_ns: int
    decode_time_ns: int
    inference_time_ns: int
    allocated_cores: float
    error: OffloadReply.Error
    error_detail: str
    timestamp_ns: int
    allocation: _edge_pb2.EdgeAllocation
    inference_cpu_time_ns: int
    padding_time_ns: int
    worker_restarts: int
    worker_threads: int
    def __init__(self, protocol_version: _Optional[int] = ..., drone_id: _Optional[str] = ..., sequence: _Optional[int] = ..., capture_time_ns: _Optional[int] = ..., steering_rad: _Optional[float] = ..., collision_prob: _Optional[float] = ..., queue_time_ns: _Optional[int] = ..., decode_time_ns: _Optional[int] = ..., inference_time_ns: _Optional[int] = ..., allocated_cores: _Optional[float] = ..., error: _Optional[_Union[OffloadReply.Error, str]] = ..., error_detail: _Optional[str] = ..., timestamp_ns: _Optional[int] = ..., allocation: _Optional[_Union[_edge_pb2.EdgeAllocation, _Mapping]] = ..., inference_cpu_time_ns: _Optional[int] = ..., padding_time_ns: _Optional[int] = ..., worker_restarts: _Optional[int] = ..., worker_threads: _Optional[int] = ...) -> None: ...
