"""Datasets on disk: frames of :func:`train.nav.dataset.sample_frames` as ``.npz`` shards.

* :func:`write_dataset` - shards plus ``manifest.json``. Shard keys: ``images`` uint8
  [N, H, W] (448 x 448 by default), ``steering_rad`` float32 [N], ``collision`` uint8 [N]
  (0/1), and per frame ``lateral_offset_m``, ``heading_error_rad``, ``s_m``,
  ``obstacle_distance_m`` (inf = none), ``altitude_m``, ``yaw_rad``, ``pitch_rad``,
  ``roll_rad``, ``route`` (str), ``texture_variant``.
* :func:`read_shard` - one shard back, with its shapes and dtypes checked.
* :class:`ShardWriter` - frames one at a time into shards of a fixed size (the datasets
  from flight logs and DroNet folders, which stream).
"""

from __future__ import annotations

import dataclasses
import json
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from a3d.errors import ConfigError, InputError
from sim.world.camera import CameraConfig
from sim.world.labels import LabelConfig
from sim.world.route import Route
from train.nav.dataset import Frame, SampleConfig, as_routes, sample_frames

DATASET_FORMAT = "a3d.world-dataset/1"


def _shard_arrays(frames: list[Frame]) -> dict[str, NDArray[Any]]:
    lab = [f.labels for f in frames]
    return {
        "images": np.stack([f.image for f in frames]),
        "steering_rad": np.array([x.steering_rad for x in lab], np.float32),
        "collision": np.array([x.collision for x in lab], np.uint8),
        "lateral_offset_m": np.array([x.lateral_offset_m for x in lab], np.float32),
        "heading_error_rad": np.array([x.heading_error_rad for x in lab], np.float32),
        "s_m": np.array([x.s_m for x in lab], np.float32),
        "obstacle_distance_m": np.array([x.obstacle_distance_m for x in lab], np.float32),
        "altitude_m": np.array([f.pose.altitude_m for f in frames], np.float32),
        "yaw_rad": np.array([f.pose.yaw_rad for f in frames], np.float32),
        "pitch_rad": np.array([f.pose.pitch_rad for f in frames], np.float32),
        "roll_rad": np.array([f.pose.roll_rad for f in frames], np.float32),
        "route": np.array([f.route for f in frames]),
        "texture_variant": np.array([f.texture_variant for f in frames], np.uint8),
    }


def write_dataset(
    out_dir: str | Path,
    routes: Sequence[Route | str],
    n_frames: int,
    seed: int,
    shard_size: int = 500,
    config: SampleConfig | None = None,
    camera: CameraConfig | None = None,
    labels: LabelConfig | None = None,
    compress: bool = True,
) -> list[Path]:
    """Write ``n_frames`` frames as shards ``shard-00000.npz``... and a manifest.

    Each shard's frames are shuffled (seeded). Returns the shard paths in order.
    ``compress`` uses zip deflate (about 3x smaller, slower to write).
    """
    if shard_size < 1:
        raise ConfigError(f"dataset: shard_size must be >= 1, got {shard_size}")
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"{out}: cannot create the dataset directory: {exc.strerror}") from None
    rs = as_routes(routes)
    cfg = config or SampleConfig()
    cam = camera or CameraConfig()
    lab = labels or LabelConfig()
    rng = np.random.default_rng([seed, 5])
    paths: list[Path] = []
    buf: list[Frame] = []
    collisions = 0

    def flush() -> None:
        nonlocal collisions
        perm = rng.permutation(len(buf))
        arrays = _shard_arrays([buf[i] for i in perm])
        collisions += int(arrays["collision"].sum())
        path = out / f"shard-{len(paths):05d}.npz"
        save: Any = np.savez_compressed if compress else np.savez  # (stubs cannot type **arrays)
        save(path, **arrays)
        paths.append(path)
        buf.clear()

    for fr in sample_frames(rs, n_frames, seed, cfg, cam, lab):
        buf.append(fr)
        if len(buf) >= shard_size:
            flush()
    if buf:
        flush()
    manifest = {
        "format": DATASET_FORMAT,
        "frames": n_frames,
        "seed": seed,
        "shards": [p.name for p in paths],
        "collision_frames": collisions,
        "routes": [{"name": r.name, "length_m": r.length_m, "source": r.source} for r in rs],
        "camera": dataclasses.asdict(cam),
        "sampling": dataclasses.asdict(cfg),
        "labels": dataclasses.asdict(lab),
    }
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    return paths


# The dtype each per-frame array of a shard is stored as (others: numpy's own choice).
ROW_DTYPES: dict[str, Any] = {
    "steering_rad": np.float32,
    "collision": np.uint8,
    "steering_known": np.uint8,
    "collision_known": np.uint8,
    "road_pose": np.float32,
    "lateral_offset_m": np.float32,
    "heading_error_rad": np.float32,
    "s_m": np.float32,
    "altitude_m": np.float32,
    "time_s": np.float64,
    "capture_time_ns": np.int64,
    "frame_index": np.int64,
}


class ShardWriter:
    """Frames (dicts of one value per key, ``images`` a 2-D uint8 frame) into
    ``shard-NNNNN.npz`` files of ``size`` frames in ``folder``, each written to a
    temporary name and renamed (a killed run leaves no half shard)."""

    def __init__(self, folder: Path, size: int = 500) -> None:
        if size < 1:
            raise ConfigError(f"dataset: shard size must be >= 1, got {size}")
        self.folder, self.size = folder, size
        self.rows: dict[str, list[Any]] = {}
        self.paths: list[Path] = []
        self.frames = 0

    def add(self, row: dict[str, Any]) -> None:
        for k, v in row.items():
            self.rows.setdefault(k, []).append(v)
        if len(self.rows["images"]) >= self.size:
            self.flush()

    def flush(self) -> None:
        if not self.rows.get("images"):
            return
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"{self.folder}: cannot create: {exc.strerror}") from None
        arrays = {
            k: np.stack(v) if k == "images" else np.asarray(v, dtype=ROW_DTYPES.get(k))
            for k, v in self.rows.items()
        }
        path = self.folder / f"shard-{len(self.paths):05d}.npz"
        tmp = path.with_name(path.stem + ".tmp.npz")
        save: Any = np.savez_compressed  # (the stubs cannot type **arrays)
        save(tmp, **arrays)
        tmp.replace(path)
        self.paths.append(path)
        self.frames += len(self.rows["images"])
        self.rows = {}


_SHARD_KEYS = {
    "images": (np.uint8, 3),
    "steering_rad": (np.float32, 1),
    "collision": (np.uint8, 1),
}


def read_shard(path: str | Path) -> dict[str, NDArray[Any]]:
    """A shard's arrays (loaded into memory), checked for the keys and dtypes above."""
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise InputError(f"{p}: not a readable dataset shard: {exc}") from None
    n = None
    for key, (dtype, ndim) in _SHARD_KEYS.items():
        if key not in arrays:
            raise InputError(f"{p}: dataset shard lacks {key!r} (has {sorted(arrays)})")
        a = arrays[key]
        if a.dtype != dtype or a.ndim != ndim:
            raise InputError(
                f"{p}: {key} must be {np.dtype(dtype).name} with {ndim} dims, "
                f"got {a.dtype} {a.shape}"
            )
        if n is None:
            n = len(a)
        elif len(a) != n:
            raise InputError(f"{p}: {key} has {len(a)} frames, images have {n}")
    return arrays
