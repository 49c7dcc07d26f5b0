"""The mock's pure core in virtual time: modes, arming, offboard rules, failsafes, faults,
parameter encoding, setpoint decoding, streams and the command protocol."""

from __future__ import annotations

import logging
import math
import struct
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from a3d.errors import ConfigError
from a3d.geo import GeoOrigin
from a3d.msgs.vehicle_pb2 import AutopilotFault
from firmware_params import ParamType, out_of_range, shipped_path
from hil.autopilot.commander import Commander
from hil.autopilot.events import LandedState, MavResult
from hil.autopilot.faults import FaultSchedule, parse_fault_spec
from hil.autopilot.mavlink import MAVLink, mav
from hil.autopilot.params import ParamTable, decode_value, encode_value
from hil.autopilot.protocol import Protocol
from hil.autopilot.px4_modes import Mode, decode_custom_mode, encode_custom_mode, mode_from_main_sub
from hil.autopilot.setpoints import SetpointRejected, decode_local_ned
from hil.autopilot.streams import LinkStreams, StreamSchedule
from hil.autopilot.telemetry import ONBOARD_RATES_HZ, Telemetry
from hil.autopilot.vehicle import MockPx4
from sim.dynamics import Multirotor

ORIGIN = GeoOrigin(47.397742, 8.545594, 488.0)
BODY_VEL_MASK = 0b0000_0101_1100_0111


def make_px4(*overrides: str, schedule: FaultSchedule | None = None) -> MockPx4:
    params = ParamTable.load(shipped_path(), overrides=list(overrides))
    return MockPx4(params, Multirotor(), ORIGIN, schedule=schedule)


def cmdr(px4: MockPx4) -> Commander:
    assert px4.commander is not None
    return px4.commander


def run(
    px4: MockPx4, until_s: float, dt: float = 0.01, setpoint_every: float | None = None
) -> None:
    """Step the simulation; optionally stream a zero body-velocity setpoint."""
    t = px4.t_s
    next_sp = t
    while t < until_s - 1e-9:
        t = min(until_s, t + dt)
        if setpoint_every is not None and t >= next_sp:
            feed_setpoint(px4, t, (0.0, 0.0, 0.0))
            next_sp = t + setpoint_every
        px4.step(t)


def feed_setpoint(
    px4: MockPx4, t: float, v: tuple[float, float, float], yaw_rate: float = 0.0
) -> None:
    c = cmdr(px4)
    s = c.state
    sp = decode_local_ned(
        received_s=t,
        frame=mav.MAV_FRAME_BODY_NED,
        type_mask=BODY_VEL_MASK,
        position=(0.0, 0.0, 0.0),
        velocity=v,
        yaw=0.0,
        yaw_rate=yaw_rate,
        vehicle_position_ned_m=s.position_ned_m,
        vehicle_yaw_rad=s.yaw_rad,
    )
    px4.step(t)
    c.offboard_setpoint(sp)


def take_off(px4: MockPx4, alt: float = 2.5) -> None:
    c = cmdr(px4)
    assert c.arm_disarm(True, force=False).result is MavResult.ACCEPTED
    assert c.takeoff(math.nan, ORIGIN.alt_m).result is MavResult.ACCEPTED
    run(px4, px4.t_s + 8.0)
    assert c.mode is Mode.HOLD and c.state.altitude_m == pytest.approx(2.5, abs=0.15)


# --- modes and parameters -------------------------------------------------------------------


@given(st.sampled_from(list(Mode)))
def test_custom_mode_round_trip(mode: Mode) -> None:
    main, sub = decode_custom_mode(mode.custom_mode)
    assert mode_from_main_sub(main, sub) is mode
    assert encode_custom_mode(6) == 6 << 16  # OFFBOARD, as MAVSDK decodes it


def _not_signalling_nan(v: int) -> bool:
    # An int32 whose bytes spell a signalling NaN cannot pass through a Python float (it
    # is quietened); pymavlink shares the limit. No PX4 parameter takes such a value.
    bits = v & 0xFFFFFFFF
    return not ((bits >> 23) & 0xFF == 0xFF and bits & 0x7FFFFF and not bits & 0x400000)


