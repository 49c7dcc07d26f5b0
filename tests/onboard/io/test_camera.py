"""Camera sources: topic (real ZeroMQ), replay of a flight log, a video file via OpenCV."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import zmq

from a3d import msgs
from a3d.bus import Publisher
from a3d.errors import ConfigError
from a3d.flight_log import FlightLogWriter
from a3d.topics import topic
from onboard.io.camera import CameraError, open_camera
from onboard.io.camera.replay_camera import ReplayFinished


def _frame(seq: int, value: int, w: int = 64, h: int = 48) -> msgs.Frame:
    return msgs.Frame(
        timestamp_ns=time.monotonic_ns(),
        camera_id="sim",
        sequence=seq,
        encoding=msgs.Frame.Encoding.ENCODING_GRAY8,
        width_px=w,
        height_px=h,
        data=bytes([value]) * (w * h),
    )


def test_topic_camera_delivers_the_newest_frame_and_drops_bad_ones() -> None:
    async def run() -> None:
        ctx = zmq.Context()
        pub = Publisher(ctx, "tcp://127.0.0.1:*")
        cam = open_camera(f"topic:{pub.endpoint}")
        await cam.start()
        t = topic("/camera/frame")
        try:
            # Publish until the subscription is up (PUB/SUB drops until then).
            seq = 0
            deadline = time.monotonic() + 5
            while cam.latest is None and time.monotonic() < deadline:
                seq += 1
                pub.publish(t, _frame(seq, 10))
                await asyncio.sleep(0.01)
            assert cam.latest is not None
            bad = _frame(seq + 1, 0)
            bad.data = b"short"
            # depth-1 topic: conflation keeps only the newest, so wait for each in turn
            deadline = time.monotonic() + 5
            while cam.frames_rejected == 0 and time.monotonic() < deadline:
                pub.publish(t, bad)
                await asyncio.sleep(0.01)
            assert cam.frames_rejected >= 1
            pub.publish(t, _frame(seq + 2, 200))
            f = await cam.next_frame(after_sequence=seq + 1, timeout_s=5)
            assert f.sequence == seq + 2 and f.image.shape == (48, 64)
            assert int(f.image[0, 0]) == 200
            with pytest.raises(CameraError, match="no new frame"):
                await cam.next_frame(after_sequence=f.sequence, timeout_s=0.2)
        finally:
            await cam.close()
            pub.close()
            ctx.term()

    asyncio.run(run())


def test_replay_camera_hands_out_every_recorded_frame_in_order(tmp_path: Path) -> None:
    log = tmp_path / "f.mcap"
    w = FlightLogWriter(log)
    for i in range(5):
        img = np.full((32, 32), i * 40, np.uint8)
        w.write_image(1_000 + i, cv2.imencode(".png", img)[1].tobytes(), fmt="png")
    w.close()

    async def run() -> None:
        cam = open_camera(f"replay:{log}")
        await cam.start()
        seq, values = -1, []
        while True:
            try:
                f = await cam.next_frame(seq)
            except ReplayFinished:
                break
            values.append(int(f.image[0, 0]))
            assert f.capture_time_ns == 1_000 + f.sequence
            seq = f.sequence
        assert values == [0, 40, 80, 120, 160]  # PNG: exactly what was recorded
        await cam.close()

    asyncio.run(run())


def test_video_file_camera(tmp_path: Path) -> None:
    path = tmp_path / "v.avi"
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 100.0, (64, 48))
    for i in range(10):
        vw.write(np.full((48, 64, 3), i * 20, np.uint8))
    vw.release()

    async def run() -> None:
        cam = open_camera(f"file:{path}")
        await cam.start()
        f = await cam.next_frame(timeout_s=5)
        assert f.image.shape == (48, 64) and f.image.dtype == np.uint8
        # the file ends: the source says so instead of hanging the loop
        with pytest.raises(CameraError, match="stopped delivering"):
            for _ in range(100):
                f = await cam.next_frame(f.sequence, timeout_s=5)
        await cam.close()

    asyncio.run(run())


def test_bad_specs() -> None:
    with pytest.raises(ConfigError, match="needs KIND:ARG"):
        open_camera("webcam")
    with pytest.raises(ConfigError, match="unknown camera kind"):
        open_camera("usb:0")

    async def run() -> None:
        with pytest.raises(CameraError, match="cannot open camera"):
            await open_camera("file:/nonexistent.mp4").start()

    asyncio.run(run())
