"""Training curves: the history of a run as CSV files and one PNG figure."""

from __future__ import annotations

import csv
import math
from dataclasses import asdict
from pathlib import Path

from train.nav.loop import EpochRecord, StepRecord, TrainHistory
from train.nav.metrics import NavMetrics

STEPS_CSV = "train_steps.csv"
EPOCHS_CSV = "train_epochs.csv"
CURVE_PNG = "training_curve.png"


def write_csv(history: TrainHistory, out_dir: Path) -> tuple[Path, Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    steps = out_dir / STEPS_CSV
    with steps.open("w", newline="", encoding="utf-8") as f:
        if history.steps:
            w = csv.DictWriter(f, fieldnames=list(asdict(history.steps[0])))
            w.writeheader()
            for s in history.steps:
                w.writerow(asdict(s))
    epochs = out_dir / EPOCHS_CSV
    with epochs.open("w", newline="", encoding="utf-8") as f:
        w2 = csv.writer(f)
        header = ["epoch", "train_loss", "val_loss"]
        res = [m.resolution for m in history.epochs[0].val] if history.epochs else []
        for r in res:
            header += [f"val_rmse_{r}", f"val_eva_{r}", f"val_acc_{r}", f"val_f1_{r}"]
        w2.writerow(header)
        for e in history.epochs:
            row: list[object] = [e.epoch, e.train_loss, e.val_loss]
            for m in e.val:
                row += [m.rmse, m.eva, m.collision_acc, m.collision_f1]
            w2.writerow(row)
    return steps, epochs


def plot(history: TrainHistory, path: Path, title: str = "DroNet-SPP training") -> Path:
    """Loss per step (smoothed, by resolution) and validation metrics per epoch."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 3.6), dpi=90)
    steps = history.steps
    for r in sorted({s.resolution_px for s in steps}):
        xs = [s.step for s in steps if s.resolution_px == r]
        ys = [s.loss for s in steps if s.resolution_px == r]
        ax1.plot(xs, _smooth(ys, 25), label=f"train loss @ {r} px", lw=1)
    if history.epochs and not math.isnan(history.epochs[0].val_loss):
        per = max(1, len(steps) // max(1, len(history.epochs)))
        ax1.plot(
            [(e.epoch + 1) * per for e in history.epochs],
            [e.val_loss for e in history.epochs],
            "k.-",
            label="val loss (beta=1)",
        )
    ax1.set_yscale("log")
    ax1.set_xlabel("step")
    ax1.set_ylabel("loss")
    ax1.legend(fontsize=7)
    ax1.grid(alpha=0.3)
    if history.epochs and history.epochs[0].val:
        for i, m0 in enumerate(history.epochs[0].val):
            ax2.plot(
                [e.epoch for e in history.epochs],
                [e.val[i].rmse for e in history.epochs],
                ".-",
                label=f"steering RMSE @ {m0.resolution} px",
            )
        ax3 = ax2.twinx()
        for i, m0 in enumerate(history.epochs[0].val):
            ax3.plot(
                [e.epoch for e in history.epochs],
                [e.val[i].collision_f1 for e in history.epochs],
                "x--",
                label=f"collision F1 @ {m0.resolution} px",
            )
        ax3.set_ylabel("collision F1")
        ax3.set_ylim(0, 1)
        ax3.legend(fontsize=7, loc="lower left")
        ax2.set_ylabel("RMSE (rad)")
        ax2.set_xlabel("epoch")
        ax2.legend(fontsize=7, loc="upper right")
        ax2.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def _smooth(ys: list[float], window: int) -> list[float]:
    out, acc = [], 0.0
    for i, y in enumerate(ys):
        acc += y
        if i >= window:
            acc -= ys[i - window]
        out.append(acc / min(i + 1, window))
    return out


def read_csv(out_dir: Path) -> TrainHistory:
    """A run's history back from its CSV files (to re-plot it)."""
    history = TrainHistory()
    with (out_dir / STEPS_CSV).open(encoding="utf-8") as f:
        for row in csv.DictReader(f):
            history.steps.append(
                StepRecord(
                    int(row["step"]),
                    int(row["epoch"]),
                    int(row["resolution_px"]),
                    float(row["loss"]),
                    float(row["mse"]),
                    float(row["bce"]),
                    float(row["beta"]),
                    int(row["k_mse"]),
                    int(row["k_bce"]),
                    float(row["lr"]),
                    float(row.get("pose_mse", 0.0)),  # absent in curves before the head
                )
            )
    with (out_dir / EPOCHS_CSV).open(encoding="utf-8") as f:
        reader = csv.reader(f)
        header = next(reader)
        res = [int(h.rsplit("_", 1)[1]) for h in header[3::4]]
        for cells in reader:
            v = [float(x) for x in cells[3:]]
            metrics = tuple(
                NavMetrics(r, 0, v[4 * i], v[4 * i + 1], v[4 * i + 2], v[4 * i + 3], 0)
                for i, r in enumerate(res)
            )
            history.epochs.append(
                EpochRecord(int(cells[0]), float(cells[1]), float(cells[2]), metrics)
            )
    return history
