"""Turn ``a3d hil autopilot`` options into an :class:`AutopilotConfig`, checking each."""

from __future__ import annotations

import argparse
import math

from a3d.errors import ConfigError
from firmware_params import shipped_path
from hil.autopilot.battery import BatteryConfig
from hil.autopilot.faults import parse_fault_spec
from hil.autopilot.geo import GeoOrigin
from hil.autopilot.links import LinkSpec
from hil.autopilot.params import ParamTable
from hil.autopilot.server import AutopilotConfig
from hil.autopilot.telemetry import SensorNoise
from hil.autopilot.vehicle import StartPose
from hil.dynamics import MultirotorConfig, WindConfig


def _port(name: str, value: int | None, default: int) -> int:
    port = default if value is None else value
    if not 0 <= port <= 65535:
        raise ConfigError(f"{name} {port} is not a port number")
    return port


def _finite(name: str, value: float, lo: float = -math.inf, hi: float = math.inf) -> float:
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ConfigError(f"{name} {value} must be a number within [{lo}, {hi}]")
    return value


def link_specs(ns: argparse.Namespace) -> list[LinkSpec]:
    n = ns.instance
    specs = [
        LinkSpec(
            "offboard",
            "udp",
            local_port=_port("--offboard-local-port", ns.offboard_local_port, 14580 + n),
            remote_port=_port("--offboard-port", ns.offboard_port, 14540 + n),
            stream_mode="onboard",
        )
    ]
    gcs = _port("--gcs-port", ns.gcs_port, 14550)
    if gcs:
        specs.append(
            LinkSpec(
                "gcs",
                "udp",
                local_port=_port("--gcs-local-port", ns.gcs_local_port, 18570 + n),
                remote_port=gcs,
                stream_mode="normal",
            )
        )
    if ns.tcp_port:
        specs.append(
            LinkSpec(
                "tcp", "tcp", local_port=_port("--tcp-port", ns.tcp_port, 0), stream_mode="normal"
            )
        )
    if ns.pty:
        specs.append(LinkSpec("pty", "pty", path=str(ns.pty), stream_mode="onboard"))
    return specs


def config_from_args(ns: argparse.Namespace) -> AutopilotConfig:
    if not 0 <= ns.instance <= 200:
        raise ConfigError(f"--instance {ns.instance} must be within 0..200")
    n = ns.instance
    files = [] if ns.factory_params else list(ns.params or [shipped_path()])
    overrides = list(ns.param)
    if not any(o.partition("=")[0].strip() == "MAV_SYS_ID" for o in overrides):
        overrides.insert(0, f"MAV_SYS_ID={1 + n}")
    params = ParamTable.load(*files, overrides=overrides)
    sys_id = params.integer("MAV_SYS_ID")
    if not 1 <= sys_id <= 254:
        raise ConfigError(f"MAV_SYS_ID {sys_id} must be within 1..254")
    lat = _finite("--home-lat", ns.home_lat, -90, 90)
    lon = _finite("--home-lon", ns.home_lon, -180, 180)
    alt = _finite("--home-alt", ns.home_alt, -500, 9000)
    start = StartPose(
        _finite("--start-north-m", ns.start_north_m, -1e5, 1e5),
        _finite("--start-east-m", ns.start_east_m, -1e5, 1e5),
        math.radians(_finite("--start-yaw-deg", ns.start_yaw_deg)),
    )
    wind = WindConfig(
        (
            _finite("--wind-north-m-s", ns.wind_north_m_s, -30, 30),
            _finite("--wind-east-m-s", ns.wind_east_m_s, -30, 30),
            0.0,
        ),
        gust_std_m_s=_finite("--gust-std-m-s", ns.gust_std_m_s, 0, 20),
    )
    noise = SensorNoise(
        _finite("--noise-pos-std-m", ns.noise_pos_std_m, 0, 100),
        _finite("--noise-vel-std-m-s", ns.noise_vel_std_m_s, 0, 100),
        math.radians(_finite("--noise-att-std-deg", ns.noise_att_std_deg, 0, 90)),
    )
    try:
        airframe = MultirotorConfig(
            rate_hz=_finite("--sim-rate-hz", ns.sim_rate_hz, 20, 5000),
            max_acc_hor_m_s2=params.real("MPC_ACC_HOR_MAX"),
            max_acc_up_m_s2=params.real("MPC_ACC_UP_MAX"),
            max_acc_down_m_s2=params.real("MPC_ACC_DOWN_MAX"),
            max_tilt_rad=math.radians(params.real("MPC_TILTMAX_AIR")),
        )
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    battery = BatteryConfig(
        cells=max(1, params.integer("BAT1_N_CELLS")),
        hover_endurance_s=_finite("--battery-endurance-s", ns.battery_endurance_s, 10, 1e6),
    )
    pose = ns.pose_endpoint if ns.pose_endpoint is not None else f"tcp://127.0.0.1:{5670 + 20 * n}"
    control = (
        ns.control_endpoint
        if ns.control_endpoint is not None
        else f"tcp://127.0.0.1:{5671 + 20 * n}"
    )
    tick_hz = _finite("--tick-hz", ns.tick_hz, 10, 1000)
    pose_rate = _finite("--pose-rate-hz", ns.pose_rate_hz, 1, tick_hz)
    duration = ns.duration_s
    if not duration > 0:
        raise ConfigError(f"--duration-s {duration} must be positive")
    cfg = AutopilotConfig(
        links=link_specs(ns),
        params=params,
        origin=GeoOrigin(lat, lon, alt),
        start=start,
        sys_id=sys_id,
        seed=ns.seed,
        wind=wind,
        noise=noise,
        airframe=airframe,
        battery=battery,
        faults=[parse_fault_spec(s) for s in ns.fault],
        pose_endpoint=pose,
        pose_rate_hz=pose_rate,
        control_endpoint=control,
        tick_hz=tick_hz,
        setpoint_trace=ns.setpoint_trace,
        duration_s=duration,
        initial_battery_frac=_finite("--battery-frac", ns.battery_frac, 0, 1),
    )
    return cfg
