from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Frame(_message.Message):
    __slots__ = ("timestamp_ns", "camera_id", "encoding", "width_px", "height_px", "jpeg_quality", "sequence", "data")
    class Encoding(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        ENCODING_UNSPECIFIED: _ClassVar[Frame.Encoding]
        ENCODING_GRAY8: _ClassVar[Frame.Encoding]
        ENCODING_BGR8: _ClassVar[Frame.Encoding]
        ENCODING_JPEG: _ClassVar[Frame.Encoding]
    ENCODING_UNSPECIFIED: Frame.Encoding
    ENCODING_GRAY8: Frame.Encoding
    ENCODING_BGR8: Frame.Encoding
    ENCODING_JPEG: Frame.Encoding
    TIMESTAMP_NS_FIELD_NUMBER: _ClassVar[int]
    CAMERA_ID_FIELD_NUMBER: _ClassVar[int]
    ENCODING_FIELD_NUMBER: _ClassVar[int]
    WIDTH_PX_FIELD_NUMBER: _ClassVar[int]
    HEIGHT_PX_FIELD_NUMBER: _ClassVar[int]
    JPEG_QUALITY_FIELD_NUMBER: _ClassVar[int]
    SEQUENCE_FIELD_NUMBER: _ClassVar[int]
    DATA_FIELD_NUMBER: _ClassVar[int]
    timestamp_ns: int
    camera_id: str
    encoding: Frame.Encoding
    width_px: int
    height_px: int
    jpeg_quality: int
    sequence: int
    data: bytes
    def __init__(self, timestamp_ns: _Optional[int] = ..., camera_id: _Optional[str] = ..., encoding: _Optional[_Union[Frame.Encoding, str]] = ..., width_px: _Optional[int] = ..., height_px: _Optional[int] = ..., jpeg_quality: _Optional[int] = ..., sequence: _Optional[int] = ..., data: _Optional[bytes] = ...) -> None: ...
