"""DroNet's loss (hard mining, beta and k schedules), metrics, data and a tiny training run."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from a3d.errors import ConfigError, InputError
from train.nav.data import AugmentConfig, NavDataset, jpeg_roundtrip, load_shards, make_batch
from train.nav.loop import (
    NavTrainConfig,
    distilled_targets,
    dronet_beta,
    dronet_k,
    hard_mined_bce,
    hard_mined_mse,
    train,
)
from train.nav.metrics import accuracy, explained_variance, f1_score, nav_metrics, rmse
from train.nav.stream import FramePool


def test_hard_mined_mse_keeps_the_k_largest_and_divides_by_k() -> None:
    pred = torch.tensor([0.0, 1.0, 0.5, -2.0, 0.1])
    true = torch.tensor([0.0, 0.0, 0.0, 0.0, 0.0])
    # squared errors 0, 1, 0.25, 4, 0.01 -> top 2 = 4 + 1
    assert hard_mined_mse(pred, true, 2).item() == pytest.approx(5.0 / 2)
    assert hard_mined_mse(pred, true, 5).item() == pytest.approx(5.26 / 5)
    # k larger than the valid samples: DroNet still divides by k
    mask = torch.tensor([1.0, 1.0, 0.0, 0.0, 0.0])
    assert hard_mined_mse(pred, true, 3, mask).item() == pytest.approx(1.0 / 3)
    assert hard_mined_mse(pred, true, 3, torch.zeros(5)).item() == 0.0


def test_hard_mined_bce_on_a_hand_built_batch() -> None:
    p = torch.tensor([0.9, 0.2, 0.6, 0.5])
    label = torch.tensor([1.0, 1.0, 0.0, 1.0])
    logit = torch.log(p / (1 - p))
    per = [-math.log(0.9), -math.log(0.2), -math.log(0.4), -math.log(0.5)]
    top2 = sorted(per, reverse=True)[:2]
    assert hard_mined_bce(logit, label, 2).item() == pytest.approx(sum(top2) / 2, rel=1e-5)
    loss = hard_mined_bce(logit.requires_grad_(), label, 1)
    loss.backward()  # type: ignore[no-untyped-call]
    assert logit.grad is not None
    # only the hardest sample (p=0.2 for a collision) gets a gradient
    assert torch.count_nonzero(logit.grad).item() == 1 and logit.grad[1] < 0


def test_dronet_schedules() -> None:
    assert dronet_beta(0) == 0.0 and dronet_beta(10) == 0.0
    assert dronet_beta(20) == pytest.approx(1 - math.exp(-1))
    assert dronet_beta(100) == pytest.approx(1 - math.exp(-9))
    assert dronet_k(0, 32, 10) == 32 and dronet_k(30, 32, 10) == 32
    assert dronet_k(60, 32, 10) == round(32 - 22 * (1 - math.exp(-1)))
    assert dronet_k(100, 32, 5) == round(32 - 27 * (1 - math.exp(-70 / 30)))
    assert dronet_k(1e6, 32, 5) == 5


def test_metrics_on_hand_worked_numbers() -> None:
    true = [0.0, 0.2, -0.2, 0.4]
    pred = [0.1, 0.2, -0.1, 0.2]
    assert rmse(pred, true) == pytest.approx(math.sqrt((0.01 + 0 + 0.01 + 0.04) / 4))
    # residuals -0.1, 0, -0.1, 0.2: var 0.015; var(true) = 0.05
    assert explained_variance(pred, true) == pytest.approx(1 - 0.015 / 0.05)
    assert math.isnan(explained_variance([1.0, 2.0], [3.0, 3.0]))
    prob = [0.9, 0.6, 0.4, 0.1, 0.7, 0.5]
    label = [1, 0, 1, 0, 1, 1]
    # predicted 1: idx 0, 1, 4, 5 -> tp 3, fp 1, fn 1, tn 1
    assert accuracy(prob, label) == pytest.approx(4 / 6)
    assert f1_score(prob, label) == pytest.approx(2 * 3 / (2 * 3 + 1 + 1))
    assert f1_score([0.1, 0.2], [0, 0]) == 0.0
    m = nav_metrics(224, 60, pred, true, prob[:4], label[:4])
    assert set(m.as_json()) >= {
        "resolution",
        "jpeg_quality",
        "rmse",
        "eva",
        "collision_acc",
        "collision_f1",
    }


def test_metrics_reject_bad_input() -> None:
    with pytest.raises(InputError, match="predictions for"):
        rmse([0.0], [0.0, 1.0])
    with pytest.raises(InputError, match=r"predictions\[1\] is nan"):
        rmse([0.0, math.nan], [0.0, 1.0])
    with pytest.raises(InputError, match="0 or 1"):
        accuracy([0.5], [2])


def synthetic(n: int, seed: int = 0) -> NavDataset:
    """Frames whose bright bar's column encodes the steering; collision = a big blob."""
    rng = np.random.default_rng(seed)
    steer = rng.uniform(-0.8, 0.8, n).astype(np.float32)
    coll = (rng.random(n) < 0.4).astype(np.uint8)
    imgs = rng.integers(40, 90, (n, 448, 448), dtype=np.uint8)
    for i in range(n):
        c = int(224 + steer[i] * 200)
        imgs[i, :, c - 24 : c + 24] = 220
        if coll[i]:
            imgs[i, 150:300, 150:300] = 10
    return NavDataset(imgs, steer, coll)


