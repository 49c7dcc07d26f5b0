from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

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
    __slots__ = ("timestamp_ns", "bandwidth_mbit_s", "rtt_s", "loss_frac", "source", "bytes", "outcome", "edge_time_s")
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    BANDWIDTH_MBIT_S_FIELD_NUMBER: _ClassVar[int]
    RTT_S_FIELD_NUMBER: _ClassVar[int]
    LOSS_FRAC_FIELD_NUMBER: _ClassVar[int]
    SOURCE_FIELD_NUMBER: _ClassVar[int]
    BYTES_FIELD_NUMBER: _ClassVar[int]
    OUTCOME_FIELD_NUMBER: _ClassVar[int]
    EDGE_TIME_S_FIELD_NUMBER: _ClassVar[int]
    timestamp_ns: int
    bandwidth_mbit_s: float
    rtt_s: float
    loss_frac: float
    source: str
    bytes: int
    outcome: str
    edge_time_s: float
    def __init__(self, timestamp_ns: _Optional[int] = ..., bandwidth_mbit_s: _Optional[float] = ..., rtt_s: _Optional[float] = ..., loss_frac: _Optional[float] = ..., source: _Optional[str] = ..., bytes: _Optional[int] = ..., outcome: _Optional[str] = ..., edge_time_s: _Optional[float] = ...) -> None: ...

class EdgeWorkerConfig(_message.Message):
    __slots__ = ("timestamp_ns", "threads", "enforced_cores", "profile_cores")
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    THREADS_FIELD_NUMBER: _ClassVar[int]
    ENFORCED_CORES_FIELD_NUMBER: _ClassVar[int]
    PROFILE_CORES_FIELD_NUMBER: _ClassVar[int]
    timestamp_ns: int
    threads: int
    enforced_cores: float
    profile_cores: float
    def __init__(self, timestamp_ns: _Optional[int] = ..., threads: _Optional[int] = ..., enforced_cores: _Optional[float] = ..., profile_cores: _Optional[float] = ...) -> None: ...

class EdgeWorkerStatus(_message.Message):
    __slots__ = ("timestamp_ns", "pid", "engine", "threads", "enforced_cores", "error")
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    PID_FIELD_NUMBER: _ClassVar[int]
    ENGINE_FIELD_NUMBER: _ClassVar[int]
    THREADS_FIELD_NUMBER: _ClassVar[int]
    ENFORCED_CORES_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    timestamp_ns: int
    pid: int
    engine: str
    threads: int
    enforced_cores: float
    error: str
    def __init__(self, timestamp_ns: _Optional[int] = ..., pid: _Optional[int] = ..., engine: _Optional[str] = ..., threads: _Optional[int] = ..., enforced_cores: _Optional[float] = ..., error: _Optional[str] = ...) -> None: ...

class EdgeDroneStats(_message.Message):
    __slots__ = ("drone_id", "requests", "served", "errors", "worker_restarts", "allocated_cores", "enforced_cores", "bandwidth_mbit_s", "cpu_time_s")
    class ErrorsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: int
        def __init__(self, key: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...
    DRONE_ID_FIELD_NUMBER: _ClassVar[int]
    REQUESTS_FIELD_NUMBER: _ClassVar[int]
    SERVED_FIELD_NUMBER: _ClassVar[int]
    ERRORS_FIELD_NUMBER: _ClassVar[int]
    WORKER_RESTARTS_FIELD_NUMBER: _ClassVar[int]
    ALLOCATED_CORES_FIELD_NUMBER: _ClassVar[int]
    ENFORCED_CORES_FIELD_NUMBER: _ClassVar[int]
    BANDWIDTH_MBIT_S_FIELD_NUMBER: _ClassVar[int]
    CPU_TIME_S_FIELD_NUMBER: _ClassVar[int]
    drone_id: str
    requests: int
    served: int
    errors: _containers.ScalarMap[str, int]
    worker_restarts: int
    allocated_cores: float
    enforced_cores: float
    bandwidth_mbit_s: float
    cpu_time_s: float
    def __init__(self, drone_id: _Optional[str] = ..., requests: _Optional[int] = ..., served: _Optional[int] = ..., errors: _Optional[_Mapping[str, int]] = ..., worker_restarts: _Optional[int] = ..., allocated_cores: _Optional[float] = ..., enforced_cores: _Optional[float] = ..., bandwidth_mbit_s: _Optional[float] = ..., cpu_time_s: _Optional[float] = ...) -> None: ...

class EdgeStats(_message.Message):
    __slots__ = ("timestamp_ns", "counters", "drones", "allocation_epoch", "controller")
    class CountersEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: int
        def __init__(self, key: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    COUNTERS_FIELD_NUMBER: _ClassVar[int]
    DRONES_FIELD_NUMBER: _ClassVar[int]
    ALLOCATION_EPOCH_FIELD_NUMBER: _ClassVar[int]
    CONTROLLER_FIELD_NUMBER: _ClassVar[int]
    timestamp_ns: int
    counters: _containers.ScalarMap[str, int]
    drones: _containers.RepeatedCompositeFieldContainer[EdgeDroneStats]
    allocation_epoch: int
    controller: str
    def __init__(self, timestamp_ns: _Optional[int] = ..., counters: _Optional[_Mapping[str, int]] = ..., drones: _Optional[_Iterable[_Union[EdgeDroneStats, _Mapping]]] = ..., allocation_epoch: _Optional[int] = ..., controller: _Optional[str] = ...) -> None: ...
