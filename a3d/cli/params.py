"""The drone's commands: ``a3d params check|apply`` (the autopilot's firmware parameters).

Heavy imports (MAVSDK) happen inside the handlers, so ``a3d --help`` stays fast.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from a3d.options.types import POSITIVE_S, input_file, mavsdk_url, output_file

DEFAULT_CONNECT = "udpin://0.0.0.0:14540"
PARAMS_FILE = input_file("parameter file", text=True)


def register(sub: argparse._SubParsersAction[Any]) -> None:
    p = sub.add_parser(
        "params",
        help="check or write the autopilot's PX4 parameters against a .params file",
        description=(
            "Compare the autopilot's parameters with a QGroundControl .params file "
            "(default: the shipped firmware_params/px4_vision_a3d.params), or write them. "
            "Works through MAVSDK against the mock and a real Pixhawk alike. A file with no "
            "parameters, or with a value outside PX4's documented range, is refused."
        ),
    )
    psub = p.add_subparsers(dest="params_command", metavar="PARAMS_COMMAND", required=True)
    for name, help_text in (
        ("check", "list every parameter that differs from the file; exit 1 if any does"),
        ("apply", "write the parameters that differ, then check again"),
    ):
        c = psub.add_parser(
            name, help=help_text, description=help_text[0].upper() + help_text[1:] + "."
        )
        c.add_argument(
            "--connect",
            default=DEFAULT_CONNECT,
            type=mavsdk_url,
            help="MAVSDK connection URL, e.g. serial:///dev/ttyACM0:921600 for a Pixhawk on USB",
        )
        c.add_argument(
            "--file", type=PARAMS_FILE, help="the .params file (default: the shipped one)"
        )
        c.add_argument(
            "--timeout-s", type=POSITIVE_S, default=60.0, help="connection and download timeout"
        )
        c.add_argument(
            "--sys-id",
            type=int,
            help="also this drone's MAVLink system id (MAV_SYS_ID, 1..250; reboot required)",
        )
        c.add_argument("--json", action="store_true", help="print the result as one JSON object")
        c.set_defaults(func=_run, params_action=name)
    ex = psub.add_parser(
        "export",
        help="write the .params file for QGroundControl, for the vehicle with system id N",
        description="Write the parameters of --file (default: the shipped file) as a "
        ".params file whose vehicle-id column is --vehicle-id: QGroundControl loads a file "
        "only into the vehicle with that MAVLink system id.",
    )
    ex.add_argument("out", type=output_file("parameter file"), help="the .params file to write")
    ex.add_argument("--file", type=PARAMS_FILE, help="the .params file (default: the shipped one)")
    ex.add_argument("--vehicle-id", type=int, default=1, help="the vehicle's MAV_SYS_ID, 1..250")
    ex.add_argument("--overwrite", action="store_true", help="replace an existing OUT")
    ex.set_defaults(func=_export)


def _export(ns: argparse.Namespace) -> int:
    from a3d.safe_output import check_new_output, write_atomic
    from firmware_params import format_params, load_params, shipped_path, with_vehicle_id

    path = ns.file or shipped_path()
    params = with_vehicle_id(load_params(path), ns.vehicle_id)
    check_new_output(ns.out, "parameter file", overwrite=ns.overwrite, inputs=[path])
    text = format_params(params, f"{path.name} for vehicle {ns.vehicle_id}")
    try:
        write_atomic(ns.out, text, overwrite=ns.overwrite)
    except OSError as exc:
        from a3d.errors import ConfigError

        raise ConfigError(f"cannot write {ns.out}: {exc.strerror}") from None
    print(f"wrote {ns.out}: {len(params)} parameters for vehicle {ns.vehicle_id}")
    return 0


def _mismatch_json(m: Any) -> dict[str, Any]:
    return {
        "name": m.param.name,
        "file": m.param.value,
        "file_type": m.param.type.name,
        "vehicle": m.actual,
        "vehicle_type": m.actual_type.name if m.actual_type is not None else None,
        "text": m.describe(),
    }


def _run(ns: argparse.Namespace) -> int:
    import asyncio

    return asyncio.run(_params(ns))


async def _params(ns: argparse.Namespace) -> int:
    from firmware_params import load_params, needs_reboot, shipped_path, sys_id_param
    from onboard.io.flight import params
    from onboard.io.flight.mavsdk_vehicle import MavsdkVehicle

    path = ns.file or shipped_path()
    expected = load_params(path)  # a broken or empty file is named before connecting
    if ns.sys_id is not None:
        expected = [p for p in expected if p.name != "MAV_SYS_ID"] + [sys_id_param(ns.sys_id)]
    vehicle = MavsdkVehicle()
    try:
        await vehicle.connect(ns.connect, ns.timeout_s)
        if ns.params_action == "check":
            mismatches = await params.check(vehicle, expected, ns.timeout_s)
            if ns.json:
                print(
                    json.dumps(
                        {
                            "file": str(path),
                            "checked": len(expected),
                            "differ": [_mismatch_json(m) for m in mismatches],
                            "ok": not mismatches,
                        },
                        indent=2,
                    )
                )
                return 1 if mismatches else 0
            for m in mismatches:
                print(m.describe())
            if mismatches:
                print(f"{len(mismatches)} parameter(s) differ from {path}")
                return 1
            print(f"all {len(expected)} parameters match {path}")
            return 0
        written, left = await params.apply(vehicle, expected, ns.timeout_s)
        left_names = {m.param.name for m in left}
        stuck = [m for m in written if m.param.name not in left_names]
        reboot = [m.param.name for m in stuck if needs_reboot(m.param.name)]
        if ns.json:
            print(
                json.dumps(
                    {
                        "file": str(path),
                        "written": [_mismatch_json(m) for m in stuck],
                        "still_differ": [_mismatch_json(m) for m in left],
                        "reboot_required": reboot,
                        "ok": not left,
                    },
                    indent=2,
                )
            )
            return 1 if left else 0
        for m in stuck:
            print(f"wrote {m.param.name} (was: {m.describe()})")
        for m in left:
            print(f"still differs: {m.describe()}")
        print(f"{len(written) - len(left)} written, {len(left)} still differ from {path}")
        if reboot:
            print(f"reboot the autopilot for these to take effect: {', '.join(reboot)}")
        return 1 if left else 0
    except TimeoutError as exc:
        from a3d.errors import A3DError

        raise A3DError(f"reading parameters over {ns.connect}: {exc or 'timed out'}") from None
    finally:
        vehicle.close()