def with_road_pose(d: NavDataset) -> NavDataset:
    """``d`` with a road pose its images show: the bar's column is the lateral offset
    too, and the heading error is a fixed fraction of it."""
    lateral = d.steering_rad / 0.8
    return replace(d, road_pose=np.stack([lateral, 0.3 * lateral], axis=1).astype(np.float32))


def write_shard(path: Path, d: NavDataset) -> Path:
    np.savez(path, images=d.images, steering_rad=d.steering_rad, collision=d.collision)
    return path


def test_shards_load_and_bad_shards_are_named(tmp_path: Path) -> None:
    d = synthetic(4)
    good = write_shard(tmp_path / "a.npz", d)
    assert len(load_shards([good, good])) == 8
    bad = tmp_path / "b.npz"
    np.savez(bad, images=d.images, steering_rad=d.steering_rad)
    with pytest.raises(ConfigError, match=r"b\.npz: missing arrays \['collision'\]"):
        load_shards([good, bad])
    broken = tmp_path / "c.npz"
    broken.write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(ConfigError, match=r"c\.npz cannot be read"):
        load_shards([broken])
    with pytest.raises(ConfigError, match="no dataset shards"):
        load_shards([])


def test_batches_downscale_and_compress_as_at_run_time() -> None:
    d = synthetic(6)
    rng = np.random.default_rng(0)
    b = make_batch(d, np.arange(6), 112, rng, AugmentConfig(raw_prob=0.0, flip_prob=0.0))
    assert b.x.shape == (6, 1, 112, 112) and b.x.dtype == np.float32
    assert b.x.min() >= 0.0 and b.x.max() <= 1.0
    np.testing.assert_array_equal(b.steering_rad, d.steering_rad)
    assert b.road_pose is None
    flipped = make_batch(d, np.arange(6), 224, rng, AugmentConfig(raw_prob=1.0, flip_prob=1.0))
    np.testing.assert_allclose(flipped.steering_rad, -d.steering_rad)
    posed = with_road_pose(d)
    kept = make_batch(posed, np.arange(6), 112, rng, AugmentConfig(flip_prob=0.0))
    mirrored = make_batch(posed, np.arange(6), 112, rng, AugmentConfig(flip_prob=1.0))
    assert posed.road_pose is not None
    np.testing.assert_array_equal(kept.road_pose, posed.road_pose)
    # A mirrored frame is offset and yawed to the other side.
    np.testing.assert_array_equal(mirrored.road_pose, -posed.road_pose)
    img = d.images[0]
    assert jpeg_roundtrip(img, 0) is img
    assert (
        np.abs(jpeg_roundtrip(img, 10).astype(int) - img).mean()
        > np.abs(jpeg_roundtrip(img, 95).astype(int) - img).mean()
    )
    with pytest.raises(InputError, match="quality"):
        jpeg_roundtrip(img, 101)


def test_training_is_seeded_and_learns_a_visible_rule() -> None:
    d = synthetic(64)
    cfg = NavTrainConfig(
        epochs=2,
        steps_per_epoch=20,
        batch_size=16,
        resolutions_px=(112,),
        resolution_weights=(1.0,),
        threads=1,
        val_samples=32,
        augment=AugmentConfig(raw_prob=0.5, flip_prob=0.5),
    )
    val = synthetic(32, seed=1)
    _, h1 = train(cfg, d, val)
    _, h2 = train(cfg, d, val)
    assert [s.loss for s in h1.steps] == [s.loss for s in h2.steps]
    first = np.mean([s.mse for s in h1.steps[:5]])
    last = np.mean([s.mse for s in h1.steps[-5:]])
    assert last < 0.7 * first
    assert h1.epochs[-1].val[0].resolution == 112
    assert h1.steps[0].beta == 0.0 and h1.steps[-1].beta > 0.0
    assert h1.steps[0].k_mse == 16 and h1.steps[-1].k_mse < 16


