"""Train -> curves -> export, and the accuracy grid of a model over resolution x JPEG quality.

IO around the pure pieces (:mod:`a3d.nav.training`, :mod:`a3d.nav.metrics`), shared by
``a3d model train`` / ``a3d model eval`` and ``scripts/train_model.py``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from a3d.nav.curves import CURVE_PNG, plot, write_csv
from a3d.nav.data import NavDataset, downscale, jpeg_roundtrip, load_shards
from a3d.nav.engines import NavEngine
from a3d.nav.export import export_weight_set
from a3d.nav.metrics import NavMetrics, nav_metrics
from a3d.nav.preprocess import RESOLUTIONS_PX
from a3d.nav.training import EpochRecord, TrainConfig, train

EVAL_QUALITIES: tuple[int, ...] = (0, 95, 60, 10)  # 0 = raw


def train_and_export(
    cfg: TrainConfig,
    train_shards: Sequence[str | Path],
    val_shards: Sequence[str | Path],
    out_dir: str | Path,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Train from shards, write curves (CSV, PNG) and the weight set into ``out_dir``."""
    out = Path(out_dir)
    train_data = load_shards(train_shards)
    val_data = load_shards(val_shards) if val_shards else None
    log(
        f"training on {len(train_data)} frames"
        + (f", validating on {len(val_data)}" if val_data is not None else "")
        + f"; {cfg.epochs} epochs x {cfg.steps_per_epoch} steps of {cfg.batch_size}, "
        f"{cfg.threads} thread(s), seed {cfg.seed}"
    )
    t0 = time.monotonic()

    def on_epoch(e: EpochRecord) -> None:
        vals = "  ".join(
            f"{m.resolution}px rmse {m.rmse:.3f} f1 {m.collision_f1:.2f}" for m in e.val
        )
        log(
            f"epoch {e.epoch + 1}/{cfg.epochs}: train {e.train_loss:.4f} "
            f"val {e.val_loss:.4f}  {vals}  ({time.monotonic() - t0:.0f} s)"
        )

    model, history = train(cfg, train_data, val_data, on_epoch)
    minutes = (time.monotonic() - t0) / 60
    write_csv(history, out)
    plot(history, out / CURVE_PNG)
    info = {
        "config": asdict(cfg),
        "train_frames": len(train_data),
        "val_frames": len(val_data) if val_data is not None else 0,
        "train_shards": [Path(p).name for p in train_shards],
        "val_shards": [Path(p).name for p in val_shards],
        "train_minutes": round(minutes, 2),
        "final_val": [m.as_json() for m in history.epochs[-1].val] if history.epochs else [],
    }
    export_weight_set(model, out, trained=True, info=info)
    log(f"trained in {minutes:.1f} min; weight set, curves and manifest in {out}")
    return info


def evaluate_grid(
    engine: NavEngine,
    data: NavDataset,
    resolutions: Sequence[int] = RESOLUTIONS_PX,
    qualities: Sequence[int] = EVAL_QUALITIES,
) -> list[NavMetrics]:
    """Metrics for every resolution x JPEG quality, through the given engine.

    Each 448 px frame is downscaled as at run time, JPEG round-tripped at the quality
    (0 = raw) and run through ``engine.infer_resized``, i.e. the deployed path.
    """
    rows: list[NavMetrics] = []
    for r in resolutions:
        small = [downscale(im, r) for im in data.images]
        for q in qualities:
            steer = np.empty(len(data), np.float64)
            prob = np.empty(len(data), np.float64)
            for i, im in enumerate(small):
                out = engine.infer_resized(jpeg_roundtrip(im, q))
                steer[i], prob[i] = out.steering_rad, out.collision_prob
            rows.append(nav_metrics(r, q, steer, data.steering_rad, prob, data.collision))
    return rows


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
