"""``a3d onboard fly``: the drone's app, on a PX4 Vision or on a desk against the mock.

Its options are the fields of :class:`~onboard.config.OnboardConfig` (declared there
once, with their checks), plus ``--config``.
"""

from __future__ import annotations

import argparse
from datetime import datetime
from pathlib import Path
from typing import Any


def default_log_path(tag: str) -> Path:
    return Path("logs") / f"{datetime.now():%Y%m%d-%H%M%S}-{tag}.mcap"


def register(sub: argparse._SubParsersAction[Any]) -> None:
    from a3d.options.settings import add_config_options, add_options
    from onboard.config import OnboardConfig

    p = sub.add_parser(
        "onboard",
        help="the drone's app (camera, scheduler, model, offboard)",
        description="The drone's onboard app.",
    )
    osub = p.add_subparsers(dest="onboard_command", metavar="ONBOARD_COMMAND", required=True)
    f = osub.add_parser(
        "fly",
        help="fly autonomously: camera -> scheduler -> model (here or on the edge) -> PX4",
        description="Fly the drone in PX4 offboard mode from the navigation model's decisions. "
        "Every tau the scheduler picks resolution, location and JPEG quality; a late or absent "
        "edge falls back to the onboard model; SIGINT/SIGTERM lands the vehicle first. Writes "
        "one MCAP flight log.",
    )
    add_options(f, OnboardConfig)
    add_config_options(f)
    f.set_defaults(func=_cmd_fly)
    _register_record(osub)


def _register_record(osub: argparse._SubParsersAction[Any]) -> None:
    from a3d.options.settings import add_options
    from onboard.config import RecordSettings

    r = osub.add_parser(
        "record",
        help="record a flight a pilot flies (a demonstration): frames, pose, mode, setpoints",
        description="Record a flight the app does not command: a pilot flies by RC in any "
        "mode while this logs the camera's frames, the vehicle's pose and flight mode and "
        "the setpoints PX4 reports (POSITION_TARGET_LOCAL_NED) into one MCAP flight log, "
        "the input of `a3d model dataset --from-log`. It arms nothing, switches no mode "
        "and sends no setpoint. Ends on Ctrl-C/SIGTERM, at --max-s, or once the vehicle "
        "has flown and is down and disarmed again.",
    )
    add_options(r, RecordSettings)
    r.set_defaults(func=_cmd_record)


def _cmd_record(ns: argparse.Namespace) -> int:
    from a3d.options.settings import build
    from onboard.config import RecordSettings
    from onboard.io.recorder import RecordConfig, run_recorder

    s = build(RecordSettings, ns)
    cfg = RecordConfig(
        connect_url=s.connect_url,
        camera=s.camera,
        log_path=s.log_path or default_log_path("demonstration"),
        log_frames=s.log_frames,
        max_frame_rate_hz=s.max_frame_rate_hz,
        record=s.record,
        max_s=s.max_s,
        end_on_landing=not s.keep_on_landing,
    )
    return run_recorder(cfg)


def _cmd_fly(ns: argparse.Namespace) -> int:
    from a3d.device_profile import load_edge_profile, load_onboard_profile
    from a3d.options.settings import build, default_of
    from a3d.safe_output import check_new_output
    from onboard.config import OnboardConfig
    from onboard.io.app import run_app

    drone_id = default_of(OnboardConfig, "drone_id")
    cfg = build(
        OnboardConfig,
        ns,
        derived={"log_path": lambda kw: default_log_path(kw.get("drone_id", drone_id))},
    )
    # The files the app reads, before its start-up opens a log and the vehicle link.
    if cfg.device_profile:
        load_onboard_profile(cfg.device_profile)
    load_edge_profile(cfg.edge_profile)
    check_new_output(
        cfg.log_path,
        "flight log",
        overwrite=cfg.overwrite,
        inputs=[ns.config, *cfg.attachments],
        flag="--log",
        live=True,
    )
    return run_app(cfg)
