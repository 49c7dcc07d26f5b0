"""``a3d onboard record``: a demonstration a scripted pilot flies on the mock PX4, logged
by the record-only app over real sockets (MAVSDK on the offboard link, the simulated
camera's topic), commanding nothing; then labelled by ``a3d model dataset --from-log``."""

from __future__ import annotations

import asyncio
import json
import math
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from a3d import msgs
from a3d.cli import main
from a3d.errors import ConfigError
from a3d.flight_log import FlightLogReader
from hil.autopilot.gcs import PymavlinkGcs
from hil.autopilot.mavlink import mav
from hil.autopilot.process import MockAutopilotProcess
from hil.autopilot.px4_modes import Mode
from hil.autopilot.server import read_setpoint_trace
from hil.scenario.processes import free_port
from onboard.io.recorder import (
    PILOT_SETPOINT_TOPIC,
    FlightEnd,
    RecordConfig,
    Recorder,
    pilot_setpoint,
)

LOCAL_NED, BODY_NED = 1, 8
VELOCITY_AND_YAW_RATE = 0b111 | 0b111000000 | 1024


def test_a_local_setpoint_is_turned_into_the_body_frame() -> None:
    east: dict[str, float] = {"type_mask": VELOCITY_AND_YAW_RATE, "coordinate_frame": LOCAL_NED}
    east |= {"vx": 0.0, "vy": 2.0, "vz": -0.5, "yaw_rate": 0.3}
    sp = pilot_setpoint(east, math.pi / 2, 7)  # heading east: all of it forward
    assert sp is not None and sp.timestamp_ns == 7
    assert (sp.forward_m_s, sp.right_m_s) == pytest.approx((2.0, 0.0), abs=1e-12)
    assert (sp.down_m_s, sp.yaw_rate_rad_s, sp.decision_capture_time_ns) == (-0.5, 0.3, 0)
    sp = pilot_setpoint(east, 0.0, 7)  # heading north: it is to the right
    assert sp is not None and (sp.forward_m_s, sp.right_m_s) == pytest.approx((0.0, 2.0))
    assert pilot_setpoint(east, None, 7) is None  # no heading yet: no body frame
    body = {**east, "coordinate_frame": BODY_NED}
    sp = pilot_setpoint(body, None, 7)
    assert sp is not None and (sp.forward_m_s, sp.right_m_s) == (0.0, 2.0)
    assert pilot_setpoint({**east, "type_mask": 0b111 << 3}, 0.0, 7) is None  # no velocity
    sp = pilot_setpoint({**east, "type_mask": 0b111 | (0b111 << 6) | (1 << 11)}, 0.0, 7)
    assert sp is not None and math.isnan(sp.yaw_rate_rad_s)


def test_the_flight_ends_once_flown_and_down_and_disarmed() -> None:
    end = FlightEnd()
    assert not end.update(False, False)  # on the ground before take-off: not yet
    assert not end.update(False, True)
    assert not end.update(True, True)
    assert not end.update(False, True)  # landed, still armed
    assert end.update(False, False)


def test_a_demonstration_needs_its_frames() -> None:
    with pytest.raises(ConfigError, match="needs its frames"):
        RecordConfig(log_frames="none")


