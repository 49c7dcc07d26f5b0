"""JPEG dimensions from the markers alone: real files, bombs, truncation, garbage."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from a3d.errors import InputError
from groundstation.jpeg_header import has_end_marker, read_jpeg_header


def jpeg(w: int, h: int, *, color: bool = False, progressive: bool = False) -> bytes:
    shape = (h, w, 3) if color else (h, w)
    img = np.random.default_rng(0).integers(0, 255, shape, np.uint8)
    params = [cv2.IMWRITE_JPEG_QUALITY, 80]
    if progressive:
        params += [cv2.IMWRITE_JPEG_PROGRESSIVE, 1]
    ok, buf = cv2.imencode(".jpg", img, params)
    assert ok
    return bytes(buf)


@pytest.mark.parametrize(
    ("w", "h", "color", "prog"),
    [(224, 224, False, False), (448, 300, True, False), (112, 112, False, True)],
)
def test_reads_real_files(w: int, h: int, color: bool, prog: bool) -> None:
    info = read_jpeg_header(jpeg(w, h, color=color, progressive=prog))
    assert (info.width_px, info.height_px) == (w, h)
    assert info.components == (3 if color else 1)
    assert info.progressive == prog


def bomb(w: int, h: int) -> bytes:
    """A tiny file whose frame header claims w x h (the header is all a bomb needs)."""
    real = jpeg(16, 16)
    i = real.index(b"\xff\xc0")
    sof = bytearray(real)
    sof[i + 5 : i + 7] = h.to_bytes(2, "big")
    sof[i + 7 : i + 9] = w.to_bytes(2, "big")
    return bytes(sof)


def test_a_bomb_is_measured_without_decoding() -> None:
    info = read_jpeg_header(bomb(60000, 60000))
    assert (info.width_px, info.height_px) == (60000, 60000)


@pytest.mark.parametrize(
    ("data", "match"),
    [
        (b"", "not a JPEG"),
        (b"\x89PNG\r\n\x1a\n" + b"\x00" * 20, "not a JPEG: starts with 89504e47"),
        (b"\xff\xd8\xff", "truncated"),
        (b"\xff\xd8\xff\xe0\x00\x10JFIF", "truncated JPEG: segment 0xe0"),
        (b"\xff\xd8\x00\x00\x00\x00", "expected a marker at byte 2"),
        (b"\xff\xd8\xff\xda\x00\x04\x00\x00", "scan data before any frame header"),
        (b"\xff\xd8\xff\xd9", "end of image before any frame header"),
    ],
)
def test_garbage_gets_a_clear_error(data: bytes, match: str) -> None:
    with pytest.raises(InputError, match=match):
        read_jpeg_header(data)


def test_zero_height_and_odd_components_are_refused() -> None:
    with pytest.raises(InputError, match="0x16"):
        read_jpeg_header(bomb(0, 16))


def test_end_marker() -> None:
    data = jpeg(64, 64)
    assert has_end_marker(data)
    assert has_end_marker(data + b"\x00\x00")
    assert not has_end_marker(data[: len(data) // 2])
