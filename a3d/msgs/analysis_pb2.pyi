from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from typing import ClassVar as _ClassVar, Optional as _Optional

DESCRIPTOR: _descriptor.FileDescriptor

class DecisionTruth(_message.Message):
    __slots__ = ("timestamp_ns", "capture_time_ns", "steering_rad", "truth_steering_rad", "error_rad", "success")
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    CAPTURE_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    STEERING_RAD_FIELD_NUMBER: _ClassVar[int]
    TRUTH_STEERING_RAD_FIELD_NUMBER: _ClassVar[int]
    ERROR_RAD_FIELD_NUMBER: _ClassVar[int]
    SUCCESS_FIELD_NUMBER: _ClassVar[int]
    timestamp_ns: int
    capture_time_ns: int
    steering_rad: float
    truth_steering_rad: float
    error_rad: float
    success: bool
    def __init__(self, timestamp_ns: _Optional[int] = ..., capture_time_ns: _Optional[int] = ..., steering_rad: _Optional[float] = ..., truth_steering_rad: _Optional[float] = ..., error_rad: _Optional[float] = ..., success: _Optional[bool] = ...) -> None: ...

class QonWindow(_message.Message):
    __slots__ = ("timestamp_ns", "window_start_ns", "qon", "decisions", "successes", "epsilon_rad")
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    WINDOW_START_NS_FIELD_NUMBER: _ClassVar[int]
    QON_FIELD_NUMBER: _ClassVar[int]
    DECISIONS_FIELD_NUMBER: _ClassVar[int]
    SUCCESSES_FIELD_NUMBER: _ClassVar[int]
    EPSILON_RAD_FIELD_NUMBER: _ClassVar[int]
    timestamp_ns: int
    window_start_ns: int
    qon: float
    decisions: int
    successes: int
    epsilon_rad: float
    def __init__(self, timestamp_ns: _Optional[int] = ..., window_start_ns: _Optional[int] = ..., qon: _Optional[float] = ..., decisions: _Optional[int] = ..., successes: _Optional[int] = ..., epsilon_rad: _Optional[float] = ...) -> None: ...
