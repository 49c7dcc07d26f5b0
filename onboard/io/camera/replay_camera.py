"""The frames recorded in a flight log (``/camera/image``), one by one and in order, for
open-loop replay: every recorded frame is handed out once, with its original capture
time, however long the consumer takes over it."""

from __future__ import annotations

import math

import cv2
import numpy as np

from a3d.flight_log import FlightLogReader
from onboard.io.camera.base import CameraError, CameraFrame, CameraSource


class ReplayFinished(CameraError):
    """The log has no more frames."""


class ReplayCamera(CameraSource):
    def __init__(self, log_path: str) -> None:
        super().__init__()
        self.log_path = log_path
        self.camera_id = f"replay:{log_path}"
        self._records: list[tuple[int, bytes]] = []

    async def start(self) -> None:
        reader = FlightLogReader(self.log_path)
        self._records = [
            (r.time_ns, bytes(r.msg.data))  # type: ignore[attr-defined]
            for r in reader.messages("/camera/image")
        ]
        if not self._records:
            raise CameraError(f"{self.log_path} holds no camera frames (/camera/image)")

    def __len__(self) -> int:
        return len(self._records)

    async def next_frame(
        self, after_sequence: int = -1, timeout_s: float = math.inf
    ) -> CameraFrame:
        index = max(after_sequence + 1, 0)
        if index >= len(self._records):
            raise ReplayFinished(f"{self.log_path}: end of the recorded frames")
        t_ns, data = self._records[index]
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
        if img is None:
            self.frames_rejected += 1
            raise CameraError(f"{self.log_path}: recorded frame {index} does not decode")
        self.frames_received += 1
        return CameraFrame(np.asarray(img, np.uint8), t_ns, index, self.camera_id)

    async def close(self) -> None:
        self._records = []
