"""A training run's checkpoint on disk: one file, written atomically, read with
``torch.load(weights_only=True)`` (tensors, numbers, strings and containers only).

What :class:`~train.nav.loop.TrainState` holds goes in as tensors (weights, optimiser
moments, the random generators, the frame pool's frames) and plain data (the history);
``load_checkpoint(save_checkpoint(state))`` gives the state back, so a resumed run goes
on exactly as it would have.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from a3d.errors import ConfigError
from train.nav.data import NavDataset
from train.nav.loop import EpochRecord, StepRecord, TrainHistory, TrainState
from train.nav.metrics import NavMetrics

CHECKPOINT_NAME = "checkpoint.pt"
CHECKPOINT_FORMAT = 1
# The trained road-pose head beside a weight set (training only: the served files do not
# include it), so a later round goes on with it instead of a fresh one.
ROAD_POSE_HEAD_NAME = "road_pose_head.pt"


def _metrics(d: dict[str, Any]) -> NavMetrics:
    d = dict(d)
    d["by_angle"] = {k: tuple(v) for k, v in d["by_angle"].items()}
    return NavMetrics(**d)


def _history_to(h: TrainHistory) -> dict[str, Any]:
    return {
        "steps": [dataclasses.astuple(s) for s in h.steps],
        "epochs": [
            {
                "epoch": e.epoch,
                "train_loss": e.train_loss,
                "val_loss": e.val_loss,
                "val": [dataclasses.asdict(m) for m in e.val],
            }
            for e in h.epochs
        ],
        "frames_seen": h.frames_seen,
    }


def _history_from(d: dict[str, Any]) -> TrainHistory:
    return TrainHistory(
        steps=[StepRecord(*s) for s in d["steps"]],
        epochs=[
            EpochRecord(
                e["epoch"], e["train_loss"], e["val_loss"], tuple(_metrics(m) for m in e["val"])
            )
            for e in d["epochs"]
        ],
        frames_seen=d["frames_seen"],
    )


def save_checkpoint(state: TrainState, out_dir: Path, extra: dict[str, Any] | None = None) -> Path:
    """Write ``out_dir/checkpoint.pt`` (via a temporary file and a rename: a run killed
    while writing leaves the previous checkpoint intact). ``extra``: plain data the
    caller needs to resume (e.g. what the frame source was)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    blob: dict[str, Any] = {
        "format": CHECKPOINT_FORMAT,
        "step": state.step,
        "model": state.model,
        "optimizer": state.optimizer,
        "numpy_rng": state.numpy_rng,
        "torch_rng": state.torch_rng,
        "history": _history_to(state.history),
        "order": torch.from_numpy(np.asarray(state.order, np.int64)),
        "cursor": state.cursor,
        "pool_frames_seen": state.pool_frames_seen,
        "extra": extra or {},
    }
    if state.pool is not None:
        blob["pool"] = {
            "images": torch.from_numpy(state.pool.images),
            "steering_rad": torch.from_numpy(state.pool.steering_rad),
            "collision": torch.from_numpy(state.pool.collision),
        }
        if state.pool.road_pose is not None:
            blob["pool"]["road_pose"] = torch.from_numpy(state.pool.road_pose)
    if state.road_pose_head is not None:
        blob["road_pose_head"] = state.road_pose_head
    path = out_dir / CHECKPOINT_NAME
    tmp = path.with_suffix(".tmp")
    torch.save(blob, tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(out_dir: Path) -> tuple[TrainState, dict[str, Any]]:
    """The state saved in ``out_dir`` and its ``extra``; ConfigError naming the file
    when it is missing or not a checkpoint of this format."""
    path = out_dir / CHECKPOINT_NAME
    if not path.is_file():
        raise ConfigError(f"no checkpoint to resume from: {path} does not exist")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a bad zip/pickle
        raise ConfigError(f"checkpoint {path} cannot be read: {exc}") from exc
    if not isinstance(blob, dict) or blob.get("format") != CHECKPOINT_FORMAT:
        raise ConfigError(f"checkpoint {path}: not a format-{CHECKPOINT_FORMAT} checkpoint")
    pool = None
    if "pool" in blob:
        p = blob["pool"]
        pose = p["road_pose"].numpy() if "road_pose" in p else None
        pool = NavDataset(
            p["images"].numpy(), p["steering_rad"].numpy(), p["collision"].numpy(), pose
        )
    state = TrainState(
        step=int(blob["step"]),
        model=blob["model"],
        optimizer=blob["optimizer"],
        numpy_rng=blob["numpy_rng"],
        torch_rng=blob["torch_rng"],
        history=_history_from(blob["history"]),
        order=blob["order"].numpy(),
        cursor=int(blob["cursor"]),
        pool=pool,
        pool_frames_seen=int(blob["pool_frames_seen"]),
        road_pose_head=blob.get("road_pose_head"),
    )
    return state, dict(blob["extra"])


def save_road_pose_head(head: dict[str, torch.Tensor] | None, out_dir: Path) -> Path:
    """Write the auxiliary head's weights to ``out_dir/road_pose_head.pt`` (atomically);
    None removes one left there by an earlier weight set, which these weights were not
    trained with."""
    path = out_dir / ROAD_POSE_HEAD_NAME
    if head is None:
        path.unlink(missing_ok=True)
        return path
    tmp = path.with_suffix(".tmp")
    torch.save(head, tmp)
    os.replace(tmp, path)
    return path


def load_road_pose_head(folder: Path) -> dict[str, torch.Tensor] | None:
    """The road-pose head trained with the weight set in ``folder``: its own file, else
    the one in the folder's checkpoint (runs from before the file existed); None when
    neither has one."""
    for name in (ROAD_POSE_HEAD_NAME, CHECKPOINT_NAME):
        path = folder / name
        if not path.is_file():
            continue
        try:  # mmap: a checkpoint holds the frame pool too, hundreds of MB
            blob = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
        except Exception as exc:  # torch raises many types for a bad zip/pickle
            raise ConfigError(f"{path} cannot be read: {exc}") from exc
        head = blob if name == ROAD_POSE_HEAD_NAME else blob.get("road_pose_head")
        if head is not None:
            if not isinstance(head, dict) or not all(
                isinstance(v, torch.Tensor) for v in head.values()
            ):
                raise ConfigError(f"{path}: not a road-pose head's weights")
            return {k: v.clone() for k, v in head.items()}
    return None
