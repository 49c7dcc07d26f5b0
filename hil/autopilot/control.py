"""The client side of the mock's control socket: send one fault, get the reply."""

from __future__ import annotations

import time

import zmq

from a3d.errors import A3DError, InputError
from a3d.msgs.vehicle_pb2 import AutopilotFault, AutopilotFaultReply
from a3d.options.settings import default_of
from hil.autopilot.settings import FaultSettings


def send_fault(
    endpoint: str,
    fault: AutopilotFault,
    *,
    timeout_s: float = default_of(FaultSettings, "timeout_s"),
) -> AutopilotFaultReply:
    """Inject ``fault`` into the mock listening at ``endpoint``; raises if it does not answer."""
    ctx = zmq.Context()
    sock = ctx.socket(zmq.REQ)
    sock.setsockopt(zmq.LINGER, 0)
    try:
        sock.connect(endpoint)
        fault.timestamp_ns = time.monotonic_ns()
        sock.send(fault.SerializeToString())
        if not sock.poll(round(timeout_s * 1000), zmq.POLLIN):
            raise A3DError(f"no mock autopilot answered on {endpoint} within {timeout_s:g} s")
        data = sock.recv()
        try:
            return AutopilotFaultReply.FromString(data)
        except Exception:
            raise InputError(
                f"{endpoint} answered with something that is not an AutopilotFaultReply"
            ) from None
    finally:
        sock.close(0)
        ctx.term()


def inject(s: FaultSettings) -> int:
    """``a3d hil fault``: send the fault, print the mock's answer; 1 if it refused."""
    from hil.autopilot.faults import KINDS

    fault = AutopilotFault(
        kind=KINDS[s.kind],
        duration_s=s.duration_s,
        battery_remaining_frac=s.battery_frac,
        link=s.link,
    )
    reply = send_fault(s.control, fault, timeout_s=s.timeout_s)
    state = "applied" if reply.accepted else "refused"
    print(f"{s.kind}: {state} at {reply.sim_time_s:.2f} s: {reply.message}")
    return 0 if reply.accepted else 1
