"""The MAVLink messages the mock streams, built from the vehicle's state, and their rates.

What MAVSDK needs and where it takes it from (measured against mavsdk 4.1):

* HEARTBEAT: armed flag and PX4 custom mode (flight mode), at 1 Hz and at every change;
* SYS_STATUS: gyro/accel/mag/GNSS present+healthy bits and ``MAV_SYS_STATUS_PREARM_CHECK``,
  the only sources of ``Health`` and ``is_armable``;
* EXTENDED_SYS_STATE: the only source of ``in_air`` and the landed state;
* HOME_POSITION: ``is_home_position_ok``; GLOBAL_POSITION_INT: position and velocity;
  LOCAL_POSITION_NED, ATTITUDE(_QUATERNION), GPS_RAW_INT, BATTERY_STATUS, ALTITUDE, ...

Rates follow PX4's two MAVLink modes: "onboard" for the companion computer's link and
"normal" for a ground station; ``SET_MESSAGE_INTERVAL`` changes them per link.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from a3d.geo import GeoOrigin
from hil.autopilot.commander import Commander
from hil.autopilot.mavlink import MAVLinkMessage, mav
from hil.autopilot.px4_modes import Mode
from sim.dynamics import State

Vec3 = tuple[float, float, float]
PX4_VERSION = (1, 15, 4)  # reported in AUTOPILOT_VERSION: the release the mock follows
CAPABILITIES = (
    mav.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mav.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION
    | mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
SENSORS = (
    mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mav.MAV_SYS_STATUS_SENSOR_GPS
    | mav.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
    | mav.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mav.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mav.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mav.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mav.MAV_SYS_STATUS_AHRS
    | mav.MAV_SYS_STATUS_SENSOR_BATTERY
    | mav.MAV_SYS_STATUS_PREARM_CHECK
)

# Stream rates [Hz] by link kind; PX4's "onboard" and "normal" MAVLink modes, roughly.
ONBOARD_RATES_HZ: dict[int, float] = {
    mav.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mav.MAVLINK_MSG_ID_SYS_STATUS: 5.0,
    mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 5.0,
    mav.MAVLINK_MSG_ID_ATTITUDE: 50.0,
    mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 50.0,
    mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 50.0,
    mav.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    mav.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    mav.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mav.MAVLINK_MSG_ID_ALTITUDE: 10.0,
    mav.MAVLINK_MSG_ID_VFR_HUD: 10.0,
    mav.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    mav.MAVLINK_MSG_ID_RC_CHANNELS: 5.0,
    mav.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 10.0,
}
NORMAL_RATES_HZ: dict[int, float] = {
    mav.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    mav.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    mav.MAVLINK_MSG_ID_ATTITUDE: 15.0,
    mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0,
    mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    mav.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    mav.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    mav.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    mav.MAVLINK_MSG_ID_ALTITUDE: 1.0,
    mav.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    mav.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    mav.MAVLINK_MSG_ID_RC_CHANNELS: 5.0,
    mav.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 1.5,
}


@dataclass(frozen=True)
class SensorNoise:
    """Estimator noise on the reported (not the true) position, velocity and attitude."""

    position_std_m: float = 0.0
    velocity_std_m_s: float = 0.0
    attitude_std_rad: float = 0.0


def _euler_to_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def _i32(x: float) -> int:
    return max(-(2**31), min(2**31 - 1, round(x)))


def _i16(x: float) -> int:
    return max(-32768, min(32767, round(x)))


class Telemetry:
    """Builds each streamed message from a :class:`Commander` at a simulation time."""

    def __init__(
        self,
        origin: GeoOrigin,
        noise: SensorNoise | None = None,
        seed: int = 0,
        unix_time: Callable[[], float] | None = None,
    ) -> None:
        self.origin = origin
        self.noise = noise or SensorNoise()
        self._rng = np.random.Generator(np.random.PCG64(seed + 1))
        self._unix_time = unix_time
        self.builders: dict[int, Callable[[Commander, float], MAVLinkMessage | None]] = {
            mav.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            mav.MAVLINK_MSG_ID_SYS_STATUS: self.sys_status,
            mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self.extended_sys_state,
            mav.MAVLINK_MSG_ID_ATTITUDE: self.attitude,
            mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self.attitude_quaternion,
            mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.local_position_ned,
            mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self.global_position_int,
            mav.MAVLINK_MSG_ID_GPS_RAW_INT: self.gps_raw_int,
            mav.MAVLINK_MSG_ID_BATTERY_STATUS: self.battery_status,
            mav.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            mav.MAVLINK_MSG_ID_ALTITUDE: self.altitude,
            mav.MAVLINK_MSG_ID_VFR_HUD: self.vfr_hud,
            mav.MAVLINK_MSG_ID_SYSTEM_TIME: self.system_time,
            mav.MAVLINK_MSG_ID_RC_CHANNELS: self.rc_channels,
            mav.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: self.position_target_local_ned,
            mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self.autopilot_version,
        }

    def build(self, msg_id: int, c: Commander, boot_s: float) -> MAVLinkMessage | None:
        builder = self.builders.get(msg_id)
        return builder(c, boot_s) if builder else None

    # --- the estimator's view: the truth plus noise -----------------------------------------

    def _noisy(self, v: tuple[float, float, float], std: float) -> tuple[float, float, float]:
        if std <= 0:
            return v
        n = self._rng.standard_normal(3) * std
        return v[0] + float(n[0]), v[1] + float(n[1]), v[2] + float(n[2])

    def _estimate(self, s: State) -> tuple[Vec3, Vec3, Vec3]:
        n = self.noise
        return (
            self._noisy(s.position_ned_m, n.position_std_m),
            self._noisy(s.velocity_ned_m_s, n.velocity_std_m_s),
            self._noisy((s.roll_rad, s.pitch_rad, s.yaw_rad), n.attitude_std_rad),
        )

    # --- builders -----------------------------------------------------------------------------

    @staticmethod
    def base_mode(c: Commander) -> int:
        flags = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if c.mode not in (Mode.MANUAL,):
            flags |= mav.MAV_MODE_FLAG_STABILIZE_ENABLED
        if c.mode in (Mode.POSCTL, Mode.OFFBOARD) or c.mode.is_auto:
            flags |= mav.MAV_MODE_FLAG_GUIDED_ENABLED
        if c.mode.is_auto:
            flags |= mav.MAV_MODE_FLAG_AUTO_ENABLED
        if c.rc_ok:
            flags |= mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if c.armed:
            flags |= mav.MAV_MODE_FLAG_SAFETY_ARMED
        return flags

    def heartbeat(self, c: Commander, boot_s: float) -> MAVLinkMessage:
        if c.terminated:
            status = mav.MAV_STATE_FLIGHT_TERMINATION
        elif c.pending is not None or (
            c.mode_changes and c.mode_changes[-1].reason.startswith("failsafe")
        ):
            status = mav.MAV_STATE_CRITICAL
        else:
            status = mav.MAV_STATE_ACTIVE if c.armed else mav.MAV_STATE_STANDBY
        return mav.MAVLink_heartbeat_message(
            type=mav.MAV_TYPE_QUADROTOR,
            autopilot=mav.MAV_AUTOPILOT_PX4,
            base_mode=self.base_mode(c),
            custom_mode=c.mode.custom_mode,
            system_status=status,
            mavlink_version=3,
        )

    @staticmethod
    def prearm_ok(c: Commander) -> bool:
        """PX4's pre-arm health (not the mode): what MAVSDK reports as ``is_armable``."""
        p = c.params
        if c.terminated or c.armed:
            return not c.terminated
        if not c.gps_ok and p.integer("COM_ARM_WO_GPS") == 0:
            return False
        if p.integer("COM_RC_IN_MODE") == 0 and not c.rc_ok:
            return False
        return c.battery.remaining_frac > p.real("BAT_CRIT_THR")

    def sys_status(self, c: Commander, boot_s: float) -> MAVLinkMessage:
        present = SENSORS
        if c.params.integer("GF_ACTION") != 0:
            present |= mav.MAV_SYS_STATUS_GEOFENCE  # ground stations report fence state
        health = present
        if c.geofence_breached:
            health &= ~mav.MAV_SYS_STATUS_GEOFENCE
        if not c.gps_ok:
            health &= ~mav.MAV_SYS_STATUS_SENSOR_GPS
        if not c.rc_ok:
            health &= ~mav.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
        if not self.prearm_ok(c):
            health &= ~mav.MAV_SYS_STATUS_PREARM_CHECK
        b = c.battery
        return mav.MAVLink_sys_status_message(
            onboard_control_sensors_present=present,
            onboard_control_sensors_enabled=present,
            onboard_control_sensors_health=health,
            load=150,
            voltage_battery=round(b.voltage_v() * 1000),
            current_battery=round(b.current_a * 100),
            battery_remaining=round(b.remaining_frac * 100),
            drop_rate_comm=0,
            errors_comm=0,
            errors_count1=0,
            errors_count2=0,
            errors_count3=0,
            errors_count4=0,
        )

    def extended_sys_state(self, c: Commander, boot_s: float) -> MAVLinkMessage:
        return mav.MAVLink_extended_sys_state_message(
            vtol_state=mav.MAV_VTOL_STATE_UNDEFINED, landed_state=int(c.landed_state)
        )

    def attitude(self, c: Commander, boot_s: float) -> MAVLinkMessage:
        s = c.state
        _, _, (r, p, y) = self._estimate(s)
        return mav.MAVLink_attitude_message(
            time_boot_ms=round(boot_s * 1000),
            roll=r,
            pitch=p,
            yaw=y,
            rollspeed=0.0,
            pitchspeed=0.0,
            yawspeed=s.yaw_rate_rad_s,
        )

    def attitude_quaternion(self, c: Commander, boot_s: float) -> MAVLinkMessage:
        s = c.state
        _, _, (r, p, y) = self._estimate(s)
        q = _euler_to_quat(r, p, y)
        return mav.MAVLink_attitude_quaternion_message(
            time_boot_ms=round(boot_s * 1000),
            q1=q[0],
            q2=q[1],
            q3=q[2],
            q4=q[3],
            rollspeed=0.0,
            pitchspeed=0.0,
            yawspeed=s.yaw_rate_rad_s,
        )

    def local_position_ned(self, c: Commander, boot_s: float) -> MAVLinkMessage | None:
        if not c.position_valid:
            return None
        pos, vel, _ = self._estimate(c.state)
        return mav.MAVLink_local_position_ned_message(
            time_boot_ms=round(boot_s * 1000),
            x=pos[0],
            y=pos[1],
            z=pos[2],
            vx=vel[0],
            vy=vel[1],
            vz=vel[2],
        )

    def global_position_int(self, c: Commander, boot_s: float) -> MAVLinkMessage | None:
        if not c.position_valid:
            return None
        s = c.state
        pos, vel, _ = self._estimate(s)
        lat, lon, alt = self.origin.to_global(*pos)
        rel_alt = c.home_ned_m[2] - pos[2]
        hdg = round(math.degrees(s.yaw_rad) % 360.0 * 100) % 36000
        return mav.MAVLink_global_position_int_message(
            time_boot_ms=round(boot_s * 1000),
            lat=_i32(lat * 1e7),
            lon=_i32(lon * 1e7),
            alt=_i32(alt * 1000),
            relative_alt=_i32(rel_alt * 1000),
            vx=_i16(vel[0] * 100),
            vy=_i16(vel[1] * 100),
            vz=_i16(vel[2] * 100),
            hdg=hdg,
        )

    def gps_raw_int(self, c: Commander, boot_s: float) -> MAVLinkMessage:
        s = c.state
        lat, lon, alt = self.origin.to_global(*s.position_ned_m)
        ok = c.gps_ok
        vn, ve, _ = s.velocity_ned_m_s
        return mav.MAVLink_gps_raw_int_message(
            time_usec=round(boot_s * 1e6),
            fix_type=3 if ok else 1,
            lat=_i32(lat * 1e7) if ok else 0,
            lon=_i32(lon * 1e7) if ok else 0,
            alt=_i32(alt * 1000) if ok else 0,
            eph=80 if ok else 9999,
            epv=120 if ok else 9999,
            vel=round(math.hypot(vn, ve) * 100) if ok else 0,
            cog=round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100) % 36000 if ok else 0,
            satellites_visible=14 if ok else 0,
            alt_ellipsoid=_i32((alt + 47.0) * 1000) if ok else 0,
            h_acc=500 if ok else 0,
            v_acc=800 if ok else 0,
            vel_acc=200 if ok else 0,
            hdg_acc=0,
            yaw=0,
        )

    def battery_status(self, c: Commander, boot_s: float) -> MAVLinkMessage:
        b = c.battery
        cells = b.cell_voltages_mv()
        voltages = [*cells, *([65535] * (10 - len(cells)))]
        hover_a = b.hover_current_a()
        time_remaining = round(b.remaining_frac * b.config.capacity_mah / 1000 * 3600 / hover_a)
        return mav.MAVLink_battery_status_message(
            id=0,
            battery_function=mav.MAV_BATTERY_FUNCTION_ALL,
            type=mav.MAV_BATTERY_TYPE_LIPO,
            temperature=32767,
            voltages=voltages,
            current_battery=round(b.current_a * 100),
            current_consumed=round(b.consumed_mah),
            energy_consumed=-1,
            battery_remaining=round(b.remaining_frac * 100),
            time_remaining=time_remaining,
            charge_state=int(c.battery_warning),
        )

    def home_position(self, c: Commander, boot_s: float) -> MAVLinkMessage | None:
        hx, hy, hz = c.home_ned_m
        lat, lon, alt = self.origin.to_global(hx, hy, hz)
        return mav.MAVLink_home_position_message(
            latitude=_i32(lat * 1e7),
            longitude=_i32(lon * 1e7),
            altitude=_i32(alt * 1000),
            x=hx,
            y=hy,
            z=hz,
            q=[1.0, 0.0, 0.0, 0.0],
            approach_x=0.0,
            approach_y=0.0,
            approach_z=0.0,
            time_usec=round(boot_s * 1e6),
        )

    def altitude(self, c: Commander, boot_s: float) -> MAVLinkMessage:
        s = c.state
        amsl = self.origin.alt_m - s.position_ned_m[2]
        rel = c.home_ned_m[2] - s.position_ned_m[2]
        return mav.MAVLink_altitude_message(
            time_usec=round(boot_s * 1e6),
            altitude_monotonic=amsl,
            altitude_amsl=amsl,
            altitude_local=-s.position_ned_m[2],
            altitude_relative=rel,
            altitude_terrain=math.nan,
            bottom_clearance=s.altitude_m,
        )

    def vfr_hud(self, c: Commander, boot_s: float) -> MAVLinkMessage:
        s = c.state
        vn, ve, vd = s.velocity_ned_m_s
        thr = 0 if not c.armed else round(100 * c.params.real("MPC_THR_HOVER"))
        return mav.MAVLink_vfr_hud_message(
            airspeed=math.hypot(vn, ve),
            groundspeed=math.hypot(vn, ve),
            heading=round(math.degrees(s.yaw_rad)) % 360,
            throttle=thr,
            alt=self.origin.alt_m - s.position_ned_m[2],
            climb=-vd,
        )

    def system_time(self, c: Commander, boot_s: float) -> MAVLinkMessage:
        unix_us = round(self._unix_time() * 1e6) if self._unix_time else 0
        return mav.MAVLink_system_time_message(
            time_unix_usec=unix_us, time_boot_ms=round(boot_s * 1000) & 0xFFFFFFFF
        )

    def rc_channels(self, c: Commander, boot_s: float) -> MAVLinkMessage:
        # A transmitter with centred sticks and the mode switch where the pilot left it.
        chans = [1500, 1500, 1500, 1500, 1000 if c.mode is Mode.POSCTL else 2000, 1500]
        chans += [0] * (18 - len(chans))
        rssi = 255 if c.rc_ok else 0
        return mav.MAVLink_rc_channels_message(
            round(boot_s * 1000), 6 if c.rc_ok else 0, *(chans if c.rc_ok else [0] * 18), rssi
        )

    def position_target_local_ned(self, c: Commander, boot_s: float) -> MAVLinkMessage | None:
        if not c.armed:
            return None
        v = c.command.velocity_ned_m_s
        ignore_pos_acc = 0b111 | 0b111000000
        return mav.MAVLink_position_target_local_ned_message(
            time_boot_ms=round(boot_s * 1000),
            coordinate_frame=mav.MAV_FRAME_LOCAL_NED,
            type_mask=ignore_pos_acc | 1024,  # velocity and yaw rate
            x=0.0,
            y=0.0,
            z=0.0,
            vx=v[0],
            vy=v[1],
            vz=v[2],
            afx=0.0,
            afy=0.0,
            afz=0.0,
            yaw=0.0,
            yaw_rate=c.command.yaw_rate_rad_s,
        )

    def autopilot_version(self, c: Commander, boot_s: float) -> MAVLinkMessage:
        major, minor, patch = PX4_VERSION
        version = (major << 24) | (minor << 16) | (patch << 8) | 0xFF  # 0xFF: release
        return mav.MAVLink_autopilot_version_message(
            capabilities=CAPABILITIES,
            flight_sw_version=version,
            middleware_sw_version=version,
            os_sw_version=0,
            board_version=0,
            flight_custom_version=list(b"a3dmock\x00"),
            middleware_custom_version=[0] * 8,
            os_custom_version=[0] * 8,
            vendor_id=0,
            product_id=0,
            uid=0xA3D0000000000001,
        )
