"""Camera frame -> model input: validation, crop, grayscale, resize, scaling.

The same functions serve inference and training so that a model sees at run time
exactly the pixels it was trained on. Two crops, named by a weight set's manifest:

* ``centre-square`` (the project's models): the largest centred square (the renders are
  square; a 4:3 camera loses its sides rather than being squashed), resized;
* ``dronet`` (the original DroNet, its authors' code): the frame resized to 1.6 r x 1.2 r
  (320 x 240 for its 200 px), then an r x r cut centred across and from the bottom.

Both resize bilinearly (``cv2.INTER_LINEAR``: cheap; ``INTER_AREA`` costs more than a
JPEG encode here) and scale to [0, 1] as DroNet does.
"""

from __future__ import annotations

import cv2
import numpy as np
import numpy.typing as npt

from a3d.crops import CENTRE_SQUARE as CENTRE_SQUARE  # re-exported
from a3d.crops import CROPS as CROPS
from a3d.crops import DRONET_CROP as DRONET_CROP
from a3d.errors import InputError

RESOLUTIONS_PX: tuple[int, ...] = (112, 224, 448)
# DroNet's frame before its crop, per pixel of the crop: 320 x 240 for 200 px.
DRONET_FRAME_SCALE = (1.6, 1.2)
# Smaller frames carry nothing a 112 px model could use; they are a caller's bug.
MIN_IMAGE_SIDE_PX = 16
INTERPOLATION = cv2.INTER_LINEAR
_SCALE = np.float32(1.0 / 255.0)

U8Image = npt.NDArray[np.uint8]
F32Array = npt.NDArray[np.float32]


def check_resolution(resolution_px: int, supported: tuple[int, ...] = RESOLUTIONS_PX) -> int:
    if isinstance(resolution_px, bool) or not isinstance(resolution_px, int | np.integer):
        raise InputError(f"resolution_px must be an int, got {resolution_px!r}")
    if int(resolution_px) not in supported:
        raise InputError(
            f"unsupported resolution_px {resolution_px}; the model serves {list(supported)}"
        )
    return int(resolution_px)


def check_image(image: object) -> U8Image:
    """Validate a camera frame: uint8, HxW (gray) or HxWx1 / HxWx3 (BGR), big enough."""
    if not isinstance(image, np.ndarray):
        raise InputError(f"image must be a numpy array, got {type(image).__name__}")
    if image.dtype != np.uint8:
        raise InputError(
            f"image dtype is {image.dtype}; expected uint8 (grayscale HxW or BGR HxWx3)"
        )
    if image.ndim not in (2, 3):
        raise InputError(
            f"image has {image.ndim} dimensions (shape {image.shape}); "
            "expected HxW grayscale or HxWx3 BGR"
        )
    if image.ndim == 3 and image.shape[2] not in (1, 3):
        raise InputError(
            f"image has {image.shape[2]} channels (shape {image.shape}); expected 1 or 3 (BGR)"
        )
    if image.size == 0:
        raise InputError(f"image is empty (shape {image.shape})")
    h, w = image.shape[:2]
    if min(h, w) < MIN_IMAGE_SIDE_PX:
        raise InputError(f"image is {w}x{h} px; need at least {MIN_IMAGE_SIDE_PX} px on each side")
    return image


def check_crop(crop: str) -> str:
    if crop not in CROPS:
        raise InputError(f"unknown crop {crop!r}; one of {list(CROPS)}")
    return crop


def dronet_frame_size(resolution_px: int) -> tuple[int, int]:
    """(width, height) DroNet resizes a frame to before cutting ``resolution_px``."""
    return (
        round(DRONET_FRAME_SCALE[0] * resolution_px),
        round(DRONET_FRAME_SCALE[1] * resolution_px),
    )


def dronet_cut(frame: U8Image, resolution_px: int) -> U8Image:
    """The ``r x r`` cut of DroNet's ``central_image_crop``: centred across, from the
    bottom (a view)."""
    h, w = frame.shape[:2]
    left = w // 2 - resolution_px // 2
    return frame[h - resolution_px : h, left : left + resolution_px]


def center_square(image: U8Image) -> U8Image:
    """The largest centred square of the frame, as a view (no copy)."""
    h, w = image.shape[:2]
    if h == w:
        return image
    side = min(h, w)
    top, left = (h - side) // 2, (w - side) // 2
    return image[top : top + side, left : left + side]


