"""Train -> curves -> export, and the accuracy grid of a model over resolution x JPEG quality.

IO around the pure pieces (:mod:`train.nav.loop`, :mod:`train.nav.metrics`), shared by
``a3d model train`` / ``a3d model eval`` and ``scripts/train_model.py``.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from torch import Tensor, nn

from a3d.extras import missing
from a3d.nav.engines import NavEngine
from a3d.nav.preprocess import CENTRE_SQUARE, resize_gray
from a3d.progress import progress_bar
from train.nav.checkpoint import save_checkpoint, save_road_pose_head
from train.nav.curves import CURVE_PNG, plot, write_csv
from train.nav.data import NavDataset, downscale, jpeg_roundtrip, load_shards
from train.nav.export import export_weight_set
from train.nav.loop import EpochRecord, NavTrainConfig, StepRecord, TrainState, train
from train.nav.metrics import NavMetrics, nav_metrics
from train.nav.stream import FrameSource

EVAL_QUALITIES: tuple[int, ...] = (0, 95, 60, 10)  # 0 = raw


def train_and_export(
    cfg: NavTrainConfig,
    train_data: Sequence[str | Path] | NavDataset | FrameSource,
    val_data: Sequence[str | Path] | NavDataset | None,
    out_dir: str | Path,
    log: Callable[[str], None] = print,
    *,
    resume: TrainState | None = None,
    init_state: dict[str, Tensor] | None = None,
    init_road_pose_head: dict[str, Tensor] | None = None,
    checkpoint_extra: dict[str, Any] | None = None,
    quiet: bool = False,
    teachers: Sequence[nn.Module] = (),
    info_extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Train (from shards, a dataset or a frame source), write curves (CSV, PNG) and the
    weight set into ``out_dir``.

    A checkpoint goes to ``out_dir`` after every epoch (with ``checkpoint_extra``);
    ``resume`` (from :func:`train.nav.checkpoint.load_checkpoint`) goes on from one.
    ``init_state`` starts from trained weights (``init_road_pose_head``: and the head
    trained with them); a trained road-pose head is kept beside the weight set
    (:data:`~train.nav.checkpoint.ROAD_POSE_HEAD_NAME`, not a served file). ``teachers``
    and ``cfg.teacher_weight`` distil their mean prediction into the targets. A progress
    bar (loss, ETA) runs on a terminal unless ``quiet``; each epoch is logged with its
    ETA either way. ``info_extra`` joins the manifest's info (where the data came from).
    """
    out = Path(out_dir)
    t_load = time.monotonic()
    train_shards: list[str] = []
    val_shards: list[str] = []
    if isinstance(train_data, str | Path):
        train_data = [train_data]
    if isinstance(val_data, str | Path):
        val_data = [val_data]
    if isinstance(train_data, NavDataset):
        data: NavDataset | FrameSource = train_data
        source = f"{len(train_data)} frames"
    elif isinstance(train_data, Sequence):
        train_shards = [Path(p).name for p in train_data]
        data = load_shards(train_data)
        source = f"{len(data)} frames in {len(train_shards)} shards"
    else:
        data = train_data
        source = train_data.describe()
    if val_data is None or isinstance(val_data, NavDataset):
        val = val_data
    else:
        val_shards = [Path(p).name for p in val_data]
        val = load_shards(val_data) if val_data else None
    log(
        f"training on {source}"
        + (f", validating on {len(val)}" if val is not None else "")
        + f"; {cfg.epochs} epochs x {cfg.steps_per_epoch} steps of {cfg.batch_size}, "
        f"{cfg.threads} thread(s), seed {cfg.seed}"
        + (
            f"; targets {cfg.teacher_weight:g} of the way to {len(teachers)} teachers' mean"
            if teachers
            else ""
        )
    )
    t0 = time.monotonic()
    cpu0 = time.process_time()
    load1 = _load_average()
    total = cfg.epochs * cfg.steps_per_epoch
    first = resume.step if resume is not None else 0
    before = dict(checkpoint_extra or {})
    if resume is not None:
        log(f"resuming at step {first} of {total}")
    spent_before = (
        float(before.pop("train_minutes", 0.0)),
        float(before.pop("train_cpu_minutes", 0.0)),
    )

    def minutes_so_far() -> tuple[float, float]:
        return (
            spent_before[0] + (time.monotonic() - t0) / 60,
            spent_before[1] + (time.process_time() - cpu0) / 60,
        )

    def on_epoch(e: EpochRecord) -> None:
        vals = "  ".join(
            f"{m.resolution}px rmse {m.rmse:.3f} f1 {m.collision_f1:.2f}" for m in e.val
        )
        done = (e.epoch + 1) * cfg.steps_per_epoch
        elapsed = time.monotonic() - t0
        eta = elapsed / max(done - first, 1) * (total - done)
        log(
            f"epoch {e.epoch + 1}/{cfg.epochs}: train {e.train_loss:.4f} "
            f"val {e.val_loss:.4f}  {vals}  ({elapsed:.0f} s, ETA {eta / 60:.1f} min, "
            f"load average {_load_average():.1f})"
        )

    last_head: list[dict[str, Tensor] | None] = [None]

    def on_checkpoint(state: TrainState) -> None:
        last_head[0] = state.road_pose_head
        wall, cpu = minutes_so_far()
        save_checkpoint(state, out, {**before, "train_minutes": wall, "train_cpu_minutes": cpu})

    with progress_bar(total, "train", unit="step", quiet=quiet, initial=first) as bar:

        def on_step(rec: StepRecord) -> None:
            bar.update(1)
            if rec.step % 10 == 0:
                shown: dict[str, object] = {"loss": f"{rec.loss:.4f}", "px": rec.resolution_px}
                if cfg.road_pose_weight > 0:
                    shown["pose"] = f"{rec.pose_mse:.4f}"
                bar.set_postfix(shown, refresh=False)

        model, history = train(
            cfg,
            data,
            val,
            on_epoch,
            on_step=on_step,
            on_checkpoint=on_checkpoint,
            resume=resume,
            init_state=init_state,
            init_road_pose_head=init_road_pose_head,
            teachers=teachers,
        )
    minutes, cpu_minutes = minutes_so_far()
    write_csv(history, out)
    info = {
        "config": asdict(cfg),
        "train_source": source,
        "train_frames": history.frames_seen,
        "val_frames": len(val) if val is not None else 0,
        "train_shards": train_shards,
        "val_shards": val_shards,
        "train_minutes": round(minutes, 2),
        "train_cpu_minutes": round(cpu_minutes, 2),
        "setup_minutes": round((t0 - t_load) / 60, 2),
        "load_average_start_end": [round(load1, 2), round(_load_average(), 2)],
        "final_val": [m.as_json() for m in history.epochs[-1].val] if history.epochs else [],
        **(info_extra or {}),
    }
    export_weight_set(model, out, trained=True, info=info)
    save_road_pose_head(last_head[0], out)
    # The curve after the weights: a missing plotting library never costs a trained model.
    if (why := missing("matplotlib")) is None:
        plot(history, out / CURVE_PNG)
    else:
        log(f"no training curve PNG ({why}); the curve's numbers are in the CSV")
    log(
        f"trained in {minutes:.1f} min ({cpu_minutes:.1f} CPU min) on "
        f"{history.frames_seen} distinct frames; "
        f"weight set, curves and manifest in {out}"
    )
    return info


