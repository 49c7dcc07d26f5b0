"""Fine-tuning a trained weight set on a new road's frames, with a replay share of the
old training distribution so the old roads are not forgotten.

The new road's frames (``a3d model dataset --from-log`` / ``--from-dronet`` shards) are
few and all of one look: trained on alone, the network forgets what it knew (the
catastrophic forgetting of continual learning). The replay share is drawn from the
distribution the shipped weights were trained on, not from a stored copy of it: frames
rendered once, at the start, on the recipe's generated training routes with the sampling
and labels the weights were trained with (their manifest's ``info.recipe``; for the
shipped weights the routes' own looks and the appearance width they saw), seeded, ``replay_count``
of them so that they are ``replay_frac`` of the mixed set. The mix is one fixed dataset:
uniform batches walk through its permutations, so each batch holds ``replay_frac`` of
replay frames on average (a label-balanced run draws by |steering| instead and the share
moves with the labels). The replay frames are written to ``out/replay/`` and read back
on ``--resume`` (the same frames, no rendering).
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from a3d.errors import ConfigError
from a3d.nav.artifacts import STATE_DICT_NAME, load_model, load_weight_set
from sim.world.labels import LabelConfig
from sim.world.route import Route
from train.nav.checkpoint import load_road_pose_head
from train.nav.data import NavDataset, concat_datasets, load_shards
from train.nav.dataset import SampleConfig
from train.nav.loop import NavTrainConfig, TrainState

REPLAY_DIR = "replay"
REPLAY_SHARD = "shard-00000.npz"
REPLAY_META = "replay.json"
# About the measured mix (300 rendered frames beside 3,000 of the new road).
DEFAULT_REPLAY_FRAC = 0.1


def replay_count(new_frames: int, replay_frac: float) -> int:
    """Replay frames that make ``replay_frac`` of a mix with ``new_frames`` new ones."""
    if not 0.0 <= replay_frac < 1.0:
        raise ConfigError(f"the replay share must be in [0, 1), got {replay_frac}")
    if new_frames < 0:
        raise ConfigError(f"new frames must be >= 0, got {new_frames}")
    return round(new_frames * replay_frac / (1.0 - replay_frac))


def render_replay(
    routes: Sequence[Route],
    n: int,
    seed: int,
    sample: SampleConfig,
    labels: LabelConfig,
) -> NavDataset:
    """``n`` frames of the old distribution: rendered on ``routes`` as the recipe does."""
    from train.nav.dataset import sample_frames
    from train.nav.recipe import frames_to_dataset

    frames = list(sample_frames(list(routes), n, seed, sample, labels=labels))
    return frames_to_dataset(frames, f"{n} replay frames from {len(routes)} routes")


def replay_frames(
    out: Path,
    routes: Sequence[Route],
    n: int,
    seed: int,
    sample: SampleConfig,
    labels: LabelConfig,
    log: Callable[[str], None] = print,
) -> NavDataset | None:
    """The replay share in ``out/replay/``: read back when it was rendered the same way
    before (a resumed run), else rendered and written (atomically). None when ``n`` is 0."""
    if n == 0:
        return None
    folder = out / REPLAY_DIR
    meta = {
        "frames": n,
        "seed": seed,
        "routes": [r.name for r in routes],
        "sample": asdict(sample),
        "labels": asdict(labels),
    }
    meta_path = folder / REPLAY_META
    shard = folder / REPLAY_SHARD
    if meta_path.is_file() and shard.is_file():
        if json.loads(meta_path.read_text("utf-8")) == meta:
            log(f"replay: {n} frames rendered before, read from {shard}")
            return load_shards([shard])
        log(f"replay: {folder} was rendered another way; rendering again")
    log(f"replay: rendering {n} frames on {len(routes)} training routes (seed {seed})")
    data = render_replay(routes, n, seed, sample, labels)
    folder.mkdir(parents=True, exist_ok=True)
    tmp = folder / (REPLAY_SHARD + ".tmp.npz")
    arrays: dict[str, np.ndarray] = {
        "images": data.images,
        "steering_rad": data.steering_rad,
        "collision": data.collision,
    }
    if data.road_pose is not None:
        arrays["road_pose"] = data.road_pose
    np.savez(tmp, **arrays)  # type: ignore[arg-type]
    os.replace(tmp, shard)
    meta_path.write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    return data


def trained_sampling(
    weights: Path, fallback: SampleConfig, fallback_labels: LabelConfig
) -> tuple[SampleConfig, LabelConfig]:
    """How ``weights``' own training frames were placed and labelled (its manifest's
    ``info.recipe``), so the replay is their distribution; the fallbacks when the
    manifest does not say (weights trained on shards). No visited poses: those belong
    to the rollouts of a recipe run."""
    from dataclasses import fields, replace

    recipe = load_weight_set(weights).manifest.get("info", {}).get("recipe", {})
    sample, labels = fallback, fallback_labels
    if isinstance(recipe.get("sample"), dict):
        known = {f.name for f in fields(SampleConfig)}
        sample = SampleConfig(**{k: v for k, v in recipe["sample"].items() if k in known})
    if isinstance(recipe.get("labels"), dict):
        known = {f.name for f in fields(LabelConfig)}
        labels = LabelConfig(**{k: v for k, v in recipe["labels"].items() if k in known})
    return replace(sample, visited_frac=0.0), labels


def weights_sha256(folder: Path) -> str:
    """The state dict's SHA-256 from a weight set's manifest (after its check)."""
    ws = load_weight_set(folder)
    ws.verify()
    return str(ws.manifest["files"][STATE_DICT_NAME]["sha256"])


def data_sha(paths: Sequence[Path]) -> str:
    """A short digest of the training shards' names and sizes (what a resume must match)."""
    h = hashlib.sha256()
    for p in paths:
        h.update(f"{Path(p).resolve()}:{Path(p).stat().st_size}\n".encode())
    return h.hexdigest()[:16]


