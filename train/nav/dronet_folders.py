"""DroNet's dataset folders, in and out: ``--from-dronet DIR`` and ``--format dronet``.

The public DroNet data (Loquercio et al. 2018: the Udacity driving set for steering, the
authors' bicycle set for collision) comes as the authors' loader reads it
(``rpg_public_dronet/utils.py``): a split folder (``training/``, ``validation/``,
``testing/``) holds one folder per experiment, each with ``images/`` (png or jpg, frame i
is the i-th file when sorted by the first integer in its name) and either
``sync_steering.txt`` (one header line, then comma-separated rows whose first column is
the steering angle in radians) or ``labels.txt`` (one 0/1 collision label a line). An
experiment is a steering one or a collision one: the other head's loss is masked.

Conversions (both ways):

* **sign**: DroNet's steering is positive to the **left** (the Udacity car's steering
  wheel turned left), the project's positive to the **right** (a clockwise yaw, as NED's
  heading): the value is negated. Units are radians on both sides.
* **scale**: the value is kept as it is. Note that a car's steering-wheel angle is not
  the project's label (a blend of bearings to the road 8 and 16 m ahead): the two agree in
  sign, not in size, so a model trained on both learns a mixture;
* **images**: to the project's frames, grayscale, the centred square, resized to 448 px
  (:func:`train.nav.log_dataset.frame_image`, what the runtime does with any camera's
  frame); written out as 448 px grayscale PNG.
* **masks**: frames of a steering experiment have no collision label
  (``collision_known`` 0) and those of a collision experiment no steering label
  (``steering_known`` 0). Written out, a frame with both labels appears in a steering
  experiment and in a collision experiment (``NAME_steering``, ``NAME_collision``, the
  images hard-linked where the file system allows).
"""

from __future__ import annotations

import json
import os
import re
import shutil
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from a3d.errors import ConfigError
from train.nav.log_dataset import frame_image
from train.nav.shards import ShardWriter

DRONET_SPLITS = {"training": "train", "validation": "val", "testing": "test"}
STEERING_FILE, LABELS_FILE, IMAGES_DIR = "sync_steering.txt", "labels.txt", "images"
STEERING_HEADER = "# angle,torque,speed,lat,long,alt"
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
DRONET_FORMAT = "a3d.dronet-import/1"


def to_project_steering(dronet_rad: float) -> float:
    """DroNet's left-positive steering as the project's right-positive one (radians)."""
    return -dronet_rad


def to_dronet_steering(project_rad: float) -> float:
    return -project_rad


@dataclass(frozen=True)
class Experiment:
    path: Path
    kind: str  # "steering" or "collision"
    images: tuple[Path, ...]
    values: tuple[float, ...]  # DroNet's own: left-positive radians, or 0/1


def _first_int(name: str) -> int:
    m = re.search(r"\d+", name)
    return int(m.group()) if m else -1


def _read_column(path: Path, skip: int, delimiter: str | None) -> list[float]:
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read: {exc.strerror}") from None
    out = []
    for i, line in enumerate(lines[skip:], start=skip + 1):
        if not line.strip():
            continue
        first = line.split(delimiter)[0].strip() if delimiter else line.split()[0]
        try:
            out.append(float(first))
        except ValueError:
            raise ConfigError(f"{path}:{i}: expected a number first, got {first!r}") from None
    return out


def read_experiment(folder: Path) -> Experiment:
    """One experiment folder; ConfigError naming what is wrong with it."""
    steering, labels = folder / STEERING_FILE, folder / LABELS_FILE
    if steering.is_file():
        kind, values = "steering", _read_column(steering, 1, ",")
    elif labels.is_file():
        kind, values = "collision", _read_column(labels, 0, None)
        bad = [v for v in values if v not in (0.0, 1.0)]
        if bad:
            raise ConfigError(f"{labels}: collision labels must be 0 or 1, got {bad[0]:g}")
    else:
        raise ConfigError(f"{folder}: neither {STEERING_FILE} nor {LABELS_FILE} in it")
    img_dir = folder / IMAGES_DIR
    if not img_dir.is_dir():
        raise ConfigError(f"{folder}: no {IMAGES_DIR}/ folder")
    files = sorted(
        (p for p in img_dir.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES),
        key=lambda p: _first_int(p.name),
    )
    if not files:
        raise ConfigError(f"{img_dir}: no png or jpg images")
    if len(values) < len(files):
        raise ConfigError(
            f"{folder}: {len(files)} images but only {len(values)} "
            f"{'steering angles' if kind == 'steering' else 'labels'}"
        )
    return Experiment(folder, kind, tuple(files), tuple(values[: len(files)]))


def experiments(folder: Path) -> Iterator[tuple[str, Experiment]]:
    """(split, experiment) of a DroNet folder: a root with training/validation/testing,
    a split folder of experiments, or one experiment."""
    if not folder.is_dir():
        raise ConfigError(f"{folder}: not a folder")
    if (folder / IMAGES_DIR).is_dir():
        yield "train", read_experiment(folder)
        return
    splits = [
        (DRONET_SPLITS[d.name], d) for d in sorted(folder.iterdir()) if d.name in DRONET_SPLITS
    ]
    roots = splits or [("train", folder)]
    found = False
    for split, root in roots:
        for sub in sorted(p for p in root.iterdir() if p.is_dir()):
            found = True
            yield split, read_experiment(sub)
    if not found:
        raise ConfigError(
            f"{folder}: no DroNet experiment folders (each with {IMAGES_DIR}/ and "
            f"{STEERING_FILE} or {LABELS_FILE})"
        )


