"""The mock autopilot as a real process, seen by a pymavlink ground station over UDP.

Each test starts its own ``a3d hil autopilot`` on free ports and waits on MAVLink
(heartbeats, acks, parameter values) with timeouts; nothing sleeps blindly.
"""

from __future__ import annotations

import math
import socket
import subprocess
import sys
import time
from collections.abc import Iterator

import pytest
import zmq

from a3d import msgs
from a3d.bus import Subscriber
from a3d.msgs.vehicle_pb2 import AutopilotFault
from a3d.topics import topic
from firmware_params import ParamType, load_params, shipped_path
from hil.autopilot.control import send_fault
from hil.autopilot.events import MavResult
from hil.autopilot.gcs import PymavlinkGcs, mode_of
from hil.autopilot.mavlink import mav
from hil.autopilot.params import FACTORY_TABLE
from hil.autopilot.process import MockAutopilotProcess
from hil.autopilot.px4_modes import Mode

pytestmark = pytest.mark.hil


@pytest.fixture
def mock() -> Iterator[MockAutopilotProcess]:
    with MockAutopilotProcess("--param", "COM_DISARM_PRFLT=-1") as m:
        yield m


@pytest.fixture
def gcs(mock: MockAutopilotProcess) -> Iterator[PymavlinkGcs]:
    g = PymavlinkGcs(f"udpin:127.0.0.1:{mock.offboard_port}")
    g.wait_heartbeat(10.0)
    yield g
    g.close()


def stream(gcs: PymavlinkGcs, seconds: float, rate_hz: float = 20.0) -> float:
    """Send zero body-velocity setpoints for ``seconds`` at ``rate_hz``, on deadlines;
    returns the monotonic time of the last one."""
    period = 1.0 / rate_hz
    t = time.monotonic()
    end = t + seconds
    sent = t
    while t < end:
        gcs.send_velocity_body(0.0, 0.0, 0.0, 0.0)
        sent = time.monotonic()
        t += period
        gcs.recv("NONE", max(0.0, t - time.monotonic()))  # reads (and records) while it waits
    return sent


def test_pymavlink_gcs_lists_every_parameter(mock: MockAutopilotProcess, gcs: PymavlinkGcs) -> None:
    params = gcs.params(timeout_s=10.0)
    factory = {p.name for p in load_params(FACTORY_TABLE)}
    shipped = {p.name: p for p in load_params(shipped_path())}
    assert set(params) == factory | set(shipped)
    assert {e.count for e in params.values()} == {len(params)}
    assert sorted(e.index for e in params.values()) == list(range(len(params)))
    for name, p in shipped.items():
        if name == "COM_DISARM_PRFLT":
            continue  # the fixture overrides it
        e = params[name]
        assert e.type is p.type and p.same_value(e.value), name
    # INT32 travels byte-wise: 5 arrives as 5, not as the float 7e-45 of its bytes.
    assert params["COM_OBL_RC_ACT"].value == 5 and params["SYS_AUTOSTART"].value == 4016
    by_name = gcs.read_param("MPC_XY_VEL_MAX")
    assert by_name is not None and by_name.value == pytest.approx(5.0)
    by_index = gcs.read_param(index=by_name.index)
    assert by_index is not None and by_index.name == "MPC_XY_VEL_MAX"
    echo = gcs.set_param("MPC_XY_VEL_MAX", 4.5, ParamType.REAL32)
    assert echo is not None and echo.value == pytest.approx(4.5)
    echo = gcs.set_param("COM_OBL_RC_ACT", 4, ParamType.INT32)
    assert echo is not None and echo.value == 4
    assert gcs.params()["COM_OBL_RC_ACT"].value == 4


def test_offboard_refused_without_setpoints(gcs: PymavlinkGcs) -> None:
    assert gcs.set_mode(Mode.OFFBOARD) == MavResult.DENIED
    gcs.send_velocity_body(0.0, 0.0, 0.0, 0.0)
    gcs.recv("NONE", 1.0)  # one setpoint, then silence for a second
    assert gcs.set_mode(Mode.OFFBOARD) == MavResult.DENIED
    stream(gcs, 0.5)
    assert gcs.set_mode(Mode.OFFBOARD) == MavResult.ACCEPTED
    gcs.wait_mode(Mode.OFFBOARD, 2.0)


@pytest.mark.parametrize(("code", "mode"), [(5, Mode.HOLD), (4, Mode.LAND)])
def test_offboard_loss_takes_com_obl_rc_act_after_com_of_loss_t(
    mock: MockAutopilotProcess, gcs: PymavlinkGcs, code: int, mode: Mode
) -> None:
    assert gcs.set_param("COM_OBL_RC_ACT", code, ParamType.INT32) is not None
    loss_t = gcs.read_param("COM_OF_LOSS_T")
    assert loss_t is not None and loss_t.value == pytest.approx(0.5)
    stream(gcs, 0.5)
    assert gcs.set_mode(Mode.OFFBOARD) == MavResult.ACCEPTED
    assert gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MavResult.ACCEPTED
    stopped = stream(gcs, 1.5)
    hb = gcs.heartbeats[-1]  # the last one heard while the stream was on
    assert mode_of(hb) is Mode.OFFBOARD and hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    changed = gcs.wait_mode(mode, 3.0)
    # The mock reports a mode change at once (PX4 would at its next 1 Hz heartbeat).
    assert 0.5 <= changed - stopped < 0.5 + 0.25


