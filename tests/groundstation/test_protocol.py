"""Request checks before any decoding: each bad input gets its own error and sentence."""

from __future__ import annotations

import math
import re

import cv2
import numpy as np
import pytest

from a3d.msgs import EdgeAllocation, OffloadReply, OffloadRequest
from a3d.wire import PROTOCOL_VERSION
from groundstation.protocol import (
    Admitted,
    Limits,
    Rejected,
    error_name,
    error_reply,
    parse_request,
)

E = OffloadReply.Error


def frame_jpeg(r: int = 224, quality: int = 80) -> bytes:
    img = np.random.default_rng(r).integers(0, 255, (r, r), np.uint8)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return bytes(buf)


def header(**kw: object) -> bytes:
    base: dict[str, object] = dict(
        protocol_version=PROTOCOL_VERSION,
        drone_id="d1",
        sequence=7,
        capture_time_ns=123,
        resolution_px=224,
        jpeg_quality=80,
        deadline_after_ns=10**9,
        bandwidth_mbit_s=5.0,
    )
    base.update(kw)
    return OffloadRequest(**base).SerializeToString()  # type: ignore[arg-type]


def check(frames: list[bytes], limits: Limits | None = None) -> Admitted | Rejected:
    return parse_request(frames, limits or Limits())


def test_a_good_request_is_admitted() -> None:
    got = check([header(), frame_jpeg()])
    assert isinstance(got, Admitted)
    assert (got.width_px, got.height_px, got.header.sequence) == (224, 224, 7)


@pytest.mark.parametrize(
    ("frames", "error", "match"),
    [
        ([header()], E.ERROR_BAD_REQUEST, "2 frames"),
        ([header(), frame_jpeg(), b""], E.ERROR_BAD_REQUEST, "got 3"),
        ([b"\xff\xff\xff\xff", frame_jpeg()], E.ERROR_BAD_REQUEST, "not an OffloadRequest"),
        ([b"x" * 2000, frame_jpeg()], E.ERROR_BAD_REQUEST, "header of 2000 bytes"),
        ([header(protocol_version=99), frame_jpeg()], E.ERROR_VERSION, r"speaks \[1\]"),
        ([header(protocol_version=0), frame_jpeg()], E.ERROR_VERSION, "0 not supported"),
        ([header(drone_id=""), frame_jpeg()], E.ERROR_BAD_REQUEST, "drone_id"),
        ([header(drone_id="../../etc"), frame_jpeg()], E.ERROR_BAD_REQUEST, "drone_id"),
        ([header(deadline_after_ns=0), frame_jpeg()], E.ERROR_BAD_REQUEST, "deadline_after"),
        ([header(), b"GIF89a" + b"\0" * 100], E.ERROR_BAD_IMAGE, "not a JPEG"),
        ([header(), frame_jpeg()[:300]], E.ERROR_BAD_IMAGE, "truncated"),
        ([header(resolution_px=448), frame_jpeg(448)], E.ERROR_NONE, ""),
        ([header(resolution_px=300), frame_jpeg()], E.ERROR_BAD_REQUEST, "not served"),
        ([header(resolution_px=112), frame_jpeg()], E.ERROR_BAD_IMAGE, "header says"),
    ],
)
def test_each_bad_input_has_its_error(frames: list[bytes], error: int, match: str) -> None:
    got = check(frames)
    if error == E.ERROR_NONE:
        assert isinstance(got, Admitted)
        return
    assert isinstance(got, Rejected)
    assert got.error == error, got.detail
    assert re.search(match, got.detail), got.detail


def test_size_limits() -> None:
    big = frame_jpeg(448, 100)
    got = check([header(resolution_px=448), big], Limits(max_jpeg_bytes=len(big) - 1))
    assert isinstance(got, Rejected) and got.error == E.ERROR_TOO_LARGE
    assert f"{len(big)} bytes" in got.detail
    # Over 448 px: refused from the frame header, before any decoding.
    img = np.zeros((600, 600), np.uint8)
    ok, buf = cv2.imencode(".jpg", img)
    assert ok
    got = check([header(resolution_px=448), bytes(buf)])
    assert isinstance(got, Rejected) and got.error == E.ERROR_TOO_LARGE
    assert "600x600" in got.detail and "before decoding" in got.detail


def test_error_reply_echoes_identity() -> None:
    h = OffloadRequest(drone_id="d9", sequence=5, capture_time_ns=77)
    alloc = EdgeAllocation(drone_id="d9", allocated_cores=1.5, epoch=3)
    r = error_reply(E.ERROR_DEADLINE, "late", h, 1000, alloc)
    assert (r.drone_id, r.sequence, r.capture_time_ns) == ("d9", 5, 77)
    assert r.allocated_cores == 1.5 and r.allocation.epoch == 3
    assert math.isnan(r.steering_rad) and r.protocol_version == PROTOCOL_VERSION
    assert error_name(E.ERROR_WORKER_RESTARTED) == "worker_restarted"