def finetune(
    cfg: NavTrainConfig,
    from_weights: Path,
    train_shards: Sequence[Path],
    val_shards: Sequence[Path],
    out: Path,
    replay: Callable[[int], NavDataset | None],
    replay_frac: float,
    *,
    resume: bool = False,
    quiet: bool = False,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Fine-tune ``from_weights`` on ``train_shards`` mixed with ``replay(n)`` (``n`` from
    :func:`replay_count`) into ``out``; checkpoints after every epoch, ``resume`` goes on
    from ``out``'s (with the same weights and shards, or a ConfigError)."""
    from train.nav.checkpoint import CHECKPOINT_NAME, load_checkpoint
    from train.nav.pipeline import train_and_export

    start_sha = weights_sha256(from_weights)
    new = load_shards(train_shards)
    n_replay = replay_count(len(new), replay_frac)
    extra: dict[str, Any] = {
        "from_weights_sha256": start_sha,
        "data_sha": data_sha(train_shards),
        "replay_frames": n_replay,
    }
    state: TrainState | None = None
    checkpoint_extra = dict(extra)
    if resume:
        if not (out / CHECKPOINT_NAME).is_file():
            raise ConfigError(f"--resume: no {CHECKPOINT_NAME} in {out}")
        state, saved = load_checkpoint(out)
        for key, what in (
            ("from_weights_sha256", "--from-weights"),
            ("data_sha", "--data"),
            ("replay_frames", "--replay-frac"),
        ):
            if saved.get(key) != extra[key]:
                raise ConfigError(
                    f"{out / CHECKPOINT_NAME} was fine-tuned with another {what}: "
                    "resume with the same one"
                )
        checkpoint_extra = {**saved, **extra}  # with the minutes spent before
    old = replay(n_replay)
    data = new if old is None else concat_datasets([new, old])
    log(
        f"fine-tuning {from_weights} on {len(new)} new frames"
        + (f" and {len(old)} replay frames ({len(old) / len(data):.0%})" if old else "")
    )
    val = load_shards(val_shards) if val_shards else None
    info_extra = {
        "finetune": {
            "from_weights": str(from_weights),
            "from_weights_sha256": start_sha,
            "data": sorted({str(Path(p).parent.parent) for p in train_shards}),
            "new_frames": len(new),
            "replay_frames": 0 if old is None else len(old),
            "replay_frac": replay_frac,
        }
    }
    head = load_road_pose_head(from_weights) if cfg.road_pose_weight > 0 else None
    return train_and_export(
        cfg,
        data,
        val,
        out,
        log,
        resume=state,
        init_state=None if state is not None else load_model(from_weights).state_dict(),
        init_road_pose_head=head,
        checkpoint_extra=checkpoint_extra,
        quiet=quiet,
        info_extra=info_extra,
    )
