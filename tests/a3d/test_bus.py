"""Typed topics over real ZeroMQ sockets on loopback."""

from __future__ import annotations

import time

import pytest
import zmq

from a3d import msgs
from a3d.bus import Publisher, Subscriber, decode, encode, wait_any
from a3d.errors import InputError
from a3d.topics import topic


def test_encode_rejects_the_wrong_type() -> None:
    with pytest.raises(TypeError, match=r"carries a3d\.msgs\.NavDecision"):
        encode(topic("/nav/decision"), msgs.Frame())


def test_decode_names_a_corrupt_payload() -> None:
    t = topic("/nav/decision")
    with pytest.raises(InputError, match=r"corrupt a3d\.msgs\.NavDecision"):
        decode(t, b"/nav/decision\x00\xff\xff\xff")


def test_depth_one_topic_keeps_only_the_newest() -> None:
    ctx = zmq.Context()
    t = topic("/vehicle/state")
    pub = Publisher(ctx, "tcp://127.0.0.1:*")
    sub: Subscriber[msgs.VehicleState] = Subscriber(ctx, pub.endpoint, t)
    try:
        # PUB/SUB drops messages until the subscription has propagated: publish until one
        # arrives, bounded by a deadline.
        deadline = time.monotonic() + 5.0
        got = None
        while got is None and time.monotonic() < deadline:
            pub.publish(t, msgs.VehicleState(timestamp_ns=1))
            got = sub.recv(timeout_s=0.05)
        assert got is not None, "subscription never connected"
        for i in range(2, 50):
            pub.publish(t, msgs.VehicleState(timestamp_ns=i))
        # The 48 messages reach the subscriber's I/O thread over some milliseconds, so
        # a reader may see a few of them on the way; it must end on the newest and see
        # far fewer than 48. Wait for the newest with a deadline: a quiet gap is no proof
        # that nothing is left on a loaded machine.
        received: list[int] = []
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and (not received or received[-1] != 49):
            m = sub.recv(timeout_s=0.1)
            if m is not None:
                received.append(m.timestamp_ns)
        assert received and received[-1] == 49, f"newest never arrived: {received}"
        assert len(received) <= 10, f"a depth-1 topic queued old messages: {received}"
        assert sub.recv(timeout_s=0.05) is None
    finally:
        sub.close()
        pub.close()
        ctx.term()


def test_wait_any_wakes_on_the_subscriber_that_has_data() -> None:
    ctx = zmq.Context()
    t = topic("/vehicle/state")
    pubs = [Publisher(ctx, "tcp://127.0.0.1:*") for _ in range(2)]
    subs: list[Subscriber[msgs.VehicleState]] = [Subscriber(ctx, p.endpoint, t) for p in pubs]
    try:
        assert not wait_any(subs, 0.05)  # nothing sent: the timeout
        deadline = time.monotonic() + 5.0
        woke = False
        while not woke and time.monotonic() < deadline:
            pubs[1].publish(t, msgs.VehicleState(timestamp_ns=7))
            woke = wait_any(subs, 0.05)
        assert woke, "subscription never connected"
        assert subs[0].recv(timeout_s=0) is None
        got = subs[1].recv(timeout_s=0)
        assert got is not None and got.timestamp_ns == 7
    finally:
        for s in subs:
            s.close()
        for p in pubs:
            p.close()
        ctx.term()