@given(st.integers(-(2**31), 2**31 - 1).filter(_not_signalling_nan))
def test_int32_travels_bytewise(v: int) -> None:
    wire = encode_value(v, ParamType.INT32)
    # The wire float holds the integer's bytes, not its value (PX4, not ArduPilot).
    assert struct.pack("<f", wire) == struct.pack("<i", v)
    assert decode_value(wire, ParamType.INT32) == v


@given(st.floats(-1e6, 1e6, allow_nan=False))
def test_real32_round_trip(v: float) -> None:
    assert decode_value(encode_value(v, ParamType.REAL32), ParamType.REAL32) == pytest.approx(
        v, rel=1e-6, abs=1e-30
    )


def test_param_table_loads_overrides_and_refuses_bad_sets() -> None:
    t = ParamTable.load(shipped_path(), overrides=["MPC_XY_VEL_MAX=7"])
    assert t.real("MPC_XY_VEL_MAX") == 7.0
    assert t.integer("COM_OBL_RC_ACT") == 5  # from the A3D file over the factory 0
    names = [p.name for p in t]
    assert names == sorted(names) and t.by_index(t.index_of("CP_DIST")).name == "CP_DIST"  # type: ignore[union-attr]
    assert not t.set("COM_OF_LOSS_T", math.nan).ok
    assert not t.set("COM_OF_LOSS_T", 1, ParamType.INT32).ok
    with pytest.raises(ConfigError, match="no parameter NOPE"):
        ParamTable.load(overrides=["NOPE=1"])
    with pytest.raises(ConfigError, match="not a valid INT32"):
        ParamTable.load(overrides=["COM_OBL_RC_ACT=1.5"])


