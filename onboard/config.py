"""The onboard app's settings: each field marked :func:`option` is an option of
``a3d onboard fly`` (and a key of its ``--config`` file), checked where it enters."""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path

from a3d.engine_kinds import DEFAULT_ENGINE_KIND, ENGINE_KINDS
from a3d.errors import ConfigError
from a3d.options.settings import check_fields, default_of, option
from a3d.options.types import (
    CONNECT_ENDPOINT,
    COUNT,
    NON_NEGATIVE_S,
    POSITIVE_S,
    Number,
    input_dir,
    input_file,
    key_value,
    mavsdk_url,
    name_or_text_file,
    non_empty,
    output_path,
    parsed_by,
    secret_file,
)
from a3d.scheduler.actions import Action
from a3d.scheduler.latency import DEFAULT_EDGE_PROFILE
from a3d.scheduler.policies import POLICY_NAMES
from a3d.timing import TAU_S
from onboard.core.camera_faults import CAMERA_TIMEOUT_S
from onboard.core.command_law import COMMAND_LAWS, PURSUIT

# The vehicle's numbers, shared with ``a3d hil run`` (sim.flight.spec).
#: Take-off and cruise altitude: the flight controller's bring-up bound (1..120 m).
ALTITUDE_M = Number(lo=1.0, hi=120.0, unit="m")
SPEED_M_S = Number(lo=0.0, lo_open=True, hi=10.0, unit="m/s")
YAW_GAIN_PER_S = Number(lo=0.0, lo_open=True, hi=10.0, unit="1/s")
LINK_DELAY_MS = Number(lo=0.0, hi=10_000.0, unit="ms")

VEHICLE, CAMERA, SCHEDULER, EDGE, LOG = "vehicle", "camera and model", "scheduler", "edge", "log"

# The vehicle options ``a3d hil run`` passes on to the app: declared once, used by both.
DEFAULT_V_MAX_M_S, DEFAULT_ALTITUDE_M, DEFAULT_YAW_GAIN_PER_S = 3.0, 2.5, 1.0
V_MAX = option("v_max [m/s]: v = v_max (1 - p)", flag="--v-max", type=SPEED_M_S, group=VEHICLE)
ALTITUDE = option("flight altitude [m]", flag="--altitude", type=ALTITUDE_M, group=VEHICLE)
YAW_GAIN = option(
    "dronet law: yaw rate per radian of steering [1/s]",
    flag="--yaw-gain",
    type=YAW_GAIN_PER_S,
    group=VEHICLE,
)
DEFAULT_COMMAND_LAW = PURSUIT
COMMAND_LAW = option(
    "steering to yaw rate: pursuit (a curvature from the steering and its look-ahead, "
    "yaw rate = curvature x the forward speed commanded: the same path at any speed) or "
    "dronet (the paper's yaw rate = yaw gain x steering)",
    choices=COMMAND_LAWS,
    group=VEHICLE,
)


def record_spec(text: str) -> tuple[str, str]:
    """``TOPIC@ENDPOINT``: a topic another process publishes, to log as well."""
    name, sep, endpoint = text.partition("@")
    if not sep or not name.startswith("/"):
        raise argparse.ArgumentTypeError(f"expected TOPIC@ENDPOINT, got {text!r}")
    return name, CONNECT_ENDPOINT(endpoint)


# Before take-off, how long the first offload may take (the virtual flight warms up alike).
EDGE_WARMUP_S = 20.0


def _edge_or_none(text: str) -> str | None:
    """An edge endpoint, or ``none`` (no edge: everything on board), as the help says."""
    return None if text.strip().lower() == "none" else CONNECT_ENDPOINT(text)


_edge_or_none.__name__ = "endpoint"


