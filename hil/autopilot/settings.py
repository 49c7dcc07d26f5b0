"""The options of ``a3d hil autopilot`` and ``a3d hil fault`` as the fields of
:class:`AutopilotSettings` and :class:`FaultSettings`, and the :class:`AutopilotConfig`
the mock runs with.

Each value was checked where it entered (the options' types, :mod:`a3d.options.types`);
what is left for :meth:`AutopilotSettings.config` are the defaults that depend on
``--instance`` and the rules that tie two values together. Light on imports (the
``a3d`` parser is built from these classes): the mock itself is imported in ``config``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from a3d.errors import ConfigError
from a3d.geo import GeoOrigin
from a3d.options.settings import default_of, option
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
from hil.autopilot.battery import BatteryConfig
from hil.autopilot.faults import DEFAULT_LOW_BATTERY_FRAC, parse_fault_spec
from sim.dynamics import MultirotorConfig

if TYPE_CHECKING:
    from hil.autopilot.links import LinkSpec
    from hil.autopilot.server import AutopilotConfig

# PX4 SITL's default home (Zurich)
PX4_SITL_HOME = GeoOrigin(47.397742, 8.545594, 488.0)
# Instance N's ports and sockets are these + N (+ 20 N for the ZeroMQ ones).
OFFBOARD_PORT, OFFBOARD_LOCAL_PORT, GCS_PORT, GCS_LOCAL_PORT = 14540, 14580, 14550, 18570
POSE_PORT, CONTROL_PORT, ZMQ_PORT_STRIDE = 5670, 5671, 20
DEFAULT_POSE_RATE_HZ = 50.0
DEFAULT_TICK_HZ = 100.0
DEFAULT_BATTERY_FRAC = 1.0
FOREVER_S = Number(lo=0.0, lo_open=True, unit="s", allow_inf=True)
LINK_NAMES = ("", "offboard", "gcs", "tcp", "pty")
FAULT_KINDS = ("takeover", "link_loss", "gps_loss", "rc_loss", "low_battery", "reboot", "clear")
LINKS, PARAMS, WORLD, FAULTS = (
    "MAVLink links",
    "parameters",
    "world and vehicle",
    "faults and outputs",
)


def local_endpoint(port: int) -> str:
    return f"tcp://127.0.0.1:{port}"


def _endpoint_or_none(text: str) -> str:
    """A bind endpoint, or '' for none."""
    return text if text == "" else BIND_ENDPOINT(text)


_endpoint_or_none.__name__ = "endpoint"


def _param_override(text: str) -> str:
    key_value(text)
    return text


def _in(lo: float, hi: float, unit: str = "") -> Number:
    return Number(lo=lo, hi=hi, unit=unit)


def _world(default: float, help_text: str, kind: Any) -> Any:
    return field(default=default, metadata=option(help_text, type=kind, group=WORLD))


@dataclass(frozen=True, kw_only=True)
class AutopilotSettings:
    instance: int = field(
        default=0,
        metadata=option(
            "instance N of several (multi-drone): system id 1+N and every default port +N",
            type=count(0, 200),
            group=LINKS,
        ),
    )
    offboard_port: int | None = field(
        default=None,
        metadata=option(
            f"UDP port the offboard API link sends to (default: {OFFBOARD_PORT}+N)",
            type=PORT,
            group=LINKS,
        ),
    )
    offboard_local_port: int | None = field(
        default=None,
        metadata=option(
            f"its local UDP port (default: {OFFBOARD_LOCAL_PORT}+N; 0 = any)",
            type=PORT_OR_ZERO,
            group=LINKS,
        ),
    )
    gcs_port: int | None = field(
        default=None,
        metadata=option(
            f"UDP port the ground-station link sends to (default: {GCS_PORT}; 0 = no GCS link)",
            type=PORT_OR_ZERO,
            group=LINKS,
        ),
    )
    gcs_local_port: int | None = field(
        default=None,
        metadata=option(
            f"its local UDP port (default: {GCS_LOCAL_PORT}+N; 0 = any)",
            type=PORT_OR_ZERO,
            group=LINKS,
        ),
    )
    tcp_port: int = field(
        default=0,
        metadata=option(
            "also serve MAVLink on this TCP port (0 = no)", type=PORT_OR_ZERO, group=LINKS
        ),
    )
    pty: Path | None = field(
        default=None,
        metadata=option(
            "also serve MAVLink on a pseudo-terminal linked at this path",
            type=output_file("pty link"),
            group=LINKS,
        ),
    )
    # () for the shipped firmware_params/px4_vision_a3d.params
    params: tuple[Path, ...] = field(
        default=(),
        metadata=option(
            "a QGroundControl .params file applied over the factory table; repeatable ("
            "default: firmware_params/px4_vision_a3d.params)",
            repeat=True,
            type=input_file("parameter file", text=True),
            to_field=tuple,
            group=PARAMS,
        ),
    )
    factory_params: bool = field(
        default=False,
        metadata=option(
            "start from the factory table only (as a fresh PX4 Vision)",
            negatable=False,
            group=PARAMS,
        ),
    )
    param: tuple[str, ...] = field(
        default=(),
        metadata=option(
            "override one parameter (repeatable)",
            repeat=True,
            metavar="NAME=VALUE",
            type=_param_override,
            to_field=tuple,
            group=PARAMS,
        ),
    )
    home_lat: float = _world(
        PX4_SITL_HOME.lat_deg, "latitude of the local frame's origin [deg]", _in(-90, 90, "deg")
    )
    home_lon: float = _world(
        PX4_SITL_HOME.lon_deg, "longitude of the origin [deg]", _in(-180, 180, "deg")
    )
    home_alt: float = _world(
        PX4_SITL_HOME.alt_m, "altitude of the origin (the ground) AMSL [m]", _in(-500, 9000, "m")
    )
    start_north_m: float = _world(
        0.0, "start position north of the origin [m]", _in(-1e5, 1e5, "m")
    )
    start_east_m: float = _world(0.0, "start position east of the origin [m]", _in(-1e5, 1e5, "m"))
    start_yaw_deg: float = _world(0.0, "start heading, 0 = north, clockwise [deg]", FINITE)
    seed: int = _world(0, "seed of the wind gusts and sensor noise", SEED)
    wind_north_m_s: float = _world(0.0, "mean wind toward north [m/s]", _in(-30, 30, "m/s"))
    wind_east_m_s: float = _world(0.0, "mean wind toward east [m/s]", _in(-30, 30, "m/s"))
    gust_std_m_s: float = _world(
        0.0, "gust strength (std of each component) [m/s]", _in(0, 20, "m/s")
    )
    noise_pos_std_m: float = _world(0.0, "noise on the reported position [m]", _in(0, 100, "m"))
    noise_vel_std_m_s: float = _world(
        0.0, "noise on the reported velocity [m/s]", _in(0, 100, "m/s")
    )
    noise_att_std_deg: float = _world(
        0.0, "noise on the reported attitude [deg]", _in(0, 90, "deg")
    )
    battery_endurance_s: float = _world(
        default_of(BatteryConfig, "hover_endurance_s"),
        "hover time on a full pack [s]",
        seconds(10, hi=1e6),
    )
    battery_frac: float = _world(DEFAULT_BATTERY_FRAC, "charge at start, 0..1", FRACTION)
    sim_rate_hz: float = _world(
        default_of(MultirotorConfig, "rate_hz"),
        "integration rate of the airframe model [Hz]",
        _in(20, 5000, "Hz"),
    )
    fault: tuple[str, ...] = field(
        default=(),
        metadata=option(
            "schedule a fault: takeover|link_loss|gps_loss|rc_loss|low_battery|reboot|clear "
            "at seconds (12) or seconds after take-off (air+10), e.g. link_loss@air+5:3",
            repeat=True,
            metavar="KIND@WHEN[:ARG]",
            type=parsed_by(parse_fault_spec, "fault"),
            to_field=tuple,
            group=FAULTS,
        ),
    )
    control_endpoint: str | None = field(
        default=None,
        metadata=option(
            f"ZeroMQ endpoint for run-time faults (default: {local_endpoint(CONTROL_PORT)}"
            f"+{ZMQ_PORT_STRIDE}N; '' = none)",
            type=_endpoint_or_none,
            group=FAULTS,
        ),
    )
    pose_endpoint: str | None = field(
        default=None,
        metadata=option(
            "where /sim/vehicle_pose is published (default: "
            f"{local_endpoint(POSE_PORT)}+{ZMQ_PORT_STRIDE}N)",
            type=BIND_ENDPOINT,
            group=FAULTS,
        ),
    )
    pose_rate_hz: float = field(
        default=DEFAULT_POSE_RATE_HZ,
        metadata=option("rate of /sim/vehicle_pose [Hz]", type=_in(1, 1000, "Hz"), group=FAULTS),
    )
    tick_hz: float = field(
        default=DEFAULT_TICK_HZ,
        metadata=option("rate of the autopilot loop [Hz]", type=_in(10, 1000, "Hz"), group=FAULTS),
    )
    setpoint_trace: Path | None = field(
        default=None,
        metadata=option(
            "write every received setpoint here (length-delimited VelocitySetpoint)",
            type=output_file("setpoint trace"),
            group=FAULTS,
        ),
    )
    duration_s: float = field(
        default=math.inf,
        metadata=option("stop after this long", type=FOREVER_S, group=FAULTS),
    )

    def link_specs(self) -> list[LinkSpec]:
        from hil.autopilot.links import LinkSpec

        n = self.instance
        specs = [
            LinkSpec(
                "offboard",
                "udp",
                local_port=_default(self.offboard_local_port, OFFBOARD_LOCAL_PORT + n),
                remote_port=_default(self.offboard_port, OFFBOARD_PORT + n),
                stream_mode="onboard",
            )
        ]
        gcs = _default(self.gcs_port, GCS_PORT)
        if gcs:
            specs.append(
                LinkSpec(
                    "gcs",
                    "udp",
                    local_port=_default(self.gcs_local_port, GCS_LOCAL_PORT + n),
                    remote_port=gcs,
                    stream_mode="normal",
                )
            )
        if self.tcp_port:
            specs.append(LinkSpec("tcp", "tcp", local_port=self.tcp_port, stream_mode="normal"))
        if self.pty:
            specs.append(LinkSpec("pty", "pty", path=str(self.pty), stream_mode="onboard"))
        return specs

    def config(self) -> AutopilotConfig:
        """The mock's configuration: the parameter table loaded, the airframe's limits
        from it, the instance's system id and sockets."""
        from firmware_params import shipped_path
        from hil.autopilot.params import ParamTable
        from hil.autopilot.server import AutopilotConfig
        from hil.autopilot.telemetry import SensorNoise
        from hil.autopilot.vehicle import StartPose
        from sim.dynamics import WindConfig

        n = self.instance
        files = [] if self.factory_params else list(self.params or [shipped_path()])
        overrides = list(self.param)
        if not any(o.partition("=")[0].strip() == "MAV_SYS_ID" for o in overrides):
            overrides.insert(0, f"MAV_SYS_ID={1 + n}")
        params = ParamTable.load(*files, overrides=overrides)
        sys_id = params.integer("MAV_SYS_ID")
        if not 1 <= sys_id <= 254:
            raise ConfigError(f"MAV_SYS_ID {sys_id} must be within 1..254")
        start = StartPose(self.start_north_m, self.start_east_m, math.radians(self.start_yaw_deg))
        wind = WindConfig(
            (self.wind_north_m_s, self.wind_east_m_s, 0.0), gust_std_m_s=self.gust_std_m_s
        )
        noise = SensorNoise(
            self.noise_pos_std_m, self.noise_vel_std_m_s, math.radians(self.noise_att_std_deg)
        )
        try:
            airframe = MultirotorConfig(
                rate_hz=self.sim_rate_hz,
                max_acc_hor_m_s2=params.real("MPC_ACC_HOR_MAX"),
                max_acc_up_m_s2=params.real("MPC_ACC_UP_MAX"),
                max_acc_down_m_s2=params.real("MPC_ACC_DOWN_MAX"),
                max_tilt_rad=math.radians(params.real("MPC_TILTMAX_AIR")),
            )
        except ValueError as exc:
            raise ConfigError(str(exc)) from None
        battery = BatteryConfig(
            cells=max(1, params.integer("BAT1_N_CELLS")),
            hover_endurance_s=self.battery_endurance_s,
        )
        stride = ZMQ_PORT_STRIDE * n
        pose = self.pose_endpoint
        control = self.control_endpoint
        if self.pose_rate_hz > self.tick_hz:
            raise ConfigError(
                f"--pose-rate-hz {self.pose_rate_hz:g} exceeds --tick-hz {self.tick_hz:g}"
            )
        return AutopilotConfig(
            links=self.link_specs(),
            params=params,
            origin=GeoOrigin(self.home_lat, self.home_lon, self.home_alt),
            start=start,
            sys_id=sys_id,
            seed=self.seed,
            wind=wind,
            noise=noise,
            airframe=airframe,
            battery=battery,
            faults=[parse_fault_spec(s) for s in self.fault],
            pose_endpoint=local_endpoint(POSE_PORT + stride) if pose is None else pose,
            pose_rate_hz=self.pose_rate_hz,
            control_endpoint=local_endpoint(CONTROL_PORT + stride) if control is None else control,
            tick_hz=self.tick_hz,
            setpoint_trace=self.setpoint_trace,
            duration_s=self.duration_s,
            initial_battery_frac=self.battery_frac,
        )


def _default(value: int | None, default: int) -> int:
    return default if value is None else value


@dataclass(frozen=True, kw_only=True)
class FaultSettings:
    kind: str = field(metadata=option("the fault to inject", positional=True, choices=FAULT_KINDS))
    duration_s: float = field(
        default=0.0,
        metadata=option(
            "for the losses and the reboot (0 = default / until cleared)", type=NON_NEGATIVE_S
        ),
    )
    battery_frac: float = field(
        default=DEFAULT_LOW_BATTERY_FRAC,
        metadata=option("low_battery: the remaining charge, 0..1", type=FRACTION),
    )
    link: str = field(
        default="",
        metadata=option(
            "link_loss: the link's name (offboard, gcs, tcp, pty); '' = all", choices=LINK_NAMES
        ),
    )
    control: str = field(
        default=local_endpoint(CONTROL_PORT),
        metadata=option("the mock's --control-endpoint", type=CONNECT_ENDPOINT),
    )
    timeout_s: float = field(
        default=3.0, metadata=option("give up after this long", type=POSITIVE_S)
    )