def test_out_of_range_values_refused_where_configured_stored_over_mavlink_as_px4(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    with pytest.raises(ConfigError, match=r"MPC_XY_VEL_MAX = -50 is outside PX4's range \[0, 20\]"):
        ParamTable.load(overrides=["MPC_XY_VEL_MAX=-50"])
    f = tmp_path / "fast.params"
    f.write_text("1\t1\tMPC_XY_VEL_MAX\t25\t9\n")
    with pytest.raises(ConfigError, match=rf"{f}:1: .*outside PX4's range"):
        ParamTable.load(f)
    t = ParamTable.load(shipped_path())
    with caplog.at_level(logging.WARNING, logger="hil.autopilot.params"):
        r = t.set("MPC_XY_VEL_MAX", -50.0)
    assert r.ok and t.real("MPC_XY_VEL_MAX") == -50.0  # PX4's firmware stores it too
    assert "outside PX4's range [0, 20]" in r.warning and "QGroundControl" in caplog.text
    assert t.set("MPC_XY_VEL_MAX", 12.0).warning == ""
    for p in t:  # the factory table and the shipped file are within PX4's ranges
        assert out_of_range(p.name, p.value) is None, p.name


# --- setpoints -------------------------------------------------------------------------------


def test_body_setpoint_is_rotated_by_the_yaw_of_its_arrival() -> None:
    sp = decode_local_ned(
        received_s=0.0,
        frame=mav.MAV_FRAME_BODY_NED,
        type_mask=BODY_VEL_MASK,
        position=(0, 0, 0),
        velocity=(2.0, 0.0, -0.5),
        yaw=0.0,
        yaw_rate=0.3,
        vehicle_position_ned_m=(0, 0, 0),
        vehicle_yaw_rad=math.pi / 2,
    )
    assert sp.velocity_ned_m_s == pytest.approx((0.0, 2.0, -0.5), abs=1e-9)
    assert sp.yaw_rate_rad_s == 0.3 and sp.yaw_rad is None


@pytest.mark.parametrize(
    ("velocity", "yaw_rate", "frame", "mask", "why"),
    [
        ((math.nan, 0, 0), 0.0, mav.MAV_FRAME_BODY_NED, BODY_VEL_MASK, "not finite"),
        ((0, 0, 0), math.inf, mav.MAV_FRAME_BODY_NED, BODY_VEL_MASK, "not finite"),
        ((500.0, 0, 0), 0.0, mav.MAV_FRAME_BODY_NED, BODY_VEL_MASK, "out of range"),
        ((0, 0, 0), 0.0, mav.MAV_FRAME_GLOBAL, BODY_VEL_MASK, "frame"),
        ((0, 0, 0), 0.0, mav.MAV_FRAME_BODY_NED, 0b111111111, "not supported"),
    ],
)
def test_bad_setpoints_are_rejected(
    velocity: tuple[float, float, float], yaw_rate: float, frame: int, mask: int, why: str
) -> None:
    with pytest.raises(SetpointRejected, match=why):
        decode_local_ned(
            received_s=0.0,
            frame=frame,
            type_mask=mask,
            position=(0, 0, 0),
            velocity=velocity,
            yaw=0.0,
            yaw_rate=yaw_rate,
            vehicle_position_ned_m=(0, 0, 0),
            vehicle_yaw_rad=0.0,
        )


# --- the commander -------------------------------------------------------------------------


def test_takeoff_hold_land_and_auto_disarm() -> None:
    px4 = make_px4()
    c = cmdr(px4)
    assert c.takeoff(math.nan, ORIGIN.alt_m).result is MavResult.TEMPORARILY_REJECTED  # disarmed
    take_off(px4)
    assert c.landed_state is LandedState.IN_AIR
    assert c.arm_disarm(False, force=False).result is MavResult.DENIED  # in the air
    assert c.land().result is MavResult.ACCEPTED
    run(px4, px4.t_s + 6.0)
    assert c.state.on_ground and not c.armed  # COM_DISARM_LAND = 0.5 s after touchdown


def test_offboard_is_refused_without_a_stream() -> None:
    px4 = make_px4()
    c = cmdr(px4)
    off = Mode.OFFBOARD
    assert c.set_mode(1, off.main, off.sub).result is MavResult.DENIED  # never a setpoint
    feed_setpoint(px4, 1.0, (0, 0, 0))
    run(px4, 1.8)
    assert c.set_mode(1, off.main, off.sub).result is MavResult.DENIED  # one, 0.8 s ago
    run(px4, 3.0, setpoint_every=0.05)
    assert c.set_mode(1, off.main, off.sub).result is MavResult.ACCEPTED
    assert c.mode is Mode.OFFBOARD


@pytest.mark.parametrize(("code", "mode"), [(0, Mode.POSCTL), (4, Mode.LAND), (5, Mode.HOLD)])
def test_offboard_loss_takes_com_obl_rc_act_after_com_of_loss_t(code: int, mode: Mode) -> None:
    px4 = make_px4(f"COM_OBL_RC_ACT={code}", "COM_OF_LOSS_T=0.8", "COM_FAIL_ACT_T=0")
    c = cmdr(px4)
    take_off(px4)
    run(px4, px4.t_s + 1.0, setpoint_every=0.05)
    assert c.request_mode(Mode.OFFBOARD, "test").result is MavResult.ACCEPTED
    run(px4, px4.t_s + 1.0, setpoint_every=0.05)
    last = c.last_setpoint_s
    run(px4, last + 0.79)
    assert c.mode is Mode.OFFBOARD
    run(px4, last + 0.82)
    assert c.mode is mode
    assert c.mode_changes[-1].reason == "failsafe: offboard signal lost"


def test_failsafe_rtl_waits_com_fail_act_t_in_hold() -> None:
    px4 = make_px4("COM_OBL_RC_ACT=3", "COM_FAIL_ACT_T=2")
    c = cmdr(px4)
    take_off(px4)
    run(px4, px4.t_s + 1.0, setpoint_every=0.05)
    c.request_mode(Mode.OFFBOARD, "test")
    t0 = px4.t_s
    run(px4, t0 + 1.0)  # COM_OF_LOSS_T 0.5 s: lost
    assert c.mode is Mode.HOLD and c.pending is not None
    run(px4, t0 + 2.4)
    assert c.mode is Mode.HOLD
    run(px4, t0 + 2.7)
    assert c.mode is Mode.RTL


def test_arming_checks() -> None:
    px4 = make_px4()
    c = cmdr(px4)
    c.set_gps(False)
    assert c.arm_disarm(True, force=False).result is MavResult.DENIED  # COM_ARM_WO_GPS = 0
    assert c.arm_disarm(True, force=True).result is MavResult.ACCEPTED  # forced: no checks
    assert c.arm_disarm(False, force=False).result is MavResult.ACCEPTED
    c.set_gps(True)
    px4.battery.set_remaining(0.05)
    assert c.arm_disarm(True, force=False).result is MavResult.DENIED
    px4.battery.set_remaining(0.9)
    c.request_mode(Mode.RTL, "test")
    assert c.arm_disarm(True, force=False).result is MavResult.DENIED  # not in RTL
    c.request_mode(Mode.HOLD, "test")
    assert c.arm_disarm(True, force=False).result is MavResult.ACCEPTED
    run(px4, px4.t_s + 10.5)
    assert not c.armed  # COM_DISARM_PRFLT: armed 10 s without taking off


def test_kill_in_the_air_drops_the_vehicle() -> None:
    px4 = make_px4()
    c = cmdr(px4)
    take_off(px4)
    # What MAVSDK's arm_force() really sends: COMPONENT_ARM_DISARM(0, 21196).
    assert c.arm_disarm(False, force=True).result is MavResult.ACCEPTED
    run(px4, px4.t_s + 3.0)
    assert c.state.on_ground and c.state.touchdown_speed_m_s > 2.5
    assert any("Crash" in s.text for s in c.statustexts)


def test_low_battery_returns_then_lands() -> None:
    px4 = make_px4("COM_FAIL_ACT_T=0")
    c = cmdr(px4)
    take_off(px4)
    px4.inject(
        AutopilotFault(kind=AutopilotFault.LOW_BATTERY, battery_remaining_frac=0.06), px4.t_s
    )
    run(px4, px4.t_s + 0.1)
    assert c.mode is Mode.RTL  # COM_LOW_BAT_ACT 3: return at critical
    px4.battery.set_remaining(0.04)
    run(px4, px4.t_s + 0.1)
    assert c.mode is Mode.LAND  # ... and land at emergency


def test_gps_loss_descends_and_geofence_returns() -> None:
    px4 = make_px4("GF_MAX_HOR_DIST=5", "COM_FAIL_ACT_T=0")
    c = cmdr(px4)
    take_off(px4)
    c.reposition(20.0, 0.0, -2.5, math.nan)
    run(px4, px4.t_s + 8.0)
    assert c.mode is Mode.RTL and c.mode_changes[-1].reason == "failsafe: geofence breached"
    px4.inject(AutopilotFault(kind=AutopilotFault.GPS_LOSS), px4.t_s)
    run(px4, px4.t_s + 0.1)
    assert c.mode is Mode.LAND and not c.position_valid


def test_pilot_takeover_and_rc_loss() -> None:
    px4 = make_px4()
    c = cmdr(px4)
    take_off(px4)
    run(px4, px4.t_s + 1.0, setpoint_every=0.05)
    c.request_mode(Mode.OFFBOARD, "test")
    out = px4.inject(AutopilotFault(kind=AutopilotFault.PILOT_TAKEOVER), px4.t_s)
    assert out.result is MavResult.ACCEPTED and c.mode is Mode.POSCTL
    px4.inject(AutopilotFault(kind=AutopilotFault.RC_LOSS, duration_s=5), px4.t_s)
    run(px4, px4.t_s + 1.0)
    assert c.mode is Mode.HOLD  # NAV_RCL_ACT 2 (Return) after COM_FAIL_ACT_T in Hold
    run(px4, px4.t_s + 5.0)
    assert c.mode is Mode.RTL


def test_reboot_in_flight_falls_and_boots_disarmed() -> None:
    px4 = make_px4()
    take_off(px4)
    px4.inject(AutopilotFault(kind=AutopilotFault.REBOOT, duration_s=2.0), px4.t_s)
    assert not px4.up
    run(px4, px4.t_s + 1.5)
    assert px4.airframe.state.on_ground and not px4.up
    run(px4, px4.t_s + 1.0)
    assert px4.up and px4.boots == 2 and not cmdr(px4).armed


def test_fault_specs() -> None:
    f = parse_fault_spec("link_loss@air+5:3/offboard")
    assert (
        f.after_takeoff and f.at_s == 5 and f.fault.duration_s == 3 and f.fault.link == "offboard"
    )
    assert parse_fault_spec("low_battery@12").fault.battery_remaining_frac == pytest.approx(0.06)
    for bad in (
        "nope@1",
        "takeover",
        "takeover@x",
        "takeover@1:3",
        "gps_loss@1/x",
        "low_battery@1:2",
    ):
        with pytest.raises(ConfigError, match="--fault"):
            parse_fault_spec(bad)
    px4 = make_px4(schedule=FaultSchedule([parse_fault_spec("gps_loss@air+1:2")]))
    c = cmdr(px4)
    c.arm_disarm(True, force=False)
    c.takeoff(math.nan, ORIGIN.alt_m)
    run(px4, 0.5)
    assert c.gps_ok and px4.first_takeoff_s is not None
    run(px4, px4.first_takeoff_s + 1.05)
    assert not c.gps_ok and c.mode is Mode.LAND  # no position: descend
    assert any("scheduled gps_loss@air+1:2" in text for _, text in px4.fault_log)
    run(px4, px4.first_takeoff_s + 3.05)
    assert c.gps_ok


# --- streams and protocol ------------------------------------------------------------------


def test_stream_schedule_keeps_absolute_deadlines() -> None:
    s = StreamSchedule({1: 10.0}, {1, 2})
    sent = sum(len(s.due(k * 0.001)) for k in range(1000))
    assert sent == 10
    assert s.set_interval_us(2, 50_000) and not s.set_interval_us(99, 1000)
    assert s.set_interval_us(1, -1) and s.interval_us(1) == -1


def _protocol() -> tuple[Protocol, MockPx4]:
    px4 = make_px4()
    tel = Telemetry(ORIGIN)
    links = {"offboard": LinkStreams("offboard", StreamSchedule(ONBOARD_RATES_HZ, tel.builders))}
    return Protocol(px4, tel, links, sys_id=1), px4


def _decode(msg: object) -> object:
    """Through bytes and back, as on a wire."""
    tx = MAVLink(None, srcSystem=255, srcComponent=190)
    data = msg.pack(tx)  # type: ignore[attr-defined]
    return MAVLink(None).parse_buffer(data)[0]


def test_a_retried_command_is_not_executed_twice() -> None:
    proto, px4 = _protocol()
    px4.step(0.1)
    takeoff = mav.MAVLink_command_long_message(
        1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
    )
    acks = [r.msg for r in proto.handle(_decode(takeoff), "offboard", 0.2)]  # type: ignore[arg-type]
    assert acks[0].result == MavResult.ACCEPTED
    assert proto.counters.commands == 1
    retry = mav.MAVLink_command_long_message(
        1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, 1, 0, 0, 0, 0, 0, 0
    )
    acks = [r.msg for r in proto.handle(_decode(retry), "offboard", 0.7)]  # type: ignore[arg-type]
    assert acks[0].get_type() == "COMMAND_ACK" and acks[0].result == MavResult.ACCEPTED
    assert proto.counters.commands == 1 and proto.counters.command_retries == 1
    armed = [s.text for s in cmdr(px4).statustexts if s.text.startswith("Armed")]
    assert len(armed) == 1


def test_unknown_commands_bad_bytes_and_foreign_targets() -> None:
    proto, px4 = _protocol()
    m = mav.MAVLink_command_long_message(1, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = proto.handle(_decode(m), "offboard", 0.1)[0].msg  # type: ignore[arg-type]
    assert ack.result == MavResult.UNSUPPORTED
    other = mav.MAVLink_command_long_message(
        7, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0
    )
    assert proto.handle(_decode(other), "offboard", 0.2) == []  # type: ignore[arg-type]
    nan_mode = mav.MAVLink_command_long_message(
        1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, math.nan, 0, 0, 0, 0, 0
    )
    assert proto.handle(_decode(nan_mode), "offboard", 0.3)[0].msg.result == MavResult.DENIED  # type: ignore[arg-type]
    parser = MAVLink(None)
    parser.robust_parsing = True
    for junk in parser.parse_buffer(b"\xfd\x09\x00\x00\x00\x01\x01\xff\xff\xff" + bytes(20)) or []:
        assert proto.handle(junk, "offboard", 0.4) == []
    assert proto.counters.bad_data >= 1 and not cmdr(px4).armed