def import_dronet(
    folders: Sequence[Path],
    out: Path,
    shard_size: int = 500,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """DroNet folders as the project's shards in ``out/train``, ``out/val`` (and
    ``out/test`` for a ``testing`` split); returns the manifest."""
    writers: dict[str, ShardWriter] = {}
    rows: list[dict[str, Any]] = []
    for folder in folders:
        for split, exp in experiments(folder):
            w = writers.setdefault(split, ShardWriter(out / split, shard_size))
            steer = exp.kind == "steering"
            for i, (img_path, value) in enumerate(zip(exp.images, exp.values, strict=True)):
                img = frame_image(img_path.read_bytes())
                if img is None:
                    raise ConfigError(f"{img_path}: does not decode as an image")
                w.add(
                    {
                        "images": img,
                        "steering_rad": to_project_steering(value) if steer else 0.0,
                        "collision": 0 if steer else int(value),
                        "steering_known": int(steer),
                        "collision_known": int(not steer),
                        "experiment": exp.path.name,
                        "frame_index": i,
                    }
                )
            w.flush()  # a shard holds one experiment
            rows.append(
                {
                    "split": split,
                    "experiment": str(exp.path),
                    "kind": exp.kind,
                    "frames": len(exp.images),
                }
            )
            log(f"{exp.path}: {len(exp.images)} frames, {exp.kind} ({split})")
    manifest = {
        "format": DRONET_FORMAT,
        "frames": sum(r["frames"] for r in rows),
        "experiments": rows,
        "shards": {s: [p.name for p in w.paths] for s, w in writers.items()},
        "steering": "DroNet's left-positive radians negated: right positive, radians",
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")
    return manifest


class DronetWriter:
    """Frames into DroNet experiment folders (see the module doc): call :meth:`add` per
    frame of an experiment ``name`` in ``split`` (``train``/``val``/``test``), then
    :meth:`close`. A frame with a steering label goes into ``NAME_steering``, one with a
    collision label into ``NAME_collision``."""

    def __init__(self, out: Path) -> None:
        self.out = out
        self._open: dict[tuple[str, str], list[str]] = {}
        self._count: dict[tuple[str, str], int] = {}
        self.written: dict[str, int] = {}

    def _folder(self, split: str, name: str) -> Path:
        inv = {v: k for k, v in DRONET_SPLITS.items()}
        return self.out / inv.get(split, split) / name

    def add(
        self,
        split: str,
        name: str,
        image: np.ndarray,
        steering_rad: float | None,
        collision: int | None,
    ) -> None:
        first: Path | None = None
        for kind, value in (("steering", steering_rad), ("collision", collision)):
            if value is None:
                continue
            key = (split, f"{name}_{kind}")
            folder = self._folder(*key) / IMAGES_DIR
            i = self._count.get(key, 0)
            if i == 0:
                folder.mkdir(parents=True, exist_ok=True)
            path = folder / f"frame_{i:05d}.png"
            if first is None:
                if not cv2.imwrite(str(path), image):
                    raise ConfigError(f"{path}: cannot write the image")
                first = path
            else:
                try:
                    os.link(first, path)
                except OSError:
                    shutil.copyfile(first, path)
            self._count[key] = i + 1
            line = (
                f"{to_dronet_steering(value):.6f},0,0,0,0,0"
                if kind == "steering"
                else str(int(value))
            )
            self._open.setdefault(key, []).append(line)

    def close(self) -> dict[str, int]:
        """Write every experiment's label file; frames per experiment folder."""
        for (split, name), lines in self._open.items():
            folder = self._folder(split, name)
            if name.endswith("_steering"):
                text = STEERING_HEADER + "\n" + "\n".join(lines) + "\n"
                (folder / STEERING_FILE).write_text(text, encoding="utf-8")
            else:
                (folder / LABELS_FILE).write_text("\n".join(lines) + "\n", encoding="utf-8")
            self.written[str(folder.relative_to(self.out))] = len(lines)
        self._open.clear()
        return self.written


def shards_to_dronet(
    shard_dirs: Mapping[str, Sequence[Path]], out: Path, name_key: str = "log"
) -> dict[str, int]:
    """The project's shards (by split) as DroNet folders: one experiment pair per value of
    ``name_key`` in the shards (a log, an experiment; ``frames`` when there is none)."""
    w = DronetWriter(out)
    for split, paths in shard_dirs.items():
        for path in paths:
            with np.load(path, allow_pickle=False) as z:
                n = len(z["images"])
                names = z[name_key] if name_key in z.files else np.full(n, "frames")
                s_known = z["steering_known"] if "steering_known" in z.files else np.ones(n)
                c_known = z["collision_known"] if "collision_known" in z.files else np.ones(n)
                for i in range(n):
                    w.add(
                        split,
                        Path(str(names[i])).stem,
                        z["images"][i],
                        float(z["steering_rad"][i]) if s_known[i] else None,
                        int(z["collision"][i]) if c_known[i] else None,
                    )
    return w.close()
