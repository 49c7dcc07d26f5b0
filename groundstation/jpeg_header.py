"""Read a JPEG's dimensions from its markers, without decoding it.

The edge server must refuse a decompression bomb (a few kilobytes claiming 60000x60000
pixels) before a decoder allocates its frame buffer, and a truncated file before libjpeg
fills the missing rows with grey and calls it a picture. Both are decided here from the
marker structure alone: SOI, the segments up to the frame header (SOFn), and the EOI at
the end. Pure functions on bytes.
"""

from __future__ import annotations

from dataclasses import dataclass

from a3d.errors import InputError

_SOI = b"\xff\xd8"
_EOI = b"\xff\xd9"
# Frame headers: SOF0-SOF15 except DHT (C4), JPG (C8) and DAC (CC).
_SOF_MARKERS = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}
_PROGRESSIVE = frozenset({0xC2, 0xC6, 0xCA, 0xCE})
_SOS = 0xDA
# Markers without a length field: TEM and RST0-7 (SOI/EOI are handled separately).
_STANDALONE = frozenset({0x01, *range(0xD0, 0xD8)})


@dataclass(frozen=True)
class JpegInfo:
    width_px: int
    height_px: int
    components: int  # 1 gray, 3 colour
    progressive: bool


def read_jpeg_header(data: bytes) -> JpegInfo:
    """Dimensions and layout from the frame header; InputError for anything else."""
    n = len(data)
    if data[:2] != _SOI:
        head = data[:4].hex() or "nothing"
        raise InputError(f"not a JPEG: starts with {head}, expected ffd8 (SOI)")
    if n < 4:
        raise InputError(f"truncated JPEG: {n} bytes")
    i = 2
    while True:
        # A marker is 0xFF, optional 0xFF fill bytes, then the code.
        if i >= n:
            raise InputError("truncated JPEG: no frame header (SOF) before the end")
        if data[i] != 0xFF:
            raise InputError(f"corrupt JPEG: expected a marker at byte {i}, got {data[i]:#04x}")
        while i < n and data[i] == 0xFF:
            i += 1
        if i >= n:
            raise InputError("truncated JPEG: ends inside a marker")
        code = data[i]
        i += 1
        if code in _STANDALONE:
            continue
        if code == 0xD9:
            raise InputError("corrupt JPEG: end of image before any frame header")
        if i + 2 > n:
            raise InputError(f"truncated JPEG: segment {code:#04x} has no length")
        length = int.from_bytes(data[i : i + 2], "big")
        if length < 2 or i + length > n:
            raise InputError(f"truncated JPEG: segment {code:#04x} of {length} bytes at byte {i}")
        if code in _SOF_MARKERS:
            if length < 8:
                raise InputError(f"corrupt JPEG: frame header of {length} bytes")
            height = int.from_bytes(data[i + 3 : i + 5], "big")
            width = int.from_bytes(data[i + 5 : i + 7], "big")
            comps = data[i + 7]
            if width == 0 or height == 0:
                raise InputError(f"JPEG frame header says {width}x{height} px (unsupported)")
            if comps not in (1, 3):
                raise InputError(f"JPEG has {comps} colour components; expected 1 or 3")
            return JpegInfo(width, height, comps, code in _PROGRESSIVE)
        if code == _SOS:
            raise InputError("corrupt JPEG: scan data before any frame header")
        i += length


def has_end_marker(data: bytes) -> bool:
    """True when the file ends with EOI (trailing zero padding allowed)."""
    return data.rstrip(b"\x00").endswith(_EOI)
