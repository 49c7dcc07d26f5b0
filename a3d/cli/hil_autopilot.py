"""``a3d hil autopilot`` (the mock PX4) and ``a3d hil fault`` (inject a fault into one)."""

from __future__ import annotations

import argparse
import math
from typing import Any

from a3d.options.types import (
    BIND_ENDPOINT,
    CONNECT_ENDPOINT,
    FINITE,
    FRACTION,
    NON_NEGATIVE_S,
    PORT,
    PORT_OR_ZERO,
    POSITIVE_S,
    SEED,
    Number,
    count,
    input_file,
    key_value,
    output_file,
    parsed_by,
    seconds,
)

FOREVER_S = Number(lo=0.0, lo_open=True, unit="s", allow_inf=True)
LINK_NAMES = ("", "offboard", "gcs", "tcp", "pty")
FAULT_KINDS = ("takeover", "link_loss", "gps_loss", "rc_loss", "low_battery", "reboot", "clear")


def _endpoint_or_none(text: str) -> str:
    """A bind endpoint, or '' for none."""
    return text if text == "" else BIND_ENDPOINT(text)


def _bounded(lo: float, hi: float, unit: str = "") -> Number:
    return Number(lo=lo, hi=hi, unit=unit)


def _fault_spec(text: str) -> str:
    from hil.autopilot.faults import parse_fault_spec

    return parsed_by(parse_fault_spec, "fault")(text)


def _param_override(text: str) -> str:
    key_value(text)
    return text


