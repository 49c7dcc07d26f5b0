"""``a3d params check|apply|export``: the autopilot's firmware parameters against a
.params file, through MAVSDK (the mock and a real Pixhawk alike). The options are the
fields of :class:`ParamsSettings` and :class:`ParamsExportSettings`; MAVSDK is imported
when a command runs, not when the parser is built."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from a3d.options.settings import default_of, option
from a3d.options.types import POSITIVE_S, input_file, mavsdk_url, output_file
from onboard.config import OnboardConfig

PARAMS_FILE = input_file("parameter file", text=True)


PARAMS_FILE_OPTION = option("the .params file (default: the shipped one)", type=PARAMS_FILE)


@dataclass(frozen=True, kw_only=True)
class ParamsSettings:
    connect: str = field(
        default=default_of(OnboardConfig, "connect_url"),
        metadata=option(
            "MAVSDK connection URL, e.g. serial:///dev/ttyACM0:921600 for a Pixhawk on USB",
            type=mavsdk_url,
        ),
    )
    file: Path | None = field(default=None, metadata=PARAMS_FILE_OPTION)
    timeout_s: float = field(
        default=60.0, metadata=option("connection and download timeout", type=POSITIVE_S)
    )
    sys_id: int | None = field(
        default=None,
        metadata=option(
            "also this drone's MAVLink system id (MAV_SYS_ID, 1..250; reboot required)",
            type=int,
        ),
    )
    json: bool = field(
        default=False, metadata=option("print the result as one JSON object", negatable=False)
    )


@dataclass(frozen=True, kw_only=True)
class ParamsExportSettings:
    out: Path = field(
        metadata=option(
            "the .params file to write", positional=True, type=output_file("parameter file")
        )
    )
    file: Path | None = field(default=None, metadata=PARAMS_FILE_OPTION)
    vehicle_id: int = field(
        default=1, metadata=option("the vehicle's MAV_SYS_ID, 1..250", type=int)
    )
    overwrite: bool = field(
        default=False, metadata=option("replace an existing OUT", negatable=False)
    )


def export_params(s: ParamsExportSettings) -> None:
    """``a3d params export``: the file for QGroundControl (an existing one kept unless
    ``overwrite``, the input never written, the file written whole)."""
    from a3d.safe_output import check_new_output, write_atomic
    from firmware_params import format_params, load_params, shipped_path, with_vehicle_id

    path = s.file or shipped_path()
    # the vehicle id is checked first: its own message, not 'already exists'
    params = with_vehicle_id(load_params(path), s.vehicle_id)
    check_new_output(s.out, "parameter file", overwrite=s.overwrite, inputs=[path])
    text = format_params(params, f"{path.name} for vehicle {s.vehicle_id}")
    try:
        write_atomic(s.out, text, overwrite=s.overwrite)
    except OSError as exc:
        from a3d.errors import ConfigError

        raise ConfigError(f"cannot write {s.out}: {exc.strerror}") from None
    print(f"wrote {s.out}: {len(params)} parameters for vehicle {s.vehicle_id}")


def mismatch_json(m: Any) -> dict[str, Any]:
    return {
        "name": m.param.name,
        "file": m.param.value,
        "file_type": m.param.type.name,
        "vehicle": m.actual,
        "vehicle_type": m.actual_type.name if m.actual_type is not None else None,
        "text": m.describe(),
    }


async def sync_params(s: ParamsSettings, action: str) -> int:
    """``a3d params check`` (``action`` "check") or ``apply``: the exit code (1: some
    parameter differs)."""
    from firmware_params import load_params, needs_reboot, shipped_path, sys_id_param
    from onboard.io.flight import params
    from onboard.io.flight.mavsdk_vehicle import MavsdkVehicle

    path = s.file or shipped_path()
    expected = load_params(path)  # a broken or empty file is named before connecting
    if s.sys_id is not None:
        expected = [p for p in expected if p.name != "MAV_SYS_ID"] + [sys_id_param(s.sys_id)]
    vehicle = MavsdkVehicle()
    try:
        await vehicle.connect(s.connect, s.timeout_s)
        if action == "check":
            mismatches = await params.check(vehicle, expected, s.timeout_s)
            if s.json:
                print(
                    json.dumps(
                        {
                            "file": str(path),
                            "checked": len(expected),
                            "differ": [mismatch_json(m) for m in mismatches],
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
        written, left = await params.apply(vehicle, expected, s.timeout_s)
        left_names = {m.param.name for m in left}
        stuck = [m for m in written if m.param.name not in left_names]
        reboot = [m.param.name for m in stuck if needs_reboot(m.param.name)]
        if s.json:
            print(
                json.dumps(
                    {
                        "file": str(path),
                        "written": [mismatch_json(m) for m in stuck],
                        "still_differ": [mismatch_json(m) for m in left],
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

        raise A3DError(f"reading parameters over {s.connect}: {exc or 'timed out'}") from None
    finally:
        vehicle.close()
