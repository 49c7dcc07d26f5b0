"""Measure the mavsdk 4.1 traps the flight controller is built around, against the mock.

    .venv/bin/python bench/bench_autopilot_mavsdk_traps.py [--json out.json]

1. Executor stall: a 30 Hz setpoint loop, first with ``await OffboardAsync.set_velocity_body``
   (the wrapper runs it in the loop's default executor: min(32, cores + 4) workers) while
   eight parameter reads of a missing parameter (MAVSDK retries, then times out) occupy
   that executor; then with :meth:`MavsdkVehicle.send_velocity_body` (the synchronous
   plugin, called directly) under the same load. Reported: per-call latency and the
   largest gap between two setpoints.
2. Cached getters before data: ``TelemetryAsync.health()/in_air()/position()`` right after
   discovery answer defaults, not the vehicle's state.
3. ``Action.arm_force()`` in flight: what the mock receives is ``COMPONENT_ARM_DISARM(0,
   21196)``, the kill: the vehicle falls (seen on ``/sim/vehicle_pose``).
4. A heartbeat that stops reporting OFFBOARD: how long MAVSDK keeps re-sending the last
   setpoint after the mode left OFFBOARD with nobody calling ``set_velocity_body``.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import zmq

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from a3d import msgs  # noqa: E402
from a3d.bus import Subscriber  # noqa: E402
from a3d.msgs.vehicle_pb2 import AutopilotFault  # noqa: E402
from a3d.topics import topic  # noqa: E402
from hil.autopilot.control import send_fault  # noqa: E402
from hil.autopilot.process import MockAutopilotProcess  # noqa: E402
from hil.autopilot.server import read_setpoint_trace  # noqa: E402
from onboard.io.flight import CommandLawConfig, FlightConfig, FlightController  # noqa: E402

FAST = ("--param", "MPC_TKO_SPEED=3", "--param", "COM_DISARM_PRFLT=-1")


def stats(xs: list[float]) -> dict[str, float]:
    a = np.asarray(xs)
    return {
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
    }


async def executor_stall(mock: MockAutopilotProcess) -> dict[str, Any]:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.offboard import OffboardAsync, VelocityBodyYawspeed
    from mavsdk.plugins.offboard import Offboard

    from onboard.io.flight.mavsdk_vehicle import MavsdkVehicle

    out: dict[str, Any] = {}
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
    await m.add_any_connection(mock.url)
    system = await m.first_autopilot(timeout_s=10.0)
    assert system is not None
    off, action = OffboardAsync(system), ActionAsync(system)
    direct = MavsdkVehicle()
    direct._plugins = {"offboard": Offboard(system._system)}  # the same system, direct path
    loop = asyncio.get_running_loop()
    commands = ("hold", "return_to_launch", "land", "disarm", "arm", "takeoff", "terminate")

    async def pending(name: str) -> None:
        # The link is down: the command is retried, then times out, holding a worker.
        with contextlib.suppress(Exception):
            await getattr(action, name)()

    for name in (
        "OffboardAsync, 7 commands pending",
        "MavsdkVehicle.send_velocity_body, 7 commands pending",
        "MavsdkVehicle.send_velocity_body, nothing pending",
    ):
        blockers = []
        if "pending" in name and "nothing" not in name:
            reply = await asyncio.to_thread(
                send_fault,
                mock.control_endpoint,
                AutopilotFault(kind=AutopilotFault.LINK_LOSS, duration_s=4.0),
            )
            assert reply.accepted
            blockers = [asyncio.create_task(pending(c)) for c in commands]
        await asyncio.sleep(0.05)
        calls: list[float] = []
        sends = [time.perf_counter()]  # from the phase start: a stall there counts too
        t, end = loop.time(), loop.time() + 3.0
        while t < end:
            t0 = time.perf_counter()
            if name.startswith("Offboard"):
                await off.set_velocity_body(VelocityBodyYawspeed(0.0, 0.0, 0.0, 0.0))
            else:
                direct.send_velocity_body(0.0, 0.0, 0.0, 0.0)
            calls.append((time.perf_counter() - t0) * 1e3)
            sends.append(time.perf_counter())
            t += 1 / 30
            await asyncio.sleep(max(0.0, t - loop.time()))
        await asyncio.gather(*blockers)  # let them time out before the next phase
        gaps = list(np.diff(sends) * 1e3)
        out[name] = {
            "call_ms": stats(calls),
            "gap_ms": stats(gaps),
            "sent in 3 s": len(calls),
            "load_avg_1min": os.getloadavg()[0],
        }
    out["default executor workers (min(32, cores + 4))"] = min(32, (os.cpu_count() or 1) + 4)
    m.destroy()
    return out


async def cached_defaults(url: str) -> dict[str, Any]:
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

    m = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
    await m.add_any_connection(url)
    system = await m.first_autopilot(timeout_s=10.0)
    tel = TelemetryAsync(system)
    early = {
        "health.is_armable": (await tel.health()).is_armable,
        "health.is_global_position_ok": (await tel.health()).is_global_position_ok,
        "position.latitude_deg": (await tel.position()).latitude_deg,
    }
    async for h in tel.subscribe_health():
        if h.is_armable:
            break
    later = {
        "health.is_armable": (await tel.health()).is_armable,
        "health.is_global_position_ok": (await tel.health()).is_global_position_ok,
        "position.latitude_deg": (await tel.position()).latitude_deg,
    }
    m.destroy()
    return {"right after discovery": early, "after the first SYS_STATUS": later}


async def kill_and_resend(mock: MockAutopilotProcess) -> dict[str, Any]:
    out: dict[str, Any] = {}
    ctx = zmq.Context()
    sub: Subscriber[msgs.VehicleState] = Subscriber(
        ctx, mock.pose_endpoint, topic("/sim/vehicle_pose")
    )
    fc = FlightController(
        FlightConfig(law=CommandLawConfig(decision_timeout_s=1.0), stall_action_after_s=30)
    )
    try:
        await fc.connect(mock.url)
        await fc.bring_up(3.0)
        # 4: leave OFFBOARD with nobody calling set_velocity_body; MAVSDK keeps re-sending.
        await fc.start_offboard()
        await asyncio.sleep(1.0)
        reply = send_fault(
            mock.control_endpoint, AutopilotFault(kind=AutopilotFault.PILOT_TAKEOVER)
        )
        t_mode = time.monotonic_ns()
        assert reply.accepted
        await asyncio.sleep(5.0)
        trace = read_setpoint_trace(Path(mock.args[mock.args.index("--setpoint-trace") + 1]))
        last = max(r.timestamp_ns for r in trace)
        out["resends after leaving OFFBOARD (s)"] = (last - t_mode) / 1e9
        # 3: arm_force() from the air.
        from mavsdk.plugins.action import Action

        action = Action(fc.vehicle._system)
        t0 = time.monotonic()
        try:
            action.arm_force()
            result = "SUCCESS"
        except Exception as exc:
            result = str(exc)
        fall, armed = 0.0, True
        while time.monotonic() - t0 < 3.0:
            s = sub.recv(timeout_s=0.5)
            if s is not None:
                fall = max(fall, s.velocity_ned_m_s.z)
                armed = s.armed
                if not s.in_air:
                    break
        out["arm_force() in flight"] = {
            "result": result,
            "armed after": armed,
            "max fall speed m/s": fall,
        }
    finally:
        await fc.shutdown()
        sub.close()
        ctx.term()
    return out


async def main_async() -> dict[str, Any]:
    res: dict[str, Any] = {}
    with MockAutopilotProcess(*FAST) as mock:
        res["executor stall"] = await executor_stall(mock)
    with MockAutopilotProcess(*FAST) as mock:
        res["cached getters"] = await cached_defaults(mock.url)
    tmp = Path(tempfile.mkdtemp(prefix="bench-traps-"))
    with MockAutopilotProcess(*FAST, "--setpoint-trace", str(tmp / "trace.bin")) as mock:
        res.update(await kill_and_resend(mock))
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path)
    ns = ap.parse_args()
    res = asyncio.run(main_async())
    print(json.dumps(res, indent=2))
    if ns.json:
        ns.json.write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
