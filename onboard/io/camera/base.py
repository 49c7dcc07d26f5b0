"""The camera interface. A source keeps only its newest frame (older ones are worthless
to a controller); the decision loop asks for the first frame newer than the last it used.

Sources are named by a spec string, so the command line and configs can pick one:

* ``opencv:0`` - a V4L2/OpenCV device index; ``file:flight.mp4`` - a video file;
  ``gst:<pipeline>`` - a GStreamer pipeline ending in ``appsink`` (OpenCV's GStreamer
  backend must be built in);
* ``topic:tcp://127.0.0.1:5681`` - frames published on ``/camera/frame`` (the HIL camera,
  or any driver process speaking that contract);
* ``replay:logs/flight.mcap`` - the frames recorded in a flight log, in order.
"""

from __future__ import annotations

import asyncio
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from a3d.errors import A3DError, ConfigError


class CameraError(A3DError):
    """The camera cannot deliver (not found, stopped, unreadable)."""


@dataclass(frozen=True)
class CameraFrame:
    image: npt.NDArray[np.uint8]  # grayscale, H x W
    capture_time_ns: int  # monotonic clock of this host
    sequence: int
    camera_id: str


class CameraSource(ABC):
    """Newest-frame-wins camera. Subclasses call :meth:`_publish` for each new frame."""

    camera_id: str = "camera"

    def __init__(self) -> None:
        self._latest: CameraFrame | None = None
        self._changed = asyncio.Condition()
        self._failure: BaseException | None = None
        self.frames_received = 0
        self.frames_rejected = 0

    @abstractmethod
    async def start(self) -> None: ...

    @abstractmethod
    async def close(self) -> None: ...

    async def _publish(self, frame: CameraFrame) -> None:
        async with self._changed:
            self._latest = frame
            self.frames_received += 1
            self._changed.notify_all()

    async def _fail(self, exc: BaseException) -> None:
        async with self._changed:
            self._failure = exc
            self._changed.notify_all()

    @property
    def latest(self) -> CameraFrame | None:
        return self._latest

    async def next_frame(
        self, after_sequence: int = -1, timeout_s: float = math.inf
    ) -> CameraFrame:
        """The newest frame with ``sequence > after_sequence``; waits up to ``timeout_s``.

        Raises :class:`CameraError` when the source failed or nothing came in time.
        """

        def ready() -> bool:
            return self._failure is not None or (
                self._latest is not None and self._latest.sequence > after_sequence
            )

        async with self._changed:
            try:
                await asyncio.wait_for(
                    self._changed.wait_for(ready), None if math.isinf(timeout_s) else timeout_s
                )
            except TimeoutError:
                raise CameraError(
                    f"camera {self.camera_id}: no new frame for {timeout_s:.1f} s"
                ) from None
            if self._failure is not None:
                raise CameraError(f"camera {self.camera_id} failed: {self._failure}")
            assert self._latest is not None
            return self._latest


def to_gray(image: np.ndarray) -> npt.NDArray[np.uint8]:
    """A camera image as the grayscale uint8 the model takes."""
    import cv2

    if image.dtype != np.uint8:
        raise CameraError(f"camera image dtype {image.dtype}, expected uint8")
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 3:
        return np.asarray(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), dtype=np.uint8)
    if image.ndim == 3 and image.shape[2] == 1:
        return image[:, :, 0]
    raise CameraError(f"camera image of shape {image.shape} is neither gray nor BGR")


def open_camera(spec: str) -> CameraSource:
    """A camera source from its spec string (see the module docstring)."""
    kind, sep, arg = spec.partition(":")
    if not sep or not arg:
        raise ConfigError(
            f"camera spec {spec!r} needs KIND:ARG, e.g. opencv:0, file:video.mp4, "
            "topic:tcp://127.0.0.1:5681, replay:flight.mcap"
        )
    if kind in ("opencv", "file", "gst"):
        from onboard.io.camera.opencv_camera import OpenCvCamera

        return OpenCvCamera(kind, arg)
    if kind == "topic":
        from onboard.io.camera.topic_camera import TopicCamera

        return TopicCamera(arg)
    if kind == "replay":
        from onboard.io.camera.replay_camera import ReplayCamera

        return ReplayCamera(arg)
    raise ConfigError(f"unknown camera kind {kind!r} in {spec!r}: opencv, file, gst, topic, replay")