DEFAULT_HOME = (47.397742, 8.545594, 488.0)  # PX4 SITL's default home (Zurich)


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
    links = p.add_argument_group("MAVLink links")
    links.add_argument(
        "--instance",
        type=count(0, 200),
        default=0,
        help="instance N of several (multi-drone): system id 1+N and every default port +N",
    )
    links.add_argument(
        "--offboard-port",
        type=PORT,
        help="UDP port the offboard API link sends to (default: 14540+N)",
    )
    links.add_argument(
        "--offboard-local-port",
        type=PORT_OR_ZERO,
        help="its local UDP port (default: 14580+N; 0 = any)",
    )
    links.add_argument(
        "--gcs-port",
        type=PORT_OR_ZERO,
        help="UDP port the ground-station link sends to (default: 14550; 0 = no GCS link)",
    )
    links.add_argument(
        "--gcs-local-port", type=PORT_OR_ZERO, help="its local UDP port (default: 18570+N; 0 = any)"
    )
    links.add_argument(
        "--tcp-port",
        type=PORT_OR_ZERO,
        default=0,
        help="also serve MAVLink on this TCP port (0 = no)",
    )
    links.add_argument(
        "--pty",
        type=output_file("pty link"),
        help="also serve MAVLink on a pseudo-terminal linked at this path",
    )
    params = p.add_argument_group("parameters")
    params.add_argument(
        "--params",
        type=input_file("parameter file", text=True),
        action="append",
        help="a QGroundControl .params file applied over the factory table; repeatable ("
        "default: firmware_params/px4_vision_a3d.params)",
    )
    params.add_argument(
        "--factory-params",
        action="store_true",
        help="start from the factory table only (as a fresh PX4 Vision)",
    )
    params.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        type=_param_override,
        help="override one parameter (repeatable)",
    )
    world = p.add_argument_group("world and vehicle")
    world.add_argument(
        "--home-lat",
        type=_bounded(-90, 90, "deg"),
        default=DEFAULT_HOME[0],
        help="latitude of the local frame's origin [deg]",
    )
    world.add_argument(
        "--home-lon",
        type=_bounded(-180, 180, "deg"),
        default=DEFAULT_HOME[1],
        help="longitude of the origin [deg]",
    )
    world.add_argument(
        "--home-alt",
        type=_bounded(-500, 9000, "m"),
        default=DEFAULT_HOME[2],
        help="altitude of the origin (the ground) AMSL [m]",
    )
    world.add_argument(
        "--start-north-m",
        type=_bounded(-1e5, 1e5, "m"),
        default=0.0,
        help="start position north of the origin [m]",
    )
    world.add_argument(
        "--start-east-m",
        type=_bounded(-1e5, 1e5, "m"),
        default=0.0,
        help="start position east of the origin [m]",
    )
    world.add_argument(
        "--start-yaw-deg",
        type=FINITE,
        default=0.0,
        help="start heading, 0 = north, clockwise [deg]",
    )
    world.add_argument(
        "--seed", type=SEED, default=0, help="seed of the wind gusts and sensor noise"
    )
    world.add_argument(
        "--wind-north-m-s",
        type=_bounded(-30, 30, "m/s"),
        default=0.0,
        help="mean wind toward north [m/s]",
    )
    world.add_argument(
        "--wind-east-m-s",
        type=_bounded(-30, 30, "m/s"),
        default=0.0,
        help="mean wind toward east [m/s]",
    )
    world.add_argument(
        "--gust-std-m-s",
        type=_bounded(0, 20, "m/s"),
        default=0.0,
        help="gust strength (std of each component) [m/s]",
    )
    world.add_argument(
        "--noise-pos-std-m",
        type=_bounded(0, 100, "m"),
        default=0.0,
        help="noise on the reported position [m]",
    )
    world.add_argument(
        "--noise-vel-std-m-s",
        type=_bounded(0, 100, "m/s"),
        default=0.0,
        help="noise on the reported velocity [m/s]",
    )
    world.add_argument(
        "--noise-att-std-deg",
        type=_bounded(0, 90, "deg"),
        default=0.0,
        help="noise on the reported attitude [deg]",
    )
    world.add_argument(
        "--battery-endurance-s",
        type=seconds(10, hi=1e6),
        default=900.0,
        help="hover time on a full pack [s]",
    )
    world.add_argument("--battery-frac", type=FRACTION, default=1.0, help="charge at start, 0..1")
    world.add_argument(
        "--sim-rate-hz",
        type=_bounded(20, 5000, "Hz"),
        default=250.0,
        help="integration rate of the airframe model [Hz]",
    )
    faults = p.add_argument_group("faults and outputs")
    faults.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="KIND@WHEN[:ARG]",
        type=_fault_spec,
        help="schedule a fault: takeover|link_loss|gps_loss|rc_loss|low_battery|reboot|clear "
        "at seconds (12) or seconds after take-off (air+10), e.g. link_loss@air+5:3",
    )
    faults.add_argument(
        "--control-endpoint",
        type=_endpoint_or_none,
        help="ZeroMQ endpoint for run-time faults (default: tcp://127.0.0.1:5671+20N; '' = none)",
    )
    faults.add_argument(
        "--pose-endpoint",
        type=BIND_ENDPOINT,
        help="where /sim/vehicle_pose is published (default: tcp://127.0.0.1:5670+20N)",
    )
    faults.add_argument(
        "--pose-rate-hz",
        type=_bounded(1, 1000, "Hz"),
        default=50.0,
        help="rate of /sim/vehicle_pose [Hz]",
    )
    faults.add_argument(
        "--tick-hz",
        type=_bounded(10, 1000, "Hz"),
        default=100.0,
        help="rate of the autopilot loop [Hz]",
    )
    faults.add_argument(
        "--setpoint-trace",
        type=output_file("setpoint trace"),
        help="write every received setpoint here (length-delimited VelocitySetpoint)",
    )
    faults.add_argument(
        "--duration-s",
        type=FOREVER_S,
        default=math.inf,
        help="stop after this long",
    )
    p.set_defaults(func=_run_autopilot)

    f = sub.add_parser(
        "fault",
        help="inject a fault into a running mock autopilot",
        description="Send one fault to a running `a3d hil autopilot` through its control socket.",
    )
    f.add_argument(
        "kind",
        choices=FAULT_KINDS,
        help="the fault to inject",
    )
    f.add_argument(
        "--duration-s",
        type=NON_NEGATIVE_S,
        default=0.0,
        help="for the losses and the reboot (0 = default / until cleared)",
    )
    f.add_argument(
        "--battery-frac",
        type=FRACTION,
        default=0.06,
        help="low_battery: the remaining charge, 0..1",
    )
    f.add_argument(
        "--link",
        default="",
        choices=LINK_NAMES,
        help="link_loss: the link's name (offboard, gcs, tcp, pty); '' = all",
    )
    f.add_argument(
        "--control",
        default="tcp://127.0.0.1:5671",
        type=CONNECT_ENDPOINT,
        help="the mock's --control-endpoint",
    )
    f.add_argument("--timeout-s", type=POSITIVE_S, default=3.0, help="give up after this long")
    f.set_defaults(func=_run_fault)


def _run_autopilot(ns: argparse.Namespace) -> int:
    import asyncio

    from hil.autopilot.server import serve
    from hil.autopilot.settings import config_from_args

    cfg = config_from_args(ns)
    server = asyncio.run(serve(cfg))
    print(f"a3d hil autopilot stopped: {server.summary()}")
    return 0


def _run_fault(ns: argparse.Namespace) -> int:
    from a3d.msgs.vehicle_pb2 import AutopilotFault
    from hil.autopilot.control import send_fault
    from hil.autopilot.faults import KINDS

    fault = AutopilotFault(
        kind=KINDS[ns.kind],
        duration_s=ns.duration_s,
        battery_remaining_frac=ns.battery_frac,
        link=ns.link,
    )
    reply = send_fault(ns.control, fault, timeout_s=ns.timeout_s)
    state = "applied" if reply.accepted else "refused"
    print(f"{ns.kind}: {state} at {reply.sim_time_s:.2f} s: {reply.message}")
    return 0 if reply.accepted else 1
