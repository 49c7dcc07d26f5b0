"""The offload protocol's edge side, sans IO: parse and check a request, build replies.

Wire format (ZeroMQ, drone DEALER -> edge ROUTER): a request is two frames
``[OffloadRequest, JPEG bytes]``; a reply is one frame ``[OffloadReply]``. Every header
carries ``protocol_version``; this server speaks the versions in ``SUPPORTED_VERSIONS``
and answers any other with ``ERROR_VERSION`` naming them.

The checks run in the order that makes each reply most useful: frame count, header
parse, version, drone id, byte limit, JPEG structure (before any decoding: dimensions
from the frame header, the end marker), resolution. Each failure is an ``OffloadReply``
with an error code and a sentence a drone operator can act on.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

from google.protobuf.message import DecodeError

from a3d.errors import InputError
from a3d.msgs import EdgeAllocation, OffloadReply, OffloadRequest
from a3d.wire import PROTOCOL_VERSION
from groundstation.defaults import DEFAULT_MAX_JPEG_BYTES
from groundstation.jpeg_header import has_end_marker, read_jpeg_header

SUPPORTED_VERSIONS: frozenset[int] = frozenset({PROTOCOL_VERSION})
RESOLUTIONS_PX: tuple[int, ...] = (448, 224, 112)
DRONE_ID_RE = re.compile(r"[A-Za-z0-9_.-]{1,64}")
MAX_HEADER_BYTES = 1024

Error = OffloadReply.Error
ERROR_NAMES: dict[int, str] = {
    v.number: v.name.removeprefix("ERROR_").lower() for v in Error.DESCRIPTOR.values
}


@dataclass(frozen=True)
class Limits:
    max_jpeg_bytes: int = DEFAULT_MAX_JPEG_BYTES
    max_side_px: int = 448
    resolutions_px: tuple[int, ...] = RESOLUTIONS_PX


@dataclass(frozen=True)
class Admitted:
    """A request that passed every check that needs no decoding."""

    header: OffloadRequest
    jpeg: bytes
    width_px: int
    height_px: int


@dataclass(frozen=True)
class Rejected:
    error: int  # OffloadReply.Error
    detail: str
    header: OffloadRequest | None  # None when the header could not be parsed


def _reject(error: int, detail: str, header: OffloadRequest | None = None) -> Rejected:
    return Rejected(error, detail, header)


def parse_request(frames: Sequence[bytes], limits: Limits) -> Admitted | Rejected:
    """Check one request (the frames after the ROUTER's routing id)."""
    if len(frames) != 2:
        return _reject(
            Error.ERROR_BAD_REQUEST,
            f"a request is 2 frames [OffloadRequest, JPEG], got {len(frames)}",
        )
    head, jpeg = frames
    if len(head) > MAX_HEADER_BYTES:
        return _reject(Error.ERROR_BAD_REQUEST, f"header of {len(head)} bytes > {MAX_HEADER_BYTES}")
    header = OffloadRequest()
    try:
        header.ParseFromString(head)
    except DecodeError:
        return _reject(Error.ERROR_BAD_REQUEST, "first frame is not an OffloadRequest")
    if header.protocol_version not in SUPPORTED_VERSIONS:
        return _reject(
            Error.ERROR_VERSION,
            f"protocol_version {header.protocol_version} not supported; "
            f"this edge speaks {sorted(SUPPORTED_VERSIONS)}",
            header,
        )
    if not DRONE_ID_RE.fullmatch(header.drone_id):
        return _reject(
            Error.ERROR_BAD_REQUEST,
            f"drone_id {header.drone_id[:80]!r} is not 1-64 of [A-Za-z0-9_.-]",
            header,
        )
    if header.deadline_after_ns <= 0:
        return _reject(
            Error.ERROR_BAD_REQUEST,
            f"deadline_after_ns must be > 0 (relative), got {header.deadline_after_ns}",
            header,
        )
    if len(jpeg) > limits.max_jpeg_bytes:
        return _reject(
            Error.ERROR_TOO_LARGE,
            f"JPEG of {len(jpeg)} bytes > the limit of {limits.max_jpeg_bytes}",
            header,
        )
    try:
        info = read_jpeg_header(jpeg)
    except InputError as exc:
        return _reject(Error.ERROR_BAD_IMAGE, str(exc), header)
    if max(info.width_px, info.height_px) > limits.max_side_px:
        return _reject(
            Error.ERROR_TOO_LARGE,
            f"JPEG is {info.width_px}x{info.height_px} px > {limits.max_side_px} px a side "
            "(refused before decoding)",
            header,
        )
    if not has_end_marker(jpeg):
        return _reject(Error.ERROR_BAD_IMAGE, "truncated JPEG: no end-of-image marker", header)
    if header.resolution_px not in limits.resolutions_px:
        return _reject(
            Error.ERROR_BAD_REQUEST,
            f"resolution_px {header.resolution_px} not served; use one of "
            f"{list(limits.resolutions_px)}",
            header,
        )
    if info.width_px != header.resolution_px or info.height_px != header.resolution_px:
        return _reject(
            Error.ERROR_BAD_IMAGE,
            f"JPEG is {info.width_px}x{info.height_px} px but the header says "
            f"resolution_px {header.resolution_px}",
            header,
        )
    return Admitted(header, bytes(jpeg), info.width_px, info.height_px)


def reply_for(
    header: OffloadRequest | None,
    now_ns: int,
    allocation: EdgeAllocation | None = None,
) -> OffloadReply:
    """A reply skeleton echoing the request's identity (results NaN until filled in)."""
    reply = OffloadReply(
        protocol_version=PROTOCOL_VERSION,
        steering_rad=math.nan,
        collision_prob=math.nan,
        timestamp_ns=now_ns,
        allocated_cores=math.nan,
    )
    if header is not None:
        reply.drone_id = header.drone_id
        reply.sequence = header.sequence
        reply.capture_time_ns = header.capture_time_ns
    if allocation is not None:
        reply.allocation.CopyFrom(allocation)
        reply.allocated_cores = allocation.allocated_cores
    return reply


def error_reply(
    error: int,
    detail: str,
    header: OffloadRequest | None,
    now_ns: int,
    allocation: EdgeAllocation | None = None,
) -> OffloadReply:
    reply = reply_for(header, now_ns, allocation)
    reply.error = error  # type: ignore[assignment]
    reply.error_detail = detail
    return reply


def error_name(error: int) -> str:
    return ERROR_NAMES.get(error, f"error_{error}")
