"""A device, video file or GStreamer pipeline through OpenCV. Reads block, so they run on
a thread of their own; each frame is stamped with the monotonic clock when grabbed."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
from typing import Any

from onboard.io.camera.base import CameraError, CameraFrame, CameraSource, to_gray

log = logging.getLogger(__name__)


class OpenCvCamera(CameraSource):
    def __init__(self, kind: str, arg: str) -> None:
        super().__init__()
        self.kind, self.arg = kind, arg
        self.camera_id = f"{kind}:{arg}"
        self._cap: Any = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    async def start(self) -> None:
        import cv2

        if self.kind == "opencv":
            try:
                index = int(self.arg)
            except ValueError:
                raise CameraError(f"opencv camera needs a device index, got {self.arg!r}") from None
            cap = cv2.VideoCapture(index)
        elif self.kind == "gst":
            cap = cv2.VideoCapture(self.arg, cv2.CAP_GSTREAMER)
        else:
            cap = cv2.VideoCapture(self.arg)
        if not cap.isOpened():
            raise CameraError(f"cannot open camera {self.camera_id}")
        self._cap = cap
        loop = asyncio.get_running_loop()
        self._thread = threading.Thread(
            target=self._read_loop, args=(loop,), daemon=True, name=f"camera-{self.kind}"
        )
        self._thread.start()

    def _read_loop(self, loop: asyncio.AbstractEventLoop) -> None:
        seq = 0
        fps = self._cap.get(5) or 0.0  # CAP_PROP_FPS: pace files as a live camera would
        period = 1.0 / fps if self.kind == "file" and fps > 0 else 0.0
        next_t = time.monotonic()
        while not self._stop.is_set():
            ok, img = self._cap.read()
            stamp = time.monotonic_ns()
            if not ok:
                exc = CameraError(f"{self.camera_id} stopped delivering frames")
                asyncio.run_coroutine_threadsafe(self._fail(exc), loop)
                return
            try:
                gray = to_gray(img)
            except CameraError as exc:
                self.frames_rejected += 1
                log.warning("%s: %s", self.camera_id, exc)
                continue
            seq += 1
            frame = CameraFrame(gray, stamp, seq, self.camera_id)
            asyncio.run_coroutine_threadsafe(self._publish(frame), loop)
            if period:
                next_t += period
                self._stop.wait(max(0.0, next_t - time.monotonic()))

    async def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            await asyncio.to_thread(self._thread.join, 5.0)
        if self._cap is not None:
            with contextlib.suppress(Exception):
                self._cap.release()
