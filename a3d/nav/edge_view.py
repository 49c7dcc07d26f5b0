"""The image as the edge sees it: one definition for the drone, the edge, the virtual
flight, replay, the post-flight ground truth and the prediction tables.

A frame offloaded at ``(resolution, quality)`` is cropped (the weight set's crop),
converted to grayscale and resized exactly as the onboard model input is
(``a3d.nav.preprocess``), JPEG-encoded at ``quality`` on board (OpenCV), and decoded to
grayscale on the edge. Whoever needs "what
the edge's model saw" or "how many bytes crossed the link" calls this module, so a change
here (a crop, another codec) changes every harness at once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np
import numpy.typing as npt

from a3d.errors import InputError
from a3d.nav.preprocess import CENTRE_SQUARE, resize_gray

if TYPE_CHECKING:
    from a3d.nav.engines import NavEngine

U8Image = npt.NDArray[np.uint8]


def encode_gray_jpeg(gray: U8Image, quality: int) -> bytes:
    """A grayscale image as JPEG at ``quality`` (1..100), as the drone sends it."""
    if not 1 <= quality <= 100:
        raise InputError(f"JPEG quality must be in 1..100, got {quality}")
    ok, buf = cv2.imencode(".jpg", gray, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise InputError("OpenCV could not encode the frame as JPEG")
    return buf.tobytes()


def decode_gray_jpeg(jpeg: bytes) -> U8Image | None:
    """JPEG bytes as the edge decodes them (grayscale); None when they are not a JPEG."""
    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
    return None if img is None else np.asarray(img, np.uint8)


def encode_for_edge(
    image: U8Image, resolution_px: int, quality: int, crop: str = CENTRE_SQUARE
) -> bytes:
    """A camera frame as the drone offloads it: the model's crop and resize, grayscale
    (the model's input; a third of the bytes of colour), JPEG at ``quality``."""
    return encode_gray_jpeg(resize_gray(image, resolution_px, crop), quality)


@dataclass(frozen=True)
class EdgeView:
    image: U8Image  # what the edge's model gets: resolution x resolution, grayscale
    jpeg_bytes: int  # what crossed the link


def jpeg_roundtrip_gray(gray: U8Image, quality: int) -> EdgeView:
    """A model-input image (already cropped, gray and resized) through JPEG and back."""
    jpeg = encode_gray_jpeg(gray, quality)
    decoded = decode_gray_jpeg(jpeg)
    if decoded is None:  # OpenCV decodes what it encoded; a failure here is a bug
        raise InputError("a JPEG the drone encoded did not decode")
    return EdgeView(decoded, len(jpeg))


def edge_view(
    image: U8Image, resolution_px: int, quality: int, crop: str = CENTRE_SQUARE
) -> EdgeView:
    """The frame as the edge's model sees it after the round trip through JPEG."""
    return jpeg_roundtrip_gray(resize_gray(image, resolution_px, crop), quality)


# The ideal decision of QoN (paper Sec. III-A): 448 px, JPEG 95, zero latency. A weight
# set without 448 px serves it at its own resolution (NavEngine.served_px).
TRUTH_RESOLUTION_PX = 448
TRUTH_JPEG_QUALITY = 95


def truth_view(
    image: U8Image, resolution_px: int = TRUTH_RESOLUTION_PX, crop: str = CENTRE_SQUARE
) -> U8Image:
    """The frame as the QoN ground truth sees it (448 px, or ``resolution_px``, through
    JPEG 95)."""
    return edge_view(image, resolution_px, TRUTH_JPEG_QUALITY, crop).image


def truth_steering_rad(engine: NavEngine, image: U8Image) -> float:
    """QoN's ideal decision for a camera frame: the model at 448 px (a single-resolution
    weight set at its own) through JPEG 95, with no latency."""
    r = engine.served_px(TRUTH_RESOLUTION_PX)
    return engine.infer(truth_view(image, r, engine.crop), r).steering_rad
