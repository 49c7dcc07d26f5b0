"""Training data for the navigation model: ``.npz`` shards and the batch augmentation.

A shard holds ``images`` (uint8 ``[N, 448, 448]`` grayscale renders), ``steering_rad``
(float32 ``[N]``, right positive) and ``collision`` (uint8 ``[N]``, 0/1), optionally
``road_pose`` (float32 ``[N, 2]``: the drone's lateral offset in the road's half widths
and its heading error in radians, both right positive; an auxiliary training target),
optionally ``steering_known`` / ``collision_known`` (uint8 ``[N]``, 0/1: whether the frame
has that label at all; absent: it has; a DroNet collision experiment has no steering, a
flight log often no collision label, and the loss of a head is masked where its label is
unknown), plus whatever metadata its writer adds (``train/nav/dataset.py``,
``train/nav/log_dataset.py``). Batches are made as
the runtime sees frames: downscaled from 448 px with the runtime's interpolation, then
(for most samples) JPEG-compressed at a random quality, as an offloaded frame would be.
"""

from __future__ import annotations

import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import numpy.typing as npt

from a3d.errors import ConfigError, InputError
from a3d.nav.edge_view import jpeg_roundtrip_gray
from a3d.nav.preprocess import INTERPOLATION, to_unit_float

SOURCE_RESOLUTION_PX = 448
REQUIRED_KEYS = ("images", "steering_rad", "collision")
ROAD_POSE_KEY = "road_pose"
ROAD_POSE_COLUMNS = ("lateral_offset_frac", "heading_error_rad")
MASK_KEYS = ("steering_known", "collision_known")