class Preprocessor:
    """Turns frames into the model input for one resolution, in preallocated buffers.

    ``prepare`` writes into and returns the same ``(1, 1, r, r)`` float32 array on every
    call: an engine binds it once and only its contents change. Not thread-safe (the
    engines serialise calls).
    """

    def __init__(
        self,
        resolution_px: int,
        crop: str = CENTRE_SQUARE,
        supported: tuple[int, ...] = RESOLUTIONS_PX,
    ) -> None:
        r = check_resolution(resolution_px, supported)
        self.resolution_px = r
        self.crop = check_crop(crop)
        self.gray = np.zeros((r, r), np.uint8)
        self.color = np.zeros((r, r, 3), np.uint8)
        self.input = np.zeros((1, 1, r, r), np.float32)
        fw, fh = dronet_frame_size(r)
        self._frame = np.zeros((fh, fw, 3), np.uint8)
        self._frame_gray = np.zeros((fh, fw), np.uint8)

    def resize_into_gray(self, image: U8Image, camera_frame: bool = False) -> U8Image:
        """Crop, resize and convert ``image`` into ``self.gray`` (no validation).
        ``camera_frame``: DroNet's crop is cut from it whatever its size (else a frame
        already ``r x r`` is taken as the cut, as the edge receives it)."""
        if self.crop == DRONET_CROP:
            return self._dronet_into_gray(image, taken_as_cut=not camera_frame)
        r = self.resolution_px
        square = center_square(image)
        if square.ndim == 3 and square.shape[2] == 3:
            # Resize first, then convert: the colour conversion then runs on r*r pixels.
            if square.shape[0] == r:
                np.copyto(self.color, square)
            else:
                cv2.resize(square, (r, r), dst=self.color, interpolation=INTERPOLATION)
            cv2.cvtColor(self.color, cv2.COLOR_BGR2GRAY, dst=self.gray)
        else:
            if square.ndim == 3:
                square = square[:, :, 0]
            if square.shape[0] == r:
                np.copyto(self.gray, square)
            else:
                cv2.resize(square, (r, r), dst=self.gray, interpolation=INTERPOLATION)
        return self.gray

    def _dronet_into_gray(self, image: U8Image, taken_as_cut: bool = True) -> U8Image:
        """The authors' order: resize the whole frame, convert to gray, cut. A frame
        already ``r x r`` is taken as that cut (what the drone sends the edge) unless
        ``taken_as_cut`` is False."""
        r = self.resolution_px
        if image.ndim == 3 and image.shape[2] == 1:
            image = image[:, :, 0]
        h, w = image.shape[:2]
        if taken_as_cut and h == r and w == r:
            if image.ndim == 3:
                cv2.cvtColor(image, cv2.COLOR_BGR2GRAY, dst=self.gray)
            else:
                np.copyto(self.gray, image)
            return self.gray
        fh, fw = self._frame_gray.shape
        if image.ndim == 3:
            cv2.resize(image, (fw, fh), dst=self._frame, interpolation=INTERPOLATION)
            cv2.cvtColor(self._frame, cv2.COLOR_BGR2GRAY, dst=self._frame_gray)
        else:
            cv2.resize(image, (fw, fh), dst=self._frame_gray, interpolation=INTERPOLATION)
        np.copyto(self.gray, dronet_cut(self._frame_gray, r))
        return self.gray

    def scale_gray(self) -> F32Array:
        np.multiply(self.gray, _SCALE, out=self.input[0, 0])
        return self.input

    def prepare(self, image: object) -> F32Array:
        """Any-size frame -> model input at this resolution."""
        self.resize_into_gray(check_image(image))
        return self.scale_gray()

    def prepare_resized(self, image: object) -> F32Array:
        """A frame already at ``r x r`` (gray or BGR) -> model input."""
        img = check_image(image)
        r = self.resolution_px
        if img.shape[0] != r or img.shape[1] != r:
            raise InputError(
                f"image is {img.shape[1]}x{img.shape[0]} px; infer_resized needs {r}x{r}"
            )
        self.resize_into_gray(img)
        return self.scale_gray()


def resize_gray(image: U8Image, resolution_px: int, crop: str = CENTRE_SQUARE) -> U8Image:
    """One camera frame, cropped, grayscale and resized as at run time (a new array).
    DroNet's crop is cut even from a frame of ``resolution_px`` (the world renders
    448 x 448: at 448 px it would otherwise be taken as already cut)."""
    pre = Preprocessor(resolution_px, crop, supported=(resolution_px,))
    return pre.resize_into_gray(check_image(image), camera_frame=True).copy()


def to_unit_float(gray: npt.NDArray[np.uint8]) -> F32Array:
    """uint8 images (any shape) -> float32 in [0, 1], DroNet's input scaling."""
    return np.multiply(gray, _SCALE, dtype=np.float32)