def tiny(**changes: Any) -> NavTrainConfig:
    """A few steps of batch 8 at 112 px on one thread."""
    base = NavTrainConfig(batch_size=8, resolutions_px=(112,), resolution_weights=(1.0,), threads=1)
    return replace(base, **changes)


class SyntheticSource:
    """A FrameSource of synthetic frames, the next ones each time (seeded)."""

    def __init__(self, seed: int, road_pose: bool = False) -> None:
        self.seed = seed
        self.taken = 0
        self.road_pose = road_pose

    def take(self, n: int) -> NavDataset:
        self.taken += n
        d = synthetic(n, seed=self.seed * 1000 + self.taken)
        return with_road_pose(d) if self.road_pose else d

    def describe(self) -> str:
        return "synthetic frames"


def test_training_on_a_frame_source_refreshes_a_pool_and_repeats() -> None:
    cfg = tiny(epochs=2, steps_per_epoch=10, pool_size=24, pool_refresh=3)
    val = synthetic(16, seed=99)
    _, h1 = train(cfg, SyntheticSource(1), val)
    _, h2 = train(cfg, SyntheticSource(1), val)
    assert [s.loss for s in h1.steps] == [s.loss for s in h2.steps]
    assert h1.frames_seen == 24 + 20 * 3
    _, h3 = train(cfg, SyntheticSource(2), val)
    assert [s.loss for s in h3.steps] != [s.loss for s in h1.steps]


def test_frame_pool_replaces_frames_and_draws_batches_without_repeats() -> None:
    src = SyntheticSource(3)
    pool = FramePool(src, 10, 4, np.random.default_rng(0))
    before = pool.data.images.copy()
    index = pool.batch_index(6)
    assert len(set(index.tolist())) == 6
    changed = [i for i in range(10) if not np.array_equal(before[i], pool.data.images[i])]
    assert len(changed) == 4 and pool.frames_seen == 14
    with pytest.raises(ConfigError, match="refresh"):
        FramePool(src, 4, 5, np.random.default_rng(0))
    posed = FramePool(SyntheticSource(3, road_pose=True), 10, 4, np.random.default_rng(0))
    posed.source = SyntheticSource(4)  # a source whose frames lose their road pose
    with pytest.raises(ConfigError, match="with and without a road pose"):
        posed.batch_index(6)


def test_balanced_probabilities_equalise_the_steering_bins() -> None:
    from train.nav.loop import balanced_probabilities

    edges = (0.0, 0.1, 0.4, math.pi)
    steer = np.array([0.0] * 8 + [0.2, -0.3] + [2.0, 5.0])  # 5.0: beyond the last edge
    uniform = balanced_probabilities(steer, edges, 0.0, 10.0)
    np.testing.assert_allclose(uniform, 1 / 12)
    p = balanced_probabilities(steer, edges, 1.0, 10.0)
    np.testing.assert_allclose([p[:8].sum(), p[8:10].sum(), p[10:].sum()], [1 / 3] * 3)
    half = balanced_probabilities(steer, edges, 0.5, 10.0)
    assert p[0] < half[0] < uniform[0] and half.sum() == pytest.approx(1.0)
    capped = balanced_probabilities(np.array([0.0] * 99 + [1.0]), edges, 1.0, 3.0)
    # Weights relative to their mean (0.02): 1/99/0.02 for a straight, 50 capped to 3.
    assert capped[-1] / capped[0] == pytest.approx(3.0 / (1 / 99 / 0.02))


def test_a_balanced_pool_draws_the_rare_bends_more_often() -> None:
    from train.nav.loop import balanced_probabilities

    src = SyntheticSource(4)
    pool = FramePool(src, 200, 0, np.random.default_rng(0))
    pool.data.steering_rad[:] = 0.0
    pool.data.steering_rad[:10] = 0.5  # 5 % bends
    weigh = lambda s: balanced_probabilities(s, (0.0, 0.1, math.pi), 1.0, 100.0)  # noqa: E731
    drawn = np.concatenate([pool.batch_index(20, weigh) for _ in range(50)])
    assert 0.35 < np.mean(drawn < 10) < 0.65  # about half the draws, not 5 %


