"""The drone's commands: ``a3d params check|apply|export`` (the autopilot's firmware
parameters). The options are the fields of the settings in
:mod:`onboard.io.flight.param_sync`, which does the work; MAVSDK is imported only when a
command runs, so ``a3d --help`` stays fast.
"""

from __future__ import annotations

import argparse
from typing import Any

from a3d.options.settings import add_options, build
from onboard.io.flight.param_sync import ParamsExportSettings, ParamsSettings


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
        add_options(c, ParamsSettings)
        c.set_defaults(func=_run, params_action=name)
    ex = psub.add_parser(
        "export",
        help="write the .params file for QGroundControl, for the vehicle with system id N",
        description="Write the parameters of --file (default: the shipped file) as a "
        ".params file whose vehicle-id column is --vehicle-id: QGroundControl loads a file "
        "only into the vehicle with that MAVLink system id.",
    )
    add_options(ex, ParamsExportSettings)
    ex.set_defaults(func=_export)


def _export(ns: argparse.Namespace) -> int:
    from onboard.io.flight.param_sync import export_params

    export_params(build(ParamsExportSettings, ns))
    return 0


def _run(ns: argparse.Namespace) -> int:
    import asyncio

    from onboard.io.flight.param_sync import sync_params

    return asyncio.run(sync_params(build(ParamsSettings, ns), ns.params_action))