def _load_average() -> float:
    """The 1-minute load average (the machine may be shared: reported with the time)."""
    try:
        return float(os.getloadavg()[0])
    except OSError:
        return math.nan


def evaluate_grid(
    engine: NavEngine,
    data: NavDataset,
    resolutions: Sequence[int] | None = None,
    qualities: Sequence[int] = EVAL_QUALITIES,
    quiet: bool = False,
    crop: str | None = None,
) -> list[NavMetrics]:
    """Metrics for every resolution (default: the engine's) x JPEG quality.

    Each 448 px frame is cropped and resized as at run time (``crop``, default: the
    weight set's), JPEG round-tripped at the quality (0 = raw) and run through
    ``engine.infer_resized``, i.e. the deployed path.
    """
    rows: list[NavMetrics] = []
    resolutions = engine.resolutions_px if resolutions is None else resolutions
    crop = engine.crop if crop is None else crop
    cells = len(resolutions) * len(qualities) * len(data)
    with progress_bar(cells, "eval", unit="frame", quiet=quiet) as bar:
        for r in resolutions:
            if crop == CENTRE_SQUARE:
                small = [downscale(im, r) for im in data.images]
            else:
                small = [resize_gray(im, r, crop) for im in data.images]
            for q in qualities:
                steer = np.empty(len(data), np.float64)
                prob = np.empty(len(data), np.float64)
                for i, im in enumerate(small):
                    out = engine.infer_resized(jpeg_roundtrip(im, q))
                    steer[i], prob[i] = out.steering_rad, out.collision_prob
                bar.update(len(data))
                known = (data.steering_known, data.collision_known)
                metrics = nav_metrics(r, q, steer, data.steering_rad, prob, data.collision, *known)
                rows.append(metrics)
    return rows


def format_angle_table(rows: Sequence[NavMetrics]) -> str:
    """Steering RMSE per bin of |label| (and the mean pred/label ratio), one row each."""
    if not rows or not rows[0].by_angle:
        return ""
    bins = list(rows[0].by_angle)
    counts = " / ".join(str(rows[0].by_angle[b][2]) for b in bins)
    lines = [
        f"Steering RMSE (rad) by |label| (rad); in brackets mean prediction / label; "
        f"frames per bin: {counts}",
        "",
        "| resolution | JPEG quality | " + " | ".join(bins) + " |",
        "|---|---|" + "---|" * len(bins),
    ]
    for m in rows:
        q = "raw" if m.jpeg_quality == 0 else str(m.jpeg_quality)
        cells = []
        for b in bins:
            e, ratio, n = m.by_angle[b]
            cells.append(
                "-" if n == 0 else f"{e:.3f}" + ("" if math.isnan(ratio) else f" ({ratio:.2f})")
            )
        lines.append(f"| {m.resolution} | {q} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def format_table(rows: Sequence[NavMetrics]) -> str:
    lines = [
        "| resolution | JPEG quality | steering RMSE (rad) | EVA | collision acc | collision F1 |",
        "|---|---|---|---|---|---|",
    ]
    for m in rows:
        q = "raw" if m.jpeg_quality == 0 else str(m.jpeg_quality)
        lines.append(
            f"| {m.resolution} | {q} | {m.rmse:.4f} | {m.eva:.3f} | "
            f"{m.collision_acc:.3f} | {m.collision_f1:.3f} |"
        )
    return "\n".join(lines)
