from a3d.msgs import common_pb2 as _common_pb2
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class FlightMode(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    FLIGHT_MODE_UNKNOWN: _ClassVar[FlightMode]
    FLIGHT_MODE_MANUAL: _ClassVar[FlightMode]
    FLIGHT_MODE_POSCTL: _ClassVar[FlightMode]
    FLIGHT_MODE_OFFBOARD: _ClassVar[FlightMode]
    FLIGHT_MODE_TAKEOFF: _ClassVar[FlightMode]
    FLIGHT_MODE_HOLD: _ClassVar[FlightMode]
    FLIGHT_MODE_MISSION: _ClassVar[FlightMode]
    FLIGHT_MODE_RTL: _ClassVar[FlightMode]
    FLIGHT_MODE_LAND: _ClassVar[FlightMode]
    FLIGHT_MODE_ALTCTL: _ClassVar[FlightMode]
FLIGHT_MODE_UNKNOWN: FlightMode
FLIGHT_MODE_MANUAL: FlightMode
FLIGHT_MODE_POSCTL: FlightMode
FLIGHT_MODE_OFFBOARD: FlightMode
FLIGHT_MODE_TAKEOFF: FlightMode
FLIGHT_MODE_HOLD: FlightMode
FLIGHT_MODE_MISSION: FlightMode
FLIGHT_MODE_RTL: FlightMode
FLIGHT_MODE_LAND: FlightMode
FLIGHT_MODE_ALTCTL: FlightMode

class VehicleState(_message.Message):
    __slots__ = ("timestamp_ns", "position_ned_m", "velocity_ned_m_s", "roll_rad", "pitch_rad", "yaw_rad", "yaw_rate_rad_s", "flight_mode", "armed", "in_air", "battery_remaining_frac", "sim_time_s")
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    POSITION_NED_M_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_NED_M_S_FIELD_NUMBER: _ClassVar[int]
    ROLL_RAD_FIELD_NUMBER: _ClassVar[int]
    PITCH_RAD_FIELD_NUMBER: _ClassVar[int]
    YAW_RAD_FIELD_NUMBER: _ClassVar[int]
    YAW_RATE_RAD_S_FIELD_NUMBER: _ClassVar[int]
    FLIGHT_MODE_FIELD_NUMBER: _ClassVar[int]
    ARMED_FIELD_NUMBER: _ClassVar[int]
    IN_AIR_FIELD_NUMBER: _ClassVar[int]
    BATTERY_REMAINING_FRAC_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_S_FIELD_NUMBER: _ClassVar[int]
    timestamp_ns: int
    position_ned_m: _common_pb2.Vector3
    velocity_ned_m_s: _common_pb2.Vector3
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    yaw_rate_rad_s: float
    flight_mode: FlightMode
    armed: bool
    in_air: bool
    battery_remaining_frac: float
    sim_time_s: float
    def __init__(self, timestamp_ns: _Optional[int] = ..., position_ned_m: _Optional[_Union[_common_pb2.Vector3, _Mapping]] = ..., velocity_ned_m_s: _Optional[_Union[_common_pb2.Vector3, _Mapping]] = ..., roll_rad: _Optional[float] = ..., pitch_rad: _Optional[float] = ..., yaw_rad: _Optional[float] = ..., yaw_rate_rad_s: _Optional[float] = ..., flight_mode: _Optional[_Union[FlightMode, str]] = ..., armed: _Optional[bool] = ..., in_air: _Optional[bool] = ..., battery_remaining_frac: _Optional[float] = ..., sim_time_s: _Optional[float] = ...) -> None: ...

class VelocitySetpoint(_message.Message):
    __slots__ = ("timestamp_ns", "forward_m_s", "right_m_s", "down_m_s", "yaw_rate_rad_s", "decision_capture_time_ns", "hover", "altitude_m")
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    FORWARD_M_S_FIELD_NUMBER: _ClassVar[int]
    RIGHT_M_S_FIELD_NUMBER: _ClassVar[int]
    DOWN_M_S_FIELD_NUMBER: _ClassVar[int]
    YAW_RATE_RAD_S_FIELD_NUMBER: _ClassVar[int]
    DECISION_CAPTURE_TIME_NS_FIELD_NUMBER: _ClassVar[int]
    HOVER_FIELD_NUMBER: _ClassVar[int]
    ALTITUDE_M_FIELD_NUMBER: _ClassVar[int]
    timestamp_ns: int
    forward_m_s: float
    right_m_s: float
    down_m_s: float
    yaw_rate_rad_s: float
    decision_capture_time_ns: int
    hover: bool
    altitude_m: float
    def __init__(self, timestamp_ns: _Optional[int] = ..., forward_m_s: _Optional[float] = ..., right_m_s: _Optional[float] = ..., down_m_s: _Optional[float] = ..., yaw_rate_rad_s: _Optional[float] = ..., decision_capture_time_ns: _Optional[int] = ..., hover: _Optional[bool] = ..., altitude_m: _Optional[float] = ...) -> None: ...

class FlightModeChange(_message.Message):
    __slots__ = ("timestamp_ns", "previous", "current", "reason")
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    PREVIOUS_FIELD_NUMBER: _ClassVar[int]
    CURRENT_FIELD_NUMBER: _ClassVar[int]
    REASON_FIELD_NUMBER: _ClassVar[int]
    timestamp_ns: int
    previous: FlightMode
    current: FlightMode
    reason: str
    def __init__(self, timestamp_ns: _Optional[int] = ..., previous: _Optional[_Union[FlightMode, str]] = ..., current: _Optional[_Union[FlightMode, str]] = ..., reason: _Optional[str] = ...) -> None: ...

class AutopilotFault(_message.Message):
    __slots__ = ("timestamp_ns", "kind", "duration_s", "battery_remaining_frac", "link")
    class Kind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        KIND_UNSPECIFIED: _ClassVar[AutopilotFault.Kind]
        PILOT_TAKEOVER: _ClassVar[AutopilotFault.Kind]
        LINK_LOSS: _ClassVar[AutopilotFault.Kind]
        GPS_LOSS: _ClassVar[AutopilotFault.Kind]
        LOW_BATTERY: _ClassVar[AutopilotFault.Kind]
        REBOOT: _ClassVar[AutopilotFault.Kind]
        RC_LOSS: _ClassVar[AutopilotFault.Kind]
        CLEAR: _ClassVar[AutopilotFault.Kind]
    KIND_UNSPECIFIED: AutopilotFault.Kind
    PILOT_TAKEOVER: AutopilotFault.Kind
    LINK_LOSS: AutopilotFault.Kind
    GPS_LOSS: AutopilotFault.Kind
    LOW_BATTERY: AutopilotFault.Kind
    REBOOT: AutopilotFault.Kind
    RC_LOSS: AutopilotFault.Kind
    CLEAR: AutopilotFault.Kind
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    DURATION_S_FIELD_NUMBER: _ClassVar[int]
    BATTERY_REMAINING_FRAC_FIELD_NUMBER: _ClassVar[int]
    LINK_FIELD_NUMBER: _ClassVar[int]
    timestamp_ns: int
    kind: AutopilotFault.Kind
    duration_s: float
    battery_remaining_frac: float
    link: str
    def __init__(self, timestamp_ns: _Optional[int] = ..., kind: _Optional[_Union[AutopilotFault.Kind, str]] = ..., duration_s: _Optional[float] = ..., battery_remaining_frac: _Optional[float] = ..., link: _Optional[str] = ...) -> None: ...

class AutopilotFaultReply(_message.Message):
    __slots__ = ("timestamp_ns", "accepted", "message", "sim_time_s")
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    ACCEPTED_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_S_FIELD_NUMBER: _ClassVar[int]
    timestamp_ns: int
    accepted: bool
    message: str
    sim_time_s: float
    def __init__(self, timestamp_ns: _Optional[int] = ..., accepted: _Optional[bool] = ..., message: _Optional[str] = ..., sim_time_s: _Optional[float] = ...) -> None: ...
