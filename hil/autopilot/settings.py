"""Turn ``a3d hil autopilot`` options into an :class:`AutopilotConfig`.

Each value was checked where it entered (the options' types, :mod:`a3d.options.types`);
what is left here are the defaults that depend on ``--instance`` and the rules that
tie two values together.
"""

from __future__ import annotations

import argparse
import math

from a3d.errors import ConfigError
from a3d.geo import GeoOrigin
from firmware_params import shipped_path
from hil.autopilot.battery import BatteryConfig
from hil.autopilot.faults import parse_fault_spec
from hil.autopilot.links import LinkSpec
from hil.autopilot.params import ParamTable
from hil.autopilot.server import AutopilotConfig
from hil.autopilot.telemetry import SensorNoise
from hil.autopilot.vehicle import StartPose
from sim.dynamics import MultirotorConfig, WindConfig


def link_specs(ns: argparse.Namespace) -> list[LinkSpec]:
    n = ns.instance
    specs = [
        LinkSpec(
            "offboard",
            "udp",
            local_port=_default(ns.offboard_local_port, 14580 + n),
            remote_port=_default(ns.offboard_port, 14540 + n),
            stream_mode="onboard",
        )
    ]
    gcs = _default(ns.gcs_port, 14550)
    if gcs:
        specs.append(
            LinkSpec(
                "gcs",
                "udp",
                local_port=_default(ns.gcs_local_port, 18570 + n),
                remote_port=gcs,
                stream_mode="normal",
            )
        )
    if ns.tcp_port:
        specs.append(LinkSpec("tcp", "tcp", local_port=ns.tcp_port, stream_mode="normal"))
    if ns.pty:
        specs.append(LinkSpec("pty", "pty", path=str(ns.pty), stream_mode="onboard"))
    return specs


def _default(value: int | None, default: int) -> int:
    return default if value is None else value


def config_from_args(ns: argparse.Namespace) -> AutopilotConfig:
    n = ns.instance
    files = [] if ns.factory_params else list(ns.params or [shipped_path()])
    overrides = list(ns.param)
    if not any(o.partition("=")[0].strip() == "MAV_SYS_ID" for o in overrides):
        overrides.insert(0, f"MAV_SYS_ID={1 + n}")
    params = ParamTable.load(*files, overrides=overrides)
    sys_id = params.integer("MAV_SYS_ID")
    if not 1 <= sys_id <= 254:
        raise ConfigError(f"MAV_SYS_ID {sys_id} must be within 1..254")
    start = StartPose(ns.start_north_m, ns.start_east_m, math.radians(ns.start_yaw_deg))
    wind = WindConfig((ns.wind_north_m_s, ns.wind_east_m_s, 0.0), gust_std_m_s=ns.gust_std_m_s)
    noise = SensorNoise(
        ns.noise_pos_std_m, ns.noise_vel_std_m_s, math.radians(ns.noise_att_std_deg)
    )
    try:
        airframe = MultirotorConfig(
            rate_hz=ns.sim_rate_hz,
            max_acc_hor_m_s2=params.real("MPC_ACC_HOR_MAX"),
            max_acc_up_m_s2=params.real("MPC_ACC_UP_MAX"),
            max_acc_down_m_s2=params.real("MPC_ACC_DOWN_MAX"),
            max_tilt_rad=math.radians(params.real("MPC_TILTMAX_AIR")),
        )
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    battery = BatteryConfig(
        cells=max(1, params.integer("BAT1_N_CELLS")),
        hover_endurance_s=ns.battery_endurance_s,
    )
    pose = ns.pose_endpoint if ns.pose_endpoint is not None else f"tcp://127.0.0.1:{5670 + 20 * n}"
    control = (
        ns.control_endpoint
        if ns.control_endpoint is not None
        else f"tcp://127.0.0.1:{5671 + 20 * n}"
    )
    if ns.pose_rate_hz > ns.tick_hz:
        raise ConfigError(f"--pose-rate-hz {ns.pose_rate_hz:g} exceeds --tick-hz {ns.tick_hz:g}")
    cfg = AutopilotConfig(
        links=link_specs(ns),
        params=params,
        origin=GeoOrigin(ns.home_lat, ns.home_lon, ns.home_alt),
        start=start,
        sys_id=sys_id,
        seed=ns.seed,
        wind=wind,
        noise=noise,
        airframe=airframe,
        battery=battery,
        faults=[parse_fault_spec(s) for s in ns.fault],
        pose_endpoint=pose,
        pose_rate_hz=ns.pose_rate_hz,
        control_endpoint=control,
        tick_hz=ns.tick_hz,
        setpoint_trace=ns.setpoint_trace,
        duration_s=ns.duration_s,
        initial_battery_frac=ns.battery_frac,
    )
    return cfg
