"""``a3d hil autopilot`` (the mock PX4) and ``a3d hil fault`` (inject a fault into one).

Their options are the fields of :class:`~hil.autopilot.settings.AutopilotSettings` and
:class:`~hil.autopilot.settings.FaultSettings`.
"""

from __future__ import annotations

import argparse
from typing import Any

from a3d.options.settings import add_config_options, add_options, build
from hil.autopilot.settings import AutopilotSettings, FaultSettings


def register_hil(sub: argparse._SubParsersAction[Any]) -> None:
    p = sub.add_parser(
        "autopilot",
        help="mock PX4 autopilot over real MAVLink 2 (MAVSDK, QGroundControl, MAVProxy)",
        description=(
            "A mock PX4 autopilot speaking MAVLink 2 on UDP (as PX4 SITL: the offboard API "
            "link sends to 14540, the ground-station link to 14550), with a multirotor model, "
            "PX4's modes, offboard rules and failsafes, a parameter table loaded from a "
            ".params file, and fault injection. Publishes the true vehicle pose on "
            "/sim/vehicle_pose for the simulated camera. Runs until Ctrl-C."
        ),
    )
    add_options(p, AutopilotSettings)
    add_config_options(p, example="wind_north_m_s = 2.0")
    p.set_defaults(func=_run_autopilot)

    f = sub.add_parser(
        "fault",
        help="inject a fault into a running mock autopilot",
        description="Send one fault to a running `a3d hil autopilot` through its control socket.",
    )
    add_options(f, FaultSettings)
    f.set_defaults(func=_run_fault)


def _run_autopilot(ns: argparse.Namespace) -> int:
    import asyncio

    from hil.autopilot.server import serve

    cfg = build(AutopilotSettings, ns).config()
    server = asyncio.run(serve(cfg))
    print(f"a3d hil autopilot stopped: {server.summary()}")
    return 0


def _run_fault(ns: argparse.Namespace) -> int:
    from hil.autopilot.control import inject

    return inject(build(FaultSettings, ns))