@dataclass(frozen=True)
class OnboardConfig:
    drone_id: str = field(
        default="drone1",
        metadata=option("this drone's id (its CURVE key's name)", type=non_empty("drone id")),
    )
    connect_url: str = field(
        default="udpin://0.0.0.0:14540",
        metadata=option(
            "MAVSDK URL of the autopilot (serial:///dev/ttyACM0:921600 on a Pixhawk)",
            flag="--connect",
            type=mavsdk_url,
            group=VEHICLE,
        ),
    )
    camera: str = field(
        default="opencv:0",
        metadata=option(
            "opencv:INDEX, file:PATH, gst:PIPELINE, topic:ENDPOINT or replay:LOG",
            type=non_empty("camera"),
            group=CAMERA,
        ),
    )
    # None: no edge, everything runs on board.
    edge_endpoint: str | None = field(
        default=None,
        metadata=option(
            "edge ROUTER endpoint, e.g. tcp://edge:5570 (none: everything on board)",
            flag="--edge",
            type=_edge_or_none,
            group=EDGE,
        ),
    )
    edge_pub_endpoint: str | None = field(
        default=None,
        metadata=option(
            "edge state-sync PUB endpoint, e.g. tcp://edge:5571",
            flag="--edge-pub",
            type=CONNECT_ENDPOINT,
            group=EDGE,
        ),
    )
    edge_server_key: Path | None = field(
        default=None,
        metadata=option(
            "the edge's public .key (with --drone-secret: CURVE)",
            flag="--edge-key",
            type=input_file("edge key", text=True),
            group=EDGE,
        ),
    )
    client_secret: Path | None = field(
        default=None,
        metadata=option(
            "this drone's .key_secret, or a pipe /dev/fd/N (with --edge-key: CURVE)",
            flag="--drone-secret",
            type=secret_file("drone secret key"),
            group=EDGE,
        ),
    )
    policy: str = field(
        default="a3d",
        metadata=option(
            "scheduler policy (a3d: the trained DRL scheduler)",
            choices=POLICY_NAMES,
            group=SCHEDULER,
        ),
    )
    fixed_action: Action | None = field(
        default=None,
        metadata=option(
            "the action of --policy fixed, e.g. 224/edge-q60 or 448/onboard",
            flag="--action",
            type=parsed_by(Action.parse, "action"),
            to_field=Action.parse,
            from_field=lambda a: a.label if a is not None else None,
            group=SCHEDULER,
        ),
    )
    tau_s: float = field(
        default=TAU_S,
        metadata=option("scheduler window", aliases=("--tau",), type=POSITIVE_S, group=SCHEDULER),
    )
    v_max_m_s: float = field(default=DEFAULT_V_MAX_M_S, metadata=V_MAX)
    altitude_m: float = field(default=DEFAULT_ALTITUDE_M, metadata=ALTITUDE)
    yaw_gain_per_s: float = field(default=DEFAULT_YAW_GAIN_PER_S, metadata=YAW_GAIN)
    command_law: str = field(default=DEFAULT_COMMAND_LAW, metadata=COMMAND_LAW)
    # The onboard profile to pad local inference to.
    device_profile: str | None = field(
        default=None,
        metadata=option(
            "onboard device profile (name or .json) to pad local inference to, so a desk "
            "machine behaves like the drone's computer (default: no padding)",
            flag="--onboard-profile",
            aliases=("--device-profile",),
            type=name_or_text_file("onboard profile"),
            group=CAMERA,
        ),
    )
    # The edge's latencies, for Dynamic's rule.
    edge_profile: str = field(
        default=DEFAULT_EDGE_PROFILE,
        metadata=option(
            "edge device profile (name or .json): the edge latencies the dynamic policy "
            "expects at the allocated cores",
            type=name_or_text_file("edge profile"),
            group=SCHEDULER,
        ),
    )
    engine: str = field(
        default=DEFAULT_ENGINE_KIND,
        metadata=option("inference engine", choices=ENGINE_KINDS, group=CAMERA),
    )
    weights: Path | None = field(
        default=None,
        metadata=option(
            "the navigation model's weight set, a folder with manifest.json "
            "(default: the shipped model)",
            type=input_dir("weight set"),
            group=CAMERA,
        ),
    )
    threads: int = field(
        default=1, metadata=option("inference threads on board", type=COUNT, group=CAMERA)
    )
    offload_deadline_s: float | None = field(
        default=None,
        metadata=option(
            "fall back to local after this (default: the onboard latency)",
            type=POSITIVE_S,
            group=EDGE,
        ),
    )
    log_path: Path = field(
        default=Path("logs/flight.mcap"),
        metadata=option(
            "flight log (default: logs/<date>-<time>-<drone>.mcap)",
            flag="--log",
            type=output_path("flight log"),
            from_field=lambda _: None,  # the command names the default by the date
            group=LOG,
        ),
    )
    overwrite: bool = field(
        default=False,
        metadata=option("replace an existing --log file (default: refuse it)", group=LOG),
    )
    # png (lossless: exact replay), jpeg, none
    log_frames: str = field(
        default="png",
        metadata=option(
            "how decision frames are logged (png: exact replay)",
            choices=("png", "jpeg", "none"),
            group=LOG,
        ),
    )
    # (topic, endpoint): more topics for the log
    record: tuple[tuple[str, str], ...] = field(
        default=(),
        metadata=option(
            "also log a topic another process publishes; repeatable",
            repeat=True,
            type=record_spec,
            metavar="TOPIC@ENDPOINT",
            to_field=tuple,
            group=LOG,
        ),
    )
    attachments: tuple[Path, ...] = field(
        default=(),
        metadata=option(
            "attach a file to the log (e.g. the route map); repeatable",
            flag="--attach",
            repeat=True,
            type=input_file("attachment"),
            metavar="FILE",
            to_field=tuple,
            group=LOG,
        ),
    )
    metadata: tuple[tuple[str, str], ...] = field(
        default=(),
        metadata=option(
            "metadata for the log; repeatable",
            flag="--meta",
            repeat=True,
            type=key_value,
            metavar="KEY=VALUE",
            to_field=tuple,
            group=LOG,
        ),
    )
    max_flight_s: float | None = field(
        default=None,
        metadata=option("end the flight after this (default: no limit)", type=POSITIVE_S),
    )
    camera_timeout_s: float = field(
        default=CAMERA_TIMEOUT_S,
        metadata=option(
            "no frame this long is a camera fault; three in a row end the flight",
            type=POSITIVE_S,
            group=CAMERA,
        ),
    )
    # land | hold
    on_exit: str = field(
        default="land",
        metadata=option(
            "what the vehicle does when the app stops or stalls",
            choices=("land", "hold"),
            group=VEHICLE,
        ),
    )
    # A network interface whose counters to log.
    interface: str | None = field(
        default=None,
        metadata=option(
            "network interface whose counters to log (e.g. wlan0)",
            type=non_empty("interface"),
            group=LOG,
        ),
    )
    # False: the vehicle is already flying in offboard (tests).
    bring_up: bool = field(
        default=True,
        metadata=option(
            "arm and take off first (--no-bring-up: the vehicle is already airborne)",
            group=VEHICLE,
        ),
    )
    # Before take-off: how long the first offload may take.
    edge_warmup_s: float = field(
        default=EDGE_WARMUP_S,
        metadata=option(
            "before take-off, wait this long for a first offload (0: skip the warm-up)",
            type=NON_NEGATIVE_S,
            group=EDGE,
        ),
    )

    def __post_init__(self) -> None:
        check_fields(self)
        if self.policy == "fixed" and self.fixed_action is None:
            raise ConfigError("--policy fixed needs --action, e.g. --action 224/edge-q60")
        if self.fixed_action is not None and self.policy != "fixed":
            raise ConfigError(
                f"--action {self.fixed_action} is the action of --policy fixed; policy "
                f"{self.policy} picks its own (add --policy fixed, or drop --action)"
            )


