"""The drone-edge wire contract, shared by both roles: the protocol version and the
framing of the edge's PUB topics.

Requests and replies are protobuf (``a3d/msgs/offload.proto``); every header carries
:data:`PROTOCOL_VERSION`. The edge's PUB socket sends one frame per message (so a
subscriber may keep only the newest with ``ZMQ_CONFLATE``, and a drone subscribes to its
own allocation only)::

    b"/edge/allocation\\x00" + drone_id + b"\\x00" + EdgeAllocation bytes
    b"/edge/stats\\x00" + EdgeStats bytes
"""

from __future__ import annotations

from a3d.msgs import EdgeAllocation

PROTOCOL_VERSION = 1
ALLOCATION_TOPIC = b"/edge/allocation"
STATS_TOPIC = b"/edge/stats"
SEPARATOR = b"\x00"


def allocation_prefix(drone_id: str) -> bytes:
    """What a drone subscribes to: its own allocations only."""
    return ALLOCATION_TOPIC + SEPARATOR + drone_id.encode() + SEPARATOR


def allocation_frame(alloc: EdgeAllocation) -> bytes:
    return allocation_prefix(alloc.drone_id) + alloc.SerializeToString()


def stats_frame(payload: bytes) -> bytes:
    return STATS_TOPIC + SEPARATOR + payload