@dataclass
class NavDataset:
    images: npt.NDArray[np.uint8]  # [N, 448, 448]
    steering_rad: npt.NDArray[np.float32]  # [N]
    collision: npt.NDArray[np.uint8]  # [N]
    road_pose: npt.NDArray[np.float32] | None = None  # [N, 2], ROAD_POSE_COLUMNS
    # 0/1 per frame: whether it has a steering / collision label; None: every frame has
    steering_known: npt.NDArray[np.uint8] | None = None
    collision_known: npt.NDArray[np.uint8] | None = None

    def __len__(self) -> int:
        return int(self.images.shape[0])

    def subset(self, index: npt.NDArray[np.int64]) -> NavDataset:
        def pick(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a[index]

        return NavDataset(
            self.images[index],
            self.steering_rad[index],
            self.collision[index],
            pick(self.road_pose),
            pick(self.steering_known),
            pick(self.collision_known),
        )


def check_arrays(
    images: np.ndarray,
    steering: np.ndarray,
    collision: np.ndarray,
    where: str,
    road_pose: np.ndarray | None = None,
    steering_known: np.ndarray | None = None,
    collision_known: np.ndarray | None = None,
) -> NavDataset:
    if images.dtype != np.uint8 or images.ndim != 3 or images.shape[1] != images.shape[2]:
        raise InputError(
            f"{where}: images must be uint8 [N, S, S], got {images.dtype} {images.shape}"
        )
    n = images.shape[0]
    if steering.shape != (n,) or collision.shape != (n,):
        raise InputError(
            f"{where}: {n} images but steering_rad {steering.shape}, collision {collision.shape}"
        )
    if not np.all(np.isfinite(steering)):
        raise InputError(f"{where}: steering_rad has non-finite values")
    if not np.all((collision == 0) | (collision == 1)):
        raise InputError(f"{where}: collision labels must be 0 or 1")
    if road_pose is not None:
        if road_pose.shape != (n, len(ROAD_POSE_COLUMNS)):
            raise InputError(
                f"{where}: {n} images but {ROAD_POSE_KEY} {road_pose.shape}, "
                f"expected ({n}, {len(ROAD_POSE_COLUMNS)})"
            )
        if not np.all(np.isfinite(road_pose)):
            raise InputError(f"{where}: {ROAD_POSE_KEY} has non-finite values")
        road_pose = road_pose.astype(np.float32)
    masks = []
    for name, m in zip(MASK_KEYS, (steering_known, collision_known), strict=True):
        if m is not None:
            if m.shape != (n,) or not np.all((m == 0) | (m == 1)):
                raise InputError(f"{where}: {name} must be {n} values of 0 or 1, got {m.shape}")
            m = m.astype(np.uint8)
        masks.append(m)
    return NavDataset(
        images,
        steering.astype(np.float32),
        collision.astype(np.uint8),
        road_pose,
        masks[0],
        masks[1],
    )


def load_shards(paths: Sequence[str | Path]) -> NavDataset:
    """Read and concatenate shards; a missing or malformed one is named in the error."""
    if not paths:
        raise ConfigError("no dataset shards given (expected .npz files)")
    parts: list[NavDataset] = []
    for p in paths:
        path = Path(p)
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [k for k in REQUIRED_KEYS if k not in z.files]
                if missing:
                    raise ConfigError(f"dataset shard {path}: missing arrays {missing}")
                pose = z[ROAD_POSE_KEY] if ROAD_POSE_KEY in z.files else None
                known = [z[k] if k in z.files else None for k in MASK_KEYS]
                parts.append(
                    check_arrays(
                        z["images"], z["steering_rad"], z["collision"], str(path), pose, *known
                    )
                )
        except (OSError, ValueError, zipfile.BadZipFile) as exc:
            raise ConfigError(f"dataset shard {path} cannot be read: {exc}") from exc
        except InputError as exc:
            raise ConfigError(str(exc)) from exc
    sides = {d.images.shape[1] for d in parts}
    if sides != {SOURCE_RESOLUTION_PX}:
        raise ConfigError(f"dataset shards must be {SOURCE_RESOLUTION_PX} px renders, got {sides}")
    return concat_datasets(parts)


def concat_datasets(parts: Sequence[NavDataset]) -> NavDataset:
    """The frames of ``parts`` one after the other. A road pose is kept only when every
    part has one (a target on some batches only would weigh the parts that have it); a
    part without a mask has every label (its mask is all ones where another part has one)."""
    if len(parts) == 1:
        return parts[0]
    poses = [d.road_pose for d in parts if d.road_pose is not None]

    def mask(get: Callable[[NavDataset], np.ndarray | None]) -> np.ndarray | None:
        if all(get(d) is None for d in parts):
            return None
        return np.concatenate([_ones_if_none(get(d), len(d)) for d in parts])

    return NavDataset(
        np.concatenate([d.images for d in parts]),
        np.concatenate([d.steering_rad for d in parts]),
        np.concatenate([d.collision for d in parts]),
        np.concatenate(poses) if len(poses) == len(parts) else None,
        mask(lambda d: d.steering_known),
        mask(lambda d: d.collision_known),
    )


def _ones_if_none(m: np.ndarray | None, n: int) -> np.ndarray:
    return np.ones(n, np.uint8) if m is None else m


def jpeg_roundtrip(gray: npt.NDArray[np.uint8], quality: int) -> npt.NDArray[np.uint8]:
    """Encode and decode as an offloaded frame would be; quality 0 returns the frame."""
    if quality == 0:
        return gray
    return jpeg_roundtrip_gray(gray, quality).image


def downscale(gray: npt.NDArray[np.uint8], resolution_px: int) -> npt.NDArray[np.uint8]:
    if gray.shape[0] == resolution_px:
        return gray
    out = cv2.resize(gray, (resolution_px, resolution_px), interpolation=INTERPOLATION)
    return np.asarray(out, dtype=np.uint8)


@dataclass(frozen=True)
class AugmentConfig:
    raw_prob: float = 0.25  # share of samples left uncompressed
    jpeg_min: int = 10
    jpeg_max: int = 95
    flip_prob: float = 0.5  # mirror image and negate steering


def sample_quality(rng: np.random.Generator, cfg: AugmentConfig) -> int:
    if rng.random() < cfg.raw_prob:
        return 0
    return int(rng.integers(cfg.jpeg_min, cfg.jpeg_max + 1))


@dataclass(frozen=True)
class Batch:
    x: npt.NDArray[np.float32]  # [B, 1, r, r] in [0, 1]
    steering_rad: npt.NDArray[np.float32]  # [B]
    collision: npt.NDArray[np.float32]  # [B]
    road_pose: npt.NDArray[np.float32] | None  # [B, 2] when the data has it
    steering_known: npt.NDArray[np.float32] | None = None  # [B] 0/1 when the data has it
    collision_known: npt.NDArray[np.float32] | None = None


def make_batch(
    data: NavDataset,
    index: npt.NDArray[np.int64],
    resolution_px: int,
    rng: np.random.Generator,
    cfg: AugmentConfig,
) -> Batch:
    """The samples ``index`` as the runtime would see them, augmented. A mirrored frame
    negates every right-positive target: steering, lateral offset and heading error."""
    imgs = np.empty((len(index), resolution_px, resolution_px), np.uint8)
    steer = data.steering_rad[index].astype(np.float32)
    pose = None if data.road_pose is None else data.road_pose[index].astype(np.float32)
    for i, j in enumerate(index):
        img = jpeg_roundtrip(downscale(data.images[j], resolution_px), sample_quality(rng, cfg))
        if rng.random() < cfg.flip_prob:
            img = img[:, ::-1]
            steer[i] = -steer[i]
            if pose is not None:
                pose[i] = -pose[i]
        imgs[i] = img
    x = to_unit_float(imgs)[:, None]

    def known(m: np.ndarray | None) -> np.ndarray | None:
        return None if m is None else m[index].astype(np.float32)

    return Batch(
        x,
        steer,
        data.collision[index].astype(np.float32),
        pose,
        known(data.steering_known),
        known(data.collision_known),
    )