@dataclass(frozen=True, kw_only=True)
class RecordSettings:
    """The options of ``a3d onboard record`` (a demonstration a pilot flies); the
    recorder's own configuration is :class:`onboard.io.recorder.RecordConfig`."""

    connect_url: str = field(
        default=default_of(OnboardConfig, "connect_url"),
        metadata=option(
            "MAVSDK URL of the autopilot (serial:///dev/ttyACM0:921600 on a Pixhawk)",
            flag="--connect",
            type=mavsdk_url,
        ),
    )
    camera: str = field(
        default=default_of(OnboardConfig, "camera"),
        metadata=option(
            "opencv:INDEX, file:PATH, gst:PIPELINE, topic:ENDPOINT or replay:LOG",
            type=non_empty("camera"),
        ),
    )
    # None: logs/<date>-<time>-demonstration.mcap, named by the command
    log_path: Path | None = field(
        default=None,
        metadata=option(
            "flight log (default: logs/<date>-<time>-demonstration.mcap)",
            flag="--log",
            type=output_path("flight log"),
        ),
    )
    log_frames: str = field(
        default="png",
        metadata=option(
            "how frames are logged (png: exact; jpeg: a fifth of the size)",
            choices=("png", "jpeg"),
        ),
    )
    max_frame_rate_hz: float = field(
        default=15.0,
        metadata=option(
            "log at most this many frames a second (the rest are skipped and counted)",
            type=Number(lo=0.1, hi=120.0, unit="Hz"),
        ),
    )
    record: tuple[tuple[str, str], ...] = field(
        default=(),
        metadata=option(
            "also log a topic another process publishes; repeatable",
            repeat=True,
            type=record_spec,
            metavar="TOPIC@ENDPOINT",
            to_field=tuple,
        ),
    )
    max_s: float | None = field(
        default=None, metadata=option("stop after this long", type=POSITIVE_S)
    )
    keep_on_landing: bool = field(
        default=False,
        metadata=option(
            "keep recording after the vehicle has landed and disarmed (default: stop)",
            negatable=False,
        ),
    )