def test_an_auxiliary_head_learns_the_road_pose_the_frames_show() -> None:
    d = with_road_pose(synthetic(64))
    cfg = tiny(epochs=2, steps_per_epoch=20, batch_size=16, road_pose_weight=1.0)
    _, h = train(cfg, d)
    first = np.mean([s.pose_mse for s in h.steps[:5]])
    last = np.mean([s.pose_mse for s in h.steps[-5:]])
    assert last < 0.5 * first
    # The loss is the weighted sum: with the head, each step's loss carries its term.
    assert all(s.loss >= s.mse + s.pose_mse - 1e-6 for s in h.steps if s.beta == 0.0)
    _, plain = train(replace(cfg, road_pose_weight=0.0), d)
    assert all(s.pose_mse == 0.0 for s in plain.steps)
    with pytest.raises(ConfigError, match="road pose"):
        train(cfg, synthetic(16))


def test_shards_may_carry_a_road_pose(tmp_path: Path) -> None:
    d = with_road_pose(synthetic(4))
    assert d.road_pose is not None
    path = tmp_path / "posed.npz"
    np.savez(
        path,
        images=d.images,
        steering_rad=d.steering_rad,
        collision=d.collision,
        road_pose=d.road_pose,
    )
    loaded = load_shards([path])
    assert loaded.road_pose is not None
    np.testing.assert_array_equal(loaded.road_pose, d.road_pose)
    # Mixed with a shard without one: no road pose at all, not a partial target.
    assert load_shards([path, write_shard(tmp_path / "plain.npz", d)]).road_pose is None
    np.savez(
        path,
        images=d.images,
        steering_rad=d.steering_rad,
        collision=d.collision,
        road_pose=d.road_pose[:, :1],
    )
    with pytest.raises(ConfigError, match=r"posed\.npz: 4 images but road_pose \(4, 1\)"):
        load_shards([path])


