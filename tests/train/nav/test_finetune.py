"""``a3d model train --from-weights W --data DIR...``: a trained weight set fine-tuned on
a new road's shards with a rendered replay share, checkpointed and resumable."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from a3d.cli import main
from a3d.errors import ConfigError
from a3d.nav.artifacts import default_weights_dir, load_model, load_weight_set
from train.nav.finetune import REPLAY_DIR, REPLAY_META, replay_count
from train.nav.recipe import PRESETS


def _road(folder: Path, n: int, seed: int) -> Path:
    """A log dataset's shape: steering labels, no collision label (masked)."""
    rng = np.random.default_rng(seed)
    (folder / "train").mkdir(parents=True)
    np.savez(
        folder / "train" / "shard-00000.npz",
        images=rng.integers(0, 256, (n, 448, 448), dtype=np.uint8),
        steering_rad=rng.uniform(-0.4, 0.4, n).astype(np.float32),
        collision=np.zeros(n, np.uint8),
        collision_known=np.zeros(n, np.uint8),
    )
    return folder


def test_the_replay_share_is_that_share_of_the_mix() -> None:
    assert replay_count(3000, 0.1) == 333
    assert replay_count(16, 0.5) == 16
    assert replay_count(16, 0.0) == 0
    for bad in (1.0, -0.1):
        with pytest.raises(ConfigError, match="replay share"):
            replay_count(10, bad)


def test_the_teach_preset_is_the_shipped_fine_tune_in_ten_short_epochs() -> None:
    teach, shipped = PRESETS["teach"], PRESETS["shipped"]
    assert (teach.finetune.epochs, teach.finetune.steps_per_epoch) == (10, 100)
    assert (teach.finetune.lr, teach.finetune.label_balance) == (shipped.finetune.lr, 0.0)
    assert teach.sample == shipped.sample and teach.seed == shipped.seed
    # Its parent, what --data fine-tunes without --from-weights, is the shipped weights.
    assert teach.parent is not None
    assert load_weight_set(teach.parent).manifest == load_weight_set().manifest


def test_fine_tune_starts_from_the_weights_mixes_replay_and_resumes(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    road_a, road_b = _road(tmp_path / "a", 10, 0), _road(tmp_path / "b", 6, 1)
    out = tmp_path / "taught"
    shipped = Path(str(default_weights_dir()))
    argv = ["model", "train", "--from-weights", str(shipped), "--out", str(out)]
    argv += ["--data", str(road_a), "--data", str(road_b), "--replay-frac", "0.5"]
    argv += ["--preset", "short", "--train-routes", "1", "--curvy-routes", "0"]
    argv += ["--batch-size", "8", "--steps-per-epoch", "2", "--threads", "1", "--quiet"]
    argv += ["--finetune-lr", "1e-7"]
    assert main([*argv, "--epochs", "1"]) == 0  # as if stopped after epoch 1 of 2
    text = capsys.readouterr().out
    assert "rendering 16 frames on 1 training routes" in text
    assert "on 16 new frames and 16 replay frames (50%)" in text
    meta = json.loads((out / REPLAY_DIR / REPLAY_META).read_text())
    assert meta["frames"] == 16 and meta["sample"]["random_look_frac"] == 0.0

    assert main([*argv, "--epochs", "2", "--resume"]) == 0
    text = capsys.readouterr().out
    assert "resuming at step 2 of 4" in text and "read from" in text  # no second render
    assert (out / "train_steps.csv").read_text().count("\n") == 1 + 4
    info = load_weight_set(out).manifest["info"]
    ft = info["finetune"]
    assert (ft["new_frames"], ft["replay_frames"], ft["replay_frac"]) == (16, 16, 0.5)
    assert ft["data"] == sorted([str(road_a), str(road_b)])
    assert info["train_frames"] == 32
    # A learning rate of 1e-7 over 4 steps: still the shipped weights, not DroNet's init.
    # (Parameters only: the batch norms' running statistics move with every batch.)
    before = dict(load_model(shipped).named_parameters())
    after = dict(load_model(out).named_parameters())
    worst = max(float((before[k] - after[k]).detach().abs().max()) for k in before)
    assert worst < 1e-4
    assert any(not torch.equal(before[k], after[k]) for k in before)

    assert main([*argv, "--epochs", "2", "--resume", "--replay-frac", "0.2"]) == 2
    assert "another --replay-frac" in capsys.readouterr().err


def test_fine_tune_refusals(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    road = _road(tmp_path / "a", 10, 0)
    base = ["model", "train", "--out", str(tmp_path / "m"), "--quiet"]
    assert main([*base, "--data", str(road), "--replay-frac", "0.1"]) == 2
    assert "give --from-weights and --data" in capsys.readouterr().err
    fw = ["--from-weights", str(default_weights_dir()), "--data", str(road)]
    assert main([*base, *fw, "--resume"]) == 2
    assert "no checkpoint.pt" in capsys.readouterr().err
