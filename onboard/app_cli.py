"""``a3d onboard fly``: the drone's app, on a PX4 Vision or on a desk against the mock."""

from __future__ import annotations

import argparse
from datetime import datetime
from pathlib import Path
from typing import Any

from a3d.scheduler.latency import DEFAULT_EDGE_PROFILE
from a3d.timing import TAU_S


def _record(text: str) -> tuple[str, str]:
    name, sep, endpoint = text.partition("@")
    if not sep or not name.startswith("/") or not endpoint:
        raise argparse.ArgumentTypeError(f"expected TOPIC@ENDPOINT, got {text!r}")
    return name, endpoint


def _meta(text: str) -> tuple[str, str]:
    k, sep, v = text.partition("=")
    if not sep or not k:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    return k, v


def default_log_path(tag: str) -> Path:
    return Path("logs") / f"{datetime.now():%Y%m%d-%H%M%S}-{tag}.mcap"


def register(sub: argparse._SubParsersAction[Any]) -> None:
    from a3d.scheduler.policies import POLICY_NAMES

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
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    g = f.add_argument_group("vehicle")
    g.add_argument(
        "--connect",
        default="udpin://0.0.0.0:14540",
        help="MAVSDK URL of the autopilot (serial:///dev/ttyACM0:921600 on a Pixhawk)",
    )
    g.add_argument("--altitude", type=float, default=2.5, help="flight altitude [m]")
    g.add_argument("--v-max", type=float, default=3.0, help="v_max [m/s]: v = v_max (1 - p)")
    g.add_argument("--yaw-gain", type=float, default=1.0, help="yaw rate per rad of steering [1/s]")
    g.add_argument(
        "--on-exit",
        choices=("land", "hold"),
        default="land",
        help="what the vehicle does when the app stops or stalls",
    )
    g.add_argument("--max-flight-s", type=float, default=None, help="end the flight after this")
    g.add_argument(
        "--no-bring-up",
        action="store_true",
        help="the vehicle is already airborne: skip arming and take-off",
    )
    g = f.add_argument_group("camera and model")
    g.add_argument(
        "--camera",
        default="opencv:0",
        help="opencv:INDEX, file:PATH, gst:PIPELINE, topic:ENDPOINT or replay:LOG",
    )
    g.add_argument(
        "--camera-timeout-s",
        type=float,
        default=2.0,
        help="no frame this long is a camera fault; three in a row end the flight",
    )
    g.add_argument("--engine", choices=("fastest", "onnx", "torchscript"), default="fastest")
    g.add_argument("--threads", type=int, default=1, help="inference threads on board")
    g.add_argument(
        "--weights",
        type=Path,
        default=None,
        help="the navigation model's weight set (a folder with manifest.json; "
        "default: the shipped model)",
    )
    g.add_argument(
        "--device-profile",
        default=None,
        help="onboard profile (up_core, jetson_nano or a file) to pad local "
        "inference to, so a desk machine behaves like the drone's computer",
    )
    g.add_argument(
        "--edge-profile",
        default=DEFAULT_EDGE_PROFILE,
        help="edge device profile (or a file): the edge latencies the dynamic policy "
        "expects at the allocated cores",
    )
    g = f.add_argument_group("scheduler")
    g.add_argument("--policy", choices=POLICY_NAMES, default="a3d")
    g.add_argument(
        "--action",
        default=None,
        help="the action of --policy fixed, e.g. 224/edge-q60 or 448/onboard",
    )
    g.add_argument("--tau", type=float, default=TAU_S, help="scheduler window [s]")
    g = f.add_argument_group("edge")
    g.add_argument("--edge", default=None, help="edge ROUTER endpoint, e.g. tcp://edge:5570")
    g.add_argument("--edge-pub", default=None, help="edge state-sync PUB endpoint")
    g.add_argument("--edge-key", type=Path, default=None, help="the edge's public .key")
    g.add_argument(
        "--drone-secret",
        type=Path,
        default=None,
        help="this drone's .key_secret (with --edge-key: CURVE)",
    )
    g.add_argument("--drone-id", default="drone1")
    g.add_argument(
        "--edge-warmup-s",
        type=float,
        default=20.0,
        help="before take-off, wait this long for a first offload (0: skip the warm-up)",
    )
    g.add_argument(
        "--offload-deadline-s",
        type=float,
        default=None,
        help="fall back to local after this (default: the onboard latency)",
    )
    g = f.add_argument_group("log")
    g.add_argument(
        "--log",
        type=Path,
        default=None,
        help="flight log (default: logs/<date>-<time>-<drone>.mcap)",
    )
    g.add_argument(
        "--log-frames",
        choices=("png", "jpeg", "none"),
        default="png",
        help="how decision frames are logged (png: exact replay)",
    )
    g.add_argument(
        "--record",
        type=_record,
        action="append",
        default=[],
        metavar="TOPIC@ENDPOINT",
        help="also log a topic another process publishes",
    )
    g.add_argument(
        "--attach",
        type=Path,
        action="append",
        default=[],
        help="attach a file to the log (e.g. the route map)",
    )
    g.add_argument(
        "--meta",
        type=_meta,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="metadata for the log",
    )
    g.add_argument(
        "--interface", default=None, help="network interface whose counters to log (e.g. wlan0)"
    )
    f.set_defaults(func=_cmd_fly)


def _cmd_fly(ns: argparse.Namespace) -> int:
    from a3d.errors import ConfigError
    from a3d.scheduler.actions import Action
    from onboard.app import run_app
    from onboard.app_config import OnboardConfig

    if ns.policy == "fixed" and ns.action is None:
        raise ConfigError("--policy fixed needs --action, e.g. --action 224/edge-q60")
    cfg = OnboardConfig(
        drone_id=ns.drone_id,
        connect_url=ns.connect,
        camera=ns.camera,
        edge_endpoint=ns.edge,
        edge_pub_endpoint=ns.edge_pub,
        edge_server_key=ns.edge_key,
        client_secret=ns.drone_secret,
        policy=ns.policy,
        fixed_action=Action.parse(ns.action) if ns.action else None,
        tau_s=ns.tau,
        v_max_m_s=ns.v_max,
        altitude_m=ns.altitude,
        yaw_gain_per_s=ns.yaw_gain,
        device_profile=ns.device_profile,
        edge_profile=ns.edge_profile,
        engine=ns.engine,
        weights=ns.weights,
        threads=ns.threads,
        offload_deadline_s=ns.offload_deadline_s,
        log_path=ns.log or default_log_path(ns.drone_id),
        log_frames=ns.log_frames,
        record=tuple(ns.record),
        attachments=tuple(ns.attach),
        metadata=tuple(ns.meta),
        max_flight_s=ns.max_flight_s,
        camera_timeout_s=ns.camera_timeout_s,
        on_exit=ns.on_exit,
        interface=ns.interface,
        bring_up=not ns.no_bring_up,
        edge_warmup_s=ns.edge_warmup_s,
    )
    return run_app(cfg)
