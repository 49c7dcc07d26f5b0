"""``a3d model ...`` on a tiny synthetic dataset: train -> weight set -> eval --json."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from a3d.cli import main
from a3d.nav.artifacts import load_weight_set

KEYS = {"resolution", "jpeg_quality", "rmse", "eva", "collision_acc", "collision_f1"}


def write_shard(path: Path, n: int, seed: int) -> Path:
    rng = np.random.default_rng(seed)
    steer = rng.uniform(-0.5, 0.5, n).astype(np.float32)
    coll = (np.arange(n) % 2).astype(np.uint8)
    imgs = rng.integers(0, 256, (n, 448, 448), dtype=np.uint8)
    np.savez(path, images=imgs, steering_rad=steer, collision=coll)
    return path


def test_train_then_eval_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = tmp_path / "data"
    (data / "train").mkdir(parents=True)
    (data / "val").mkdir()
    write_shard(data / "train" / "shard-00000.npz", 16, 0)
    write_shard(data / "val" / "shard-00000.npz", 6, 1)
    out = tmp_path / "model"
    argv = ["model", "train", "--data", str(data), "--out", str(out)]
    argv += ["--epochs", "1", "--steps-per-epoch", "2", "--batch-size", "8", "--threads", "1"]
    assert main(argv) == 0
    ws = load_weight_set(out)
    assert ws.trained and ws.manifest["info"]["train_frames"] == 16
    assert (out / "train_steps.csv").read_text().count("\n") == 3
    assert (out / "training_curve.png").stat().st_size > 1000
    capsys.readouterr()

    shard = write_shard(tmp_path / "held_out.npz", 5, 2)
    argv = ["model", "eval", "--data", str(shard), "--weights", str(out), "--json"]
    assert main(argv) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 12
    assert all(set(r) >= KEYS for r in rows)
    grid = {(r["resolution"], r["jpeg_quality"]) for r in rows}
    assert grid == {(r, q) for r in (112, 224, 448) for q in (0, 95, 60, 10)}

    assert main(["model", "eval", "--data", str(shard), "--weights", str(out)]) == 0
    table = capsys.readouterr().out
    assert "| 448 | raw |" in table and "| 112 | 10 |" in table


def test_missing_shards_and_bad_weights_are_user_errors(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["model", "train", "--data", str(tmp_path), "--out", str(tmp_path / "m")]) == 2
    assert "no training shards" in capsys.readouterr().err
    assert main(["model", "info", "--weights", str(tmp_path)]) == 2
    assert "manifest" in capsys.readouterr().err


def test_eval_renders_held_out_frames_on_the_fly(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["model", "eval", "--route", "campus", "--frames", "6", "--json"]
    assert main(argv) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 12 and all(r["samples"] == 6 for r in rows)