async def _until(pred: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        await asyncio.sleep(0.02)


def _fly_by_sticks(gcs_port: int) -> list[str]:
    """The scripted pilot on the ground station's link: arm, take off, fly forward and
    turn right in Position mode by MAVLink joystick, land; returns what it saw."""
    g = PymavlinkGcs(f"udpin:127.0.0.1:{gcs_port}")
    seen = []
    try:
        g.wait_heartbeat(10.0)
        assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
        nan = math.nan
        takeoff = g.command(
            mav.MAV_CMD_NAV_TAKEOFF, nan, 0, 0, nan, nan, nan, nan
        )  # MIS_TAKEOFF_ALT
        assert takeoff == mav.MAV_RESULT_ACCEPTED
        g.wait_mode(Mode.HOLD, 15.0)  # the take-off's end
        seen.append("hold")
        assert g.set_mode(Mode.POSCTL) == mav.MAV_RESULT_ACCEPTED
        t = time.monotonic()
        end = t + 12.0
        while t < end:  # 20 Hz: sticks half forward, a little yaw right, throttle centred
            # (PX4's 10% dead zone: 15% yaw is 18 deg/s, a 120 deg bend over the 12 s)
            g.conn.mav.manual_control_send(g.target_system, 500, 0, 500, 150, 0)
            t += 0.05
            g.recv("NONE", max(0.0, t - time.monotonic()))
        seen.append("flown")
        assert g.set_mode(Mode.LAND) == mav.MAV_RESULT_ACCEPTED
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            _mode, armed = g.mode(3.0)
            if not armed:
                seen.append("disarmed")
                break
    finally:
        g.close()
    return seen


@pytest.mark.hil
def test_a_scripted_pilots_flight_is_recorded_and_becomes_a_dataset(tmp_path: Path) -> None:
    trace = tmp_path / "setpoints.bin"
    # The shipped parameters take RC only; the scripted pilot's sticks are a MAVLink
    # joystick, which PX4 takes with COM_RC_IN_MODE 3 (RC or joystick).
    fast = ("--param", "MPC_TKO_SPEED=3", "--param", "MPC_LAND_SPEED=1.5")
    joystick = ("--param", "COM_RC_IN_MODE=3")
    mock = MockAutopilotProcess(*fast, *joystick, "--setpoint-trace", str(trace), gcs=True).start()
    frame_endpoint = f"tcp://127.0.0.1:{free_port(socket.SOCK_STREAM)}"
    camera = subprocess.Popen(
        [
            *(sys.executable, "-m", "a3d.cli", "hil", "camera", "--route", "campus"),
            *("--pose-endpoint", mock.pose_endpoint, "--frame-endpoint", frame_endpoint),
            *("--rate-hz", "10"),
        ],
        stdout=subprocess.DEVNULL,
        stderr=(tmp_path / "camera.txt").open("w"),
    )
    log = tmp_path / "demo.mcap"
    cfg = RecordConfig(
        connect_url=mock.url,
        camera=f"topic:{frame_endpoint}",
        log_path=log,
        max_frame_rate_hz=10.0,
        record=(("/sim/vehicle_pose", mock.pose_endpoint),),
        max_s=90.0,
    )
    rec = Recorder(cfg)

    async def demonstration() -> tuple[int, list[str]]:
        run = asyncio.create_task(rec.run())
        await _until(
            lambda: (
                rec.stats.frames >= 3
                and rec.vehicle is not None
                and getattr(rec.vehicle, "ned", None) is not None
                and rec.vehicle.ned.value is not None
            ),
            60.0,
            "the recorder's first frames and telemetry",
        )
        seen = await asyncio.to_thread(_fly_by_sticks, mock.gcs_port)
        code = await asyncio.wait_for(run, 30.0)  # it stops by itself once disarmed
        return code, seen

    try:
        code, seen = asyncio.run(demonstration())
    finally:
        camera.terminate()
        camera.wait(10)
        mock.stop()
    assert seen == ["hold", "flown", "disarmed"]
    assert code == 0 and rec.stats.exit_reason == "the vehicle flew and is down and disarmed"
    # It commanded nothing: the autopilot received no setpoint at all.
    assert len(read_setpoint_trace(trace)) == 0

    reader = FlightLogReader(log)
    topics = {r.topic for r in reader.messages()}
    assert {"/camera/image", "/vehicle/state", "/vehicle/mode", PILOT_SETPOINT_TOPIC} <= topics
    modes = [r.msg.current for r in reader.messages("/vehicle/mode")]  # type: ignore[attr-defined]
    FM = msgs.FlightMode
    for m in (FM.FLIGHT_MODE_TAKEOFF, FM.FLIGHT_MODE_POSCTL, FM.FLIGHT_MODE_LAND):
        assert m in modes
    assert FM.FLIGHT_MODE_OFFBOARD not in modes
    # The pilot's sticks, as PX4 reports its setpoint: forward and turning right in POSCTL.
    sps = [r.msg for r in reader.messages(PILOT_SETPOINT_TOPIC)]
    flying = [s for s in sps if s.forward_m_s > 1.0]  # type: ignore[attr-defined]
    assert len(flying) >= 10
    assert np.median([s.yaw_rate_rad_s for s in flying]) > 0.05  # type: ignore[attr-defined]
    assert abs(float(np.median([s.right_m_s for s in flying]))) < 0.5  # type: ignore[attr-defined]
    frames = sum(1 for _ in reader.messages("/camera/image"))
    assert frames == rec.stats.frames >= 40

    # The demonstration is a dataset: labelled on the track it flew itself.
    out = tmp_path / "ds"
    assert main(["model", "dataset", "--from-log", str(log), "--out", str(out)]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["frames"] > 10
    steering = np.concatenate(
        [np.load(p)["steering_rad"] for p in sorted((out / "train").glob("*.npz"))]
    )
    assert np.median(steering) > 0.05  # the bend it flew is to the right
