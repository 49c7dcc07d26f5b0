"""``a3d hil camera``: the simulated camera (:mod:`hil.sim_camera`) as a process. Its
options are the fields of :class:`~hil.camera_settings.CameraSettings`."""

from __future__ import annotations

import argparse
from typing import Any

from a3d.options.settings import add_options, build
from hil.camera_settings import CameraSettings


def register_hil(sub: argparse._SubParsersAction[Any]) -> None:
    p = sub.add_parser(
        "camera",
        help="simulated camera: renders /sim/vehicle_pose into /camera/frame",
        description=(
            "The simulated camera: subscribes the simulator's vehicle pose (the mock "
            "autopilot publishes it), renders the route from it at a fixed rate and "
            "publishes grayscale frames on /camera/frame. Runs until Ctrl-C / SIGTERM."
        ),
    )
    add_options(p, CameraSettings)
    p.set_defaults(func=_run)


def _run(ns: argparse.Namespace) -> int:
    from hil.camera_settings import serve_camera

    serve_camera(build(CameraSettings, ns))
    return 0
