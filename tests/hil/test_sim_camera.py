"""The simulated camera: its pure core, and ``a3d hil camera`` as a real process."""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable

import numpy as np
import pytest
import zmq

from a3d import msgs
from a3d.bus import Publisher, Subscriber
from a3d.topics import topic
from hil.sim_camera import READY, SimCamera
from sim.world.appearance import Appearance
from sim.world.camera import CameraConfig, DronePose
from sim.world.renderer import Renderer
from sim.world.route_io import load_route

SMALL = CameraConfig(width_px=64, height_px=64)


def _state(n: float, e: float, d: float, yaw: float) -> msgs.VehicleState:
    return msgs.VehicleState(
        timestamp_ns=1, position_ned_m=msgs.Vector3(x=n, y=e, z=d), yaw_rad=yaw
    )


def test_core_waits_for_a_pose_then_numbers_frames() -> None:
    route = load_route("campus")
    core = SimCamera(Renderer(route, SMALL), Appearance.plain(), "cam7")
    assert core.frame(10) is None and core.pose_age_s(10) == math.inf
    assert not core.on_pose(_state(math.nan, 0.0, -2.5, 0.0), 20)
    assert not core.on_pose(msgs.VehicleState(yaw_rad=0.0), 20)  # no position at all
    assert core.on_pose(_state(10.0, 0.0, -2.5, 0.0), 1_000)
    a, b = core.frame(2_000), core.frame(3_000)
    assert a is not None and b is not None
    assert (a.sequence, b.sequence) == (0, 1)
    assert a.timestamp_ns == 2_000 and a.camera_id == "cam7"
    assert a.encoding == msgs.Frame.Encoding.ENCODING_GRAY8
    assert (a.width_px, a.height_px, len(a.data)) == (64, 64, 64 * 64)
    expected = Renderer(route, SMALL).render(DronePose(10.0, 0.0, -2.5, 0.0), Appearance.plain())
    assert np.frombuffer(a.data, np.uint8).reshape(64, 64).tobytes() == expected.tobytes()
    assert core.pose_age_s(1_000 + 500_000_000) == pytest.approx(0.5)


def test_core_keeps_a_grounded_camera_above_the_ground() -> None:
    core = SimCamera(Renderer(load_route("campus"), SMALL), Appearance.plain())
    assert core.on_pose(_state(10.0, 0.0, 0.0, 0.0), 0)  # on the ground, before take-off
    assert core.frame(1) is not None


def _wait(pred: Callable[[], bool], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(0.01)


@pytest.mark.hil
def test_camera_process_publishes_frames_from_poses() -> None:
    ctx = zmq.Context()
    pose_pub = Publisher(ctx, "tcp://127.0.0.1:*")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "a3d.cli",
            "hil",
            "camera",
            "--route",
            "campus",
            "--pose-endpoint",
            pose_pub.endpoint,
            "--frame-endpoint",
            "tcp://127.0.0.1:*",
            "--rate-hz",
            "30",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    lines: list[str] = []

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    sub: Subscriber[msgs.Frame] | None = None
    publishing = threading.Event()
    stop_poses = threading.Event()

    def poses() -> None:
        # The mock autopilot's role: a pose at 50 Hz, the drone hovering over s = 20 m.
        while not stop_poses.is_set():
            if publishing.is_set():
                pose_pub.publish(topic("/sim/vehicle_pose"), _state(20.0, 0.0, -2.5, 0.0))
            time.sleep(0.02)

    feeder = threading.Thread(target=poses, daemon=True)
    feeder.start()
    try:
        _wait(lambda: any(READY in x for x in lines), 30.0, "the camera's ready line")
        ready = next(x for x in lines if READY in x)
        endpoint = ready.split(" on ")[1].split(",")[0]
        sub = Subscriber(ctx, endpoint, topic("/camera/frame"))
        _wait(
            lambda: any("waiting for /sim/vehicle_pose" in x for x in lines),
            10.0,
            "the camera to say it waits for poses",
        )
        assert sub.recv(timeout_s=0.3) is None, "no frames before the first pose"

        publishing.set()
        frames: list[msgs.Frame] = []
        deadline = time.monotonic() + 20.0
        while len(frames) < 15 and time.monotonic() < deadline:
            f = sub.recv(timeout_s=1.0)
            if f is not None:
                frames.append(f)
        assert len(frames) == 15, f"only {len(frames)} frames arrived"
        seq = [f.sequence for f in frames]
        assert np.all(np.diff(seq) > 0), seq
        stamps = np.array([f.timestamp_ns for f in frames])
        assert np.all(np.diff(stamps) > 0)
        # Loose: a shared machine may be busy, but 30 Hz must not be 10 or 100.
        assert 20e6 < float(np.median(np.diff(stamps))) < 50e6
        img = np.frombuffer(frames[-1].data, np.uint8).reshape(448, 448)
        assert frames[-1].encoding == msgs.Frame.Encoding.ENCODING_GRAY8
        expected = Renderer(load_route("campus")).render(DronePose(20.0, 0.0, -2.5, 0.0))
        assert np.array_equal(img, expected), "the frame is the render of the published pose"

        # Poses stop: frames go on from the last pose, with one warning.
        publishing.clear()
        _wait(lambda: any("rendering the last pose" in x for x in lines), 10.0, "the warning")
        later = [sub.recv(timeout_s=1.0) for _ in range(5)]
        assert all(f is not None for f in later)
        assert later[-1] is not None and later[-1].sequence > frames[-1].sequence
        assert sum("rendering the last pose" in x for x in lines) == 1
    finally:
        stop_poses.set()
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=15.0)
        reader.join(timeout=5.0)
        if sub is not None:
            sub.close()
        pose_pub.close()
        ctx.term()
    assert rc == 0, "".join(lines)
    assert any("a3d hil camera stopped:" in x for x in lines), "".join(lines)


@pytest.mark.hil
def test_camera_process_names_a_bad_endpoint_and_exits() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "a3d.cli", "hil", "camera", "--frame-endpoint", "bogus://x"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    assert "--frame-endpoint" in done.stderr and "'bogus://x'" in done.stderr
    assert "Traceback" not in done.stderr
