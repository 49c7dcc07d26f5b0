from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from typing import ClassVar as _ClassVar, Optional as _Optional

DESCRIPTOR: _descriptor.FileDescriptor

class EdgeAllocation(_message.Message):
    __slots__ = ("timestamp_ns", "drone_id", "allocated_cores", "enforced_cores", "total_cores", "allocator", "epoch", "bandwidth_mbit_s")
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    DRONE_ID_FIELD_NUMBER: _ClassVar[int]
    ALLOCATED_CORES_FIELD_NUMBER: _ClassVar[int]
    ENFORCED_CORES_FIELD_NUMBER: _ClassVar[int]
    TOTAL_CORES_FIELD_NUMBER: _ClassVar[int]
    ALLOCATOR_FIELD_NUMBER: _ClassVar[int]
    EPOCH_FIELD_NUMBER: _ClassVar[int]
    BANDWIDTH_MBIT_S_FIELD_NUMBER: _ClassVar[int]
    timestamp_ns: int
    drone_id: str
    allocated_cores: float
    enforced_cores: float
    total_cores: float
    allocator: str
    epoch: int
    bandwidth_mbit_s: float
    def __init__(self, timestamp_ns: _Optional[int] = ..., drone_id: _Optional[str] = ..., allocated_cores: _Optional[float] = ..., enforced_cores: _Optional[float] = ..., total_cores: _Optional[float] = ..., allocator: _Optional[str] = ..., epoch: _Optional[int] = ..., bandwidth_mbit_s: _Optional[float] = ...) -> None: ...

class LinkSample(_message.Message):
    __slots__ = ("timestamp_ns", "bandwidth_mbit_s", "rtt_s", "loss_frac", "source", "bytes")
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    BANDWIDTH_MBIT_S_FIELD_NUMBER: _ClassVar[int]
    RTT_S_FIELD_NUMBER: _ClassVar[int]
    LOSS_FRAC_FIELD_NUMBER: _ClassVar[int]
    SOURCE_FIELD_NUMBER: _ClassVar[int]
    BYTES_FIELD_NUMBER: _ClassVar[int]
    timestamp_ns: int
    bandwidth_mbit_s: float
    rtt_s: float
    loss_frac: float
    source: str
    bytes: int
    def __init__(self, timestamp_ns: _Optional[int] = ..., bandwidth_mbit_s: _Optional[float] = ..., rtt_s: _Optional[float] = ..., loss_frac: _Optional[float] = ..., source: _Optional[str] = ..., bytes: _Optional[int] = ...) -> None: ...
