"""Typed topics over ZeroMQ PUB/SUB, between processes on one machine or a network.

A message on the wire is one ZeroMQ frame: the topic name, a NUL byte, and the protobuf
bytes. One frame (not multipart) so that depth-1 topics can use ``ZMQ_CONFLATE``, which
keeps only the newest message, as a uORB topic does; deeper topics get a receive high-water
mark of their depth. A subscriber listens to exactly one topic.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from typing import Any, Generic, TypeVar

import zmq
import zmq.asyncio
from google.protobuf.message import DecodeError, Message

from a3d.errors import InputError
from a3d.topics import Topic

M = TypeVar("M", bound=Message)

_SEP = b"\x00"


def encode(topic: Topic, msg: Message) -> bytes:
    if not isinstance(msg, topic.msg_type):
        raise TypeError(f"{topic.name} carries {topic.schema_name}, not {type(msg).__name__}")
    return topic.name.encode() + _SEP + msg.SerializeToString()


def decode(topic: Topic, frame: bytes) -> Message:
    prefix = topic.name.encode() + _SEP
    if not frame.startswith(prefix):
        raise InputError(f"frame is not on topic {topic.name}")
    msg = topic.msg_type()
    try:
        msg.ParseFromString(frame[len(prefix) :])
    except DecodeError as exc:
        raise InputError(f"corrupt {topic.schema_name} on {topic.name}: {exc}") from None
    return msg


class Publisher:
    """Publishes any registered topic on one PUB socket. Never blocks the caller."""

    def __init__(self, ctx: zmq.Context, endpoint: str, *, bind: bool = True) -> None:
        self._sock = ctx.socket(zmq.PUB)
        self._sock.setsockopt(zmq.LINGER, 0)
        self._sock.setsockopt(zmq.SNDHWM, 64)
        if bind:
            self._sock.bind(endpoint)
        else:
            self._sock.connect(endpoint)
        self.endpoint = self._sock.getsockopt_string(zmq.LAST_ENDPOINT) if bind else endpoint

    def publish(self, topic: Topic, msg: Message) -> None:
        # A slow subscriber loses messages; the publisher never waits for it.
        with contextlib.suppress(zmq.Again):
            self._sock.send(encode(topic, msg), zmq.NOBLOCK)

    def close(self) -> None:
        self._sock.close(0)


def _sub_socket(ctx: zmq.Context, endpoint: str, topic: Topic, bind: bool) -> zmq.Socket:
    sock = ctx.socket(zmq.SUB)
    sock.setsockopt(zmq.LINGER, 0)
    if topic.depth <= 1:
        sock.setsockopt(zmq.CONFLATE, 1)
    else:
        sock.setsockopt(zmq.RCVHWM, topic.depth)
    sock.setsockopt(zmq.SUBSCRIBE, topic.name.encode() + _SEP)
    if bind:
        sock.bind(endpoint)
    else:
        sock.connect(endpoint)
    return sock


class Subscriber(Generic[M]):
    """Receives one topic (blocking, with a timeout)."""

    def __init__(
        self, ctx: zmq.Context, endpoint: str, topic: Topic, *, bind: bool = False
    ) -> None:
        self.topic = topic
        self._sock = _sub_socket(ctx, endpoint, topic, bind)

    def recv(self, timeout_s: float | None = None) -> M | None:
        """The next message, or None after ``timeout_s`` (None waits forever)."""
        timeout_ms = -1 if timeout_s is None else max(0, round(timeout_s * 1000))
        if not self._sock.poll(timeout_ms, zmq.POLLIN):
            return None
        return decode(self.topic, self._sock.recv())  # type: ignore[return-value]

    def close(self) -> None:
        self._sock.close(0)


def wait_any(subscribers: Sequence[Subscriber[Any]], timeout_s: float) -> bool:
    """Block until one of ``subscribers`` has a message or ``timeout_s`` passes; True if
    one has (a loop that also checks other things wakes on data, not on a fixed tick)."""
    poller = zmq.Poller()
    for sub in subscribers:
        poller.register(sub._sock, zmq.POLLIN)
    return bool(poller.poll(max(0, round(timeout_s * 1000))))


class AsyncSubscriber(Generic[M]):
    """Receives one topic inside an asyncio loop."""

    def __init__(
        self, ctx: zmq.asyncio.Context, endpoint: str, topic: Topic, *, bind: bool = False
    ) -> None:
        self.topic = topic
        self._sock = _sub_socket(ctx, endpoint, topic, bind)

    async def recv(self) -> M:
        frame: bytes = await self._sock.recv()  # type: ignore[misc]
        return decode(self.topic, frame)  # type: ignore[return-value]

    def close(self) -> None:
        self._sock.close(0)
