"""Frames from the ``/camera/frame`` topic: the HIL camera, or any camera driver process
that publishes the ``a3d.msgs.Frame`` contract. The drone never imports the simulator:
this is the same path a real driver process would take.

Capture times are the publisher's monotonic clock, so publisher and drone must share a
host (they do in HIL; a camera on another host would need clock sync first).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging

import cv2
import numpy as np
import zmq.asyncio

from a3d import msgs
from a3d.bus import AsyncSubscriber
from a3d.errors import InputError
from a3d.topics import topic
from onboard.io.camera.base import CameraFrame, CameraSource, to_gray

log = logging.getLogger(__name__)
_ENC = msgs.Frame.Encoding


def decode_frame(f: msgs.Frame) -> np.ndarray:
    """The image of a Frame message; InputError naming what is wrong with a bad one."""
    w, h = f.width_px, f.height_px
    if f.encoding == _ENC.ENCODING_JPEG:
        img = cv2.imdecode(np.frombuffer(f.data, np.uint8), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise InputError(f"frame {f.sequence}: JPEG data does not decode")
        return img
    channels = {_ENC.ENCODING_GRAY8: 1, _ENC.ENCODING_BGR8: 3}.get(f.encoding)
    if channels is None:
        raise InputError(f"frame {f.sequence}: unsupported encoding {f.encoding}")
    if len(f.data) != w * h * channels or w == 0 or h == 0:
        raise InputError(f"frame {f.sequence}: {len(f.data)} bytes for {w}x{h}x{channels}")
    arr = np.frombuffer(f.data, np.uint8)
    return arr.reshape(h, w) if channels == 1 else to_gray(arr.reshape(h, w, 3))


class TopicCamera(CameraSource):
    def __init__(self, endpoint: str) -> None:
        super().__init__()
        self.endpoint = endpoint
        self.camera_id = f"topic:{endpoint}"
        self._ctx = zmq.asyncio.Context()
        self._sub: AsyncSubscriber[msgs.Frame] | None = None
        self._task: asyncio.Task[None] | None = None

    async def start(self) -> None:
        self._sub = AsyncSubscriber(self._ctx, self.endpoint, topic("/camera/frame"))
        self._task = asyncio.create_task(self._receive(), name="topic-camera")

    async def _receive(self) -> None:
        assert self._sub is not None
        warned = False
        while True:
            try:
                f = await self._sub.recv()
                img = decode_frame(f)
            except InputError as exc:
                self.frames_rejected += 1
                if not warned:  # a stream of bad frames must not flood the log
                    log.warning("%s: dropping bad frame: %s", self.camera_id, exc)
                    warned = True
                continue
            self.camera_id = f.camera_id or self.camera_id
            await self._publish(CameraFrame(img, f.timestamp_ns, int(f.sequence), self.camera_id))

    async def close(self) -> None:
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
        if self._sub is not None:
            self._sub.close()
        self._ctx.term()
