"""``a3d hil ...``: the desk stand-ins for the world. Each part adds its own subcommands.

Every module listed here has ``register_hil(subparsers)``; keep heavy imports inside the
handlers so that ``a3d --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
from typing import Any

HIL_COMMAND_MODULES: tuple[str, ...] = (
    "a3d.cli.hil_link",
    "a3d.cli.hil_run",
    "a3d.cli.hil_autopilot",
    "a3d.cli.hil_camera",
)


def register(sub: argparse._SubParsersAction[Any]) -> None:
    p = sub.add_parser(
        "hil",
        help="hardware-in-the-loop on a desk: mock autopilot, simulated camera, flights",
        description="Hardware-in-the-loop: stand-ins for the autopilot, camera and link.",
    )
    hil_sub = p.add_subparsers(dest="hil_command", metavar="HIL_COMMAND", required=True)
    for name in HIL_COMMAND_MODULES:
        importlib.import_module(name).register_hil(hil_sub)