def test_bad_input_does_not_crash_it(mock: MockAutopilotProcess, gcs: PymavlinkGcs) -> None:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    addr = ("127.0.0.1", mock.offboard_local_port)
    for junk in (
        b"",
        b"\xfd",
        b"\xfd" + bytes(300),
        bytes(range(256)) * 4,
        b"\xfe\x05" + b"\x00" * 20,
    ):
        sock.sendto(junk, addr)
    # A valid frame of a message id the common dialect does not have.
    raw = bytearray(
        mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav.MAVLink(None, 255, 190))
    )
    raw[7:10] = (54321).to_bytes(3, "little")
    sock.sendto(bytes(raw), addr)
    sock.close()
    c = gcs.conn.mav
    ts, tc = gcs.target_system, gcs.target_component
    body = mav.MAV_FRAME_BODY_NED
    mask = 0b0000_0101_1100_0111
    for vals in ((math.nan, 0, 0, 0), (1e9, 0, 0, 0), (0, 0, 0, math.inf), (0, math.nan, 0, 0)):
        c.set_position_target_local_ned_send(
            0, ts, tc, body, mask, 0, 0, 0, vals[0], vals[1], vals[2], 0, 0, 0, 0, vals[3]
        )
    # NaN setpoints are not a stream: offboard stays refused.
    assert gcs.set_mode(Mode.OFFBOARD) == MavResult.DENIED
    # Commands in the wrong state, or unknown.
    assert gcs.command(mav.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == MavResult.TEMPORARILY_REJECTED
    assert gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, math.nan) == MavResult.DENIED
    assert gcs.command(31000) == MavResult.UNSUPPORTED
    assert gcs.command(mav.MAV_CMD_DO_SET_MODE, 1, 99, 0) == MavResult.DENIED
    gcs.recv("NONE", 0.5)
    assert any("Offboard setpoint ignored" in t for t in gcs.statustexts), gcs.statustexts
    assert mock.alive()
    gcs.wait_heartbeat(3.0)
    assert gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MavResult.ACCEPTED


def test_duplicate_command_retry_is_answered_not_executed(gcs: PymavlinkGcs) -> None:
    assert gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == MavResult.ACCEPTED
    assert gcs.command(mav.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == MavResult.ACCEPTED
    # MAVSDK resends after 0.5 s without an ACK, same parameters, confirmation + 1.
    assert (
        gcs.command(mav.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7), confirmation=1)
        == MavResult.ACCEPTED
    )
    gcs.recv("NONE", 1.0)  # let any second status text arrive
    texts = gcs.statustexts
    assert sum(t.startswith("Takeoff to") for t in texts) == 1, texts


def test_pose_topic_control_socket_and_mode_changes(
    mock: MockAutopilotProcess, gcs: PymavlinkGcs
) -> None:
    ctx = zmq.Context()
    sub: Subscriber[msgs.VehicleState] = Subscriber(
        ctx, mock.pose_endpoint, topic("/sim/vehicle_pose")
    )
    try:
        first = sub.recv(timeout_s=5.0)
        assert first is not None
        n, t0 = 0, time.monotonic()
        last = first
        while time.monotonic() - t0 < 1.0:
            m = sub.recv(timeout_s=1.0)
            assert m is not None
            n += 1
            last = m
        assert n >= 45  # 50 Hz, less what CONFLATE merges on a busy machine
        assert (
            last.sim_time_s > first.sim_time_s
            and last.flight_mode == msgs.FlightMode.FLIGHT_MODE_HOLD
        )
        reply = send_fault(
            mock.control_endpoint, AutopilotFault(kind=AutopilotFault.PILOT_TAKEOVER)
        )
        assert reply.accepted, reply.message
        gcs.wait_mode(Mode.POSCTL, 2.0)
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            m = sub.recv(timeout_s=0.5)
            if m is not None and m.flight_mode == msgs.FlightMode.FLIGHT_MODE_POSCTL:
                break
        else:
            pytest.fail("the pose topic never showed POSCTL")
        bad = send_fault(
            mock.control_endpoint,
            AutopilotFault(kind=AutopilotFault.LOW_BATTERY, battery_remaining_frac=3.0),
        )
        assert not bad.accepted and "0..1" in bad.message
    finally:
        sub.close()
        ctx.term()


def test_link_loss_silences_the_link(mock: MockAutopilotProcess, gcs: PymavlinkGcs) -> None:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "a3d.cli",
            "hil",
            "fault",
            "link_loss",
            # Long enough that the silence outlasts the CLI's own exit on a loaded
            # machine (the window below starts only once the subprocess has returned).
            "--duration-s",
            "3.0",
            "--control",
            mock.control_endpoint,
        ],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    gcs.recv("NONE", 0.2)  # drain what was in flight
    assert gcs.recv("HEARTBEAT", 0.6) is None
    gcs.wait_heartbeat(10.0)


def test_two_instances_fly_side_by_side() -> None:
    with MockAutopilotProcess(instance=1) as a, MockAutopilotProcess(instance=2) as b:
        ga, gb = (
            PymavlinkGcs(f"udpin:127.0.0.1:{a.offboard_port}"),
            PymavlinkGcs(f"udpin:127.0.0.1:{b.offboard_port}"),
        )
        try:
            ga.wait_heartbeat(10.0)
            gb.wait_heartbeat(10.0)
            assert (ga.target_system, gb.target_system) == (2, 3)
            assert ga.params()["MAV_SYS_ID"].value == 2
        finally:
            ga.close()
            gb.close()