@pytest.mark.parametrize("road_pose_weight", [0.0, 0.5])
def test_training_resumes_from_a_checkpoint_exactly(
    tmp_path: Path, road_pose_weight: float
) -> None:
    from train.nav.checkpoint import load_checkpoint, save_checkpoint

    cfg = tiny(
        epochs=3,
        steps_per_epoch=4,
        pool_size=16,
        pool_refresh=2,
        label_balance=0.5,
        road_pose_weight=road_pose_weight,
    )
    posed = road_pose_weight > 0
    val = synthetic(8, seed=99)
    model_a, whole = train(cfg, SyntheticSource(1, posed), val)

    saved: list[int] = []

    def stop_after_one(state: object) -> None:
        from train.nav.loop import TrainState

        assert isinstance(state, TrainState)
        if not saved:
            save_checkpoint(state, tmp_path, {"note": "x"})
            saved.append(state.step)

    train(cfg, SyntheticSource(1, posed), val, on_checkpoint=stop_after_one)
    state, extra = load_checkpoint(tmp_path)
    assert state.step == 4 and extra == {"note": "x"} and len(state.history.epochs) == 1
    assert (state.road_pose_head is not None) == posed
    assert state.pool is not None and (state.pool.road_pose is not None) == posed
    source = SyntheticSource(1, posed)
    source.taken = state.pool_frames_seen  # the source goes on where it stood
    model_b, resumed = train(cfg, source, val, resume=state)
    assert [s.loss for s in resumed.steps] == [s.loss for s in whole.steps]
    assert resumed.frames_seen == whole.frames_seen
    for a, b in zip(model_a.state_dict().values(), model_b.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    (tmp_path / "checkpoint.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ConfigError, match="cannot be read"):
        load_checkpoint(tmp_path)
    with pytest.raises(ConfigError, match="no checkpoint"):
        load_checkpoint(tmp_path / "missing")


def test_without_hard_mining_every_sample_counts_and_a_round_can_start_late() -> None:
    d = synthetic(32)
    cfg = tiny(epochs=1, steps_per_epoch=3, hard_mining=False, dronet_epoch_start=100.0)
    model, h = train(cfg, d)
    assert all(s.k_mse == 8 and s.k_bce == dronet_k(100.0, 8, 5) for s in h.steps)
    _, h_all = train(replace(cfg, hard_mining_bce=False), d)
    assert all(s.k_bce == 8 for s in h_all.steps)
    assert h.steps[0].beta == pytest.approx(dronet_beta(100.0))
    # A round that starts from trained weights (no step taken: they come back as given).
    again, _ = train(replace(cfg, epochs=0), d, init_state=model.state_dict())
    for a, b in zip(model.state_dict().values(), again.state_dict().values(), strict=True):
        assert torch.equal(a, b)


def test_eval_rows_carry_the_ratio_per_label_bin() -> None:
    true = np.array([0.05, 0.15, -0.15, 0.3, 0.5, 0.7, 1.2])
    pred = np.array([0.0, 0.3, -0.3, 0.3, 0.25, 0.7, 0.6])
    m = nav_metrics(448, 0, pred, true, np.zeros(7), np.zeros(7, int))
    bins = m.as_json()["ratio_by_label_bin"]
    assert [(b["lo_rad"], b["hi_rad"]) for b in bins][:3] == [(0.0, 0.1), (0.1, 0.2), (0.2, 0.4)]
    assert bins[-1]["hi_rad"] == pytest.approx(math.pi)
    assert bins[0]["ratio"] is None  # no ratio around zero
    assert bins[1] == {"lo_rad": 0.1, "hi_rad": 0.2, "ratio": pytest.approx(2.0), "n": 2}
    assert bins[3]["ratio"] == pytest.approx(0.5) and bins[4]["ratio"] == pytest.approx(1.0)
    assert sum(b["n"] for b in bins) == 7


def test_a_fine_tuning_round_goes_on_with_the_road_pose_head_trained_before(
    tmp_path: Path,
) -> None:
    """The head trained with a weight set is kept beside it and is where the next round's
    head starts (a fresh one would pull the trained features towards its random start);
    runs from before the head file have it in their checkpoint."""
    from train.nav.checkpoint import (
        ROAD_POSE_HEAD_NAME,
        load_road_pose_head,
        save_checkpoint,
        save_road_pose_head,
    )
    from train.nav.loop import TrainState

    cfg = tiny(epochs=1, steps_per_epoch=2, pool_size=16, pool_refresh=2, road_pose_weight=0.5)
    states: list[TrainState] = []
    model, _ = train(cfg, SyntheticSource(1, True), on_checkpoint=states.append)
    trained = states[-1].road_pose_head
    assert trained is not None
    save_checkpoint(states[-1], tmp_path / "old-run")
    assert not (tmp_path / "old-run" / ROAD_POSE_HEAD_NAME).is_file()
    from_checkpoint = load_road_pose_head(tmp_path / "old-run")
    assert from_checkpoint is not None
    assert all(torch.equal(trained[k], from_checkpoint[k]) for k in trained)
    save_road_pose_head(trained, tmp_path)
    head = load_road_pose_head(tmp_path)
    assert head is not None and all(torch.equal(trained[k], head[k]) for k in trained)
    # With no learning the head a round ends with is the one it started from.
    frozen = replace(cfg, lr=0.0)
    for init, same in ((head, True), (None, False)):
        after: list[TrainState] = []
        train(
            frozen,
            SyntheticSource(2, True),
            init_state=model.state_dict(),
            init_road_pose_head=init,
            on_checkpoint=after.append,
        )
        end = after[-1].road_pose_head
        assert end is not None
        assert all(torch.equal(trained[k], end[k]) for k in trained) == same
    assert load_road_pose_head(tmp_path / "no-such-run") is None
    save_road_pose_head(None, tmp_path / "old-run")  # nothing to remove: no error
    save_road_pose_head(None, tmp_path)  # weights with no head: a stale one goes
    assert not (tmp_path / ROAD_POSE_HEAD_NAME).is_file()
    save_road_pose_head(trained, tmp_path)
    (tmp_path / ROAD_POSE_HEAD_NAME).write_bytes(b"not a head")
    with pytest.raises(ConfigError, match="cannot be read"):
        load_road_pose_head(tmp_path)


class ConstantTeacher(torch.nn.Module):
    """A stand-in for a trained model: the same answer for every frame."""

    def __init__(self, steering_rad: float, collision_prob: float) -> None:
        super().__init__()
        self.answer = (steering_rad, collision_prob)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        ones = torch.ones(x.shape[0], 1)
        return ones * self.answer[0], ones * self.answer[1]


def test_distilled_targets_move_the_labels_to_the_teachers_mean() -> None:
    x = torch.zeros(2, 1, 112, 112)
    steer, coll = torch.tensor([0.0, 0.4]), torch.tensor([0.0, 1.0])
    teachers = [ConstantTeacher(0.2, 0.0), ConstantTeacher(0.6, 1.0)]  # mean 0.4, 0.5
    s, c = distilled_targets(teachers, x, steer, coll, 0.5)
    assert torch.allclose(s, torch.tensor([0.2, 0.4])) and torch.allclose(
        c, torch.tensor([0.25, 0.75])
    )
    s, c = distilled_targets(teachers, x, steer, coll, 1.0)
    assert torch.allclose(s, torch.tensor([0.4, 0.4])) and torch.allclose(
        c, torch.tensor([0.5, 0.5])
    )
    assert distilled_targets([], x, steer, coll, 1.0)[0] is steer  # no teacher: the labels


def test_a_student_learns_its_teachers_answer_instead_of_the_labels() -> None:
    d = synthetic(64)
    cfg = tiny(epochs=1, steps_per_epoch=40, batch_size=16, lr=3e-3, hard_mining=False)
    teacher = ConstantTeacher(0.6, 0.9)  # the labels: uniform over +-0.8 rad, mean ~0
    student, _ = train(replace(cfg, teacher_weight=1.0), d, teachers=[teacher])
    plain, _ = train(cfg, d)
    x = torch.from_numpy(
        make_batch(d, np.arange(32), 112, np.random.default_rng(0), AugmentConfig()).x
    )
    with torch.no_grad():
        taught, alone = student(x)[0].mean().item(), plain(x)[0].mean().item()
    assert abs(taught - 0.6) < abs(alone - 0.6) - 0.2  # pulled towards the teacher
    with pytest.raises(ConfigError, match="teacher"):
        train(replace(cfg, teacher_weight=1.0), d)  # a weight without a teacher
    with pytest.raises(ConfigError, match="teacher"):
        train(cfg, d, teachers=[teacher])  # a teacher with weight 0


def test_a_head_without_labels_has_no_loss_and_no_metrics() -> None:
    """Frames that say they have no collision label (a flight log) or no steering label
    (a DroNet collision experiment): that head's loss is 0 and its metrics NaN."""
    d = synthetic(32)
    zeros, ones = np.zeros(len(d), np.uint8), np.ones(len(d), np.uint8)
    no_coll = replace(d, collision_known=zeros)
    cfg = tiny(epochs=1, steps_per_epoch=3, dronet_epoch_start=100.0)
    _, h = train(cfg, no_coll, no_coll)
    assert all(s.bce == 0.0 and s.mse > 0.0 for s in h.steps)
    (m,) = h.epochs[-1].val
    assert math.isnan(m.collision_f1) and math.isfinite(m.rmse)
    no_steer = replace(d, steering_known=zeros, collision_known=ones)
    _, h = train(cfg, no_steer, no_steer)
    assert all(s.mse == 0.0 and s.bce > 0.0 for s in h.steps)
    (m,) = h.epochs[-1].val
    assert math.isnan(m.rmse) and math.isfinite(m.collision_acc)
    half = np.arange(len(d)) % 2
    m = nav_metrics(112, 0, d.steering_rad + 1.0, d.steering_rad, d.collision, d.collision, half)
    assert m.samples == len(d) and m.rmse == pytest.approx(1.0)


def test_a_trunk_starts_a_run_with_new_heads_and_can_stay_frozen() -> None:
    from a3d.nav.model import DroNetSPP

    torch.manual_seed(3)
    donor = DroNetSPP().state_dict()
    trunk = {k: v for k, v in donor.items() if not k.startswith(("steering.", "collision."))}
    d = synthetic(32)
    frozen, _ = train(tiny(epochs=1, steps_per_epoch=4, trunk_lr_scale=0.0), d, init_state=trunk)
    after = frozen.state_dict()
    assert all(torch.equal(after[k], v) for k, v in trunk.items())  # weights and BN stats
    assert not torch.equal(after["steering.weight"], donor["steering.weight"])  # new heads
    slow, _ = train(tiny(epochs=1, steps_per_epoch=4, trunk_lr_scale=0.1), d, init_state=trunk)
    assert not torch.equal(slow.state_dict()["stem.weight"], trunk["stem.weight"])
    with pytest.raises(ConfigError, match="do not fit"):
        train(tiny(epochs=1, steps_per_epoch=1), d, init_state={"stem.weight": torch.zeros(1)})
